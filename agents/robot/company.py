"""One process for every robot of a company (issue 19): `robot-agent company --folder F ...`.

A robot process costs about 100 MB (the interpreter, the chain client, the simulation's
libraries), so a company of 100 robots run one process each needs 10 GB. The company host
runs them in one process, each still itself: its own account key, ledger, status.json,
pricing and state machine (the unchanged `RobotAgent`). What they share is what is the same
for all of them: the interpreter and its libraries, the algod client, the market's app client
(one `Market`: within a round every robot's tick reads what the chain holds, so a job box one
robot read is not read again by the next), and the site file.

- **One loop, ticking each robot in turn.** A robot with work of its own ticks again after its
  `poll_s`; an idle one when the chain moves or after its `round_wait_s`, as in its own process.
- **One long poll for the idle robots**: when every robot is idle, the host alone waits for the
  next round (`Market.wait_for_round_after`); while some robot is busy, its ticks read the round
  (one read per `poll_s` for all of them) and the idle robots tick when it has moved, with no
  wait of their own.
- **Mapping stays off the loop**: each agent drives in its own mapping thread, as it always
  has, so a tick never waits for another robot's drive.
- **A robot that fails does not stop the others.** A network outage or a local error is waited
  out robot by robot, as `RobotAgent.run` does; anything else (a bug) is logged with its
  traceback and the robot is built again from its config and ledger, as a supervisor would
  restart its process, once its old mapping thread has finished.
- **SIGTERM stops all cleanly**: the tick under way ends, every ledger is saved, the process
  exits 0. A restart continues from the ledgers, as a restarted robot process does.
"""

from __future__ import annotations

import logging
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from agents.accounts import load_account
from agents.errors import UserError
from agents.market_check import open_market
from agents.robot.config import RobotConfig, load_robot_config
from agents.robot.retry import CHAIN, Backoff, failure_kind, local_text
from agents.robot.startup import open_store_and_state_dir, say_started
from agents.runtime import short_error
from agents.site import Site, load_site
from deploy.network import algorand_client
from market.client import Market

log = logging.getLogger("robot")
WATCHING_S = 30.0  # a quiet robot says it is there this often (as RobotAgent.run does)
RESTART_FIRST_S = 1.0  # a robot that failed is built again after this, doubling up to ...
RESTART_MAX_S = 30.0
MIN_WAIT_S = 0.05  # a long poll shorter than this is a sleep


# ---------------------------------------------------------------- which robots


def company_configs(
    folder: Path, company: str | None = None, robots: Sequence[str] | None = None
) -> list[Path]:
    """The robot configs of a market folder (`F/robots/NAME.toml`, as fleet.folder writes
    them) for one company, or the robots named; a UserError naming what is there otherwise."""
    robots_dir = folder / "robots"
    if not robots_dir.is_dir():
        raise UserError(f"{folder}: no robots/ folder of robot configs here")
    paths = sorted(robots_dir.glob("*.toml"))
    if robots:
        missing = [name for name in robots if not (robots_dir / f"{name}.toml").is_file()]
        if missing:
            have = ", ".join(sorted(p.stem for p in paths)) or "none"
            raise UserError(
                f"{robots_dir}: no config for robot(s) {', '.join(missing)} (has {have})"
            )
        chosen = [robots_dir / f"{name}.toml" for name in dict.fromkeys(robots)]
    else:
        chosen = paths
    configs = [load_robot_config(p) for p in chosen]
    if company is not None:
        companies = sorted({c.company for c in configs})
        configs = [c for c in configs if c.company == company]
        if not configs:
            raise UserError(
                f"{robots_dir}: no robot of company {company!r} "
                f"(companies: {', '.join(companies) or 'none'})"
            )
    for key, what in ((lambda c: c.name, "name"), (lambda c: c.state_dir.resolve(), "state_dir")):
        seen: dict[Any, Path] = {}
        for c in configs:
            if key(c) in seen:
                raise UserError(
                    f"{c.path} and {seen[key(c)]} give one {what} ({key(c)}): each robot needs "
                    "its own ledger"
                )
            seen[key(c)] = c.path
    others = sorted({c.company for c in configs})
    if len(others) > 1:
        raise UserError(
            f"one host runs one company's robots; these belong to {', '.join(others)} "
            "(choose them with --company)"
        )
    return [c.path for c in configs]


# ---------------------------------------------------------------- building the agents


@dataclass
class SharedClients:
    """What the company's robots share: one algod client (every robot's signer registered in
    it), one `Market` per app id, one `Site` per site file, and per app id the boxes of the
    jobs in their auctions (`RobotAgent._auctions`: a job's box holds what a bidder decides on
    unchanged until its reveal window ends, so the robot that sees a new job first reads it,
    and its company's other robots do not read it again: 160 jobs opened together cost 160
    box reads a company, not 160 a robot). The shared `Market` also reads the round once per
    `poll_s` for all of them (`Market.status_max_age_s`)."""

    algorand: Any
    markets: dict[int, Market] = field(default_factory=dict)
    sites: dict[Path, Site] = field(default_factory=dict)
    auctions: dict[int, dict[int, Any]] = field(default_factory=dict)

    def market(self, config: RobotConfig) -> Market:
        app_id = config.app_id if config.app_id is not None else _recorded_app_id(self.algorand)
        if app_id not in self.markets:
            where = f"{config.path} [market] app_id" if config.app_id else "the recorded market"
            self.markets[app_id] = open_market(self.algorand, app_id, where)
            self.markets[app_id].status_max_age_s = config.poll_s
        market = self.markets[app_id]
        # One round status for the host's busy robots: each sees a round at most its poll_s
        # old, as between two ticks of its own process (at 100 robots, 5.4 of a host's 8.3
        # requests a round were each busy robot reading the round).
        market.status_max_age_s = min(market.status_max_age_s, config.poll_s)
        return market

    def site(self, config: RobotConfig) -> Site:
        key = Path(config.site_path).resolve()
        if key not in self.sites:
            self.sites[key] = load_site(config.site_path)
        return self.sites[key]


def _recorded_app_id(algorand: Any) -> int:
    from deploy.market import DeployError, recorded_market

    try:
        return recorded_market(algorand).app_id
    except DeployError as exc:
        raise UserError(str(exc)) from None


def build_robot(config_path: Path, shared: SharedClients):
    """One robot's agent from its config, on the shared clients: the checks and steps of
    `robot-agent run`'s build_agent, with the algod client, market and site shared."""
    from agents.robot.agent import RobotAgent

    config = load_robot_config(config_path)
    site = shared.site(config)
    site.depot(config.name)
    store = open_store_and_state_dir(config)
    account = load_account(config.account, shared.algorand)
    market = shared.market(config)
    agent = RobotAgent(config, shared.algorand, account, market, store, site)
    agent._auctions = shared.auctions.setdefault(market.app_id, {})
    return agent


# ---------------------------------------------------------------- what the host needs of an agent
# RobotAgent.run() holds the loop of one robot; the host needs its parts one tick at a time.
# These few reads of the agent's insides stand in for hooks agent.py does not have (yet).


def _is_idle(agent: Any, tick: Any) -> bool:
    """RobotAgent._pause's rule: an idle robot waits for the next round, a busy one polls."""
    busy = tick.actions or agent.state.queue or not agent.state.registered
    return agent.config.round_wait_s > 0 and not busy


def _forget_reads(agent: Any) -> None:
    """After an outage or a fault, read every job again (as RobotAgent.run does; an agent
    without that cache has nothing to forget)."""
    cache = getattr(agent, "_auctions", None)
    if cache is not None:
        cache.clear()


def _stop_mapping(agent: Any, wait: bool = True) -> threading.Thread | None:
    """Stop the agent's mapping worker: nothing queued starts, and a drive under way runs to
    its end with its result dropped (its map is made again by the next agent, as after a robot
    process stops). With `wait`, the thread returned ends when the worker has."""
    executor = getattr(agent, "_executor", None)
    if executor is None:
        return None
    if not wait:
        executor.shutdown(wait=False, cancel_futures=True)
        return None
    waiter = threading.Thread(
        target=executor.shutdown,
        kwargs={"wait": True, "cancel_futures": True},
        name=f"stopping {agent.config.name}",
        daemon=True,
    )
    waiter.start()
    return waiter


# ---------------------------------------------------------------- the host


@dataclass
class RobotSlot:
    """One robot in the host: its agent (None while it waits to be built again) and when it
    ticks next."""

    config_path: Path
    name: str
    agent: Any = None
    due_at: float = 0.0  # time.monotonic(): it ticks by then at the latest
    after_round: int | None = None  # idle: it ticks as soon as the chain is past this round
    trouble: tuple[str, str] | None = None  # (kind, text) of the failure being waited out
    trouble_since: float = 0.0
    outage: Backoff = field(default_factory=lambda: Backoff(first_s=0.5, max_s=5.0))
    restarts: Backoff = field(
        default_factory=lambda: Backoff(first_s=RESTART_FIRST_S, max_s=RESTART_MAX_S)
    )
    stopping: threading.Thread | None = None  # a failed agent's mapping worker, ending
    said: float = field(default_factory=time.monotonic)
    crashes: int = 0


class CompanyHost:
    """Every robot of one company, ticked in turn in one loop (see the module's docstring)."""

    def __init__(
        self,
        slots: Sequence[RobotSlot],
        build: Callable[[Path], Any],
        on_robot: Callable[[str], None] = lambda name: None,
    ) -> None:
        self.slots = list(slots)
        self.build = build
        self.on_robot = on_robot  # who the next log lines are about
        self.seen_round = 0  # the highest round any tick or wait has seen
        self.ticking = False  # inside one robot's tick (SIGTERM then waits for its end)
        self.stop_requested = False
        self._wake = threading.Event()

    # ---- the loop

    def run(self, until: float | None = None) -> None:
        """Tick until `stop()` or the wall-clock time `until`."""
        while not self.stop_requested and (until is None or time.time() < until):
            self.step()
            if not self.stop_requested:
                self.wait()

    def step(self) -> None:
        """Tick every robot that is due, in turn."""
        for slot in self.slots:
            if self.stop_requested:
                return
            if not self._due(slot, time.monotonic()):
                continue
            self.ticking = True
            self.on_robot(slot.name)
            try:
                if slot.agent is None:
                    self._restart(slot)
                if slot.agent is not None:
                    self._tick(slot)
            finally:
                self.on_robot("")
                self.ticking = False

    def wait(self) -> None:
        """Until the next robot is due: one long poll of the next round when every robot is
        idle, else a sleep until the first busy robot's tick (whose status read tells the idle
        ones that the chain moved)."""
        now = time.monotonic()
        next_due = min((s.due_at for s in self.slots), default=now + 1.0)
        if next_due <= now or any(self._due(s, now) for s in self.slots):
            return  # (an idle robot that ticked before another saw the chain move)
        idle = [s.after_round for s in self.slots if s.after_round is not None]
        polling = [s for s in self.slots if s.after_round is None]
        if idle and not polling and next_due - now >= MIN_WAIT_S:
            market = self._a_market()
            if market is not None:
                try:
                    got = market.wait_for_round_after(min(idle), max_wait_s=next_due - now)
                except Exception:  # an outage: the ticks meet it, each robot on its own
                    self._wake.wait(min(1.0, next_due - now))
                    return
                self.seen_round = max(self.seen_round, got)
                return
        self._wake.wait(next_due - now)

    def stop(self) -> None:
        """End the loop after the tick under way (from another thread)."""
        self.stop_requested = True
        self._wake.set()

    def stop_after_tick(self) -> None:
        """The same from a signal handler, which must not take the wake event's lock (the
        interrupted code may hold it): raises KeyboardInterrupt to end a wait, and lets a
        tick under way end first."""
        self.stop_requested = True
        if not self.ticking:
            raise KeyboardInterrupt

    def _due(self, slot: RobotSlot, now: float) -> bool:
        return now >= slot.due_at or (
            slot.after_round is not None and self.seen_round > slot.after_round
        )

    def close(self) -> None:
        """Save every ledger and stop the mapping workers (a drive under way ends before the
        process does, its result dropped and made again after a restart, as for a robot
        process that stops)."""
        for slot in self.slots:
            if slot.agent is None:
                continue
            self.on_robot(slot.name)
            try:
                slot.agent.save()
            except OSError as exc:
                log.warning("saving the ledger failed: %s", local_text(exc))
            _stop_mapping(slot.agent, wait=False)
        self.on_robot("")

    # ---- one robot

    def _tick(self, slot: RobotSlot) -> None:
        agent = slot.agent
        try:
            tick = agent.tick()
        except Exception as exc:
            self._failed(slot, exc)
            return
        if slot.trouble is not None:
            what = "chain reachable" if slot.trouble[0] == CHAIN else "local error cleared"
            log.info("%s again after %.1f s", what, time.monotonic() - slot.trouble_since)
            slot.trouble = None
            slot.outage.reset()
        slot.restarts.reset()
        self.seen_round = max(self.seen_round, tick.round)
        for action in tick.actions:
            log.info("round %d: %s", tick.round, action)
        now = time.monotonic()
        if tick.actions:
            slot.said = now
        elif now - slot.said >= WATCHING_S:
            log.info("round %d: %s", tick.round, agent.watching())
            slot.said = now
        if _is_idle(agent, tick):
            slot.after_round = tick.round
            slot.due_at = now + agent.config.round_wait_s
        else:
            slot.after_round = None
            slot.due_at = now + agent.config.poll_s

    def _failed(self, slot: RobotSlot, exc: Exception) -> None:
        """An outage or a local error is waited out (said once); a bug restarts the robot."""
        slot.after_round = None
        _forget_reads(slot.agent)
        kind = failure_kind(exc)
        if kind is None:
            slot.crashes += 1
            what = f"{type(exc).__name__}: {short_error(exc)}"
            log.error("failed (%s); restarting it from its ledger", what, exc_info=exc)
            slot.stopping = _stop_mapping(slot.agent)
            slot.agent = None
            slot.due_at = time.monotonic() + slot.restarts.failed()
            return
        text = short_error(exc) if kind == CHAIN else local_text(exc)
        if slot.trouble is None or slot.trouble[0] != kind:
            slot.trouble_since = time.monotonic()
        if slot.trouble != (kind, text):
            if kind == CHAIN:
                log.warning("chain unreachable (%s); retrying", text)
            else:
                log.warning("local error, not the chain: %s; retrying", text)
        slot.trouble = (kind, text)
        slot.due_at = time.monotonic() + slot.outage.failed()

    def _restart(self, slot: RobotSlot) -> None:
        """Build the robot again from its config and ledger, once the failed agent's mapping
        thread has ended (two drives of one robot never write one map folder)."""
        if slot.stopping is not None and slot.stopping.is_alive():
            slot.due_at = time.monotonic() + 0.2
            return
        slot.stopping = None
        try:
            slot.agent = self.build(slot.config_path)
        except Exception as exc:
            wait = slot.restarts.failed()
            log.error("could not be built again (%s); retrying in %.0f s", short_error(exc), wait)
            slot.due_at = time.monotonic() + wait
            return
        log.info("restarted (%d jobs in its ledger)", len(slot.agent.state.jobs))

    def _a_market(self) -> Market | None:
        for slot in self.slots:
            if slot.agent is not None:
                return slot.agent.market
        return None


# ---------------------------------------------------------------- the command


class _RobotNames(logging.Filter):
    """Puts the robot a log line is about in front of it (`%(robot)s`), as each robot process
    names itself; lines of the host itself carry the company's name."""

    def __init__(self, company: str) -> None:
        super().__init__()
        self.company = company
        self.current = ""

    def filter(self, record: logging.LogRecord) -> bool:
        record.robot = self.current or self.company
        return True


def _configure_logging(company: str) -> _RobotNames:
    names = _RobotNames(company)
    handler = logging.StreamHandler(sys.stdout)
    handler.addFilter(names)
    handler.setFormatter(logging.Formatter("%(asctime)s %(robot)s: %(message)s", "%H:%M:%S"))
    logging.basicConfig(level=logging.INFO, handlers=[handler])
    return names


def run_company(config_paths: Iterable[Path], until: float | None = None) -> int:
    """Build every robot (a mistake in any config is one error line before anything runs),
    then run them until SIGTERM, Ctrl-C or `until`; every ledger is saved on the way out."""
    paths = list(config_paths)
    shared = SharedClients(algorand_client())
    agents = [build_robot(p, shared) for p in paths]
    company = agents[0].config.company
    names = _configure_logging(company)

    def about(name: str) -> None:
        names.current = name

    slots = [RobotSlot(p, a.config.name, a) for p, a in zip(paths, agents, strict=True)]
    host = CompanyHost(slots, lambda path: build_robot(path, shared), on_robot=about)
    log.info("hosting %d robot(s) of %s in one process", len(slots), company)
    for slot in slots:
        about(slot.name)
        say_started(slot.agent, log)
    about("")

    previous = signal.signal(signal.SIGTERM, lambda *_: host.stop_after_tick())
    try:
        host.run(until)
    except KeyboardInterrupt:  # SIGTERM during a wait, or Ctrl-C
        pass
    finally:
        signal.signal(signal.SIGTERM, previous)
        host.close()
    log.info("stopping; every robot's ledger is saved (%d robots)", len(slots))
    return 0

"""The robot agent's loop: watch the market, price, commit, reveal, map, deliver, get paid.

Each tick reads the chain (the job boxes and the round) and the robot's own ledger, and takes the
one step each job needs next; nothing is kept only in memory. A job's phases:

    (new job) --price and windows ok--> committing --commit lands--> committed --reveal--> revealed
    revealed --auction closed, we won--> won --mapped + deliver--> delivered --paid--> done
    revealed --another bid won--> lost (bond settled back)    committed --too late--> forfeited

A job is bid on only if the robot expects to honour it (agents.robot.readiness): the bond is one
it accepts to risk, and the reveal and delivery windows are long enough for what it has measured
of the chain's pace and of its own mapping, and (with `[bidding] min_orderer_score`) the
orderer's record does not show too many overturned rejections (agents.reputation), and its own
record meets the job's gate (market.client.gate_problem, what commit_bid checks). The orderer
closes its auctions; the robot closes one only when the orderer is late, and settles its own
revealed bid.

The salt and price are saved before the commit is sent, the delivery's files before the deliver
call, so a robot killed at any point and restarted carries on: it reveals what it committed,
re-sends a commit or delivery that did not land, and maps again a job whose map was lost.
"""

from __future__ import annotations

import hashlib
import logging
import math
import os
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from algokit_utils import AlgorandClient, SigningAccount

from agents.cost import format_algo
from agents.funds import group_cost, is_funds_error, shortfall, spendable
from agents.in_flight import clear_sent, mark_sent, may_still_land
from agents.ledger_key import bind_ledger, ledger_key
from agents.pricing import JobPricer
from agents.reputation import from_orderer_box, orderer_problem
from agents.robot.config import RobotConfig
from agents.robot.hold import QuietClock
from agents.robot.mapping_backend import backend_for
from agents.robot.readiness import Capacity, ChainPace, Smoothed, bid_problem, too_busy
from agents.robot.retry import CHAIN, Backoff, failure_kind, local_text
from agents.robot.state import (
    TERMINAL_PHASES,
    AuditEntry,
    AuditPhase,
    JobEntry,
    JobPhase,
    MappedJob,
    RobotState,
    StateStore,
    SurveyEntry,
    SurveyPhase,
)
from agents.robot.status import RobotStatus, write_status
from agents.runtime import learn_award_prices, median_price, short_error
from agents.site import Site, robot_world
from market.client import (
    MAX_COVERAGE,
    MIN_FEE,
    MIN_LISTING_PRICE,
    DisputeStage,
    Market,
    Status,
    bid_payment,
    gate_problem,
    new_salt,
)
from market.content import ContentStore
from market.events import EventFollower
from market.metadata import DeclaredQuality, GridParams, MapFiles, MapFrame, build_metadata
from sim.geometry import Pose

log = logging.getLogger("robot")
# What a bid costs in fees besides its bond and box: the commit's two transactions, the reveal
# and the settlement of a losing bid.
BID_FEES = 4 * MIN_FEE
WATCHING_S = 30.0  # a line at least this often while nothing happens

ZERO_ADDRESS = "AAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAY5HFKQ"
# Rounds after the reveal window before a robot closes an auction itself (the orderer's step).
CLOSE_GRACE_ROUNDS = 2


@dataclass
class Tick:
    """What one pass of the loop saw (for logs and the status file)."""

    round: int
    actions: list[str]


class RobotAgent:
    _budget: int | None = None  # what this tick's commitments may still lock (set per tick)

    def __init__(
        self,
        config: RobotConfig,
        algorand: AlgorandClient,
        account: SigningAccount,
        market: Market,
        store: ContentStore,
        site: Site,
    ) -> None:
        self.config = config
        self.algorand = algorand
        self.account = account
        self.address = account.address
        self.market = market
        self.store = store
        self.site = site
        config.state_dir.mkdir(parents=True, exist_ok=True)  # the status file goes there too
        self.ledger = StateStore(config.state_dir / "state.json")
        existed = self.ledger.path.exists()
        self.state: RobotState = self.ledger.load(config.name, self.address, market.app_id)
        existed = existed and self.ledger.path.exists()  # (another account's is moved aside)
        key = ledger_key(algorand, market.app_id)
        adopted = bind_ledger(self.state, key, self.ledger.path, existed=existed)
        if adopted:
            log.warning(adopted)
            self.ledger.save(self.state)
        pose = Pose(*self.state.pose) if self.state.pose else None
        self.world = robot_world(site, config.name, pose)
        self.planner = JobPricer(self.world, config.name, config.cost, config.mode)
        self.planner.restore(  # where the robot will be after the jobs it has won
            [h for h in (self._hexagon(j) for j in self.state.queue) if h]
        )
        self.last_path: list[list[float]] = []
        self._open_cells: set[int] = set()
        self._idle_since: float | None = None
        self.quiet = QuietClock(config.hold_rounds)
        self.pace = ChainPace()
        self.send_time = Smoothed(prior=0.5)  # seconds; measured from every send after that
        self.mapping_time = Smoothed(prior=config.expected_mapping_s)
        self._auction_running = False
        self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="mapping")
        self._mapping: tuple[str, int, Future] | None = None  # (kind, job id or cell, result)
        self.events = EventFollower(algorand, market.app_id, self.state.events_round)
        self.registration = Backoff(first_s=max(1.0, config.poll_s * 4))
        self.grid = market.goldberg_grid()
        self.audit_join = Backoff(first_s=max(1.0, config.poll_s * 4))
        self._audit_declined: str | None = None  # why the audit fee does not pay us
        self._jobs_seen = 0  # the market's job count at the last tick (for the quiet-spell line)
        self._auctions: dict[int, Any] = {}  # job id -> its box, read while it was open
        self._own_record: tuple[int, Any] | None = None  # (round read at, our Reputation)
        self.mapping_backend = backend_for(config, self.world, site, self.grid)
        self._unsaved = False  # the ledger has changes not yet on disk (_save_later)
        self._junk_delivered = 0  # deliveries made junk by the [cheat] of a test or demo

    # ------------------------------------------------------------------ the loop

    def save(self) -> None:
        self.ledger.save(self.state)
        self._unsaved = False

    def _save_later(self) -> None:
        """A change no send depends on (a pass, the jobs looked at): written with the tick's
        next save, at the latest when the tick ends. Lost in a crash, it only has the robot
        look at those jobs again. A fsynced write of the whole ledger for each of the 50 jobs
        of a new order that lie beyond its reach made a company host's ticks minutes long."""
        self._unsaved = True

    def run(self, until: float | None = None) -> None:
        """Tick forever (or until the wall-clock time `until`), riding out network outages and
        local failures (a full disk, a missing folder) with a back-off, each named as what it
        is. Anything else is a bug and stops the robot."""
        trouble: tuple[str, str] | None = None  # (kind, text) of the failure being waited out
        since = 0.0
        backoff = Backoff(first_s=min(2.0, self.config.poll_s * 4), max_s=5.0)
        said = time.time()
        while until is None or time.time() < until:
            try:
                tick = self.tick()
            except Exception as exc:
                self._auctions.clear()  # after an outage or a fault, read every job again
                kind = failure_kind(exc)
                if kind is None:
                    raise
                text = short_error(exc) if kind == CHAIN else local_text(exc)
                if trouble is None or trouble[0] != kind:
                    since = time.time()
                if trouble != (kind, text):  # say it once, not on every retry
                    if kind == CHAIN:
                        log.warning("chain unreachable (%s); retrying", text)
                    else:
                        log.warning("local error, not the chain: %s; retrying", text)
                trouble = (kind, text)
                time.sleep(backoff.failed())
                continue
            if trouble is not None:
                what = "chain reachable" if trouble[0] == CHAIN else "local error cleared"
                log.info("%s again after %.1f s", what, time.time() - since)
                trouble = None
                backoff.reset()
            for action in tick.actions:
                log.info("round %d: %s", tick.round, action)
            if tick.actions:
                said = time.time()
            elif time.time() - said >= WATCHING_S:  # a quiet robot still says it is there
                log.info("round %d: %s", tick.round, self.watching())
                said = time.time()
            self._pause(tick)

    def _pause(self, tick: Tick) -> None:
        """Wait for the chain to move rather than poll it: everything a robot reacts to comes
        with a new block (deadlines are rounds), so an idle robot long-polls for the next
        round, at most `round_wait_s` (its timed work, retries and the idle survey, waits no
        longer than that). A robot with work of its own (actions this tick, won jobs to map)
        or not yet registered ticks again after `poll_s`. A failed wait is the next tick's to
        meet (the outage handling of `run`)."""
        wait_s = self.config.round_wait_s
        if wait_s <= 0 or tick.actions or self.state.queue or not self.state.registered:
            time.sleep(self.config.poll_s)
            return
        try:
            self.market.wait_for_round_after(tick.round, max_wait_s=wait_s)
        except Exception:
            time.sleep(self.config.poll_s)

    def watching(self) -> str:
        """One line for a quiet spell: what the robot has and waits for. It reads nothing from
        the chain (it runs outside the outage handling of `run`): the job count is the last
        tick's."""
        bids = self._bids_open()
        mapping = f", mapping job {self.state.queue[0]}" if self.state.queue else ""
        return (
            f"watching the market: {self._jobs_seen} job(s) so far, "
            f"{bids} bid(s) of ours open, {len(self.state.queue)} won job(s) to map{mapping}"
        )

    def tick(self) -> Tick:
        """One pass over the robot's jobs on one read of the chain's round and the app's global
        state (Market.tick): a box read twice in a tick is read once, until a send of ours."""
        with self.market.tick():
            try:
                return self._tick()
            finally:
                if self._unsaved:
                    self.save()

    def _tick(self) -> Tick:
        actions: list[str] = []
        self._open_cells: set[int] = set()
        self._auction_running = False  # a job in its commit or reveal window
        self._budget = None
        current = self._round()
        self.pace.observe(current)
        if not self.state.registered:
            if self.registration.due():
                actions.append(self._register())
            if not self.state.registered:  # nothing to bid with: wait for the next attempt
                self._write_status(current)
                return Tick(current, actions)
        job_count = self._jobs_seen = self.market.job_count()
        looked_at = self._jobs_to_look_at(job_count)
        for job_id in looked_at:
            action = self._step_job(job_id, current)
            if action:
                actions.append(action)
        self.quiet.observe(current, self._auction_running)
        action = self._audit_duty(current)
        if action:
            actions.append(action)
        action = self._map_next(current)
        if action:
            actions.append(action)
        action = self._maybe_survey(current)
        if action:
            actions.append(action)
        self._keep_watching(looked_at, job_count)
        self._write_status(current)
        return Tick(current, [a for a in actions if a])

    def _round(self) -> int:
        return self.market.last_round()

    # ------------------------------------------------------------------ registration

    def _register(self) -> str:
        if self.market.provider(self.address) is None:
            try:
                self._timed(self.market.register_provider, self.config.company)
            except Exception as exc:
                if failure_kind(exc) == CHAIN:
                    raise  # an outage, not a refusal: run() waits for the chain
                why = self._why_refused(
                    exc,
                    lambda: self.market.compose_register_provider(
                        self.address, self.config.company
                    ),
                    f"registering as a provider of {self.config.company}",
                )
                wait = self.registration.failed()
                return f"registration failed: {why}; retrying in {wait:.0f} s"
            action = (
                f"registered as a provider of {self.config.company} "
                f"(stake {format_algo(int(self.market.rules.provider_stake))})"
            )
        else:
            action = f"already registered as a provider of {self.config.company}"
        self.registration.reset()
        self.state.registered = True
        self.save()
        return action

    def _why_refused(self, exc: BaseException, compose: Any, what: str) -> str:
        """Why the chain refused a group: for a shortfall, the account's figures (the group's
        cost built again, not sent); else the chain's own words."""
        if not is_funds_error(exc):
            return short_error(exc)
        try:
            need = group_cost(compose(), self.address)
            return shortfall(self.address, spendable(self.algorand, self.address), need, what)
        except Exception:  # the explanation must not hide the refusal
            return f"the account {self.address} cannot pay for it ({short_error(exc)})"

    # ------------------------------------------------------------------ one job

    def _step_job(self, job_id: int, current: int) -> str | None:
        entry = self.state.entry(job_id)
        if entry is not None and entry.phase in TERMINAL_PHASES:
            return None
        job = self._job_in_auction(job_id, current)
        if job is not None and job.status == Status.OPEN:
            self._open_cells.add(int(job.cell_id))
            self._auction_running |= current <= int(job.reveal_end)
        if entry is None:
            return self._consider(job_id, job, current)
        if entry.phase == JobPhase.DEFENDED:
            return self._follow_defence(job_id, job, entry, current)
        if job is None:  # the box is gone: the job and every bid on it are settled
            return self._finished(job_id, entry)
        phase = entry.phase
        if phase == JobPhase.COMMITTING:
            return self._commit(job_id, job, entry, current)
        if phase == JobPhase.COMMITTED:
            return self._reveal(job_id, job, entry, current)
        if phase == JobPhase.REVEALED:
            return self._await_award(job_id, job, entry, current)
        if phase == JobPhase.DELIVERED and job.status == Status.DISPUTED:
            return self._answer_rejection(job_id, job, entry)
        if phase == JobPhase.DELIVERED:
            return self._await_payment(job_id, job, entry, current)
        if (
            phase == JobPhase.WON
            and job.winner == self.address
            and job.status
            in (
                Status.DELIVERED,
                Status.PAID,
                Status.SETTLED,
            )
        ):  # the delivery landed but the robot stopped before it could write that down
            entry.phase = JobPhase.DELIVERED
            entry.asset = int(job.asset)
            self._unqueue(job_id)
            self.save()
            return f"job {job_id}: delivery found on chain (NFT {entry.asset})"
        if phase == JobPhase.WON and job.status != Status.AWARDED:
            entry.phase = JobPhase.FAILED
            entry.reason = f"job is {Status(job.status).name} before delivery"
            self._unqueue(job_id)
            self.save()
            return f"job {job_id}: {entry.reason}"
        return None

    def _job_in_auction(self, job_id: int, current: int) -> Any:
        """The job's box, or the copy read in an earlier round while it provably holds: an open
        job stays open, with the fields the robot decides on, until its reveal window has ended
        (close_auction needs a later round; only the bid counters move, and those are read
        after). So a job waiting for its windows is read once, not every round."""
        known = self._auctions.get(job_id)
        if known is not None and current <= int(known.reveal_end):
            return known
        job = self.market.job(job_id)
        if job is not None and job.status == Status.OPEN and current <= int(job.reveal_end):
            self._auctions[job_id] = job
        else:
            self._auctions.pop(job_id, None)
        return job

    def _consider(self, job_id: int, job: Any, current: int) -> str | None:
        if job is None:
            return None
        if job.status != Status.OPEN or current + 1 > job.commit_end:
            return None  # not biddable any more; nothing to remember
        hexagon = self.site.hexagon_of(int(job.cell_id))
        reason = ""
        if job.orderer == self.address:
            reason = "our own order"
        elif hexagon is None:
            reason = f"cell {job.cell_id} is outside the site"
        elif (away := self._beyond_reach(hexagon)) is not None:
            reach = self.config.reach_m
            reason = (
                f"cell {job.cell_id} is {away:.0f} m from our depot, beyond our {reach:g} m reach"
            )
        elif len(self.state.queue) >= self.config.max_queue:
            return None  # busy: look again next tick while the window is open
        else:
            reason = self._orderer_problem(job.orderer) or self._gate_problem(job, current) or ""
            capacity = None if reason else self._capacity()  # one count for both checks
            if capacity and too_busy(capacity, delivery_rounds=int(job.windows.delivery)):
                return None  # our won jobs and open bids fill its window: look again next tick
        if reason:
            self.state.set(
                job_id, JobEntry(cell_id=int(job.cell_id), phase=JobPhase.PASSED, reason=reason)
            )
            self._save_later()
            return f"job {job_id}: pass ({reason})"
        quote = self.planner.quote(hexagon)
        price = quote.price_microalgo
        if not quote.reachable:
            reason = "the planner finds no way through the hexagon"
        elif price > job.max_price:
            reason = f"price {price} above the orderer's max {job.max_price}"
        else:
            reason = bid_problem(
                capacity,
                bond=int(job.bond),
                reveal_rounds=int(job.windows.reveal),
                delivery_rounds=int(job.windows.delivery),
            )
        if reason:
            entry = JobEntry(cell_id=int(job.cell_id), phase=JobPhase.PASSED, reason=reason)
            entry.quote = quote.as_dict()
            self.state.set(job_id, entry)
            self._save_later()
            return f"job {job_id}: pass ({reason})"
        entry = JobEntry(
            cell_id=int(job.cell_id),
            phase=JobPhase.COMMITTING,
            price=price,
            salt=new_salt().hex(),
            quote=quote.as_dict(),
        )
        self.state.set(job_id, entry)
        self.save()  # the salt is on disk before the commitment is on chain
        return self._commit(job_id, job, entry, current)

    def _beyond_reach(self, hexagon: str) -> float | None:
        """The hexagon's distance from our depot when it lies beyond our service area (a robot
        of a large site serves its part of it: the bids, fees and quotes of the rest would be
        spent where a nearer robot is cheaper), else None."""
        if self.config.reach_m <= 0:
            return None
        depot = self.site.depot(self.config.name)
        x, y = self.world.hexagon(hexagon).centre
        away = math.hypot(float(x) - depot.x, float(y) - depot.y)
        return away if away > self.config.reach_m else None

    def _orderer_problem(self, orderer: str) -> str | None:
        """Why the orderer's record keeps us from bidding (one box read, only with a minimum)."""
        minimum = self.config.min_orderer_score
        if minimum <= 0:
            return None
        standing = from_orderer_box(self.market.orderer_record(orderer))
        return orderer_problem(standing, min_score=minimum)

    def _gate_problem(self, job: Any, current: int) -> str | None:
        """Why the job's gate (min_jobs, min_score_bps, checked on chain by commit_bid) would
        refuse our commitment, so that a doomed commit never costs a fee. Only a gated job reads
        our record: one box read a round (the record changes only with a block)."""
        if job.detail.min_jobs == 0 and job.detail.min_score_bps == 0:
            return None
        if self._own_record is None or self._own_record[0] != current:
            self._own_record = (current, self.market.reputation(self.address))
        return gate_problem(self._own_record[1], job.detail)

    def _capacity(self) -> Capacity:
        return Capacity(
            round_s=self.pace.round_s(),
            send_s=self.send_time.value,
            poll_s=self.config.poll_s,
            mapping_s=self.mapping_time.value,
            queue_ahead=len(self.state.queue),
            bids_open=self._bids_open(),
            hold_rounds=self.config.hold_rounds,
            max_bond=self.config.max_bond_microalgo,
        )

    def _bids_open(self) -> int:
        """Our bids whose auction is not decided yet (each may still win)."""
        open_phases = (JobPhase.COMMITTING, JobPhase.COMMITTED, JobPhase.REVEALED)
        return sum(1 for e in self.state.jobs.values() if e.phase in open_phases)

    def _timed(self, call: Any, *args: Any, **kwargs: Any) -> Any:
        """Send one transaction, learning how long the robot's sends take to land."""
        started = time.monotonic()
        result = call(self.address, *args, **kwargs)
        self.send_time.add(time.monotonic() - started)
        return result

    def _commit(self, job_id: int, job: Any, entry: JobEntry, current: int) -> str | None:
        """Commit the sealed bid. It is sent without waiting for its block (`Market.submit`),
        so the commitments and reveals due in one tick go into the same round, not one round
        each; the next ticks read the bid box to learn that it landed, and send again only
        if the node refused or forgot the last attempt (`_still_in_flight`)."""
        if self.market.bid(job_id, self.address) is not None:
            sent = clear_sent(entry)
            entry.phase = JobPhase.COMMITTED
            self.save()
            if not sent:
                return f"job {job_id}: commitment found on chain"
            return (
                f"job {job_id}: committed a sealed bid for cell {entry.cell_id} "
                f"({format_algo(entry.price)}, hidden until the reveal; bond {format_algo(job.bond)})"
            )
        if current + 1 > job.commit_end or job.status != Status.OPEN:
            entry.phase = JobPhase.PASSED
            entry.reason = "commit window closed before the commitment landed"
            self.save()
            return f"job {job_id}: {entry.reason}"
        if self._still_in_flight(job_id, entry, current, "commitment"):
            return None
        need = bid_payment(int(job.bond)) + BID_FEES
        if not self._can_lock(need):
            return None  # the bids in flight take what we have: again next tick, while it opens
        salt = bytes.fromhex(entry.salt)
        compose = partial(
            self.market.compose_commit_bid, self.address, job_id, price=entry.price, salt=salt
        )
        try:
            sent = self.market.submit(compose())
        except Exception as exc:
            if failure_kind(exc) == CHAIN:
                raise
            why = self._why_refused(exc, compose, f"the bid bond for job {job_id}")
            return f"job {job_id}: commit failed, will retry ({why})"
        mark_sent(entry, sent, current)
        self._budget = (self._budget or 0) - need
        self.save()
        return f"job {job_id}: sent a sealed bid"

    def _can_lock(self, need: int) -> bool:
        """Whether our spendable balance, less what the commitments we sent and have not yet
        seen land will lock, pays for one more bid: a robot that waited for each commitment
        learned this from the chain; one that does not wait must count its own sends, or its
        surplus commitments fail in the block and leave nothing for its reveals' fees."""
        if self._budget is None:
            in_flight = 0
            for key, e in self.state.jobs.items():
                if e.phase != JobPhase.COMMITTING or not e.in_flight_tx:
                    continue
                job = self._auctions.get(int(key))  # an open job's box, read this tick
                if job is not None:
                    in_flight += bid_payment(int(job.bond)) + BID_FEES
            self._budget = self.market.spendable(self.address) - in_flight
        return self._budget >= need

    def _still_in_flight(self, job_id: int, entry: JobEntry, current: int, what: str) -> bool:
        """Whether our last send of this step may still land: yes until `in_flight_until`, and
        after that for as long as the node holds it unrefused. A refused or forgotten one is
        named in the log, and the caller sends it again."""
        landing, why = may_still_land(self.market, entry, current)
        if not landing and why:
            log.info("job %d: our %s did not land (%s); sending it again", job_id, what, why)
        return landing

    def _revealed(self, job_id: int, entry: JobEntry) -> str | None:
        sent = clear_sent(entry)
        entry.phase = JobPhase.REVEALED
        self.save()
        return f"job {job_id}: revealed our bid of {format_algo(entry.price)}" if sent else None

    def _reveal(self, job_id: int, job: Any, entry: JobEntry, current: int) -> str | None:
        """Reveal in the reveal window, sent like the commitment (no wait for the block)."""
        if job.status != Status.OPEN or current + 1 > job.reveal_end:
            bid = self.market.bid(job_id, self.address)
            if bid is not None and bid.revealed:
                return self._revealed(job_id, entry)
            entry.phase = JobPhase.FORFEITED
            entry.reason = "reveal window missed: the bond is burned"
            self.save()
            self._settle_own_bid(job_id, entry)
            return f"job {job_id}: {entry.reason}"
        if current < job.commit_end:
            return None  # the reveal window opens after commit_end
        bid = self.market.bid(job_id, self.address)
        if bid is not None and bid.revealed:
            return self._revealed(job_id, entry)
        if self._still_in_flight(job_id, entry, current, "reveal"):
            return None
        try:
            sent = self.market.submit(
                self.market.compose_reveal_bid(
                    self.address,
                    job_id,
                    price=entry.price,
                    salt=bytes.fromhex(entry.salt),
                )
            )
        except Exception as exc:
            if failure_kind(exc) == CHAIN:
                raise
            return f"job {job_id}: reveal failed, will retry ({short_error(exc)})"
        mark_sent(entry, sent, current)
        self.save()
        return f"job {job_id}: sent our reveal"

    def _await_award(self, job_id: int, job: Any, entry: JobEntry, current: int) -> str | None:
        if job.status == Status.OPEN:
            if current < job.reveal_end + CLOSE_GRACE_ROUNDS:
                return None  # closing is the orderer's step; we take it only when it is late
            try:
                self.market.close_auction(self.address, job_id)
            except Exception as exc:
                job = self.market.job(job_id)
                if job is not None and job.status == Status.OPEN:
                    return f"job {job_id}: close failed, will retry ({short_error(exc)})"
            job = self.market.job(job_id)
            if job is None or job.status == Status.OPEN:
                return None
        if job.winner == self.address and job.status == Status.AWARDED:
            entry.phase = JobPhase.WON
            entry.paid = int(job.price)
            self.planner.won(self.site.hexagon_of(entry.cell_id))  # its cheapest place
            self.state.queue.append(job_id)
            self._follow_planner_order()
            self.save()
            return f"job {job_id}: WON cell {entry.cell_id} at {format_algo(job.price)}"
        entry.phase = JobPhase.LOST
        if job.status != Status.EXPIRED:
            entry.reason = f"another bid won at {format_algo(job.price)}"
        elif job.reveals < job.bids:
            entry.reason = "auction void: a bid was left sealed"
        else:
            entry.reason = "job expired"
        self.save()
        self._settle_own_bid(job_id, entry)
        return f"job {job_id}: lost ({entry.reason})"

    def _settle_own_bid(self, job_id: int, entry: JobEntry) -> None:
        """Get back the bid box's deposit (and the bond, if the bid was revealed). Sent without
        waiting for its block (`Market.submit`): a robot that lost 60 auctions at once settles
        them all in one round, not one a round, and its next windows do not wait behind them.
        The node refuses a settlement that cannot pass at once; one that fails in its block
        (another bid of the job settled first) leaves the bid to the orderer, who settles a
        late robot's revealed bid with the same refund to it (SETTLE_GRACE_ROUNDS)."""
        if entry.bid_settled or self.market.bid(job_id, self.address) is None:
            entry.bid_settled = True
            self.save()
            return
        try:
            self.market.submit(
                self.market.compose_settle_bid(self.address, job_id, bidder=self.address)
            )
        except Exception as exc:
            if self.market.bid(job_id, self.address) is not None:
                log.info(
                    "job %d: settling our bid failed (%s); the orderer settles it once we are late",
                    job_id,
                    short_error(exc),
                )
                return  # (else somebody settled it for us meanwhile)
        entry.bid_settled = True
        self.save()

    def _await_payment(self, job_id: int, job: Any, entry: JobEntry, current: int) -> str | None:
        if job.status in (Status.SETTLED, Status.PAID):
            return self._finished(job_id, entry)
        if job.status == Status.DELIVERED and current >= job.accept_end:
            try:
                self.market.claim_payment(self.address, job_id)
            except Exception as exc:
                return f"job {job_id}: claim failed, will retry ({short_error(exc)})"
            entry.phase = JobPhase.DONE
            entry.reason = "claimed: the orderer did not accept in time"
            self.save()
            return f"job {job_id}: claimed {format_algo(entry.paid)} after the acceptance deadline"
        return None

    # ------------------------------------------------------------------ serving as an auditor

    def _audit_duty(self, current: int) -> str | None:
        """In the audit pool when the config says so; when drawn (the pool box counts our
        pending audits), find the dispute, drive to its spots, score the delivered map and
        report before the deadline."""
        if not self.config.audit.enabled:
            return None
        member = self.market.auditor(self.address)
        if member is None:
            if not self.audit_join.due() or self._audit_declined:
                return None
            problem = self._audit_fee_problem()
            if problem:
                self._audit_declined = problem
                return f"not joining the audit pool: {problem}"
            try:
                self._timed(self.market.join_audit_pool)
            except Exception as exc:
                wait = self.audit_join.failed()
                return (
                    f"joining the audit pool failed ({short_error(exc)}); retrying in {wait:.0f} s"
                )
            self.audit_join.reset()
            stake = int(self.market.dispute_rules.audit_stake)
            return f"joined the audit pool (stake {stake} microalgo)"
        open_audits = [
            a
            for a in self.state.audits.values()
            if a.phase in (AuditPhase.SURVEYING, AuditPhase.SCORED)
        ]
        if not open_audits and int(member.busy) > 0:
            found = self._find_audit()
            if found is None:
                return None
            open_audits = [found]
            self.save()
            return f"drawn to audit job {found.job_id} (cell {found.cell_id}) by round {found.deadline}"
        for audit in open_audits:
            dispute = self.market.dispute(audit.job_id)
            ours = (
                dispute is not None
                and dispute.stage == DisputeStage.AUDIT
                and dispute.auditor == self.address
            )
            if not ours or current > audit.deadline:
                # our report landed before a restart (the dispute moved on with it), or not
                landed = audit.phase == AuditPhase.SCORED and (
                    dispute is None or (dispute.reported and dispute.auditor == self.address)
                )
                audit.phase = AuditPhase.REPORTED if landed else AuditPhase.MISSED
                if not landed:
                    audit.reason = audit.reason or "the audit window closed before our report"
                self.save()
                return f"audit of job {audit.job_id}: {audit.phase}"
            if audit.phase == AuditPhase.SCORED:
                return self._report(audit)
            if self._mapping is None:
                return self._start_audit(audit)
        return None

    def _audit_fee_problem(self) -> str | None:
        """Whether the market's audit fee pays for our drive to the spots (agents.auditor)."""
        from agents.auditor import audit_estimate, audit_fee_problem
        from sim.external_map import cell_polygon

        cells = [
            (cell_polygon(self.grid, cell), np.array(self._cell_offset(cell)))
            for cell in self.site.cell_ids
        ]
        rules = self.market.dispute_rules
        start = np.array(self.world.robot(self.config.name).estimate().xy)
        estimate = audit_estimate(self.config.cost, start, cells, int(rules.spots))
        return audit_fee_problem(fee=int(rules.audit_fee), estimate=estimate)

    def _find_audit(self) -> AuditEntry | None:
        for job_id in range(self.market.job_count(), 0, -1):
            if str(job_id) in self.state.audits:
                continue
            job = self.market.job(job_id)
            if job is None or job.status != Status.DISPUTED:
                continue
            dispute = self.market.dispute(job_id)
            if dispute.stage == DisputeStage.AUDIT and dispute.auditor == self.address:
                audit = AuditEntry(
                    job_id=job_id,
                    cell_id=int(job.cell_id),
                    phase=AuditPhase.SURVEYING,
                    mix=bytes(dispute.mix).hex(),
                    deadline=int(dispute.deadline),
                )
                self.state.audits[str(job_id)] = audit
                return audit
        return None

    def _start_audit(self, audit: AuditEntry) -> str:
        from agents.audit import sample_spots
        from agents.auditor import survey_spots
        from sim.external_map import cell_polygon

        hexagon_id = self.site.hexagon_of(audit.cell_id)
        if hexagon_id is None:
            audit.reason = f"cell {audit.cell_id} is outside our site: we cannot survey it"
            self.save()
            return f"audit of job {audit.job_id}: {audit.reason}"
        job = self.market.job(audit.job_id)
        polygon = cell_polygon(self.grid, audit.cell_id)
        spots = sample_spots(
            bytes.fromhex(audit.mix), polygon, int(self.market.dispute_rules.spots)
        )
        offset = np.array(self._cell_offset(audit.cell_id))
        hexagon = self.world.hexagon(hexagon_id)
        resolution = int(job.detail.resolution_mm) / 1000.0
        future = self._executor.submit(
            survey_spots, self.world, self.config.name, hexagon, spots + offset, resolution
        )
        self._mapping = ("audit", audit.job_id, future)
        return f"audit of job {audit.job_id}: driving to {len(spots)} sample spots of cell {audit.cell_id}"

    def _audit_surveyed(self, job_id: int, future: Future) -> str:
        from agents.audit import sample_spots
        from agents.auditor import delivered_map, evidence_json, score_delivery
        from agents.market_view import fetch_map
        from sim.external_map import cell_polygon

        audit = self.state.audits[str(job_id)]
        try:
            survey = future.result()
        except Exception as exc:
            log.exception("surveying the spots of job %s failed", job_id)
            return f"audit of job {job_id}: survey failed, will retry ({short_error(exc)})"
        self.state.pose = self.world.robot(self.config.name).pose.as_list()
        job = self.market.job(job_id)
        polygon = cell_polygon(self.grid, audit.cell_id)
        spots = sample_spots(
            bytes.fromhex(audit.mix), polygon, int(self.market.dispute_rules.spots)
        )
        offset = self._cell_offset(audit.cell_id)

        def load():
            info = fetch_map(self.algorand, self.market, self.store, int(job.asset))
            if info is None or info.metadata is None:
                why = "; ".join(info.problems) if info is not None else "not a map NFT"
                raise ValueError(why)
            return delivered_map(self.store, info.metadata, offset)

        scores, problem = score_delivery(survey, offset, spots, load)
        evidence = evidence_json(
            job_id=job_id, cell_id=audit.cell_id, spots=spots, scores=scores, survey=survey,
            problem=problem,
        )  # fmt: skip
        audit.evidence_cid = str(self.store.put(evidence))
        audit.scores = [s.score for s in scores]
        audit.reason = problem
        audit.phase = AuditPhase.SCORED
        self.save()
        return self._report(audit)

    def _report(self, audit: AuditEntry) -> str:
        from market.content.cid import parse_cid

        digest = bytes(parse_cid(audit.evidence_cid).raw_digest)
        try:
            self._timed(self.market.report, audit.job_id, audit.scores, digest)
        except Exception as exc:
            return f"audit of job {audit.job_id}: report failed, will retry ({short_error(exc)})"
        audit.phase = AuditPhase.REPORTED
        self.save()
        return f"audit of job {audit.job_id}: reported scores {audit.scores} (evidence {audit.evidence_cid})"

    # ------------------------------------------------------------------ a rejected delivery

    def delivery_problems(self, job: Any, entry: JobEntry) -> list[str]:
        """Our own check of what we delivered: the map we stored is the one on chain (files,
        content hash, metadata CID = the NFT's reserve) and meets the order as declared."""
        result = entry.result
        if result is None or not entry.map_dir or not entry.metadata_cid:
            return ["no record of the delivered map"]
        problems = []
        pgm = Path(entry.map_dir) / "map.pgm"
        try:
            digest = hashlib.sha256(pgm.read_bytes()).hexdigest()
        except OSError as exc:
            return [f"the delivered map's file is gone ({exc})"]
        if digest != result.content_hash or bytes.fromhex(digest) != bytes(job.content_hash):
            problems.append("the map file is not the content hash delivered on chain")
        if self._reserve_digest(int(job.asset)) != result.cid_digest:
            problems.append("the NFT's metadata CID is not the one we stored")
        try:
            from market.metadata import parse_metadata

            meta = parse_metadata(self.store.get(entry.metadata_cid))
            if meta.files.pgm_sha256 != digest:
                problems.append("the metadata names another map file")
        except Exception as exc:  # not fetchable or not hex-map metadata
            problems.append(f"our metadata cannot be read back ({short_error(exc)})")
        if result.coverage_permille < int(job.detail.min_coverage):
            problems.append(f"coverage {result.coverage_permille} per mille is below the order")
        if int(job.coverage) > result.coverage_permille:
            problems.append("more coverage was declared on chain than the map has")
        return problems

    def _answer_rejection(self, job_id: int, job: Any, entry: JobEntry) -> str:
        """The orderer rejected our delivery: defend (prepay the audit) if our own check of it
        passes, else concede at once (silence would concede too, only later)."""
        problems = self.delivery_problems(job, entry)
        dispute = self.market.dispute(job_id)
        try:
            if problems:
                self._timed(self.market.concede, job_id)
            elif dispute is not None and dispute.stage == DisputeStage.REJECTED:
                self._timed(self.market.defend, job_id)
        except Exception as exc:
            return f"job {job_id}: answering the rejection failed, will retry ({short_error(exc)})"
        if problems:
            entry.phase = JobPhase.CONCEDED
            entry.reason = f"conceded: {'; '.join(problems)}"
            self.save()
            return f"job {job_id}: rejected by the orderer; {entry.reason}"
        entry.phase = JobPhase.DEFENDED
        entry.reason = "rejected; defended (our check of the map passes)"
        self.save()
        return f"job {job_id}: rejected by the orderer; defended, the audit fee prepaid"

    def _follow_defence(self, job_id: int, job: Any, entry: JobEntry, current: int) -> str | None:
        """Wait for the dispute's end, drawing the auditor, appealing a failing report (the
        map passed our own check, or we would have conceded) and applying the defaults that
        favour us (an orderer that never reveals its seed loses; a passed report stands)."""
        if job is None or job.status in (Status.PAID, Status.SETTLED):
            if job is None and not self._asset_exists(entry.asset):
                entry.phase = JobPhase.CONCEDED
                entry.reason = "the audit found the map bad (or the dispute was void)"
                self.save()
                return f"job {job_id}: {entry.reason}"
            entry.phase = JobPhase.DONE
            entry.reason = "the dispute found the map good: paid"
            self.save()
            return f"job {job_id}: {entry.reason} ({entry.paid} microalgo)"
        dispute = self.market.dispute(job_id)
        if dispute is None:
            return None
        stage, stale = DisputeStage(dispute.stage), current > int(dispute.deadline)
        ours = stage == DisputeStage.DEFENDED or (
            stage in (DisputeStage.REPORTED, DisputeStage.APPEALED) and bool(dispute.passed)
        )
        try:
            if stage == DisputeStage.DRAWING:
                self.market.draw_auditor(self.address, job_id)
                return f"job {job_id}: drew the auditor"
            if stage == DisputeStage.REPORTED and not dispute.passed and not stale:
                # our own check passed (we defended): a failing report goes to the arbiter
                self._timed(self.market.appeal, job_id)
                return f"job {job_id}: the audit failed a map our check passes: appealed"
            if stale and ours:
                self.market.advance(self.address, job_id)
                return f"job {job_id}: dispute deadline passed: advanced"
        except Exception as exc:
            return f"job {job_id}: dispute step failed, will retry ({short_error(exc)})"
        return None

    def _asset_exists(self, asset_id: int) -> bool:
        from algosdk.error import AlgodHTTPError

        try:
            self.algorand.client.algod.asset_info(asset_id)
        except AlgodHTTPError as exc:
            if exc.code == 404:
                return False
            raise
        return True

    def _finished(self, job_id: int, entry: JobEntry) -> str | None:
        if (
            entry.phase == JobPhase.DELIVERED
            and entry.asset
            and not self._asset_exists(entry.asset)
        ):
            entry.phase = JobPhase.CONCEDED  # rejected while we were away: silence conceded
            entry.reason = "rejected, and not answered in time: conceded"
            self.save()
            return f"job {job_id}: {entry.reason}"
        if entry.phase == JobPhase.DELIVERED:
            entry.phase = JobPhase.DONE
            entry.reason = entry.reason or "accepted and paid"
            self.save()
            return f"job {job_id}: paid {format_algo(entry.paid)} ({entry.reason})"
        if entry.phase in (JobPhase.COMMITTED, JobPhase.REVEALED, JobPhase.COMMITTING):
            entry.phase = JobPhase.LOST
            entry.reason = entry.reason or "job finished without us"
            entry.bid_settled = True
            self.save()
            return f"job {job_id}: {entry.reason}"
        if entry.phase == JobPhase.WON:
            entry.phase = JobPhase.FAILED
            entry.reason = "job finished before delivery"
            self._unqueue(job_id)
            self.save()
            return f"job {job_id}: {entry.reason}"
        return None

    # ------------------------------------------------------------------ mapping and delivery

    def _hexagon(self, job_id: int) -> str | None:
        entry = self.state.entry(job_id)
        return self.site.hexagon_of(entry.cell_id) if entry else None

    def _follow_planner_order(self) -> None:
        """Map the won jobs in the order of the planner's route (a new job may go first)."""
        order = {h: i for i, h in enumerate(self.planner.queue)}
        self.state.queue.sort(key=lambda j: order.get(self._hexagon(j), len(order)))

    def _unqueue(self, job_id: int) -> None:
        if job_id in self.state.queue:
            self.state.queue.remove(job_id)
            entry = self.state.entry(job_id)
            if entry is not None:
                hexagon = self.site.hexagon_of(entry.cell_id)
                if hexagon:
                    self.planner.mapped(hexagon)

    def _map_next(self, current: int) -> str | None:
        """Map the first won job in the background (the robot keeps bidding while it drives),
        then deliver it; a map already made and stored is delivered without driving again."""
        if self._mapping is not None:
            return self._collect_mapping()
        if not self.state.queue:
            return None
        job_id = self.state.queue[0]
        entry = self.state.entry(job_id)
        job = self.market.job(job_id)
        if entry is None or job is None or job.status != Status.AWARDED:
            return None  # _step_job settles what became of it
        if current + 1 > job.delivery_end:
            entry.phase = JobPhase.FAILED
            entry.reason = "delivery deadline passed before the map was made"
            self._unqueue(job_id)
            self.save()
            return f"job {job_id}: {entry.reason}"
        if entry.metadata_cid and entry.map_dir:
            return self._deliver(job_id, entry, job)  # mapped before: only the call is missing
        if not self.quiet.may_drive(current, int(job.reveal_end), int(job.delivery_end)):
            return None  # auctions still running: more wins may come first in the queue
        resolution_mm = int(job.detail.resolution_mm)
        min_coverage = int(job.detail.min_coverage)
        map_dir = self.config.out_dir / f"job-{job_id}-cell-{entry.cell_id}"
        self.planner.start(self._hexagon(job_id))  # under way: it keeps its place
        future = self._executor.submit(
            self._make_map, entry.cell_id, resolution_mm, min_coverage, map_dir
        )
        self._mapping = ("job", job_id, future)
        return f"job {job_id}: driving to cell {entry.cell_id} to map it"

    def _collect_mapping(self) -> str | None:
        kind, key, future = self._mapping
        if not future.done():
            return None
        self._mapping = None
        if kind == "audit":
            return self._audit_surveyed(key, future)
        try:
            paths, mapped, end_pose = future.result()
        except Exception as exc:  # a simulation failure: try again next tick
            log.exception("mapping %s %s failed", kind, key)
            return f"mapping {kind} {key} failed, will retry ({short_error(exc)})"
        self.state.pose = end_pose.as_list()
        self.last_path = mapped.path
        self.mapping_time.add(mapped.wall_s)
        if kind == "survey":
            return self._survey_mapped(key, paths, mapped)
        job_id, entry = key, self.state.entry(key)
        job = self.market.job(job_id)
        entry.result = mapped
        entry.map_dir = str(paths["pgm"].parent)
        if job is None or job.status != Status.AWARDED:
            self.save()
            return None
        coverage = mapped.coverage_permille
        if coverage < int(job.detail.min_coverage):
            entry.phase = JobPhase.FAILED
            entry.reason = (
                f"coverage {coverage} per mille below the ordered {job.detail.min_coverage}"
            )
            self._unqueue(job_id)
            self.save()
            return f"job {job_id}: {entry.reason}"
        metadata, cid = self._store_map(
            paths, entry.cell_id, job_id, int(job.detail.resolution_mm), mapped
        )
        entry.metadata_cid = str(cid)
        mapped.cid_digest = bytes(cid.raw_digest).hex()  # the ARC-19 reserve address
        mapped.content_hash = hashlib.sha256(paths["pgm"].read_bytes()).hexdigest()
        self.save()
        return self._deliver(job_id, entry, job)

    def _deliver(self, job_id: int, entry: JobEntry, job: Any) -> str:
        assert entry.result is not None  # delivered only once mapped
        coverage = entry.result.coverage_permille
        cid_digest = bytes.fromhex(entry.result.cid_digest)
        junk = self._junk_delivered < self.config.cheat_junk_deliveries
        if junk:  # the [cheat] of a test or demo: random bytes claimed as a perfect map
            cid_digest, coverage = os.urandom(32), MAX_COVERAGE
        try:
            result = self._timed(
                self.market.deliver,
                job_id,
                cid_digest=cid_digest,
                content_hash=bytes.fromhex(entry.result.content_hash),
                coverage=coverage,
                resolution_mm=int(job.detail.resolution_mm),
            )
        except Exception as exc:
            return f"job {job_id}: deliver failed, will retry ({short_error(exc)})"
        entry.asset = int(result.value)
        entry.phase = JobPhase.DELIVERED
        self._unqueue(job_id)
        self.save()
        if junk:
            self._junk_delivered += 1
            return (
                f"job {job_id}: CHEAT ([cheat] junk_deliveries): delivered cell {entry.cell_id} "
                f"as NFT {entry.asset} naming random bytes as its metadata, {coverage} per mille "
                "claimed"
            )
        return (
            f"job {job_id}: delivered cell {entry.cell_id} as NFT {entry.asset} "
            f"({coverage} per mille, metadata {entry.metadata_cid})"
        )

    def _make_map(
        self, cell_id: int, resolution_mm: int, min_coverage: int, map_dir: Path
    ) -> tuple[dict[str, Path], dict[str, Any], Pose]:
        """Runs in the mapping thread: make the cell's map with the configured backend (the
        simulation, or a real robot's SLAM map) and write its files; returns them, the measured
        figures and where the robot ended."""
        return self.mapping_backend.make_map(cell_id, resolution_mm, min_coverage, map_dir)

    def _store_map(
        self,
        paths: dict[str, Path],
        cell_id: int,
        job_id: int,
        resolution_mm: int,
        mapped: MappedJob,
    ) -> tuple[bytes, Any]:
        """Put the map files and their ARC-3 metadata in the content store (by CID)."""
        pgm, yaml, png = (paths[k].read_bytes() for k in ("pgm", "yaml", "png"))
        for data in (pgm, yaml, png):
            self.store.put(data)
        quality = DeclaredQuality(
            coverage_permille=mapped.coverage_permille,
            resolution_m=resolution_mm / 1000.0,
            accuracy_m=float(mapped.odometry_error_m),
            distance_m=float(mapped.distance_m),
            energy_j=float(mapped.energy_j),
        )
        metadata = build_metadata(
            grid=GridParams(self.grid.m, self.grid.n, self.grid.radius_m),
            cell_id=cell_id,
            files=MapFiles.from_bytes(pgm, yaml, png),
            robot_address=self.address,
            company=self.config.company,
            job_id=job_id,
            app_id=self.market.app_id,
            quality=quality,
            frame=MapFrame("site", self._cell_offset(cell_id)),
        )
        return metadata, self.store.put(metadata)

    def _cell_offset(self, cell_id: int) -> tuple[float, float]:
        """Where the cell's own frame has its origin in the site's flat frame (the frame of the
        map files' YAML): the difference of the cell's two polygons' centres."""
        from sim.external_map import cell_polygon

        hexagon = self.world.hexagon(self.site.hexagon_of(cell_id))
        offset = hexagon.polygon.mean(axis=0) - cell_polygon(self.grid, cell_id).mean(axis=0)
        return float(offset[0]), float(offset[1])

    # ------------------------------------------------------------------ surveys (the buy side)

    def _busy(self) -> bool:
        active = (JobPhase.COMMITTING, JobPhase.COMMITTED, JobPhase.REVEALED, JobPhase.WON)
        return bool(self.state.queue or self._open_cells) or any(
            e.phase in active for e in self.state.jobs.values()
        )

    def _survey_resolution_mm(self) -> int:
        """The survey's map cells: the robot's own choice, never coarser than the market allows."""
        wanted = round(self.config.survey.resolution_m * 1000)
        return min(wanted, int(self.market.rules.max_resolution_mm))

    def _maybe_survey(self, current: int) -> str | None:
        """When idle for a while, map a cell of the site that nobody has mapped, ordered or
        listed, and publish it for sale: the maps a service orderer can buy instead of having
        them made. A listing that expired is put up again."""
        policy = self.config.survey
        if not policy.enabled:
            return None
        pending = [
            s
            for s in self.state.surveys.values()
            if s.phase in (SurveyPhase.PUBLISHING, SurveyPhase.RELISTING)
        ]
        if pending:
            survey = pending[0]
            return (
                self._publish(survey)
                if survey.phase is SurveyPhase.PUBLISHING
                else self._relist(survey)
            )
        expired = [
            s
            for s in self.state.surveys.values()
            if s.phase is SurveyPhase.LISTED and s.expires_round and current >= s.expires_round
        ]
        if expired:
            expired[0].phase = SurveyPhase.RELISTING
            self.save()
            return self._relist(expired[0])
        listed = sum(1 for s in self.state.surveys.values() if s.phase is SurveyPhase.LISTED)
        if listed >= policy.max_surveys:
            return None
        if self._busy() or self._mapping is not None:
            self._idle_since = None
            return None
        now = time.time()
        if self._idle_since is None:
            self._idle_since = now
        if now - self._idle_since < policy.idle_s:
            return None
        known = {e.cell_id for e in self.state.jobs.values()} | {int(k) for k in self.state.surveys}
        for_sale = self.market.listed_cells()
        candidates = [
            c
            for c in self.site.cell_ids
            if c not in known
            and c not in self._open_cells
            and c not in for_sale
            and self.market.map_of_cell(c) is None
        ]
        if not candidates:
            return None
        quotes = [(self.planner.quote(self.site.hexagon_of(c)), c) for c in candidates]
        quote, cell = min(
            ((q, c) for q, c in quotes if q.reachable),
            key=lambda qc: qc[0].price_microalgo,
            default=(None, None),
        )
        if cell is None:
            return None
        map_dir = self.config.out_dir / f"survey-cell-{cell}"
        coverage = int(self.market.rules.min_coverage)
        future = self._executor.submit(
            self._make_map, cell, self._survey_resolution_mm(), coverage, map_dir
        )
        self._mapping = ("survey", cell, future)
        return f"idle: surveying cell {cell} on its own initiative"

    def _survey_mapped(self, cell: int, paths: dict[str, Path], mapped: MappedJob) -> str:
        self.planner.restore(self.planner.queue)  # the robot moved: plan from where it is
        resolution_mm = self._survey_resolution_mm()
        coverage = mapped.coverage_permille
        if coverage < int(self.market.rules.min_coverage):
            self.state.surveys[str(cell)] = SurveyEntry(
                cell_id=cell,
                phase=SurveyPhase.FAILED,
                map_dir=str(paths["pgm"].parent),
                result=mapped,
            )
            self.save()
            return (
                f"surveyed cell {cell} ({coverage} per mille): below the market's "
                f"{self.market.rules.min_coverage}, not published"
            )
        metadata, cid = self._store_map(paths, cell, 0, resolution_mm, mapped)
        mapped.cid_digest = bytes(cid.raw_digest).hex()  # the ARC-19 reserve address
        mapped.content_hash = hashlib.sha256(paths["pgm"].read_bytes()).hexdigest()
        survey = SurveyEntry(
            cell_id=cell,
            phase=SurveyPhase.PUBLISHING,
            price=self._ask(mapped.real_cost_microalgo),
            metadata_cid=str(cid),
            map_dir=str(paths["pgm"].parent),
            result=mapped,
        )
        self.state.surveys[str(cell)] = survey
        self.save()
        published = self._publish(survey) or ""
        return f"surveyed cell {cell} ({coverage} per mille); {published}"

    def _ask(self, real_cost: int) -> int:
        """The asking price of a survey: `list_factor` x what it cost, but no more than
        `undercut` x the market's median winning price (so that buying beats making), and never
        below what it cost nor below the market's least listing price."""
        self.state.award_prices = learn_award_prices(
            self.state.award_prices, self.events.poll(last_round=self._round())
        )
        self.state.events_round = self.events.next_round
        policy = self.config.survey
        ask = round(policy.list_factor * real_cost)
        median = median_price(self.state.award_prices)
        if median is not None:
            ask = min(ask, round(policy.undercut * median))
        return max(ask, real_cost, MIN_LISTING_PRICE)

    def _our_listing(self, survey: SurveyEntry) -> tuple[int, Any] | None:
        """Our listing of this survey's NFT on chain, found by the NFT's reserve (its metadata's
        CID digest): (asset id, listing), or None."""
        for asset, listing in self.market.listings_for_cell(survey.cell_id).items():
            if str(listing.seller) == self.address and (
                asset == survey.asset or self._reserve_digest(asset) == survey.result.cid_digest
            ):
                return asset, listing
        return None

    def _publish(self, survey: SurveyEntry) -> str | None:
        found = self._our_listing(survey)
        if found is not None:  # it landed before a restart
            survey.asset, survey.phase = found[0], SurveyPhase.LISTED
            survey.expires_round = int(found[1].expires_round)
            self.save()
            return f"survey of cell {survey.cell_id} found on chain as NFT {survey.asset}"
        try:
            result = self.market.publish_map(
                self.address,
                survey.cell_id,
                cid_digest=bytes.fromhex(survey.result.cid_digest),
                content_hash=bytes.fromhex(survey.result.content_hash),
                coverage=survey.result.coverage_permille,
                resolution_mm=self._survey_resolution_mm(),
                price=survey.price,
            )
        except Exception as exc:
            return f"publishing the survey of cell {survey.cell_id} failed, will retry ({short_error(exc)})"
        survey.asset, survey.phase = int(result.value), SurveyPhase.LISTED
        survey.expires_round = int(result.event("Listed").args["expires_round"])
        self.save()
        return (
            f"published cell {survey.cell_id} as NFT {survey.asset}, listed for "
            f"{format_algo(survey.price)} (metadata {survey.metadata_cid})"
        )

    def _relist(self, survey: SurveyEntry) -> str | None:
        """Put an expired listing up again: take the NFT back, then list it anew. Either step
        may have landed before a restart; the chain says which."""
        found = self._our_listing(survey)
        try:
            if found is not None and self._round() < int(found[1].expires_round):
                listed = found[1]
            else:
                if found is not None:
                    self.market.delist_map(self.address, survey.asset)
                listed = None
            if listed is None:
                result = self.market.list_map(self.address, survey.asset, price=survey.price)
                expires = int(result.event("Listed").args["expires_round"])
            else:
                expires = int(listed.expires_round)
        except Exception as exc:
            return f"relisting NFT {survey.asset} failed, will retry ({short_error(exc)})"
        survey.phase, survey.expires_round = SurveyPhase.LISTED, expires
        self.save()
        return (
            f"listing of NFT {survey.asset} (cell {survey.cell_id}) renewed until round {expires}"
        )

    def _reserve_digest(self, asset_id: int) -> str:
        from algosdk import encoding

        params = self.algorand.client.algod.asset_info(asset_id)["params"]
        return encoding.decode_address(params.get("reserve", ZERO_ADDRESS)).hex()

    # ------------------------------------------------------------------ bookkeeping

    def _jobs_to_look_at(self, job_count: int) -> list[int]:
        """The jobs a tick steps: the ones watched (unfinished ones of ours, auctions we may still
        bid in or are waiting on) and every job created since the last tick. A job passed over
        for good (closed, or its windows gone by without a bid of ours) is not read again, so a
        tick's reads grow with the robot's own work and the open auctions, not with history."""
        if self.state.seen_to == 0 and not self.state.jobs and job_count:
            self.state.seen_to = self._first_job_in_reach(job_count) - 1
            self._save_later()  # found once: a restart does not search again
        ours = (int(k) for k, e in self.state.jobs.items() if e.phase not in TERMINAL_PHASES)
        watched = set(self.state.watching).union(ours)
        return sorted(watched.union(range(self.state.seen_to + 1, job_count + 1)))

    def _first_job_in_reach(self, job_count: int) -> int:
        """A robot that joins a market with a history: the first job whose auction may still be
        running, found by bisection on the ids (they grow with the creation round) instead of
        reading every job once. A job created before the longest commit and reveal windows the
        market allows cannot be in its auction; a job whose box is gone is settled, and is taken
        as old too (at worst an older job still open is not bid on: nothing is owed on it)."""
        rules = self.market.rules
        reach = int(rules.commit.max_rounds) + int(rules.reveal.max_rounds)
        oldest_open_round = self._round() - reach

        def too_old(job_id: int) -> bool:
            job = self.market.job(job_id)
            return job is None or int(job.created_round) < oldest_open_round

        low, high = 1, job_count + 1  # the answer is in [low, high]
        while low < high:
            middle = (low + high) // 2
            if too_old(middle):
                low = middle + 1
            else:
                high = middle
        return low

    def _keep_watching(self, looked_at: list[int], job_count: int) -> None:
        """Of the jobs this tick stepped, keep those that may need the robot again."""

        def may_need_us(job_id: int) -> bool:
            entry = self.state.entry(job_id)
            if entry is not None:
                return entry.phase not in TERMINAL_PHASES
            return job_id in self._auctions  # still open and in its windows (_job_in_auction)

        watching = [j for j in looked_at if may_need_us(j)]
        if watching != self.state.watching or job_count != self.state.seen_to:
            self.state.watching, self.state.seen_to = watching, job_count
            self._save_later()

    def _write_status(self, current: int) -> None:
        """A read-only status the robot publishes about itself (for people and the web UI)."""
        robot = self.world.robots[self.config.name]
        x, y, heading = robot.pose.as_list()
        status = RobotStatus(
            name=self.config.name,
            company=self.config.company,
            address=self.address,
            app_id=self.market.app_id,
            round=current,
            updated=time.time(),
            x=x,
            y=y,
            heading_rad=heading,
            last_path=self.last_path,
            queue=list(self.state.queue),
            jobs={
                k: {"cell_id": v.cell_id, "phase": v.phase, "price": v.price, "asset": v.asset}
                for k, v in self.state.jobs.items()
                if v.phase != JobPhase.PASSED
            },
        )
        write_status(self.config.state_dir, status)

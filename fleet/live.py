"""One live market for a whole run: a chain (a private devnet of its own, or the network the
environment names) with a MappingMarket app deployed, shared by every run of an experiment or a
test session; and the waits every harness needs (the robots registered, a condition met).

The demo, the dashboard's sandbox, the full-stack experiment and the agents' tests start their
markets through `fleet`; this module is the part they share beyond the folder and processes."""

from __future__ import annotations

import logging
import shutil
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

from agents.errors import UserError
from deploy.market import MarketConfig, deploy_market
from deploy.network import advance_rounds, algorand_client, dispenser
from fleet.chain import scratch_dir
from fleet.folder import MarketFolder
from fleet.processes import AgentProcess, BlockClock, DevnetProcess, robot_process
from market.client import Market


class SessionError(UserError):
    """A live market could not be set up or did not get where it had to (one line)."""


def say_stderr(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def wait_until(
    predicate: Callable[[], Any],
    timeout_s: float,
    what: str,
    check: Callable[[], None] | None = None,
    poll_s: float = 0.2,
) -> Any:
    """Poll `predicate` until it returns something true (returned) or `timeout_s` passes
    (SessionError naming `what`); `check` raises when waiting is pointless (an agent died)."""
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        if check is not None:
            check()
        value = predicate()
        if value:
            return value
        time.sleep(poll_s)
    raise SessionError(f"timed out after {timeout_s:.0f} s waiting for {what}")


def ensure_alive(processes: Iterable[AgentProcess]) -> None:
    """SessionError naming the first agent that exited, with the last line of its log."""
    for p in processes:
        if not p.alive:
            lines = p.log_path.read_text().strip().splitlines() if p.log_path.exists() else []
            code = p.proc.returncode if p.proc is not None else None
            raise SessionError(
                f"robot {p.name} exited (code {code}): "
                f"{lines[-1] if lines else 'no output'} (log: {p.log_path})"
            )


def wait_registered(
    market: Market,
    addresses: Iterable[str],
    timeout_s: float,
    check: Callable[[], None] | None = None,
) -> None:
    """Until every robot account is a registered provider of the market."""
    addresses = list(addresses)
    wait_until(
        lambda: all(market.provider(a) is not None for a in addresses),
        timeout_s,
        f"the {len(addresses)} robot(s) to register as providers",
        check,
    )


def quiet_algokit() -> None:
    """algokit-utils logs a traceback for every refused transaction; the agents retry and
    report in one line (as the orderer's CLI does)."""
    from algokit_utils.config import config

    config.logger.setLevel(logging.CRITICAL)


class MarketSession:
    """One chain and one MappingMarket app: for every run of an experiment, a test session,
    the demo or the dashboard's sandbox.

    With `network_env` None it starts a private devnet (its own process, free ports) under
    `root` (a scratch folder when None); otherwise it uses that network (as `deploy.network`
    reads it). Either way it deploys its own market app (`market_name`; on a network that
    outlives the session a deployment of that name is reused). `close()` stops the devnet and
    removes a scratch folder (kept if a run failed, for its logs); a given `root` stays. The
    devnet's ledger is kept in `root`/devnet, or with `scratch_devnet` in a scratch folder of its
    own (in memory where there is room: no fsync costs), removed at close."""

    scratch_prefix = "market-session-"
    market_name = "MappingMarket"
    label = "market"

    def __init__(
        self,
        network_env: Mapping[str, str] | None = None,
        root: Path | None = None,
        *,
        market_name: str | None = None,
        label: str | None = None,
        scratch_devnet: bool = False,
    ):
        self.network_env = dict(network_env) if network_env is not None else None
        self.root = root
        self.scratch_devnet = scratch_devnet
        if market_name is not None:
            self.market_name = market_name
        if label is not None:
            self.label = label
        self.devnet: DevnetProcess | None = None
        self.env: dict[str, str] = {}
        self.market: Market | None = None
        self.runs = 0
        self.keep = False  # a run failed: leave its folder for the logs
        self._own_root = root is None
        self._old_sigterm: Any = None

    @property
    def app_id(self) -> int:
        assert self.market is not None, "the session is not open"
        return self.market.app_id

    @property
    def algorand(self):
        assert self.market is not None, "the session is not open"
        return self.market.algorand

    def open(self, say: Callable[[str], None] = say_stderr) -> MarketSession:
        if self.market is not None:
            return self
        t0 = time.perf_counter()
        self.root = self.root or scratch_dir(self.scratch_prefix)
        self.root.mkdir(parents=True, exist_ok=True)
        self._catch_sigterm()
        try:
            if self.network_env is None:
                data_dir = self.root / "devnet"
                if self.scratch_devnet:
                    data_dir = scratch_dir(f"{self.scratch_prefix}devnet-")
                self.devnet = DevnetProcess(data_dir)
                self.env = self.devnet.start()
            else:
                self.env = self.network_env
            algorand = algorand_client(self.env)
            funder = dispenser(algorand, self.env)
            deployed = deploy_market(
                algorand,
                funder,
                MarketConfig(name=self.market_name),
                self.root / "deployments.json",
            )
        except Exception as exc:
            self.close()
            raise SessionError(f"the market could not be set up: {exc}") from None
        quiet_algokit()
        self.market = Market(algorand, deployed.deployment.app_id)
        where = "a private devnet" if self.devnet else "the network ALGOD_SERVER names"
        say(
            f"[{self.label}] {where}, algod {self.env.get('ALGOD_SERVER', '?')}:"
            f"{self.env.get('ALGOD_PORT', '?')}; {self.market_name} app {self.app_id} deployed "
            f"({time.perf_counter() - t0:.1f} s)"
        )
        return self

    def clock(self, interval_s: float) -> BlockClock:
        """A block every `interval_s` while in use: the market's windows count rounds, and on a
        dev-mode chain rounds move only with transactions."""
        algorand = self.algorand
        return BlockClock(lambda: advance_rounds(algorand, 1), interval_s=interval_s)

    def start_robots(
        self,
        folder: MarketFolder,
        timeout_s: float,
        on_line: Callable[[str, str], None] | None = None,
    ) -> list[AgentProcess]:
        """Every robot of `folder` as its own process on this chain, returned once all are
        registered providers; a robot that exits first ends the wait (SessionError), and then
        none of them is left running. The chain must be making blocks (`clock`)."""
        assert self.market is not None, "the session is not open"
        processes: list[AgentProcess] = []
        try:
            for r in folder.robots:
                processes.append(robot_process(folder, r.name, self.env, on_line).start())
            wait_registered(
                self.market,
                (r.account.address for r in folder.robots),
                timeout_s,
                lambda: ensure_alive(processes),
            )
        except BaseException:
            for p in processes:
                p.stop()
            raise
        return processes

    def serve_until_stopped(self, clock_s: float) -> None:
        """Keep the market live (a block every `clock_s`) until Ctrl-C or SIGTERM, which end
        here quietly; SIGINT counts even where the shell started the program in the background
        (and so ignoring it)."""
        previous = {}
        if threading.current_thread() is threading.main_thread():
            previous = {sig: signal.getsignal(sig) for sig in (signal.SIGTERM, signal.SIGINT)}
            signal.signal(signal.SIGTERM, _interrupt)
            signal.signal(signal.SIGINT, signal.default_int_handler)
        try:
            with self.clock(clock_s):
                while True:
                    time.sleep(3600)
        except KeyboardInterrupt:
            pass
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)

    def new_run_dir(self) -> Path:
        assert self.root is not None
        self.runs += 1
        return self.root / f"run-{self.runs:03d}"

    def close(self) -> None:
        if self.devnet is not None:
            self.devnet.stop()
            if self.scratch_devnet:
                shutil.rmtree(self.devnet.data_dir, ignore_errors=True)
            self.devnet = None
        self.market = None
        if self._old_sigterm is not None:
            if threading.current_thread() is threading.main_thread():
                signal.signal(signal.SIGTERM, self._old_sigterm)
            self._old_sigterm = None
        if self._own_root and self.root is not None and not self.keep:
            shutil.rmtree(self.root, ignore_errors=True)

    def _catch_sigterm(self) -> None:
        """SIGTERM becomes KeyboardInterrupt, so the robots and the devnet are stopped."""
        if threading.current_thread() is not threading.main_thread():
            return
        if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
            self._old_sigterm = signal.SIG_DFL
            signal.signal(signal.SIGTERM, _interrupt)

    def __enter__(self) -> MarketSession:
        return self.open()

    def __exit__(self, *exc: Any) -> None:
        self.close()


def _interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt

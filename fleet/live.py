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
from deploy.network import algorand_client, dispenser
from fleet.chain import scratch_dir
from fleet.processes import DevnetProcess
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
    """One chain and one MappingMarket app for every run of an experiment.

    With `network_env` None it starts a private devnet (its own process, free ports) under a
    scratch folder; otherwise it uses that network (as `deploy.network` reads it). Either way
    it deploys its own market app. `close()` stops the devnet and removes the folder (kept if a
    run failed, for its logs)."""

    scratch_prefix = "market-session-"
    market_name = "MappingMarket"
    label = "market"

    def __init__(self, network_env: Mapping[str, str] | None = None, root: Path | None = None):
        self.network_env = dict(network_env) if network_env is not None else None
        self.root = root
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
                self.devnet = DevnetProcess(self.root / "devnet")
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
        where = "a private devnet" if self.devnet else f"{self.env.get('ALGOD_SERVER', '?')}"
        say(
            f"[{self.label}] {where} at port {self.env.get('ALGOD_PORT', '?')}, MappingMarket app "
            f"{self.app_id} deployed ({time.perf_counter() - t0:.1f} s)"
        )
        return self

    def new_run_dir(self) -> Path:
        assert self.root is not None
        self.runs += 1
        return self.root / f"run-{self.runs:03d}"

    def close(self) -> None:
        if self.devnet is not None:
            self.devnet.stop()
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

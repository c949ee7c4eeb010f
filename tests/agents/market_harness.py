"""A small live market for the agents' end-to-end tests: robot agents as real OS processes.

Every test gets its own folder of keys and configs and its own robots on one shared network (the
`chain` fixture: a private devnet, or the network ALGOD_SERVER names) and one market app per
session. The orderer runs in the test's process through `OrdererAgent`, so that a test can step
it and look at its ledger between steps.
"""

from __future__ import annotations

import hashlib
import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from deadlines import seconds

from agents.orderer.agent import OrdererAgent
from agents.orderer.config import load_orderer_config
from agents.robot.state import JobEntry, JobPhase
from agents.robot.status import read_status
from fleet.chain import ChainSession
from fleet.folder import MarketFolder, RobotSpecEntry, SiteSpec, prepare
from fleet.processes import AgentProcess, BlockClock, robot_process
from market.client import Market
from market.content import LocalContentStore

LAT, LON = -5.0, 33.0

TWO_ROBOTS = (
    RobotSpecEntry("west", "West Robotics", (-11.0, 0.0, 0.0)),
    RobotSpecEntry("east", "East Mapping", (11.0, 0.0, 180.0)),
)


def network_env(chain: ChainSession) -> dict[str, str]:
    if chain.devnet is not None:
        return dict(chain.devnet.env())
    keys = [k for k in os.environ if k.split("_")[0] in ("ALGOD", "INDEXER", "KMD", "DISPENSER")]
    return {k: os.environ[k] for k in keys}


def seven_cells(market: Market, lat: float = LAT, lon: float = LON) -> list[int]:
    from sim.grid import seven_hexagons

    grid = market.goldberg_grid()
    return [int(c) for c in seven_hexagons(grid, lat, lon).cells]


def site_of(root: Path) -> tuple[float, float]:
    """A site centre of the test's own (its folder's name, e.g. test_x0, picks it): tests that
    share one market never order, map or register maps of the same cells."""
    digest = int.from_bytes(hashlib.sha256(root.name.encode()).digest()[:4], "big")
    return LAT, LON + (digest % 4000) * 0.01  # 0.01 degree: about 300 m apart on the Moon


@dataclass
class LiveMarket:
    chain: ChainSession
    market: Market
    folder: MarketFolder
    env: dict[str, str]
    cells: list[int]
    processes: dict[str, AgentProcess] = field(default_factory=dict)

    # ---- robots

    def start_robot(self, name: str) -> AgentProcess:
        proc = robot_process(self.folder, name, self.env).start()
        self.processes[name] = proc
        return proc

    def kill_robot(self, name: str) -> None:
        self.processes[name].kill()

    def stop_all(self) -> None:
        for proc in self.processes.values():
            proc.stop()

    def robot_job(self, name: str, job_id: int) -> JobEntry | None:
        """The robot's ledger entry for a job, as it last saved it."""
        return self.folder.robot_state(name).entry(job_id)

    def robot_ticked_since(self, name: str, since: float) -> bool:
        """Whether the robot has published its status (it does every tick) after `since`."""
        try:
            return read_status(self.folder.root / "state" / name).updated > since
        except (OSError, ValueError):  # not written yet, or caught mid-replace on a slow disk
            return False

    def robot_phase(self, name: str, job_id: int | None) -> JobPhase | None:
        entry = self.robot_job(name, job_id) if job_id else None
        return entry.phase if entry is not None else None

    def log(self, name: str) -> str:
        path = self.folder.root / "logs" / f"{name}.log"
        return path.read_text() if path.exists() else ""

    # ---- the orderer, in process

    def orderer(self, name: str = "so-1") -> OrdererAgent:
        participant = self.folder.orderer(name)
        config = load_orderer_config(participant.config_path)
        store = LocalContentStore(self.folder.content_dir)
        self.chain.algorand.account.set_signer_from_account(participant.account)
        return OrdererAgent(config, self.chain.algorand, participant.account, self.market, store)

    # ---- accounting

    def addresses(self) -> list[str]:
        people = [p.account.address for p in self.folder.robots + self.folder.orderers]
        return people + [self.market.address]

    def balances(self) -> dict[str, int]:
        algod = self.chain.algorand.client.algod
        return {a: int(algod.account_info(a)["amount"]) for a in self.addresses()}


def wait_until(predicate: Callable[[], object], timeout_s: float, what: str) -> object:
    """Poll until `predicate` is truthy; `timeout_s` is for a quiet machine (TEST_TIME_FACTOR)."""
    limit = seconds(timeout_s)
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out after {limit:.0f} s waiting for {what}")


def step_until(
    agent: OrdererAgent, predicate: Callable[[], object], timeout_s: float, what: str
) -> None:
    def stepped() -> object:
        agent.step()
        return predicate()

    wait_until(stepped, timeout_s, what)


def fees_since(chain: ChainSession, addresses: set[str], first_round: int) -> int:
    from market.events import fetch_block, sender

    total = 0
    for rnd in range(first_round, chain.last_round() + 1):
        for stxn in fetch_block(chain.algorand, rnd).get("txns", []) or []:
            if sender(stxn) in addresses:
                total += int(stxn["txn"].get("fee", 0))
    return total


@contextmanager
def live_market(
    chain: ChainSession,
    market: Market,
    root: Path,
    robots=TWO_ROBOTS,
    order: dict | None = None,
    clock_s: float = 0.2,
) -> Iterator[LiveMarket]:
    """Accounts, configs and a block clock; robots are started by the test. The seven cells
    are the test's own (`site_of`)."""
    cells = seven_cells(market, *site_of(root))
    defaults = {
        "resolution_m": 0.05,
        "min_coverage_permille": 900,
        "max_price_algo": 1.0,
        "commit_rounds": 12,
        "reveal_rounds": 12,
        "delivery_rounds": 300,
        "accept_rounds": 100,
    } | (order or {})
    folder = prepare(
        root,
        chain.algorand,
        market.app_id,
        SiteSpec(cells=cells, seed=5),
        robots,
        ("so-1",),
        order_defaults=defaults,
        poll_s=0.1,
    )
    live = LiveMarket(chain, market, folder, network_env(chain), cells)
    with BlockClock(lambda: chain.advance_rounds(1), interval_s=clock_s):
        try:
            yield live
        finally:
            live.stop_all()

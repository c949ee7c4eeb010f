"""A live market to try the dashboard on: `market-ui --sandbox DIR` (and the browser tests).

Starts what `make demo` starts, on the network the environment names (a private embedded devnet
when `ALGOD_SERVER` is unset): the MappingMarket deployed, two companies' robots running as
their own processes (`robot-agent run`), blocks made every `block_s` seconds so the rounds the
auction windows count keep moving, and two funded orderers: `so-1`, whose config the dashboard
uses, and `so-2`, which has one cell of the site mapped and lists that map for sale, so that the
make-or-buy quote has something to buy. Everything is written under DIR (configs, keys, the
content store, the robots' state and status files, logs).
"""

from __future__ import annotations

import dataclasses
import os
import shutil
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from algokit_utils import AlgorandClient

from agents.errors import UserError
from agents.make_or_buy import Order
from agents.orderer.agent import OrdererAgent
from agents.orderer.state import JobState
from deploy.network import network_env
from fleet.folder import DEMO_LAT_LON, DEMO_ROBOTS, MarketFolder, SiteSpec, demo_cells, prepare
from fleet.live import MarketSession
from market.client import MIN_LISTING_PRICE, Windows
from ui.orderer import load_orderer

LAT, LON = DEMO_LAT_LON
# The demo's two companies; surveys off, so that the sandbox's market stays as set up.
ROBOTS = tuple(dataclasses.replace(r, survey={}) for r in DEMO_ROBOTS)
ORDER_DEFAULTS: dict[str, Any] = {
    "resolution_m": 0.05,
    "min_coverage_permille": 900,
    "max_price_algo": 1.0,
    "mode": "sequential",
    "commit_rounds": 12,  # 3 s at 4 blocks a second: robots commit within a tick or two
    "reveal_rounds": 8,
    "delivery_rounds": 400,
    "accept_rounds": 2400,  # 10 minutes for a person to look at the map before accepting
}
LISTING_PRICE = MIN_LISTING_PRICE  # 0.1 ALGO, the least a listing asks: under an auction's price


@dataclass
class Sandbox:
    root: Path
    env: dict[str, str]
    algorand: AlgorandClient
    app_id: int
    folder: MarketFolder
    site_cells: list[int]
    seven: list[int]  # the paper's seven hexagons, in the site's middle
    listed_cell: int | None = None
    listed_asset: int | None = None

    @property
    def orderer_config(self) -> Path:
        return self.folder.orderer("so-1").config_path

    @property
    def robots_dir(self) -> Path:
        return self.root / "state"


@contextmanager
def sandbox(
    root: Path,
    say: Callable[[str], None] = print,
    block_s: float = 0.25,
    order_defaults: dict[str, Any] | None = None,
    seed_listing: bool = True,
    market_name: str = "MappingMarket",
) -> Iterator[Sandbox]:
    """Start the sandbox market under `root` (emptied first); stop everything on exit.

    On a network that outlives the sandbox (LocalNet, say) the deployment is reused by name:
    give another `market_name` for a market of its own."""
    if root.exists():
        shutil.rmtree(root)
    root.mkdir(parents=True)
    network = network_env() if os.environ.get("ALGOD_SERVER") else None
    session = MarketSession(
        network, root, market_name=market_name, label="sandbox", scratch_devnet=True
    )
    with ExitStack() as stack:
        say("sandbox: starting the chain (a private embedded devnet unless ALGOD_SERVER is set)")
        session.open(say)
        stack.callback(session.close)
        algorand, market, env = session.algorand, session.market, session.env
        seven, site_cells = demo_cells(market.goldberg_grid())
        folder = prepare(
            root,
            algorand,
            session.app_id,
            SiteSpec(cells=site_cells),
            ROBOTS,
            ("so-1", "so-2"),
            order_defaults={**ORDER_DEFAULTS, **(order_defaults or {})},
        )
        say(f"sandbox: site of {len(site_cells)} cells near {LAT} N {LON} E")
        stack.enter_context(session.clock(block_s))
        say(f"sandbox: robots {', '.join(r.name for r in folder.robots)} starting")
        for proc in session.start_robots(folder, 90):
            stack.callback(proc.stop)
        box = Sandbox(root, dict(env), algorand, session.app_id, folder, site_cells, seven)
        if seed_listing:
            _seed_listing(box, say)
        say("sandbox: ready")
        yield box
        say("sandbox: stopping the robots and the chain")


def _seed_listing(box: Sandbox, say: Callable[[str], None]) -> None:
    """so-2 has a cell outside the seven mapped (a real auction), then lists the map."""
    agent = load_orderer(box.folder.orderer("so-2").config_path, box.algorand, OrdererAgent)
    cell = next(c for c in box.site_cells if c not in box.seven)
    for attempt in (1, 2):
        say(f"sandbox: so-2 orders cell {cell} (auction, mapping, delivery); attempt {attempt}")
        agent.place_order(
            Order((cell,), 0.05, 900, 1_000_000),
            "sequential",
            Windows(commit=8, reveal=6, delivery=400, accept=200),
        )
        agent.follow(timeout_s=90)
        job = next((j for j in agent.state.jobs.values() if j.cell_id == cell and j.asset), None)
        if job is not None and job.state is JobState.ACCEPTED:
            agent.market.list_map(agent.address, job.asset, price=LISTING_PRICE)
            box.listed_cell, box.listed_asset = cell, job.asset
            say(f"sandbox: so-2 lists its map NFT {job.asset} of cell {cell} for 0.1 ALGO")
            return
    raise UserError(f"sandbox: so-2 could not get cell {cell} mapped to list it")

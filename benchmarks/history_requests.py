"""A robot's requests per round against the market's history (issue 19); prints figures and
draws a plot (not a test).

    python benchmarks/history_requests.py [--sizes 10,100,1000] [--idle-s 20]
        [--round-s 0.5] [--block-ms 100] [--out out/history_requests]

One private devnet (batch mode), one market whose commit and reveal windows are at most 8
rounds, one site of 37 cells and two robot processes of one company:

- the **watcher** runs from the start and sees the history grow;
- the **joiner** is started afresh with an empty ledger at each size, as a robot that joins
  the market (or restarts without its ledger) does.

The history is jobs on the site's cells with the shortest windows the market allows, whose
auctions ended with no bid (the price is under the robots' quotes) and that nobody closed: the
kind that kept the old scan re-reading every later job each round. At each size it prints:

- the watcher's requests per round at the tip, over `--idle-s` seconds, by route, and its box
  reads per round (the figure that grew with history before);
- the joiner's box reads and requests until its ledger has caught up with every job (the old
  first tick read every job once).

Requests are counted by the devnet's HTTP layer; the clock's and this script's own calls are
left out.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
import time
from collections import Counter
from dataclasses import dataclass, replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agents.robot.config import load_robot_config  # noqa: E402
from deploy.market import DEFAULT_RULES, Bounds, MarketConfig, deploy_market  # noqa: E402
from deploy.network import advance_rounds  # noqa: E402
from fleet.chain import chain_session  # noqa: E402
from fleet.folder import DEMO_LAT_LON, RobotSpecEntry, SiteSpec, prepare  # noqa: E402
from fleet.live import wait_registered  # noqa: E402
from fleet.processes import BlockClock, robot_process  # noqa: E402
from market import client as mk  # noqa: E402
from market.client import Market  # noqa: E402

PROJECT_ROOT = Path(__file__).resolve().parents[1]
COMPANY = "Lunar Fleet"
BOX = "GET /v2/applications/{app_id}/box"
OWN_ROUTES = ("POST /v2/devnet/advance/{rounds}", "GET /v2/devnet/stats")
STATUS = "GET /v2/status"
SHORT_RULES = replace(DEFAULT_RULES, commit=Bounds(4, 8), reveal=Bounds(4, 8))
REACH = 8 + 8 + 1  # rounds after which no job of the history can be in its auction
DETAIL = mk.Detail(resolution_mm=50, min_coverage=900)
UNDER_QUOTES = 100_000  # microalgo: a max price below any robot's quote, so nobody bids


@dataclass
class Figures:
    history: int
    watcher_per_round: float
    watcher_box_per_round: float
    watcher_routes: dict[str, float]
    joiner_boxes: int
    joiner_requests: int
    joiner_s: float


def requests(algorand) -> Counter:
    counts = algorand.client.algod.algod_request("GET", "/devnet/stats")["requests"]
    return Counter({k: v for k, v in counts.items() if k not in OWN_ROUTES})


def last_round(algorand) -> int:
    return int(algorand.client.algod.status()["last-round"])


def ledger(state_dir: Path) -> dict:
    try:
        return json.loads((state_dir / "state.json").read_text())
    except (OSError, ValueError):
        return {}


def wait_caught_up(state_dir: Path, job_count: int, timeout_s: float) -> float:
    """Seconds until the robot's ledger has looked at every job (`seen_to`)."""
    t0 = time.monotonic()
    while ledger(state_dir).get("seen_to", -1) < job_count:
        if time.monotonic() - t0 > timeout_s:
            raise SystemExit(f"error: the robot did not catch up with {job_count} jobs")
        time.sleep(0.1)
    return time.monotonic() - t0


def add_history(market: Market, orderer: str, cells: list[int], jobs: int) -> None:
    rules = market.rules
    windows = mk.Windows(
        commit=int(rules.commit.min_rounds),
        reveal=int(rules.reveal.min_rounds),
        delivery=int(rules.delivery.min_rounds),
        accept=int(rules.accept.min_rounds),
    )
    start = market.job_count()
    for i in range(jobs):
        market.create_job(
            orderer,
            cells[(start + i) % len(cells)],
            max_price=UNDER_QUOTES,
            detail=DETAIL,
            windows=windows,
        )
        if (i + 1) % 100 == 0:
            print(f"  {start + i + 1} jobs", flush=True)


def measure_size(net, market, folder, cells, size: int, args) -> Figures:
    algorand = net.algorand
    orderer = folder.orderer("so-1").account.address
    watcher, joiner = folder.robots
    watcher_dir = load_robot_config(watcher.config_path).state_dir
    joiner_dir = load_robot_config(joiner.config_path).state_dir
    t0 = time.monotonic()
    add_history(market, orderer, cells, size - market.job_count())
    print(f"  history built in {time.monotonic() - t0:.0f} s", flush=True)
    advance_rounds(algorand, REACH)
    wait_caught_up(watcher_dir, size, 120)
    time.sleep(2.0)
    req0, round0 = requests(algorand), last_round(algorand)
    time.sleep(args.idle_s)
    req1, round1 = requests(algorand), last_round(algorand)
    rounds = max(round1 - round0, 1)
    spent = req1 - req0
    spent[STATUS] -= 1  # our own read of round0
    figures = Figures(
        history=size,
        watcher_per_round=sum(spent.values()) / rounds,
        watcher_box_per_round=spent.get(BOX, 0) / rounds,
        watcher_routes={route: n / rounds for route, n in sorted(spent.items()) if n},
        joiner_boxes=0,
        joiner_requests=0,
        joiner_s=0.0,
    )
    shutil.rmtree(joiner_dir, ignore_errors=True)  # an empty ledger: it joins afresh
    before = requests(algorand)
    started = robot_process(folder, joiner.name, net.devnet.env()).start()
    try:
        figures.joiner_s = wait_caught_up(joiner_dir, size, 120)
    finally:
        started.stop()
    spent = requests(algorand) - before
    figures.joiner_boxes = spent.get(BOX, 0)  # the watcher reads none (its figure above)
    figures.joiner_requests = sum(spent.values())
    return figures


def table(results: list[Figures]) -> str:
    lines = [
        "| past jobs | watcher: requests a round | box reads a round "
        "| joiner: box reads to catch up | its requests | 2 log2(jobs) |",
        "|---|---|---|---|---|---|",
    ]
    for f in results:
        lines.append(
            f"| {f.history} | {f.watcher_per_round:.2f} | {f.watcher_box_per_round:.2f} "
            f"| {f.joiner_boxes} | {f.joiner_requests} | {2 * math.log2(f.history):.0f} |"
        )
    return "\n".join(lines)


def plot(results: list[Figures], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sizes = [f.history for f in results]
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4))
    left.plot(sizes, [f.watcher_per_round for f in results], "o-", label="all requests")
    left.plot(sizes, [f.watcher_box_per_round for f in results], "s-", label="box reads")
    left.set(xscale="log", xlabel="past jobs", ylabel="per round", title="a robot at the tip")
    left.set_ylim(bottom=0)
    left.legend()
    right.plot(sizes, [f.joiner_boxes for f in results], "o-", label="box reads")
    right.plot(sizes, sizes, ":", color="grey", label="one per job (the old first tick)")
    right.set(xscale="log", yscale="log", xlabel="past jobs", title="a robot joining")
    right.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="10,100,1000", help="past jobs, growing, e.g. 10,100,1000")
    ap.add_argument("--idle-s", type=float, default=20.0, help="the watcher's spell at each size")
    ap.add_argument("--round-s", type=float, default=0.5)
    ap.add_argument("--block-ms", type=int, default=100)
    ap.add_argument("--out", type=Path, default=PROJECT_ROOT / "out" / "history_requests")
    args = ap.parse_args(argv)
    try:
        sizes = [int(s) for s in args.sizes.split(",")]
    except ValueError:
        sizes = []
    if not sizes or min(sizes) < 2 or sizes != sorted(set(sizes)):
        print(f"error: --sizes must be growing job counts of 2 or more, got {args.sizes!r}")
        return 2
    if args.idle_s <= 0 or args.round_s <= 0 or args.block_ms < 1:
        print("error: --idle-s and --round-s must be positive, --block-ms >= 1")
        return 2
    shutil.rmtree(args.out, ignore_errors=True)
    args.out.mkdir(parents=True)
    results: list[Figures] = []
    with chain_session(env={}, block_ms=args.block_ms) as net:
        deployed = deploy_market(
            net.algorand,
            net.dispenser,
            MarketConfig(name="HistoryRequestsMarket", rules=SHORT_RULES),
            path=args.out / "deployments.json",
        )
        market = Market(net.algorand, deployed.deployment.app_id)
        from sim.grid import seven_hexagons

        grid = market.goldberg_grid()
        middle = int(seven_hexagons(grid, *DEMO_LAT_LON).cells[0])
        cells = [int(c) for c in grid.disk(middle, 3)]  # 37 cells
        robots = [
            RobotSpecEntry("watcher", COMPANY, (-10.0, 0.0, 0.0)),
            RobotSpecEntry("joiner", COMPANY, (10.0, 0.0, 180.0)),
        ]
        funds = 300_000 * max(sizes) + 100_000_000  # escrow, job box and fees per job
        folder = prepare(
            args.out / "market",
            net.algorand,
            market.app_id,
            SiteSpec(cells=cells),
            robots,
            orderer_funds_microalgo=funds,
        )
        env = net.devnet.env()
        with BlockClock(lambda: advance_rounds(net.algorand, 1), interval_s=args.round_s):
            joiner = robot_process(folder, "joiner", env).start()
            try:
                wait_registered(market, [folder.robot("joiner").account.address], 120)
            finally:
                joiner.stop()
            watcher = robot_process(folder, "watcher", env).start()
            try:
                wait_registered(market, [folder.robot("watcher").account.address], 120)
                for size in sizes:
                    print(f"{size} past jobs ...", flush=True)
                    results.append(f := measure_size(net, market, folder, cells, size, args))
                    print(f"  {f}", flush=True)
            finally:
                watcher.stop()
    print()
    print(
        f"a round every {args.round_s} s, devnet batch mode {args.block_ms} ms, "
        f"watcher measured over {args.idle_s:.0f} s at each size, {os.cpu_count()} cores"
    )
    print(table(results))
    print("\nthe watcher's requests a round, by route:")
    for f in results:
        routes = ", ".join(f"{r} {n:.2f}" for r, n in f.watcher_routes.items())
        print(f"  {f.history}: {routes}")
    plot(results, args.out / "history_requests.png")
    print(f"\nplot: {args.out / 'history_requests.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

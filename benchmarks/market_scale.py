"""The market under load on the embedded devnet (batch mode); prints figures (not a test).

    python benchmarks/market_scale.py [--robots 4] [--companies 2] [--orderers 2] [--jobs 4]
        [--block-ms 100] [--round-s 0.5] [--timeout 900] [--out out/market_scale]

N robot processes in C companies and M orderer processes, each orderer ordering its share of the
jobs (parallel auctions) on a site of Goldberg cells, against a private devnet in this process
(batch mode: groups gather for --block-ms into one block; a clock adds a round every --round-s).
At the end it prints jobs settled per minute, rounds per settled job, jobs expired, bonds
forfeited, algod requests per agent per round (counted by the devnet's HTTP layer, the
benchmark's own left out), CPU and RSS per robot process, and conservation: the algos of every
account involved (the app's included) plus the fees they paid are what they were.

This is the skeleton of issue 19's load benchmark: one size per run, no plots yet.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from deploy.market import MarketConfig, deploy_market  # noqa: E402
from deploy.network import advance_rounds  # noqa: E402
from fleet.chain import chain_session  # noqa: E402
from fleet.demo import balances, fees_paid  # noqa: E402
from fleet.folder import DEMO_LAT_LON, RobotSpecEntry, SiteSpec, prepare  # noqa: E402
from fleet.live import wait_registered  # noqa: E402
from fleet.processes import BlockClock, orderer_process, robot_process  # noqa: E402
from market.client import Market  # noqa: E402
from market.events import EventFollower  # noqa: E402

PROJECT_ROOT = Path(__file__).resolve().parents[1]
ORDER_DEFAULTS = {
    "resolution_m": 0.05,
    "min_coverage_permille": 900,
    "max_price_algo": 1.0,
    "mode": "parallel",
    "commit_rounds": 8,
    "reveal_rounds": 8,
    "delivery_rounds": 400,
    "accept_rounds": 100,
}
# The benchmark's own calls (the round clock, its progress polls): left out of the agents' count.
OWN_ROUTES = ("POST /v2/devnet/advance/{rounds}", "GET /v2/devnet/stats")


def robots_around(n: int, companies: int, radius_m: float = 12.0) -> list[RobotSpecEntry]:
    """`n` robots on a circle round the site's middle, facing it, in `companies` companies."""
    out = []
    for i in range(n):
        a = 2 * math.pi * i / n
        depot = (radius_m * math.cos(a), radius_m * math.sin(a), math.degrees(a) + 180.0)
        out.append(RobotSpecEntry(f"r{i + 1:03d}", f"Company {i % companies + 1}", depot))
    return out


def disk_for(jobs: int) -> int:
    """The smallest k whose disk (1 + 3k(k+1) cells) holds `jobs` cells, at least 2."""
    k = 2
    while 1 + 3 * k * (k + 1) < jobs:
        k += 1
    return k


def stats(algorand) -> dict:
    return algorand.client.algod.algod_request("GET", "/devnet/stats")


def proc_figures(pid: int) -> tuple[float, float]:
    """(CPU seconds, RSS MiB) of a live process, from /proc."""
    fields = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()
    cpu = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    rss_kib = next(
        int(line.split()[1])
        for line in Path(f"/proc/{pid}/status").read_text().splitlines()
        if line.startswith("VmRSS:")
    )
    return cpu, rss_kib / 1024


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=4)
    ap.add_argument("--companies", type=int, default=2)
    ap.add_argument("--orderers", type=int, default=2)
    ap.add_argument("--jobs", type=int, default=4)
    ap.add_argument("--block-ms", type=int, default=100)
    ap.add_argument("--round-s", type=float, default=0.5)
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds for the whole run")
    ap.add_argument("--out", type=Path, default=PROJECT_ROOT / "out" / "market_scale")
    args = ap.parse_args(argv)
    if min(args.robots, args.companies, args.orderers, args.jobs) < 1:
        print("error: --robots, --companies, --orderers and --jobs must be at least 1")
        return 2
    if args.companies > args.robots:
        print("error: --companies cannot exceed --robots")
        return 2
    if args.block_ms < 1 or args.round_s <= 0:
        print("error: --block-ms must be at least 1 and --round-s positive")
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    print(
        f"{args.robots} robots in {args.companies} companies, {args.orderers} orderers, "
        f"{args.jobs} jobs; devnet batch mode {args.block_ms} ms, a round every {args.round_s} s",
        flush=True,
    )
    with chain_session(env={}, block_ms=args.block_ms) as net:
        algorand = net.algorand
        deployed = deploy_market(
            algorand, net.dispenser, MarketConfig(), path=args.out / "deployments.json"
        )
        market = Market(algorand, deployed.deployment.app_id)
        from sim.grid import seven_hexagons

        grid = market.goldberg_grid()
        middle = int(seven_hexagons(grid, *DEMO_LAT_LON).cells[0])
        site_cells = [int(c) for c in grid.disk(middle, disk_for(args.jobs))]
        job_cells = site_cells[: args.jobs]
        orderer_names = [f"so-{i + 1}" for i in range(args.orderers)]
        folder = prepare(
            args.out / "market",
            algorand,
            market.app_id,
            SiteSpec(cells=site_cells),
            robots_around(args.robots, args.companies),
            orderer_names,
            order_defaults=ORDER_DEFAULTS,
        )
        env = net.devnet.env()
        everyone = [p.account.address for p in folder.robots + folder.orderers] + [market.address]
        before = balances(algorand, everyone)
        burned_before = market.burned()
        first_round = int(algorand.client.algod.status()["last-round"]) + 1
        processes = []
        robots = []
        with BlockClock(lambda: advance_rounds(algorand, 1), interval_s=args.round_s):
            for r in folder.robots:
                robots.append(robot_process(folder, r.name, env).start())
            processes += robots
            wait_registered(market, (p.account.address for p in folder.robots), 300)
            print(f"{len(robots)} robots registered; ordering", flush=True)
            requests_at_start = Counter(stats(algorand)["requests"])
            round_at_start = int(algorand.client.algod.status()["last-round"])
            t0 = time.time()
            orderers = []
            for i, name in enumerate(orderer_names):
                share = job_cells[i :: args.orderers]
                if not share:
                    continue
                cells = ",".join(str(c) for c in share)
                order = ["order", "--cells", cells, "--mode", "parallel"]
                order += ["--timeout", str(int(args.timeout))]
                orderers.append(orderer_process(folder, name, order, env).start())
            processes += orderers
            deadline, shown = t0 + args.timeout, (-1, 0.0)
            while any(o.alive for o in orderers) and time.time() < deadline:
                time.sleep(2.0)
                done = sum(not o.alive for o in orderers)
                if done != shown[0] or time.time() - shown[1] > 15:
                    rnd = int(algorand.client.algod.status()["last-round"])
                    print(f"  round {rnd}: {done}/{len(orderers)} orderers done", flush=True)
                    shown = (done, time.time())
            elapsed = time.time() - t0
            rounds = int(algorand.client.algod.status()["last-round"]) - round_at_start
            requests = Counter(stats(algorand)["requests"]) - requests_at_start
            figures = [proc_figures(p.proc.pid) for p in robots if p.alive]
        for p in processes:
            p.stop()
        timed_out = elapsed >= args.timeout
        last_round = int(algorand.client.algod.status()["last-round"])
        after = balances(algorand, everyone)
        fees = fees_paid(algorand, set(everyone), first_round, last_round)
        follower = EventFollower(algorand, market.app_id, next_round=first_round)
        follower.max_blocks_per_poll = last_round - first_round + 1
        names = Counter(e.event.name for e in follower.poll())
        burned = market.burned() - burned_before

    agents = len(robots) + len(orderers)
    agent_requests = sum(n for route, n in requests.items() if route not in OWN_ROUTES)
    settled = names["Paid"]  # the winner paid, on acceptance or by its own claim
    print()
    print(
        f"  wall time ordering                 {elapsed:8.1f} s{'  (TIMED OUT)' if timed_out else ''}"
    )
    print(f"  rounds                             {rounds:8d}")
    print(
        f"  jobs created / awarded / settled   {names['JobCreated']} / {names['Awarded']} / {settled}"
    )
    print(f"  jobs settled per minute            {settled / max(elapsed / 60, 1e-9):8.2f}")
    print(
        f"  rounds per settled job             {rounds / settled if settled else float('nan'):8.1f}"
    )
    print(f"  jobs expired                       {names['Expired']:8d}")
    print(f"  bonds forfeited (microalgos)       {burned:8d}")
    print(
        f"  algod requests per agent per round {agent_requests / max(agents * rounds, 1):8.2f}"
        f"   ({agent_requests} requests, {agents} agents)"
    )
    top = ", ".join(f"{route} {n}" for route, n in requests.most_common(4))
    print(f"  busiest routes                     {top}")
    print("  agents' requests by route          (count, per agent per round)")
    for route, n in requests.most_common():
        if route not in OWN_ROUTES:
            print(f"    {route:<44} {n:7d} {n / max(agents * rounds, 1):7.2f}")
    if figures:
        cpu = sum(c for c, _ in figures) / len(figures)
        rss = sum(r for _, r in figures) / len(figures)
        print(f"  per robot process                  CPU {cpu:.1f} s, RSS {rss:.0f} MiB")
    gap = sum(before.values()) - sum(after.values()) - fees
    print(
        f"  conservation                       {'exact' if gap == 0 else f'OFF BY {gap}'} "
        f"({len(everyone)} accounts, fees {fees} microalgos)"
    )
    return 0 if gap == 0 and not timed_out else 1


if __name__ == "__main__":
    raise SystemExit(main())

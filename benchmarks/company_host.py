"""Memory and CPU per robot: one company process hosting N robots against N robot processes
(issue 19); prints figures (not a test).

    python benchmarks/company_host.py [--sizes 1,4,16] [--idle-s 30] [--jobs 0]
        [--round-s 0.5] [--block-ms 100] [--out out/company_host]

For each size N, twice on one private devnet (batch mode, a round every --round-s): N robots of
one company as N processes (`robot-agent run`), then as one process (`robot-agent company`),
each with fresh accounts. It measures, per robot:

- startup: CPU seconds from the start until every robot is a registered provider;
- idle: CPU seconds per minute and algod requests per round over --idle-s seconds at the tip
  (counted by the devnet's HTTP layer; the benchmark's own calls left out);
- RSS and PSS (MiB) at the end of the idle spell (`/proc/PID/smaps_rollup`: PSS shares each
  page among the processes that map it, so the processes' common libraries count once);
- with --jobs J: one orderer process orders J cells at once (parallel auctions) after the idle
  spell: the wall time to the order's end, the CPU seconds per robot while it ran, and the RSS
  per robot at its end.

`--tick-latency` measures instead what one process costs a robot's loop (it has one GIL): the
time of an idle robot's tick (`RobotAgent.tick`, at 0.2 s rounds; the devnet in a process of
its own) alone, while a second robot of the same process maps cell after cell in its mapping
thread, and while a second robot maps in another process.
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import sys
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from deploy.market import MarketConfig, deploy_market  # noqa: E402
from deploy.network import advance_rounds  # noqa: E402
from fleet.chain import chain_session  # noqa: E402
from fleet.folder import DEMO_LAT_LON, RobotSpecEntry, SiteSpec, prepare  # noqa: E402
from fleet.live import wait_registered  # noqa: E402
from fleet.processes import (  # noqa: E402
    BlockClock,
    company_process,
    orderer_process,
    robot_process,
)
from market.client import Market  # noqa: E402

PROJECT_ROOT = Path(__file__).resolve().parents[1]
COMPANY = "Lunar Fleet"
ORDER_DEFAULTS = {
    "resolution_m": 0.05,
    "min_coverage_permille": 900,
    "max_price_algo": 1.0,
    "commit_rounds": 8,
    "reveal_rounds": 8,
    "delivery_rounds": 600,
    "accept_rounds": 100,
}
OWN_ROUTES = ("POST /v2/devnet/advance/{rounds}", "GET /v2/devnet/stats")


@dataclass
class Figures:
    startup_cpu_s: float
    idle_cpu_s_per_min: float
    requests_per_round: float
    rss_mib: float
    pss_mib: float
    order_wall_s: float | None = None
    order_cpu_s: float | None = None
    order_rss_mib: float | None = None  # RSS per robot at the order's end


def robots_of_one_company(n: int, radius_m: float = 12.0) -> list[RobotSpecEntry]:
    """`n` robots of one company on a circle round the site's middle, facing it."""
    out = []
    for i in range(n):
        a = 2 * math.pi * i / n
        depot = (radius_m * math.cos(a), radius_m * math.sin(a), math.degrees(a) + 180.0)
        out.append(RobotSpecEntry(f"r{i + 1:03d}", COMPANY, depot))
    return out


def cpu_s(pid: int) -> float:
    """User plus system CPU seconds of a live process (all its threads)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def memory_mib(pid: int) -> tuple[float, float]:
    """(RSS, PSS) of a live process in MiB."""
    values = {}
    for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines():
        key, _, rest = line.partition(":")
        if key in ("Rss", "Pss"):
            values[key] = int(rest.split()[0]) / 1024
    return values["Rss"], values["Pss"]


def requests(algorand) -> Counter:
    return Counter(algorand.client.algod.algod_request("GET", "/devnet/stats")["requests"])


def last_round(algorand) -> int:
    return int(algorand.client.algod.status()["last-round"])


def measure(net, market: Market, n: int, hosted: bool, args, root: Path) -> Figures:
    algorand = net.algorand
    grid = market.goldberg_grid()
    from sim.grid import seven_hexagons

    middle = int(seven_hexagons(grid, *DEMO_LAT_LON).cells[0])
    cells = [int(c) for c in grid.disk(middle, 3)]  # 37 cells
    folder = prepare(
        root,
        algorand,
        market.app_id,
        SiteSpec(cells=cells),
        robots_of_one_company(n),
        ("so-1",),
        order_defaults=ORDER_DEFAULTS,
    )
    env = net.devnet.env()
    if hosted:
        processes = [company_process(folder, COMPANY, env).start()]
    else:
        processes = [robot_process(folder, r.name, env).start() for r in folder.robots]
    pids = [p.proc.pid for p in processes]

    def cpu_total() -> float:
        return sum(cpu_s(pid) for pid in pids)

    try:
        wait_registered(market, (r.account.address for r in folder.robots), 600)
        startup = cpu_total()
        time.sleep(3.0)  # past the registrations' last ticks
        cpu0, req0, round0 = cpu_total(), requests(algorand), last_round(algorand)
        time.sleep(args.idle_s)
        cpu1, req1, round1 = cpu_total(), requests(algorand), last_round(algorand)
        memory = [memory_mib(pid) for pid in pids]
        agent_requests = sum(n for route, n in (req1 - req0).items() if route not in OWN_ROUTES)
        figures = Figures(
            startup_cpu_s=startup / n,
            idle_cpu_s_per_min=(cpu1 - cpu0) / n / (args.idle_s / 60),
            requests_per_round=agent_requests / n / max(round1 - round0, 1),
            rss_mib=sum(m[0] for m in memory) / n,
            pss_mib=sum(m[1] for m in memory) / n,
        )
        if args.jobs:
            ordered = ",".join(str(c) for c in cells[: args.jobs])
            command = ["order", "--cells", ordered, "--mode", "parallel", "--timeout", "900"]
            t0, cpu2 = time.time(), cpu_total()
            orderer = orderer_process(folder, "so-1", command, env).start()
            processes.append(orderer)
            while orderer.alive and time.time() < t0 + 900:
                time.sleep(0.5)
            figures.order_wall_s = time.time() - t0
            figures.order_cpu_s = (cpu_total() - cpu2) / n
            figures.order_rss_mib = sum(memory_mib(pid)[0] for pid in pids) / n
    finally:
        for p in processes:
            p.stop()
    return figures


def table(results: dict[tuple[int, bool], Figures], with_jobs: bool) -> str:
    head = (
        "| robots | how | RSS MiB/robot | PSS MiB/robot | startup CPU s/robot "
        "| idle CPU s/min/robot | requests/round/robot |"
    )
    rule = "|---|---|---|---|---|---|---|"
    if with_jobs:
        head += " order wall s | order CPU s/robot | RSS MiB/robot after it |"
        rule += "---|---|---|"
    lines = [head, rule]
    for (n, hosted), f in sorted(results.items()):
        how = "1 company process" if hosted else f"{n} robot process{'es' if n > 1 else ''}"
        row = (
            f"| {n} | {how} | {f.rss_mib:.1f} | {f.pss_mib:.1f} | {f.startup_cpu_s:.2f} "
            f"| {f.idle_cpu_s_per_min:.2f} | {f.requests_per_round:.2f} |"
        )
        if with_jobs:
            row += f" {f.order_wall_s:.1f} | {f.order_cpu_s:.2f} | {f.order_rss_mib:.1f} |"
        lines.append(row)
    return "\n".join(lines)


def tick_latency(root: Path, samples: int = 40) -> None:
    """Print the idle tick's median, 90th percentile and maximum in the three cases."""
    import multiprocessing
    import statistics
    import threading

    from agents.robot.company import SharedClients, build_robot
    from deploy.network import algorand_client
    from fleet.live import MarketSession
    from sim.grid import seven_hexagons

    with MarketSession(root=root / "session") as session:
        market = session.market
        grid = market.goldberg_grid()
        middle = int(seven_hexagons(grid, *DEMO_LAT_LON).cells[0])
        cells = [int(c) for c in grid.disk(middle, 2)]
        robots = robots_of_one_company(2)
        site = SiteSpec(cells=cells)
        folder = prepare(root / "market", session.algorand, market.app_id, site, robots)
        shared = SharedClients(algorand_client(session.env))
        mapper, idler = (build_robot(r.config_path, shared) for r in folder.robots)

        def drive(stop) -> None:
            i = 0
            while not stop.is_set():
                out = root / "maps" / f"{os.getpid()}-{i}"
                mapper.mapping_backend.make_map(cells[i % len(cells)], 50, 900, out)
                i += 1

        def ticks() -> list[float]:
            spent = []
            for _ in range(samples):
                t0 = time.perf_counter()
                idler.tick()
                spent.append(time.perf_counter() - t0)
                time.sleep(0.2)
            return sorted(spent)

        with session.clock(0.2):
            while not (mapper.state.registered and idler.state.registered):
                mapper.tick()
                idler.tick()
                time.sleep(0.1)
            cases = {"alone": ticks()}
            stop = threading.Event()
            worker = threading.Thread(target=drive, args=(stop,))
            worker.start()
            cases["another robot of this process mapping"] = ticks()
            stop.set()
            worker.join()
            forked = multiprocessing.get_context("fork")
            stop = forked.Event()
            child = forked.Process(target=drive, args=(stop,))
            child.start()
            cases["another process mapping"] = ticks()
            stop.set()
            child.join()
    print(f"\nan idle robot's tick, {samples} samples each, {os.cpu_count()} cores")
    print("| while | median ms | p90 ms | max ms |\n|---|---|---|---|")
    for name, spent in cases.items():
        median, p90 = statistics.median(spent), spent[int(0.9 * len(spent))]
        print(f"| {name} | {1000 * median:.1f} | {1000 * p90:.1f} | {1000 * spent[-1]:.1f} |")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1,4,16", help="robot counts, e.g. 1,4,16")
    ap.add_argument("--idle-s", type=float, default=30.0, help="the idle spell measured")
    ap.add_argument("--jobs", type=int, default=0, help="cells ordered after the idle spell")
    ap.add_argument("--round-s", type=float, default=0.5)
    ap.add_argument("--block-ms", type=int, default=100)
    ap.add_argument("--out", type=Path, default=PROJECT_ROOT / "out" / "company_host")
    ap.add_argument("--tick-latency", action="store_true", help="measure an idle tick instead")
    args = ap.parse_args(argv)
    try:
        sizes = [int(s) for s in args.sizes.split(",")]
    except ValueError:
        sizes = []
    if not sizes or min(sizes) < 1:
        print(f"error: --sizes must be robot counts like 1,4,16, got {args.sizes!r}")
        return 2
    if args.idle_s <= 0 or args.round_s <= 0 or args.block_ms < 1 or not 0 <= args.jobs <= 37:
        print("error: --idle-s and --round-s must be positive, --block-ms >= 1, --jobs 0 to 37")
        return 2
    shutil.rmtree(args.out, ignore_errors=True)  # ledgers and records of an old devnet
    args.out.mkdir(parents=True)
    if args.tick_latency:
        tick_latency(args.out)
        return 0
    results: dict[tuple[int, bool], Figures] = {}
    with chain_session(env={}, block_ms=args.block_ms) as net:
        deployed = deploy_market(
            net.algorand, net.dispenser, MarketConfig(), path=args.out / "deployments.json"
        )
        market = Market(net.algorand, deployed.deployment.app_id)
        with BlockClock(lambda: advance_rounds(net.algorand, 1), interval_s=args.round_s):
            for n in sizes:
                for hosted in (False, True):
                    how = "one company process" if hosted else "robot processes"
                    print(f"{n} robot(s), {how} ...", flush=True)
                    root = args.out / f"{n}-{'company' if hosted else 'processes'}"
                    results[(n, hosted)] = f = measure(net, market, n, hosted, args, root)
                    print(f"  {f}", flush=True)
    print()
    print(
        f"idle spell {args.idle_s:.0f} s, a round every {args.round_s} s, "
        f"devnet batch mode {args.block_ms} ms, {os.cpu_count()} cores"
    )
    print(table(results, bool(args.jobs)))
    return 0


if __name__ == "__main__":
    sys.exit(main())

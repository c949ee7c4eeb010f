"""The market under load on the embedded devnet (batch mode); prints figures (not a test).

    python benchmarks/market_scale.py [--robots 4 | --sizes 8,32,100] [--companies 2]
        [--orderers 2] [--jobs 4] [--order-mode parallel|sequential] [--block-ms 100]
        [--round-s 0.5] [--timeout 900] [--out out/market_scale]

N robot processes in C companies and M orderer processes, each orderer ordering its share of the
jobs (parallel auctions: all at once; sequential: each when the one before is awarded, a steady
load) on a site of Goldberg cells, against a private devnet in this process
(batch mode: groups gather for --block-ms into one block; a clock adds a round every --round-s).
At the end it prints jobs settled per minute, rounds per settled job, jobs expired (those for
lack of a timely bid apart), bonds forfeited (honest robots' and orderers' apart from a
cheater's), algod requests per agent per round (counted by the devnet's HTTP layer, the
benchmark's own left out), CPU and RSS per robot process, algod latency (the benchmark's own
status polls, timed here: the devnet does not time requests) and conservation: the algos of
every account involved (the app's included) plus the fees they paid are what they were. It also
times the clock's empty blocks and counts how many rounds into their windows the bids landed:
under load, these show the break before any bond is lost.

`--sizes 8,32,100` runs each number of robots in turn, each on a fresh devnet (companies capped
at the robots), writes each size's figures to `--out`/robots-NNN.json and then draws the growth
plots, `--out`/growth.png, from every robots-*.json in `--out` (sizes run separately into one
folder are drawn together). `--jobs` is one number for every size or one per size.

The exit code is 1 when a job expired, an honest party's bond was forfeited, conservation is off,
a job was left unsettled, a robot exited or the run timed out; 2 for bad options; 130 on Ctrl-C
(the size under way is dropped, its agents and devnet stopped).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import re
import statistics
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agents.errors import UserError  # noqa: E402
from agents.robot.config import load_robot_config  # noqa: E402
from deploy.market import MarketConfig, deploy_market  # noqa: E402
from deploy.network import advance_rounds  # noqa: E402
from fleet.chain import chain_session  # noqa: E402
from fleet.demo import balances  # noqa: E402
from fleet.folder import (  # noqa: E402
    DEMO_LAT_LON,
    MarketFolder,
    RobotSpecEntry,
    SiteSpec,
    prepare,
)
from fleet.live import wait_registered  # noqa: E402
from fleet.processes import (  # noqa: E402
    AgentProcess,
    BlockClock,
    company_process,
    orderer_process,
    robot_process,
)
from market.client import Market, MarketEvent  # noqa: E402
from market.events import events_in_block, fetch_block, sender  # noqa: E402
from sim.grid import seven_hexagons  # noqa: E402

PROJECT_ROOT = Path(__file__).resolve().parents[1]
ORDER_DEFAULTS = {
    "resolution_m": 0.05,
    "min_coverage_permille": 900,
    "max_price_algo": 1.0,
    "commit_rounds": 8,
    "reveal_rounds": 8,
    "delivery_rounds": 400,
    "accept_rounds": 100,
}
# The devnet's own routes, which only this benchmark calls (the round clock, the request counts).
OWN_ROUTES = ("POST /v2/devnet/advance/{rounds}", "GET /v2/devnet/stats")
STATUS_ROUTE, BLOCK_ROUTE = "GET /v2/status", "GET /v2/blocks/{round}"
CELL_SPACING_M = 6.5  # between neighbouring hexagons' centres on the benchmark's site
POLL_S = 1.0  # the benchmark's status poll (progress, and the algod latency it times)
SETTLE_ROUNDS = 3  # blocks made after the agents stop, for what they sent last to land
PROGRESS_S = 20.0  # a progress line at least this often,
PROGRESS_MIN_S = 5.0  # and when jobs settled, at most this often


@dataclass(frozen=True)
class Size:
    robots: int
    companies: int
    orderers: int
    jobs: int


def robots_around(n: int, companies: int, radius_m: float = 12.0) -> list[RobotSpecEntry]:
    """`n` robots on a circle round the site's middle, facing it, in `companies` companies."""
    out = []
    for i in range(n):
        a = 2 * math.pi * i / n
        depot = (radius_m * math.cos(a), radius_m * math.sin(a), math.degrees(a) + 180.0)
        out.append(RobotSpecEntry(f"r{i + 1:03d}", f"Company {i % companies + 1}", depot))
    return out


def robots_spread(n: int, companies: int, radius_m: float) -> list[RobotSpecEntry]:
    """`n` robots spread evenly over a disk of `radius_m` (a sunflower: radius sqrt(i/n) of it,
    a golden angle apart), the companies interleaved: each robot has a part of the site near
    it, as a fleet serving a large site would be placed."""
    golden = math.pi * (3.0 - math.sqrt(5.0))
    out = []
    for i in range(n):
        r, a = radius_m * math.sqrt((i + 0.5) / n), i * golden
        depot = (r * math.cos(a), r * math.sin(a), math.degrees(a) + 180.0)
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


def own_cpu_s() -> float:
    """CPU seconds of this process (the devnet's API, the benchmark) and of its children that
    have ended (the devnet's evaluator runs, one a block; and the orderers once done)."""
    fields = Path("/proc/self/stat").read_text().rpartition(")")[2].split()
    return sum(int(f) for f in fields[11:15]) / os.sysconf("SC_CLK_TCK")


def parse_counts(text: str, what: str) -> list[int]:
    """`8,32,100` as numbers of at least 1 (ValueError naming `what` otherwise)."""
    try:
        values = [int(part) for part in text.split(",")]
    except ValueError:
        raise ValueError(
            f"{what} must be whole numbers separated by commas, not {text!r}"
        ) from None
    if not values or min(values) < 1:
        raise ValueError(f"{what} must be at least 1 each, not {text!r}")
    return values


def sizes_from(args: argparse.Namespace) -> list[Size]:
    """The sizes to run, from --sizes (or --robots) and --jobs (one, or one per size)."""
    robots = parse_counts(args.sizes, "--sizes") if args.sizes else [args.robots]
    jobs = parse_counts(str(args.jobs), "--jobs")
    if len(jobs) == 1:
        jobs *= len(robots)
    if len(jobs) != len(robots):
        raise ValueError(f"--jobs names {len(jobs)} counts for {len(robots)} sizes")
    if min(robots + [args.companies, args.orderers]) < 1:
        raise ValueError("--robots, --companies and --orderers must be at least 1")
    if not args.sizes and args.companies > args.robots:
        raise ValueError("--companies cannot exceed --robots")
    if args.block_ms < 1 or args.round_s <= 0:
        raise ValueError("--block-ms must be at least 1 and --round-s positive")
    if args.reach_m < 0:
        raise ValueError("--reach-m must be 0 or more metres")
    if args.batch < 0:
        raise ValueError("--batch must be 0 or more cells")
    if not 20 <= args.delivery_rounds <= 200_000:
        raise ValueError("--delivery-rounds must be 20 to 200000 (the market's bounds)")
    return [
        Size(n, min(args.companies, n), args.orderers, j) for n, j in zip(robots, jobs, strict=True)
    ]


# ------------------------------------------------------------------ reading the chain


@dataclass
class Timings:
    """Durations (seconds) of one kind of call the benchmark makes itself."""

    samples: list[float] = field(default_factory=list)

    def time(self, call: Callable[[], object]) -> object:
        t = time.perf_counter()
        try:
            return call()
        finally:
            self.samples.append(time.perf_counter() - t)

    def summary_ms(self) -> dict[str, float]:
        if not self.samples:
            return {"count": 0, "median": math.nan, "p95": math.nan, "max": math.nan}
        ordered = sorted(self.samples)
        p95 = ordered[min(len(ordered) - 1, math.ceil(0.95 * len(ordered)) - 1)]
        return {
            "count": len(ordered),
            "median": round(statistics.median(ordered) * 1000, 1),
            "p95": round(p95 * 1000, 1),
            "max": round(ordered[-1] * 1000, 1),
        }


@dataclass
class ChainReader:
    """Reads each new block once: the market's events and the fees the run's accounts paid.
    It counts its own algod requests so that they can be taken out of the agents' count."""

    algorand: object
    app_id: int
    accounts: set[str]
    next_round: int
    events: list[MarketEvent] = field(default_factory=list)
    block_time: dict[int, int] = field(default_factory=dict)  # round -> its timestamp (s)
    fees: int = 0
    own_requests: Counter = field(default_factory=Counter)
    status_timings: Timings = field(default_factory=Timings)

    def last_round(self) -> int:
        self.own_requests[STATUS_ROUTE] += 1
        status = self.status_timings.time(self.algorand.client.algod.status)
        return int(status["last-round"])

    def read_to(self, last: int) -> None:
        while self.next_round <= last:
            block = fetch_block(self.algorand, self.next_round)
            self.own_requests[BLOCK_ROUTE] += 1
            self.block_time[self.next_round] = int(block.get("ts", 0))
            for stxn in block.get("txns", []) or []:
                if sender(stxn) in self.accounts:
                    self.fees += int(stxn["txn"].get("fee", 0))
            self.events += [
                MarketEvent(self.next_round, e) for e in events_in_block(block, self.app_id)
            ]
            self.next_round += 1

    def count(self, name: str) -> int:
        return sum(e.name == name for e in self.events)


# ------------------------------------------------------------------ what the events say


def expired_jobs(events: Iterable[MarketEvent]) -> dict[str, int]:
    """Expired jobs: for lack of a timely bid (no bid revealed in time), or voided by a
    commitment left sealed (some bids revealed, not all)."""
    expired = [e.event.args for e in events if e.name == "Expired"]
    no_bid = sum(int(a["reveals"]) == 0 for a in expired)
    return {"total": len(expired), "no_timely_bid": no_bid, "voided": len(expired) - no_bid}


def bid_timing(events: list[MarketEvent]) -> dict[str, dict[str, float]]:
    """How late in their windows the bids landed, in rounds: commits counted from the job's
    creation (window: to commit_end), reveals from the reveal window's opening (commit_end + 1,
    to reveal_end). A robot too busy to send in time shows here first, then as a forfeit."""
    jobs = {int(e.event.args["job_id"]): e for e in events if e.name == "JobCreated"}

    def lags(name: str, start: Callable[[MarketEvent], int]) -> list[int]:
        return [
            e.round - start(jobs[int(e.event.args["job_id"])])
            for e in events
            if e.name == name and int(e.event.args["job_id"]) in jobs
        ]

    def commit_end(job: MarketEvent) -> int:
        return int(job.event.args["commit_end"])

    commits = lags("BidCommitted", lambda job: job.round)
    reveals = lags("BidRevealed", lambda job: commit_end(job) + 1)
    windows = {
        "commit": [commit_end(j) - j.round for j in jobs.values()],
        "reveal": [int(j.event.args["reveal_end"]) - commit_end(j) - 1 for j in jobs.values()],
    }
    out = {}
    for kind, values in (("commit", commits), ("reveal", reveals)):
        out[kind] = {
            "count": len(values),
            "median": statistics.median(values) if values else math.nan,
            "max": max(values) if values else math.nan,
            "window": min(windows[kind]) if windows[kind] else math.nan,
        }
    return out


# A robot logs each action of a tick when the tick ends, under the round the tick read first:
# "00:49:08 r001: round 57: job 5: committed ...".
TICK_LINE = re.compile(r"^(\d\d):(\d\d):(\d\d) \S+: round (\d+): ")


def reaction_seconds(log_text: str, block_time: dict[int, int]) -> list[int]:
    """For each tick a robot's log shows (those that acted), the seconds from the block it read
    to the end of the tick: how long the robot took to act on what it saw (long ticks, sends
    waiting for their confirmations). Whole seconds, as the log and the blocks keep time."""
    ends: dict[int, int] = {}
    for line in log_text.splitlines():
        match = TICK_LINE.match(line)
        if match:
            hours, minutes, seconds, rnd = map(int, match.groups())
            ends[rnd] = hours * 3600 + minutes * 60 + seconds  # its last line
    out = []
    for rnd, end in ends.items():
        if rnd in block_time:
            made = time.localtime(block_time[rnd])
            start = made.tm_hour * 3600 + made.tm_min * 60 + made.tm_sec
            out.append((end - start) % 86400)  # a tick across midnight
    return out


def reaction_figures(seconds: list[int], round_interval_s: float) -> dict[str, float]:
    if not seconds:
        nan = math.nan
        return {"ticks": 0, "median_s": nan, "p95_s": nan, "max_s": nan, "max_rounds": nan}
    ordered = sorted(seconds)
    return {
        "ticks": len(ordered),
        "median_s": statistics.median(ordered),
        "p95_s": ordered[min(len(ordered) - 1, math.ceil(0.95 * len(ordered)) - 1)],
        "max_s": ordered[-1],
        "max_rounds": round(ordered[-1] / round_interval_s, 1) if round_interval_s else math.nan,
    }


def forfeits_by_party(events: list[MarketEvent]) -> list[tuple[str, int]]:
    """(address, microalgos) of every amount the app burned, named by whose it was."""
    winner = {
        int(e.event.args["job_id"]): e.event.args["winner"] for e in events if e.name == "Awarded"
    }
    orderer = {
        int(e.event.args["job_id"]): e.event.args["orderer"]
        for e in events
        if e.name == "JobCreated"
    }
    out = []
    for e in events:
        a = e.event.args
        burned = int(a.get("burned", 0))
        if not burned:
            continue
        if e.name == "BidSettled":
            out.append((a["bidder"], burned))
        elif e.name == "Paid":
            out.append((a["winner"], burned))
        elif e.name == "AuditorMissed":
            out.append((a["auditor"], burned))
        elif e.name == "Reclaimed":  # a late winner's bond
            out.append((winner.get(int(a["job_id"]), ""), burned))
        elif e.name == "Resolved":  # map bad: the winner's bond; map good: the orderer's part
            job = int(a["job_id"])
            out.append((winner.get(job, "") if int(a["outcome"]) == 0 else orderer[job], burned))
        else:
            out.append(("", burned))
    return out


def forfeit_figures(
    burns: list[tuple[str, int]], cheaters: set[str], total_burned: int
) -> dict[str, int]:
    """Forfeits split between honest parties (every robot that is no cheater, and the orderers)
    and cheaters; what the app burned that no event names is `unattributed`."""
    honest = [(a, b) for a, b in burns if a and a not in cheaters]
    cheat = [(a, b) for a, b in burns if a in cheaters]
    return {
        "honest_count": len(honest),
        "honest_microalgo": sum(b for _, b in honest),
        "cheater_count": len(cheat),
        "cheater_microalgo": sum(b for _, b in cheat),
        "unattributed_microalgo": total_burned - sum(b for a, b in burns if a),
    }


# ------------------------------------------------------------------ one size


def open_market(
    net,
    size: Size,
    out: Path,
    delivery_rounds: int = ORDER_DEFAULTS["delivery_rounds"],
    reach_m: float = 0.0,
) -> tuple[Market, MarketFolder, list[int]]:
    """The market deployed, the site (a disk of cells big enough for the jobs) and the funded
    accounts and configs of every robot and orderer; the cells to order. With `reach_m`, the
    robots are spread over the site and each bids only on the hexagons within `reach_m` of
    its depot (`[bidding] reach_m`); else they stand on a circle round its middle and bid on
    every hexagon."""
    algorand = net.algorand
    deployed = deploy_market(algorand, net.dispenser, MarketConfig(), path=out / "deployments.json")
    market = Market(algorand, deployed.deployment.app_id)
    grid = market.goldberg_grid()
    middle = int(seven_hexagons(grid, *DEMO_LAT_LON).cells[0])
    site_cells = [int(c) for c in grid.disk(middle, disk_for(size.jobs))]
    if reach_m > 0:
        site_radius_m = CELL_SPACING_M * disk_for(size.jobs)
        robots = robots_spread(size.robots, size.companies, site_radius_m)
    else:
        robots = robots_around(size.robots, size.companies)
    folder = prepare(
        out / "market",
        algorand,
        market.app_id,
        SiteSpec(cells=site_cells),
        robots,
        [f"so-{i + 1}" for i in range(size.orderers)],
        order_defaults={**ORDER_DEFAULTS, "delivery_rounds": delivery_rounds},
        # each job locks up to 1 ALGO of escrow and its box, and each map's NFT holding 0.1
        orderer_funds_microalgo=100_000_000 + 1_500_000 * math.ceil(size.jobs / size.orderers),
    )
    if reach_m > 0:
        for robot in folder.robots:
            with robot.config_path.open("a") as config:
                config.write(f"\n[bidding]\nreach_m = {reach_m}\n")
        in_reach = robots_in_reach(folder, site_cells[: size.jobs], reach_m)
        print(
            f"[{size.robots} robots] robots within {reach_m:g} m of a job: min {min(in_reach)}, "
            f"median {statistics.median(in_reach):g}, max {max(in_reach)}",
            flush=True,
        )
    return market, folder, site_cells[: size.jobs]


def robots_in_reach(folder: MarketFolder, cells: list[int], reach_m: float) -> list[int]:
    """For each cell, how many robots' depots lie within `reach_m` of its centre."""
    from agents.site import load_site

    site = load_site(folder.site_path)
    hexagons = {h.id: h for h in site.scenario.hexagons}
    depots = [site.depot(r.name) for r in folder.robots]
    out = []
    for cell in cells:
        x, y = hexagons[site.hexagon_of(cell)].centre
        out.append(sum(math.hypot(x - d.x, y - d.y) <= reach_m for d in depots))
    return out


def start_robots(
    folder: MarketFolder, env: dict, hosts: str
) -> tuple[list[AgentProcess], dict[str, int]]:
    """The robots, one process each or one process per company; with how many robots each
    process hosts (by process name)."""
    if hosts == "processes":
        robots = [robot_process(folder, r.name, env).start() for r in folder.robots]
        return robots, {p.name: 1 for p in robots}
    by_company = Counter(load_robot_config(r.config_path).company for r in folder.robots)
    robots = [company_process(folder, company, env).start() for company in sorted(by_company)]
    return robots, {p.name: by_company[p.name.removeprefix("company ")] for p in robots}


@dataclass
class Orders:
    """Each orderer's `orderer order` of its share of the cells, in orders of at most `batch`
    cells (0: one order of the whole share), each order once the one before has ended: all
    auctioned at once (`parallel`), or each when the one before is awarded (`sequential`)."""

    folder: MarketFolder
    env: dict
    mode: str
    timeout_s: float
    to_order: dict[str, list[list[int]]] = field(default_factory=dict)  # name -> orders left
    processes: list[AgentProcess] = field(default_factory=list)  # every one started
    latest: dict[str, AgentProcess] = field(default_factory=dict)

    def start(self, job_cells: list[int], batch: int = 0) -> Orders:
        for i, participant in enumerate(self.folder.orderers):
            share = job_cells[i :: len(self.folder.orderers)]
            size = batch or len(share) or 1
            self.to_order[participant.name] = [
                share[k : k + size] for k in range(0, len(share), size)
            ]
        self.step()
        return self

    def step(self) -> None:
        """Start the next order of every orderer whose last order has ended."""
        for name, left in self.to_order.items():
            last = self.latest.get(name)
            if left and (last is None or not last.alive):
                cells = left.pop(0)
                order = ["order", "--cells", ",".join(map(str, cells)), "--mode", self.mode]
                order += ["--timeout", str(int(self.timeout_s))]
                process = orderer_process(self.folder, name, order, self.env).start()
                self.processes.append(process)
                self.latest[name] = process

    def running(self) -> int:
        """Orderers with an order under way or still to place."""
        return sum(bool(self.to_order[name]) or self.latest[name].alive for name in self.latest)


@dataclass
class EvaluatorWatch:
    """The devnet evaluator's mean time a block between two looks (`/v2/devnet/stats`): its
    floor grows with the ledger (devnet/README.md, "Speed"), and on a long run it, not the
    agents, sets how fast the rounds come."""

    algorand: object
    last: tuple[float, int] = (0.0, 0)  # (evaluator seconds, runs) at the last look
    samples: list[tuple[float, float]] = field(default_factory=list)  # (run's second, ms)

    def __post_init__(self) -> None:
        self.last = self._read()

    def _read(self) -> tuple[float, int]:
        s = stats(self.algorand)
        return float(s.get("evaluator_s", 0.0)), int(s.get("evaluator_runs", 0))

    def look(self, at_s: float) -> float:
        """The mean ms a block since the last look (nan: no block)."""
        now = self._read()
        runs = now[1] - self.last[1]
        ms = 1000 * (now[0] - self.last[0]) / runs if runs > 0 else math.nan
        self.last = now
        if runs > 0:
            self.samples.append((round(at_s, 1), round(ms, 1)))
        return ms


@dataclass
class Watched:
    """What watching the orders gave: the seconds it took, each orderer process's last CPU
    seconds, the evaluator's ms a block and the timeline at each progress line."""

    elapsed_s: float
    orderer_cpu: dict[str, float]
    evaluator_ms: list[tuple[float, float]]
    timeline: list[dict]  # {"s", "round", "settled", "expired", "block_ms"} a progress line


def watch_orders(
    tag: str, jobs: int, orders: Orders, reader: ChainReader, timeout_s: float
) -> Watched:
    """Until every orderer is done or `timeout_s` passed, reading the chain as it grows,
    placing each orderer's next order when its last one ended, and printing the jobs settled
    so far."""
    t0 = time.time()
    orderer_cpu: dict[str, float] = {}
    evaluator = EvaluatorWatch(reader.algorand)
    timeline: list[dict] = []

    def progress(rnd: int) -> None:
        at_s = time.time() - t0
        ms = evaluator.look(at_s)
        timeline.append(
            {
                "s": round(at_s, 1),
                "round": rnd,
                "settled": reader.count("Paid"),
                "expired": reader.count("Expired"),
                "block_ms": None if math.isnan(ms) else round(ms, 1),
            }
        )
        block = "" if math.isnan(ms) else f", the devnet's blocks {ms:.0f} ms each"
        print(
            f"{tag} {time.time() - t0:6.0f} s, round {rnd}: {reader.count('Paid')}/{jobs} "
            f"jobs settled, {reader.count('Expired')} expired, "
            f"{orders.running()}/{len(orders.latest)} orderers running{block}",
            flush=True,
        )

    shown = (-1, 0.0)  # (jobs settled, when) at the last progress line
    while orders.running() and time.time() < t0 + timeout_s:
        time.sleep(POLL_S)
        for o in orders.processes:
            with contextlib.suppress(OSError, StopIteration):  # ended just now
                if o.alive:
                    orderer_cpu[f"{o.name} {o.proc.pid}"] = proc_figures(o.proc.pid)[0]
        orders.step()
        rnd = reader.last_round()
        reader.read_to(rnd)
        settled, since = reader.count("Paid"), time.time() - shown[1]
        if (settled != shown[0] and since >= PROGRESS_MIN_S) or since >= PROGRESS_S:
            progress(rnd)
            shown = (settled, time.time())
    rnd = reader.last_round()
    reader.read_to(rnd)
    progress(rnd)
    return Watched(time.time() - t0, orderer_cpu, evaluator.samples, timeline)


def run_size(size: Size, args: argparse.Namespace, out: Path) -> dict:
    """One run on a fresh devnet: the market opened, the robots registered, the orders placed,
    and the figures read once every orderer is done (or the timeout passed)."""
    tag = f"[{size.robots} robots]"
    pace = (
        f"devnet steady mode: a block every {args.round_s} s"
        if args.steady
        else f"devnet batch mode {args.block_ms} ms, a round every {args.round_s} s"
    )
    print(
        f"{tag} {size.robots} robots in {size.companies} companies, {size.orderers} orderers, "
        f"{size.jobs} jobs ({args.order_mode}); {pace}",
        flush=True,
    )
    if args.steady:  # the devnet's own steady blocks, one a round: no clock of ours
        session = chain_session(env={}, block_ms=round(args.round_s * 1000), steady=True)
    else:
        session = chain_session(env={}, block_ms=args.block_ms)
    with session as net:
        algorand = net.algorand
        market, folder, job_cells = open_market(net, size, out, args.delivery_rounds, args.reach_m)
        env = net.devnet.env()
        everyone = [p.account.address for p in folder.robots + folder.orderers] + [market.address]
        cheaters = {
            p.account.address
            for p in folder.robots
            if load_robot_config(p.config_path).cheat_junk_deliveries > 0
        }
        before = balances(algorand, everyone)
        burned_before = market.burned()
        first_round = int(algorand.client.algod.status()["last-round"]) + 1
        reader = ChainReader(algorand, market.app_id, set(everyone), first_round)
        block_timings = Timings()
        clock = (
            contextlib.nullcontext()
            if args.steady
            else BlockClock(
                lambda: block_timings.time(lambda: advance_rounds(algorand, 1)),
                interval_s=args.round_s,
            )
        )
        robots: list[AgentProcess] = []
        orderers: list[AgentProcess] = []
        try:
            with clock:
                robots, hosted = start_robots(folder, env, args.hosts)
                addresses = [p.account.address for p in folder.robots]
                wait_registered(market, addresses, 300 + 10 * size.robots)
                print(f"{tag} {len(robots)} robots registered; ordering", flush=True)
                block_timings.samples.clear()  # the blocks of the ordering only
                robot_cpu_at_start = {p.name: proc_figures(p.proc.pid)[0] for p in robots}
                own_cpu_at_start = own_cpu_s()
                requests_at_start = Counter(stats(algorand)["requests"])
                round_at_start = reader.last_round()
                own_at_start = Counter(reader.own_requests)
                orders = Orders(folder, env, args.order_mode, args.timeout)
                orderers = orders.start(job_cells, args.batch).processes
                watched = watch_orders(tag, size.jobs, orders, reader, args.timeout)
                elapsed, orderer_cpu = watched.elapsed_s, watched.orderer_cpu
                rounds = reader.last_round() - round_at_start
                requests = Counter(stats(algorand)["requests"]) - requests_at_start
                requests -= reader.own_requests - own_at_start
                robot_figures = [  # per robot: a company process's figures shared out
                    (p.name, *(x / hosted[p.name] for x in proc_figures(p.proc.pid)))
                    for p in robots
                    if p.alive
                    for _ in range(hosted[p.name])
                ]
                for o in orderers:
                    if o.alive:
                        orderer_cpu[f"{o.name} {o.proc.pid}"] = proc_figures(o.proc.pid)[0]
                devnet_cpu = own_cpu_s() - own_cpu_at_start - sum(orderer_cpu.values())
        finally:
            for p in robots + orderers:
                p.stop()
        # What the agents sent last without waiting may still be queued for a block: let it
        # land (a queued group goes into the next block) before balances and fees are read,
        # and read the fees after the balances, so both cover the same blocks.
        advance_rounds(algorand, SETTLE_ROUNDS)
        after = balances(algorand, everyone)
        last_round = int(algorand.client.algod.status()["last-round"])
        reader.read_to(last_round)
        ordering_blocks = {r: t for r, t in reader.block_time.items() if r >= round_at_start}
        reactions = [
            s for p in robots for s in reaction_seconds(p.log_path.read_text(), ordering_blocks)
        ]
        burned = market.burned() - burned_before

    agents = len(robots) + len({o.name for o in orderers})  # an orderer of several orders once
    agent_requests = Counter({r: n for r, n in requests.items() if r not in OWN_ROUTES})
    settled = reader.count("Paid")  # the winner paid, on acceptance or by its own claim
    gap = sum(before.values()) - sum(after.values()) - reader.fees
    cpu = [c - robot_cpu_at_start[name] / hosted[name] for name, c, _ in robot_figures]
    rss = [r for _, _, r in robot_figures]
    return {
        "size": asdict(size),
        "order_mode": args.order_mode,
        "hosts": args.hosts,
        "block_ms": args.block_ms,
        "round_s": args.round_s,
        "delivery_rounds": args.delivery_rounds,
        "reach_m": args.reach_m,
        "batch": args.batch,
        "steady": args.steady,
        "wall_s": round(elapsed, 1),
        "timed_out": elapsed >= args.timeout,
        "rounds": rounds,
        "round_interval_s": round(elapsed / rounds, 3) if rounds else math.nan,
        "jobs_created": reader.count("JobCreated"),
        "jobs_awarded": reader.count("Awarded"),
        "jobs_settled": settled,
        "jobs_settled_per_min": round(settled / max(elapsed / 60, 1e-9), 2),
        "rounds_per_settled_job": round(rounds / settled, 1) if settled else math.nan,
        "expired": expired_jobs(reader.events),
        "bid_lag_rounds": bid_timing(reader.events),
        "forfeits": forfeit_figures(forfeits_by_party(reader.events), cheaters, burned),
        "burned_microalgo": burned,
        "agents": agents,
        "agent_requests": sum(agent_requests.values()),
        "requests_per_agent_per_round": round(
            sum(agent_requests.values()) / max(agents * rounds, 1), 2
        ),
        "requests_by_route": dict(agent_requests.most_common()),
        "robot_reaction": reaction_figures(reactions, elapsed / rounds if rounds else 0.0),
        "robot_processes_alive": len(robot_figures),
        "robot_cpu_s": round(statistics.fmean(cpu), 2) if cpu else math.nan,
        "robot_cpu_pct": round(100 * statistics.fmean(cpu) / elapsed, 1) if cpu else math.nan,
        "robot_rss_mib": round(statistics.fmean(rss), 1) if rss else math.nan,
        "robot_rss_max_mib": round(max(rss), 1) if rss else math.nan,
        "orderer_cpu_s": round(statistics.fmean(orderer_cpu.values()), 2)
        if orderer_cpu
        else math.nan,
        "devnet_cpu_pct": round(100 * devnet_cpu / elapsed, 1),
        "algod_status_ms": reader.status_timings.summary_ms(),
        "block_ms_taken": block_timings.summary_ms(),
        "evaluator_ms": evaluator_figures(watched.evaluator_ms),
        "timeline": watched.timeline,
        "accounts": len(everyone),
        "fees_microalgo": reader.fees,
        "conservation_gap_microalgo": gap,
    }


def evaluator_figures(samples: list[tuple[float, float]]) -> dict:
    """The evaluator's ms a block over the first and the last tenth of the run's progress
    lines (its growth with the ledger), and every sample (second of the run, ms)."""
    if not samples:
        return {"first": math.nan, "last": math.nan, "samples": []}
    tenth = max(1, len(samples) // 10)
    return {
        "first": round(statistics.median(ms for _, ms in samples[:tenth]), 1),
        "last": round(statistics.median(ms for _, ms in samples[-tenth:]), 1),
        "samples": samples,
    }


def failures(f: dict) -> list[str]:
    """What makes the run fail (empty: it passed)."""
    out = []
    if f["timed_out"]:
        out.append("timed out")
    if f["jobs_settled"] < f["size"]["jobs"]:
        out.append(f"{f['size']['jobs'] - f['jobs_settled']} job(s) not settled")
    if f["expired"]["total"]:
        out.append(f"{f['expired']['total']} job(s) expired")
    forfeits = f["forfeits"]
    if forfeits["honest_count"] or forfeits["unattributed_microalgo"]:
        out.append("honest bonds forfeited")
    if f["conservation_gap_microalgo"]:
        out.append("conservation off")
    if f["robot_processes_alive"] < f["size"]["robots"]:
        out.append(f"{f['size']['robots'] - f['robot_processes_alive']} robot(s) exited")
    return out


def json_safe(value):
    """NaN (a figure with nothing to measure) as null: JSON has no NaN."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, float) and math.isnan(value):
        return None
    return value


def print_summary(f: dict) -> None:
    settled, rounds = f["jobs_settled"], f["rounds"]
    expired, forfeits = f["expired"], f["forfeits"]
    timed_out = "  (TIMED OUT)" if f["timed_out"] else ""
    print()
    print(f"  wall time ordering                 {f['wall_s']:8.1f} s{timed_out}")
    print(f"  rounds                             {rounds:8d}   ({f['round_interval_s']} s each)")
    print(
        f"  jobs created / awarded / settled   "
        f"{f['jobs_created']} / {f['jobs_awarded']} / {settled}"
    )
    print(f"  jobs settled per minute            {f['jobs_settled_per_min']:8.2f}")
    print(f"  rounds per settled job             {f['rounds_per_settled_job']:8.1f}")
    print(
        f"  jobs expired                       {expired['total']:8d}   "
        f"({expired['no_timely_bid']} for lack of a timely bid, "
        f"{expired['voided']} voided by a sealed bid)"
    )
    print(
        f"  bonds forfeited, honest            {forfeits['honest_count']:8d}   "
        f"({forfeits['honest_microalgo']} microalgos)"
    )
    print(
        f"  bonds forfeited, cheaters          {forfeits['cheater_count']:8d}   "
        f"({forfeits['cheater_microalgo']} microalgos)"
    )
    if forfeits["unattributed_microalgo"]:
        print(f"  burned, named by no event          {forfeits['unattributed_microalgo']:8d}")
    for kind, lag in f["bid_lag_rounds"].items():
        print(
            f"  {kind + 's landed, rounds into window':<34} median {lag['median']}, "
            f"max {lag['max']} of {lag['window']} ({lag['count']} bids)"
        )
    tick = f["robot_reaction"]
    print(
        f"  robots' ticks, block read to acted median {tick['median_s']} s, p95 {tick['p95_s']} s, "
        f"max {tick['max_s']} s (~{tick['max_rounds']} rounds; "
        f"{tick['ticks']} ticks that acted)"
    )
    per = max(f["agents"] * rounds, 1)
    print(
        f"  algod requests per agent per round {f['requests_per_agent_per_round']:8.2f}"
        f"   ({f['agent_requests']} requests, {f['agents']} agents)"
    )
    print("  agents' requests by route          (count, per agent per round)")
    for route, n in f["requests_by_route"].items():
        print(f"    {route:<44} {n:7d} {n / per:7.2f}")
    print(
        f"  per robot process                  CPU {f['robot_cpu_s']:.1f} s "
        f"({f['robot_cpu_pct']:.1f} % of a core), RSS {f['robot_rss_mib']:.0f} MiB "
        f"(max {f['robot_rss_max_mib']:.0f}; {f['robot_processes_alive']} alive at the end)"
    )
    print(f"  per orderer process                CPU {f['orderer_cpu_s']:.1f} s")
    print(
        f"  devnet (this process, evaluator)   CPU {f['devnet_cpu_pct']:.1f} % of a core "
        "(with the benchmark's own polls)"
    )
    status, block = f["algod_status_ms"], f["block_ms_taken"]
    print(
        f"  algod latency, GET /v2/status      median {status['median']} ms, "
        f"p95 {status['p95']} ms, max {status['max']} ms ({status['count']} polls of ours)"
    )
    print(
        f"  a round's block (advance)          median {block['median']} ms, "
        f"p95 {block['p95']} ms, max {block['max']} ms"
    )
    evaluator = f["evaluator_ms"]
    print(
        f"  the devnet's evaluator, a block    {evaluator['first']} ms in the run's first tenth, "
        f"{evaluator['last']} ms in its last"
    )
    gap = f["conservation_gap_microalgo"]
    print(
        f"  conservation                       {'exact' if gap == 0 else f'OFF BY {gap}'} "
        f"({f['accounts']} accounts, fees {f['fees_microalgo']} microalgos)"
    )


# ------------------------------------------------------------------ growth plots


def number(value: float | None) -> float:
    return math.nan if value is None else value


# One panel per entry: (title, y label, its lines as (label, the figure of a run)).
PANELS: tuple[tuple[str, str, tuple[tuple[str, Callable[[dict], float]], ...]], ...] = (
    ("jobs settled per minute", "jobs / min", (("", lambda f: f["jobs_settled_per_min"]),)),
    ("rounds per settled job", "rounds", (("", lambda f: f["rounds_per_settled_job"]),)),
    (
        "algod requests per agent per round",
        "requests",
        (("", lambda f: f["requests_per_agent_per_round"]),),
    ),
    ("CPU per robot process", "% of a core", (("", lambda f: f["robot_cpu_pct"]),)),
    (
        "RSS per robot process",
        "MiB",
        (("mean", lambda f: f["robot_rss_mib"]), ("max", lambda f: f["robot_rss_max_mib"])),
    ),
    (
        "algod latency (GET /v2/status)",
        "ms",
        (
            ("median", lambda f: f["algod_status_ms"]["median"]),
            ("p95", lambda f: f["algod_status_ms"]["p95"]),
        ),
    ),
    (
        "a round's block (POST advance)",
        "ms",
        (
            ("median", lambda f: f["block_ms_taken"]["median"]),
            ("p95", lambda f: f["block_ms_taken"]["p95"]),
        ),
    ),
    (
        "failures",
        "jobs or bonds",
        (
            ("jobs expired", lambda f: f["expired"]["total"]),
            ("honest bonds forfeited", lambda f: f["forfeits"]["honest_count"]),
        ),
    ),
)


def size_files(out: Path) -> list[Path]:
    return sorted(out.glob("robots-*.json"))


def draw_growth(runs: list[dict], path: Path) -> None:
    """One panel per figure against the number of robots, a point per size."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = sorted(runs, key=lambda f: f["size"]["robots"])
    robots = [f["size"]["robots"] for f in runs]
    fig, axes = plt.subplots(2, 4, figsize=(17, 7))
    for ax, (title, unit, lines) in zip(axes.flat, PANELS, strict=True):
        for (label, figure), style in zip(lines, ("o-", "s--"), strict=False):
            ax.plot(robots, [number(figure(f)) for f in runs], style, label=label or None)
        if len(lines) > 1:
            ax.legend()
        ax.set_title(title)
        ax.set_xlabel("robots")
        ax.set_ylabel(unit)
        ax.set_xticks(robots)
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
    jobs = ", ".join(
        f"{f['size']['robots']}: {f['size']['jobs']} {f.get('order_mode', 'parallel')}"
        for f in runs
    )
    pace = ", ".join(
        sorted({f"a round every {f['round_s']} s, {f['block_ms']} ms batches" for f in runs})
    )
    fig.suptitle(f"the market under load on the embedded devnet ({pace}; jobs per size: {jobs})")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def run_label(f: dict) -> str:
    size = f["size"]
    return f.get("label") or f"{size['robots']} robots, {size['jobs']} jobs"


def draw_timelines(runs: list[dict], path: Path) -> None:
    """A run as it went: jobs settled, the seconds a round took and the devnet's evaluator
    time a block, against the minutes of the run; a line per run (to compare two runs)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (settled_ax, round_ax, block_ax) = plt.subplots(1, 3, figsize=(17, 4.8))
    for i, f in enumerate(runs):
        points = f["timeline"]
        label, colour = run_label(f), f"C{i}"  # a run's colour, the same in every panel
        minutes = [p["s"] / 60 for p in points]
        settled_ax.plot(minutes, [p["settled"] for p in points], colour, label=label)
        paces = [
            (b["s"] / 60, (b["s"] - a["s"]) / (b["round"] - a["round"]))
            for a, b in zip(points, points[1:], strict=False)
            if b["round"] > a["round"]
        ]
        round_ax.plot([m for m, _ in paces], [x for _, x in paces], colour, label=label)
        blocks = [(p["s"] / 60, p["block_ms"]) for p in points if p.get("block_ms") is not None]
        if blocks:
            block_ax.plot([m for m, _ in blocks], [x for _, x in blocks], colour, label=label)
    jobs = max(f["size"]["jobs"] for f in runs)
    settled_ax.axhline(jobs, color="grey", lw=0.8, ls=":")
    settled_ax.set_title("jobs settled")
    round_ax.axhline(runs[0]["round_s"], color="grey", lw=0.8, ls=":", label="the clock")
    round_ax.set_title("seconds a round")
    block_ax.set_title("the devnet's evaluator, ms a block")
    for ax in (settled_ax, round_ax, block_ax):
        ax.set_xlabel("minutes of ordering")
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def draw_timelines_of(files: list[Path], out: Path) -> int:
    """`--draw-timelines`: one picture of the runs whose figures are in ``files``."""
    runs = []
    for file in files:
        try:
            f = json.loads(file.read_text())
        except (OSError, ValueError) as exc:
            print(f"error: {file}: {exc}")
            return 2
        if not f.get("timeline"):
            print(f"error: {file} has no timeline (a run before the benchmark kept one)")
            return 2
        runs.append(f)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "timelines.png"
    draw_timelines(runs, path)
    print(f"timelines of {len(runs)} run(s): {path}")
    return 0


# ------------------------------------------------------------------ the command


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=4, help="robots of a single size")
    ap.add_argument("--sizes", help="robots per size, in turn, e.g. 8,32,100 (draws plots)")
    ap.add_argument("--companies", type=int, default=2, help="at most the robots of a size")
    ap.add_argument("--orderers", type=int, default=2)
    ap.add_argument("--jobs", default="4", help="jobs per size: one number, or one per size")
    ap.add_argument(
        "--order-mode",
        choices=("parallel", "sequential"),
        default="parallel",
        help="each orderer auctions its cells all at once, or one after another",
    )
    ap.add_argument(
        "--hosts",
        choices=("processes", "company"),
        default="processes",
        help="one process per robot, or one per company hosting its robots",
    )
    ap.add_argument(
        "--delivery-rounds",
        type=int,
        default=ORDER_DEFAULTS["delivery_rounds"],
        help="each job's delivery window: the robots bid only on what they can map inside it, "
        "and this machine maps every robot's jobs on its own cores",
    )
    ap.add_argument(
        "--reach-m",
        type=float,
        default=0.0,
        help="spread the robots over the site, each bidding only within this many metres of "
        "its depot (0: every robot round the middle, bidding on every hexagon)",
    )
    ap.add_argument(
        "--batch",
        type=int,
        default=0,
        help="each orderer orders its share in orders of this many cells, the next once the "
        "last has ended (0: one order each)",
    )
    ap.add_argument(
        "--steady",
        action="store_true",
        help="the devnet makes exactly one block every --round-s, empty or not, so that rounds "
        "keep their pace under load as a real network's do (batch mode makes a block per "
        "--block-ms batch besides the clock's, so rounds run faster the more is sent)",
    )
    ap.add_argument("--block-ms", type=int, default=100)
    ap.add_argument("--round-s", type=float, default=0.5)
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds for each size's run")
    ap.add_argument("--out", type=Path, default=PROJECT_ROOT / "out" / "market_scale")
    ap.add_argument(
        "--draw-timelines",
        type=Path,
        nargs="+",
        metavar="JSON",
        help="only draw these runs' timelines (robots-NNN.json files) into --out/timelines.png",
    )
    args = ap.parse_args(argv)
    if args.draw_timelines:
        return draw_timelines_of(args.draw_timelines, args.out)
    try:
        sizes = sizes_from(args)
    except ValueError as exc:
        print(f"error: {exc}")
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    failed = []
    for size in sizes:
        try:
            figures = run_size(size, args, args.out / f"robots-{size.robots:03d}")
        except UserError as exc:  # a robot that never registered, say
            print(f"error: {size.robots} robots: {exc}")
            return 1
        except KeyboardInterrupt:  # its agents and devnet are stopped on the way out
            print(f"interrupted during the size of {size.robots} robots; sizes done: {args.out}")
            return 130
        print_summary(figures)
        json_path = args.out / f"robots-{size.robots:03d}.json"
        json_path.write_text(json.dumps(json_safe(figures), indent=2) + "\n")
        print(f"  figures                            {json_path}")
        timeline_path = args.out / f"timeline-{size.robots:03d}.png"
        draw_timelines([figures], timeline_path)
        print(f"  the run as it went                 {timeline_path}")
        problems = failures(figures)
        if problems:
            print(f"  FAILED: {', '.join(problems)}")
            failed.append(size.robots)
        print(flush=True)
    if args.sizes:
        runs = [json.loads(p.read_text()) for p in size_files(args.out)]
        plot = args.out / "growth.png"
        draw_growth(runs, plot)
        print(
            f"growth plots of {len(runs)} size(s) ({', '.join(str(f['size']['robots']) for f in runs)} robots): {plot}"
        )
    if failed:
        print(f"sizes that failed: {', '.join(map(str, failed))} robots")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())

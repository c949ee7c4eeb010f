"""Simulation benchmark: real-time factors, time to map a hexagon, lidar and planner costs, and
where the time goes. Prints figures; asserts nothing.

    .venv/bin/python benchmarks/sim_bench.py            # about a minute
    .venv/bin/python benchmarks/sim_bench.py --quick    # one repetition of each

Targets (issue 6): >= 100x real time for 1 and 2 robots with a 360-ray lidar at 10 Hz, and
<= 3 s wall time to map one 4 m hexagon to >= 95 % coverage. Wall times on a shared machine vary
with the load, so each figure is the best of a few repetitions, and CPU time is shown as well.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import sys
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pymunk

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import sim.jobs as jobs_mod  # noqa: E402
import sim.world as world_mod  # noqa: E402
from sim.jobs import map_hexagon, plan_job, run_jobs  # noqa: E402
from sim.lidar import LidarSpec, cast, cast_pymunk  # noqa: E402
from sim.occupancy import OccupancyGrid  # noqa: E402
from sim.scenario import default_scenario, open_scenario  # noqa: E402
from sim.world import build_world  # noqa: E402


def best_of(reps: int, fn: Callable[[], tuple[float, float, float]]) -> tuple[float, float, float]:
    """Run fn (returning sim s, wall s, cpu s) reps times; keep the run with the least wall."""
    runs = [fn() for _ in range(reps)]
    return min(runs, key=lambda r: r[1])


def timed(fn: Callable[[], object]) -> tuple[object, float, float]:
    c0, t0 = time.process_time(), time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0, time.process_time() - c0


def section(title: str) -> None:
    print(f"\n== {title}")


def machine() -> None:
    section("machine")
    load = os.getloadavg()
    print(
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, load average "
        f"{load[0]:.2f} {load[1]:.2f} {load[2]:.2f} (other work on the machine slows wall times)"
    )
    print(f"python {platform.python_version()}, numpy {np.__version__}, pymunk {pymunk.version}")


def lidar(reps: int) -> None:
    section("lidar: one 360-ray scan, numpy cast vs pymunk segment queries (default rocky world)")
    world = build_world(default_scenario())
    spec = LidarSpec(noise_sigma_m=0.0)
    rng = np.random.default_rng(0)
    pts = rng.uniform(-12, 12, (400, 2))
    pts = pts[~world.terrain.occupied(pts)][:100]
    heads = rng.uniform(-math.pi, math.pi, len(pts))
    worst, hits = 0.0, 0
    for p, h in zip(pts, heads, strict=True):
        ours = cast(p[None, :], np.array([h]), spec, world.obstacles)[0]
        ref = cast_pymunk(world.space, tuple(p), float(h), spec, pymunk.ShapeFilter(mask=0b01))
        fin = np.isfinite(ref)
        hits += int(fin.sum())
        worst = max(worst, float(np.abs(ours[fin] - ref[fin]).max()) if fin.any() else 0.0)

    def per_call(fn: Callable[[], object], n: int) -> float:
        best = math.inf
        for _ in range(max(reps, 3)):
            t = time.perf_counter()
            for _ in range(n):
                fn()
            best = min(best, (time.perf_counter() - t) / n)
        return best * 1e6

    one = per_call(lambda: cast(pts[:1], heads[:1], spec, world.obstacles), 300)
    two = per_call(lambda: cast(pts[:2], heads[:2], spec, world.obstacles), 300)
    ten = per_call(lambda: cast(pts[:10], heads[:10], spec, world.obstacles), 100)
    ref_us = per_call(lambda: cast_pymunk(world.space, tuple(pts[0]), float(heads[0]), spec), 20)
    print(
        f"numpy: {one:.0f} us for 1 robot, {two:.0f} us for 2 robots in one call, {ten:.0f} us for 10"
    )
    print(f"pymunk: {ref_us:.0f} us a scan ({ref_us / spec.n_rays:.2f} us a ray)")
    print(f"agreement over {len(pts)} scans, {hits} returns: max |numpy - pymunk| = {worst:.1e} m")


def sensing_core(reps: int) -> None:
    section(
        "sensing core: physics + odometry + 10 Hz 360-ray scans, robots driving arcs, no mapping"
    )
    for n in (1, 2):

        def run(n: int = n) -> tuple[float, float, float]:
            world = build_world(default_scenario())
            robots = list(world.robots.values())[:n]
            ticks = 600  # 60 s

            def loop() -> None:
                for _ in range(ticks):
                    world.scan(robots)
                    for r in robots:
                        r.command(0.2, 0.3, 0.1)
                    world.step_physics(0.1)

            _, wall, cpu = timed(loop)
            return ticks * 0.1, wall, cpu

        sim_s, wall, cpu = best_of(reps, run)
        print(f"{n} robot(s): {sim_s / wall:6.0f}x real time (wall), {sim_s / cpu:6.0f}x (CPU)")


def mapping_rtf(reps: int) -> dict[int, float]:
    section("full mapping loop (scan, map, plan, replan, follow, physics): rocky default world")
    out = {}
    for n in (1, 2):
        queues = {"r1": ["h4"]} if n == 1 else {"r1": ["h4"], "r2": ["h1"]}

        def run(queues: dict[str, list[str]] = queues) -> tuple[float, float, float]:
            world = build_world(default_scenario())
            _, wall, cpu = timed(lambda: run_jobs(world, queues))
            return world.time_s, wall, cpu

        sim_s, wall, cpu = best_of(reps, run)
        out[n] = sim_s / wall
        print(
            f"{n} robot(s): {sim_s:.0f} s simulated in {wall:.2f} s wall, {cpu:.2f} s CPU: "
            f"{sim_s / wall:.0f}x real time (wall), {sim_s / cpu:.0f}x (CPU)   [target >= 100x]"
        )
    return out


def per_hexagon(reps: int) -> None:
    section(
        "mapping one 4 m hexagon (travel from outside + exploration)   [target <= 3 s, >= 950/1000]"
    )
    print(
        f"{'world':7s} {'mode':9s} {'wall s':>7s} {'CPU s':>6s} {'sim s':>6s} {'coverage':>9s} "
        f"{'free cov':>9s} {'driven m':>9s} {'planned m':>9s} {'ratio':>6s}"
    )
    for label, scenario, hexagon in (
        ("open", open_scenario, "h0"),
        ("rocky", default_scenario, "h4"),
    ):
        for mode in ("centroids", "frontier"):
            runs = []
            for _ in range(reps):
                world = build_world(scenario(mode=mode))
                result, wall, cpu = timed(lambda w=world, h=hexagon: map_hexagon(w, "r1", h))
                runs.append((wall, cpu, result))
            wall, cpu, r = min(runs, key=lambda x: x[0])
            q = r.quality
            print(
                f"{label:7s} {mode:9s} {wall:7.2f} {cpu:6.2f} {r.time_s:6.1f} {q.coverage_permille:9.0f} "
                f"{q.coverage_free_permille:9.0f} {r.distance_m:9.2f} {r.planned.distance_m:9.2f} "
                f"{r.distance_m / r.planned.distance_m:6.3f}"
            )


def pricing_accuracy() -> None:
    section("priced vs driven over 3 seeds x 7 rocky hexagons (two robots each mapping its share)")
    for mode in ("centroids", "frontier"):
        dist, tim, energy = [], [], []
        for seed in (7, 8, 9):
            world = build_world(default_scenario(seed=seed, mode=mode))
            for r in run_jobs(world, {"r1": ["h3", "h4", "h0"], "r2": ["h1", "h6", "h5", "h2"]}):
                dist.append(r.distance_m / r.planned.distance_m)
                tim.append(r.time_s / r.planned.time_s)
                energy.append(r.energy_j / r.planned.energy_j)

        def stats(x: list[float]) -> str:
            return f"mean {statistics.mean(x):.3f} sd {statistics.pstdev(x):.3f} [{min(x):.3f}, {max(x):.3f}]"

        print(f"{mode:9s} driven/planned distance {stats(dist)}")
        print(f"{'':9s} time {stats(tim)}; energy {stats(energy)}")


def planning() -> None:
    section("plan_job: pricing each of the 7 hexagons from r1's start")
    world = build_world(default_scenario())
    robot = world.robots["r1"]
    for label in ("knowing nothing", "after mapping h4 and h3"):
        if label.startswith("after"):
            run_jobs(world, {"r1": ["h4", "h3"]})
        times = []
        for h in world.hexagons:
            t = time.perf_counter()
            plan_job(world, robot, h, "centroids")
            times.append((time.perf_counter() - t) * 1e3)
        print(
            f"{label}: {statistics.mean(times):.1f} ms a hexagon on average, {max(times):.1f} ms at most"
        )


def profile() -> None:
    section("where the time goes: 2 robots mapping h4 and h1 (CPU time by stage)")
    acc: Counter[str] = Counter()
    calls: Counter[str] = Counter()
    patched = []

    def wrap(owner: object, name: str, label: str) -> None:
        original = getattr(owner, name)
        patched.append((owner, name, original))

        def timed_call(*a, **k):
            t = time.process_time_ns()
            try:
                return original(*a, **k)
            finally:
                acc[label] += time.process_time_ns() - t
                calls[label] += 1

        setattr(owner, name, timed_call)

    wrap(world_mod, "cast", "lidar ray cast (numpy)")
    wrap(world_mod, "add_noise", "lidar noise")
    wrap(OccupancyGrid, "integrate", "mapping (log-odds update)")
    wrap(jobs_mod, "plan", "global planning (Dijkstra, smoothing)")
    wrap(jobs_mod, "frontiers", "frontier detection")
    wrap(jobs_mod.Follower, "command", "path following")
    wrap(world_mod.World, "step_physics", "physics + swept motion + odometry")
    wrap(jobs_mod.JobRunner, "act", "act (all decisions, includes planning)")
    wrap(jobs_mod.JobRunner, "after_step", "bookkeeping (contacts, trajectory)")
    try:
        for mode in ("centroids", "frontier"):
            acc.clear()
            calls.clear()
            world = build_world(default_scenario(mode=mode))
            _, wall, total = timed(lambda w=world: run_jobs(w, {"r1": ["h4"], "r2": ["h1"]}))
            ticks = round(world.time_s * 10)
            print(
                f"{mode}: {total:.2f} s CPU for {ticks} ticks ({total / ticks * 1e6:.0f} us a tick, "
                f"{world.time_s / total:.0f}x real time on CPU)"
            )
            for label, ns in acc.most_common():
                share = ns / 1e9 / total
                print(
                    f"  {label:40s} {ns / 1e9:6.3f} s {100 * share:5.1f} %  {ns / 1e3 / ticks:6.0f} us/tick  "
                    f"{calls[label]} calls"
                )
    finally:
        for owner, name, original in reversed(patched):
            setattr(owner, name, original)
    print("  (act includes the planning and path-following rows; the rest is Python glue)")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="one repetition of each measurement")
    args = ap.parse_args()
    reps = 1 if args.quick else 3
    machine()
    lidar(reps)
    sensing_core(reps)
    mapping_rtf(reps)
    per_hexagon(reps)
    planning()
    if not args.quick:
        pricing_accuracy()
    profile()
    return 0


if __name__ == "__main__":
    sys.exit(main())

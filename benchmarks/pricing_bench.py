"""Time per quote against the robot's queue length: planning every route afresh (before) against
planning each (pose, hexagon) once per quote (after, agents.pricing's default).

A field of regular 4 m hexagons (axial rings round the origin, 61 of them) on rocky ground; the
robot's queue is the first N of a shuffled list, the quoted hexagon one not in it. Each line also
checks that both ways give the same price and route.

    python benchmarks/pricing_bench.py [--lengths 0,1,10,25,50] [--repeat 3] [--before-max 25]
"""

from __future__ import annotations

import argparse
import math
import random
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agents.cost import CostModel  # noqa: E402
from agents.pricing import JobPricer  # noqa: E402
from sim.geometry import Pose, regular_hexagon  # noqa: E402
from sim.scenario import RobotStart, Scenario  # noqa: E402
from sim.world import World, build_world  # noqa: E402

EDGE_M = 4.0


def hexagon_field(rings: int) -> list:
    """Regular flat-topped hexagons (a vertex on +x) on axial coordinates within `rings` of the
    origin, edge to edge."""
    out = []
    h = math.sqrt(3) * EDGE_M
    for q in range(-rings, rings + 1):
        for r in range(max(-rings, -q - rings), min(rings, -q + rings) + 1):
            centre = (1.5 * EDGE_M * q, h * (r + q / 2))
            out.append(regular_hexagon(f"q{q}r{r}", centre, EDGE_M))
    return out


def field_world(rings: int, seed: int) -> World:
    hexagons = hexagon_field(rings)
    west = min(h.polygon[:, 0].min() for h in hexagons) - 2.0
    scenario = Scenario(
        name=f"pricing field, {len(hexagons)} hexagons",
        seed=seed,
        hexagons=tuple(hexagons),
        robots=(RobotStart("r1", Pose(west, 0.0, 0.0)),),
    )
    return build_world(scenario)


def time_quote(pricer: JobPricer, hexagon_id: str, repeat: int) -> tuple[float, object]:
    times, quote = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        quote = pricer.quote(hexagon_id)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), quote


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lengths", default="0,1,10,25,50")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--rings", type=int, default=4)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument(
        "--before-max",
        type=int,
        default=50,
        help="longest queue to time the before way on (it grows as the square)",
    )
    args = ap.parse_args(argv)
    try:
        lengths = [int(x) for x in args.lengths.split(",") if x]
    except ValueError:
        print(f"error: --lengths must be comma-separated integers, got {args.lengths!r}")
        return 2
    print(f"building a field of {3 * args.rings * (args.rings + 1) + 1} hexagons ...", flush=True)
    world = field_world(args.rings, args.seed)
    ids = sorted(world.hexagons)
    if max(lengths) + 1 > len(ids):
        print(
            f"error: a queue of {max(lengths)} needs more than {len(ids)} hexagons: raise --rings"
        )
        return 2
    random.Random(args.seed).shuffle(ids)
    cost = CostModel.from_config({})
    print(f"{'queue':>5}  {'before s/quote':>14}  {'after s/quote':>13}  {'speed-up':>8}  same")
    for n in lengths:
        queue, target = ids[:n], ids[n]
        after = JobPricer(world, "r1", cost)
        after.restore(queue)
        t_after, q_after = time_quote(after, target, args.repeat)
        if n <= args.before_max:
            before = JobPricer(world, "r1", cost, reuse_plans=False)
            before.restore(queue)
            t_before, q_before = time_quote(before, target, 1)
            same = (q_before.price_microalgo, q_before.route) == (
                q_after.price_microalgo,
                q_after.route,
            )
            print(
                f"{n:5d}  {t_before:14.3f}  {t_after:13.3f}  {t_before / t_after:7.1f}x  "
                f"{'yes' if same else 'NO'}",
                flush=True,
            )
        else:
            print(f"{n:5d}  {'-':>14}  {t_after:13.3f}  {'-':>8}  -", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

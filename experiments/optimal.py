"""The exact optimum of the plan: which robot maps which hexagons, in which order.

Objective "distance": minimum total planned distance; "makespan": minimum planned time until the
last robot is done (ties broken by total planned time). Both on the robots' own planner
(`Planning.job`), the same one they price with.

A planned job's cost depends on where the robot comes from, and where it ends depends on where
it entered (the centroid tour starts at the centroid nearest to the robot), so costs are not a
fixed matrix between hexagons. The DP therefore keeps the robot's pose as part of its state:
for each robot, a forward Held-Karp over (subset done, pose at the end) gives the cheapest open
route through every subset from the robot's start; then a DP over robots splits the requested
set into one subset per robot (sum or max over robots), enumerating submasks: O(R * 3^k).
Exact: the cost of the rest of a route depends only on the pose and on what is left.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from experiments.problem import Planning
from sim.geometry import Pose

OBJECTIVES = ("distance", "makespan")


def _pose_key(pose: Pose, objective: str) -> tuple[float, ...]:
    # Planned distance depends only on the position; planned time also on the heading (turns).
    xy = (round(pose.x, 9), round(pose.y, 9))
    return xy if objective == "distance" else (*xy, round(pose.theta, 9))


def best_routes_per_subset(
    planning: Planning, robot: str, hexagons: Sequence[str], objective: str = "distance"
) -> list[tuple[float, tuple[str, ...]]]:
    """For every subset of `hexagons` (as a bitmask index), the robot's cheapest route through
    it from its start: (planned distance or time, hexagons in order)."""
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    k = len(hexagons)
    start = planning.start(robot)
    best: list[tuple[float, tuple[str, ...]]] = [(math.inf, ())] * (1 << k)
    best[0] = (0.0, ())
    layer: dict[tuple, tuple[float, Pose, tuple[str, ...]]] = {
        (0, _pose_key(start, objective)): (0.0, start, ())
    }
    for _ in range(k):
        nxt: dict[tuple, tuple[float, Pose, tuple[str, ...]]] = {}
        for (mask, _), (cost, pose, route) in layer.items():
            for i in range(k):
                if mask >> i & 1:
                    continue
                job = planning.job(robot, pose, hexagons[i])
                c = cost + (job.distance_m if objective == "distance" else job.time_s)
                key = (mask | 1 << i, _pose_key(job.end_pose, objective))
                old = nxt.get(key)
                if old is None or c < old[0]:
                    nxt[key] = (c, job.end_pose, (*route, hexagons[i]))
        layer = nxt
        for (mask, _), (c, _, route) in layer.items():
            if c < best[mask][0]:
                best[mask] = (c, route)
    return best


def _submasks(mask: int):
    sub = mask
    while True:
        yield sub
        if sub == 0:
            return
        sub = (sub - 1) & mask


def optimal_routes(
    planning: Planning,
    robots: Sequence[str],
    hexagons: Sequence[str],
    objective: str = "distance",
) -> dict[str, tuple[str, ...]]:
    """The optimal routes (every robot, possibly empty) for the objective."""
    k = len(hexagons)
    per_robot = [best_routes_per_subset(planning, r, hexagons, objective) for r in robots]
    full = (1 << k) - 1

    def score(prev: tuple[float, float], c: float) -> tuple[float, float]:
        # (objective value, total): sum for distance; (max, sum) for makespan.
        if objective == "distance":
            return (prev[0] + c, prev[1] + c)
        return (max(prev[0], c), prev[1] + c)

    # f[mask] = best (score, subsets per robot so far) for the first robots covering mask.
    f: list[tuple[tuple[float, float], tuple[int, ...]]] = [
        ((b[0], b[0]), (m,)) for m, b in enumerate(per_robot[0])
    ]
    for best in per_robot[1:]:
        g: list[tuple[tuple[float, float], tuple[int, ...]]] = []
        for mask in range(full + 1):
            choice: tuple[tuple[float, float], tuple[int, ...]] | None = None
            for sub in _submasks(mask):
                prev_score, prev_subs = f[mask ^ sub]
                s = score(prev_score, best[sub][0])
                if choice is None or s < choice[0]:
                    choice = (s, (*prev_subs, sub))
            assert choice is not None
            g.append(choice)
        f = g
    _, subsets = f[full]
    return {r: per_robot[i][sub][1] for i, (r, sub) in enumerate(zip(robots, subsets, strict=True))}

"""The exact optimum: equal to brute force, and never beaten (on the plan) by any method."""

from __future__ import annotations

import itertools
import math

import pytest

from experiments.layouts import grid_scenario
from experiments.methods import METHODS, make_methods
from experiments.optimal import best_routes_per_subset, optimal_routes
from experiments.problem import Planning, Problem


def brute_force(planning: Planning, robots, hexagons, objective: str) -> float:
    """Every assignment of hexagons to robots, every visiting order of each robot's share."""
    best = math.inf
    for owners in itertools.product(range(len(robots)), repeat=len(hexagons)):
        per_robot = []
        for i, r in enumerate(robots):
            share = [h for h, o in zip(hexagons, owners, strict=True) if o == i]
            cost = planning.route_distance if objective == "distance" else planning.route_time
            per_robot.append(min(cost(r, order) for order in itertools.permutations(share)))
        value = sum(per_robot) if objective == "distance" else max(per_robot)
        best = min(best, value)
    return best


def exhaustive_best(planning: Planning, robots, hexagons, objective: str) -> float:
    """The same exhaustive search for larger k: every visiting order of every subset is walked
    (depth first, sharing only the cost of a common prefix, which is a sum), each subset keeps
    its cheapest order, then every assignment of the hexagons to the robots is scored. Unlike
    the DP it never merges two routes that end in the same pose."""
    per_robot = [_cheapest_order_per_subset(planning, r, hexagons, objective) for r in robots]
    combine = sum if objective == "distance" else max
    return min(
        combine(best[sum(1 << i for i, o in enumerate(owners) if o == r)]
                for r, best in enumerate(per_robot))
        for owners in itertools.product(range(len(robots)), repeat=len(hexagons))
    )  # fmt: skip


def _cheapest_order_per_subset(planning: Planning, robot, hexagons, objective) -> list[float]:
    k = len(hexagons)
    best = [math.inf] * (1 << k)
    best[0] = 0.0
    jobs: dict[tuple[int, int], tuple[float, object]] = {}  # (id of a pose, hexagon) -> step

    def step(pose, i: int) -> tuple[float, object]:
        key = (id(pose), i)  # Planning returns one PlannedJob (and end pose) per planned job
        if key not in jobs:
            job = planning.job(robot, pose, hexagons[i])
            jobs[key] = (job.distance_m if objective == "distance" else job.time_s, job.end_pose)
        return jobs[key]

    def walk(mask: int, pose, cost: float) -> None:
        for i in range(k):
            if not mask >> i & 1:
                c, end = step(pose, i)
                here, total = mask | 1 << i, cost + c
                best[here] = min(best[here], total)
                walk(here, end, total)

    walk(0, planning.start(robot), 0.0)
    return best


def value_of(planning: Planning, routes, objective: str) -> float:
    if objective == "distance":
        return sum(planning.route_distance(r, q) for r, q in routes.items())
    return max(planning.route_time(r, q) for r, q in routes.items())


@pytest.mark.parametrize("objective", ["distance", "makespan"])
@pytest.mark.parametrize("hexagons", [("h0",), ("h4", "h1"), ("h0", "h2", "h5", "h6")])
def test_optimum_equals_brute_force_on_the_paper_set(
    problem_of, paper_scenario, hexagons, objective
):
    problem, planning = problem_of(paper_scenario, hexagons)
    routes = optimal_routes(planning, problem.robots, hexagons, objective)
    assert sorted(h for q in routes.values() for h in q) == sorted(hexagons)
    assert value_of(planning, routes, objective) == pytest.approx(
        brute_force(planning, problem.robots, hexagons, objective), rel=1e-12
    )


def test_optimum_equals_brute_force_with_three_mixed_robots():
    scenario, costs = grid_scenario(4, 3, "sparse", "heterogeneous", layout_seed=3)
    hexagons = tuple(h.id for h in scenario.hexagons)
    planning = Planning(Problem(scenario, costs, hexagons, seed=1))
    robots = [r.name for r in scenario.robots]
    for objective in ("distance", "makespan"):
        routes = optimal_routes(planning, robots, hexagons, objective)
        assert value_of(planning, routes, objective) == pytest.approx(
            brute_force(planning, robots, hexagons, objective), rel=1e-12
        )


@pytest.mark.slow  # about 10 s each on a quiet machine: most of it planning 780 jobs
@pytest.mark.parametrize(
    ("robots", "fleet", "layout"),
    [(2, "homogeneous", "compact"), (3, "heterogeneous", "sparse")],
)
def test_optimum_is_exact_up_to_the_eight_hexagons_the_sweeps_use(robots, fleet, layout):
    """The experiments compute the optimum up to 8 hexagons (experiments/README.md): at 8, the
    DP's value equals exhaustive search, for both objectives, and its routes are valid."""
    scenario, costs = grid_scenario(8, robots, layout, fleet, layout_seed=4)
    hexagons = tuple(h.id for h in scenario.hexagons)
    planning = Planning(Problem(scenario, costs, hexagons, seed=1))
    names = [r.name for r in scenario.robots]
    for objective in ("distance", "makespan"):
        routes = optimal_routes(planning, names, hexagons, objective)
        assert sorted(h for q in routes.values() for h in q) == sorted(hexagons)
        assert value_of(planning, routes, objective) == pytest.approx(
            exhaustive_best(planning, names, hexagons, objective), rel=1e-12
        )


def test_exhaustive_search_agrees_with_plain_brute_force(problem_of, paper_scenario):
    """The faster exhaustive search above is itself checked against the plain enumeration."""
    hexagons = ("h0", "h2", "h5", "h6")
    problem, planning = problem_of(paper_scenario, hexagons)
    for objective in ("distance", "makespan"):
        assert exhaustive_best(planning, problem.robots, hexagons, objective) == pytest.approx(
            brute_force(planning, problem.robots, hexagons, objective), rel=1e-12
        )


def test_per_subset_routes_are_the_cheapest_order(problem_of, paper_scenario):
    hexagons = ("h1", "h3", "h5", "h6")
    _, planning = problem_of(paper_scenario, hexagons)
    best = best_routes_per_subset(planning, "r2", hexagons)
    assert best[0] == (0.0, ())
    full = best[(1 << 4) - 1]
    assert full[0] == pytest.approx(
        min(planning.route_distance("r2", p) for p in itertools.permutations(hexagons))
    )
    assert full[0] == pytest.approx(planning.route_distance("r2", full[1]))


@pytest.mark.parametrize("seed", [1, 2])
def test_no_method_beats_the_optimum_on_the_plan(problem_of, paper_scenario, seed):
    hexagons = ("h3", "h0", "h6", "h1")
    problem, planning = problem_of(paper_scenario, hexagons, seed=seed)
    methods = make_methods(list(METHODS))
    routes = {m.name: m.allocate(problem, planning).routes for m in methods}
    distance = {n: value_of(planning, r, "distance") for n, r in routes.items()}
    makespan = {n: value_of(planning, r, "makespan") for n, r in routes.items()}
    for name in routes:
        assert distance["optimal"] <= distance[name] + 1e-9, name
        assert makespan["optimal_makespan"] <= makespan[name] + 1e-9, name
    # and random allocation on this draw is strictly worse than the optimum
    assert distance["random"] > distance["optimal"]

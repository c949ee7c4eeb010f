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

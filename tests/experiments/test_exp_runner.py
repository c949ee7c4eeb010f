"""Executing allocations in the simulation and recording them; the full-stack adapter path."""

from __future__ import annotations

import dataclasses
import math

import pytest

from experiments.allocation import Allocation, ChainStats, JobOutcome
from experiments.methods import SequentialAuction, make_methods
from experiments.problem import Planning, Problem
from experiments.runner import RECORD_FIELDS, execute, record, run_problem
from experiments.runner import decide as decide_all

WALL = {"decide_wall_s", "sim_wall_s"}


def _stable(rows):
    return [{k: v for k, v in r.as_row().items() if k not in WALL} for r in rows]


@pytest.fixture(scope="module")
def two_hexagon_runs(open_paper_scenario):
    from experiments.problem import default_costs

    problem = Problem(open_paper_scenario, default_costs(["r1", "r2"]), ("h4", "h0"), seed=9)
    methods = make_methods(["random", "auction_sequential", "optimal", "greedy_nearest"])
    return problem, methods, run_problem(problem, methods)


def test_records_measure_the_drive(two_hexagon_runs):
    problem, _, (records, decisions) = two_hexagon_runs
    by = {r.method: r for r in records}
    assert set(by) == {"random", "auction_sequential", "optimal", "greedy_nearest"}
    for r in records:
        assert r.k == 2 and r.hexagons == "h4 h0"
        assert r.jobs_incomplete == 0 and r.coverage_min_permille > 900
        # open ground: the drive follows the plan closely
        assert r.distance_m == pytest.approx(r.planned_distance_m, rel=0.05)
        assert 0 < r.makespan_s <= r.robot_time_s + 1e-9
        assert r.contracted_to_real == pytest.approx(r.contracted_microalgo / r.real_cost_microalgo)
        assert math.prod(
            [r.f_pricing_rule, r.f_margin, r.f_uncertainty, r.f_lifespan, r.f_distance,
             r.f_energy_per_m]
        ) == pytest.approx(r.contracted_to_real, rel=1e-9)  # fmt: skip
        assert r.ratio_to_optimal_planned >= 1.0 - 1e-12
        assert r.mode == "offchain" and r.chain_transactions is None
    assert by["optimal"].ratio_to_optimal_planned == 1.0
    assert by["optimal"].ratio_to_optimal_measured == 1.0


def test_identical_routes_share_one_simulation_run(two_hexagon_runs):
    _, _, (records, decisions) = two_hexagon_runs
    runs: dict[tuple, set[int]] = {}
    for r, d in zip(records, decisions, strict=True):
        runs.setdefault(d.allocation.route_key(), set()).add(r.sim_run)
    assert all(len(ids) == 1 for ids in runs.values())
    assert len({i for ids in runs.values() for i in ids}) == len(runs)


def test_same_seed_same_records(two_hexagon_runs):
    problem, methods, (records, _) = two_hexagon_runs
    again, _ = run_problem(dataclasses.replace(problem), methods)
    assert _stable(again) == _stable(records)


def test_a_fullstack_allocation_is_recorded_without_driving_again(two_hexagon_runs):
    """What the full-stack adapter returns: the allocation, the jobs its robots measured, and
    the chain's bill. The runner records it like any other method."""
    problem, _, (records, _) = two_hexagon_runs
    off = next(r for r in records if r.method == "auction_sequential")
    planning = Planning(problem)
    offchain = SequentialAuction().allocate(problem, planning)
    measured = execute(problem, offchain)  # stands in for the robot processes' reports

    class FullStack:
        name = "fullstack_auction"

        def allocate(self, problem: Problem, planning: Planning) -> Allocation:
            return dataclasses.replace(
                offchain,
                method=self.name,
                outcomes=measured,
                chain=ChainStats(transactions=31, fees_microalgo=31_000, rounds=40),
            )

    [full], _ = run_problem(problem, [FullStack()])
    assert full.mode == "fullstack" and full.sim_run == -1
    assert (full.chain_transactions, full.chain_fees_microalgo, full.chain_rounds) == (
        31,
        31_000,
        40,
    )
    assert full.distance_m == pytest.approx(off.distance_m)
    assert full.contracted_microalgo == off.contracted_microalgo
    assert set(full.as_row()) == set(RECORD_FIELDS)


def test_outcomes_must_match_the_routes(two_hexagon_runs):
    problem, methods, _ = two_hexagon_runs
    [d] = decide_all(problem, [methods[1]])
    wrong = (JobOutcome("r1", "h4", 1.0, 1.0, 1.0, 1000.0, True),)
    with pytest.raises(ValueError, match="do not match the routes"):
        record(problem, d, wrong)

"""Execute an allocation in the simulation and measure it: one `RunRecord` per method and draw.

Every method's allocation goes through the same path: the robots drive their routes in a fresh
world built from the scenario (all robots at once, `sim.jobs.run_jobs`), and the record takes
the planned figures from the time-zero planner and the reported figures from the drive.
Allocations that route the robots identically share one simulation run (the world is
deterministic, so a second run would measure the same thing). An allocation that carries its own
`outcomes` (the full-stack mode, whose robot processes drive) is recorded without driving again.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

from experiments.allocation import Allocation, JobOutcome, Method, applies
from experiments.costs import cost_sums
from experiments.problem import Planning, Problem
from sim.jobs import run_jobs
from sim.scenario import Scenario
from sim.world import build_world


@dataclass(frozen=True)
class RunRecord:
    """One method on one draw. Distances in metres, times in simulated seconds, money in
    microalgo. `planned_*` come from the robots' planner at time zero (what decisions use);
    the unprefixed figures are measured by driving in the simulation."""

    method: str
    k: int  # hexagons requested
    hexagons: str  # requested, in the SO's order, space separated
    routes: str  # "r1: h4 h3 | r2: h1"
    unallocated: int
    robots_used: int
    planned_distance_m: float  # chained plan of the routes driven
    priced_distance_m: float  # sum of the distances the prices were computed on
    planned_makespan_s: float
    distance_m: float  # measured total distance driven by all robots
    makespan_s: float  # measured time until every requested hexagon is mapped
    robot_time_s: float  # measured robot-seconds of work (sum over robots)
    energy_j: float
    coverage_mean_permille: float
    coverage_min_permille: float
    jobs_incomplete: int
    contracted_microalgo: int
    bid_microalgo: int
    real_cost_microalgo: int
    contracted_to_real: float
    # partial sums behind the factors (experiments.costs.CostSums), so that pooled factors over
    # many runs can be computed exactly from the CSV
    cost_before_margin_microalgo: float
    cost_without_buffer_microalgo: float
    planned_energy_microalgo: float
    driven_energy_at_assumed_ed_microalgo: float
    measured_energy_microalgo: float
    f_pricing_rule: float
    f_margin: float
    f_uncertainty: float
    f_lifespan: float
    f_distance: float  # priced (planned) distance / driven distance
    f_energy_per_m: float  # E_d assumed / E_d measured
    ed_assumed_j_per_m: float
    ed_measured_j_per_m: float
    ratio_to_optimal_planned: float  # planned_distance_m / the optimum's (NaN: no optimum)
    ratio_to_optimal_measured: float  # distance_m / the optimum's measured distance
    ratio_to_best_planned: float  # planned_distance_m / the best method's of this draw
    makespan_ratio_to_optimal_planned: float  # planned_makespan_s / optimal_makespan's
    sim_run: int  # runs with the same number drove the same routes (one simulation)
    decide_wall_s: float
    sim_wall_s: float
    seed: int
    mode: str = "offchain"  # "fullstack" when the allocation came from the devnet
    chain_transactions: int | None = None
    chain_fees_microalgo: int | None = None
    chain_rounds: int | None = None
    chain_deposits_microalgo: int | None = None

    def as_row(self) -> dict[str, object]:
        return dataclasses.asdict(self)


RECORD_FIELDS = tuple(f.name for f in dataclasses.fields(RunRecord))


def execute_routes(
    scenario: Scenario, routes: Mapping[str, Sequence[str]]
) -> tuple[JobOutcome, ...]:
    """Drive the routes in a fresh world: every robot starts at its start pose, all at once."""
    world = build_world(scenario)
    jobs = {r: list(q) for r, q in routes.items() if q}
    return tuple(JobOutcome.from_result(r) for r in run_jobs(world, jobs))


def execute(problem: Problem, allocation: Allocation) -> tuple[JobOutcome, ...]:
    """Drive an allocation's routes in the simulation."""
    return execute_routes(problem.scenario, allocation.routes)


def _routes_text(allocation: Allocation) -> str:
    return " | ".join(f"{r}: {' '.join(q)}" for r, q in allocation.routes.items())


def _check_outcomes(allocation: Allocation, outcomes: Sequence[JobOutcome]) -> None:
    want = sorted((r, h) for r, q in allocation.routes.items() for h in q)
    got = sorted((o.robot, o.hexagon) for o in outcomes)
    if want != got:
        raise ValueError(f"{allocation.method}: outcomes {got} do not match the routes {want}")


@dataclass(frozen=True)
class PlannedAllocation:
    """A method's allocation with its planned figures (computed where the planner is)."""

    allocation: Allocation
    planned_distance_m: float  # the routes' chained plan, summed over robots
    planned_makespan_s: float  # the longest robot's chained planned time


def decide(
    problem: Problem, methods: Sequence[Method], planning: Planning | None = None
) -> list[PlannedAllocation]:
    """Every applicable method's allocation of the problem, with its planned figures."""
    planning = planning or Planning(problem)
    out = []
    for m in methods:
        if not applies(m, problem):
            continue
        alloc = m.allocate(problem, planning)
        chains = [planning.chain(r, q) for r, q in alloc.routes.items()]
        out.append(
            PlannedAllocation(
                alloc,
                sum(j.distance_m for js in chains for j in js),
                max((sum(j.time_s for j in js) for js in chains), default=0.0),
            )
        )
    return out


def record(
    problem: Problem,
    decision: PlannedAllocation,
    outcomes: Sequence[JobOutcome],
    *,
    sim_run: int = 0,
    sim_wall_s: float = 0.0,
) -> RunRecord:
    """Measure one executed allocation (ratios to the optimum are filled by `with_ratios`)."""
    allocation = decision.allocation
    _check_outcomes(allocation, outcomes)
    per_robot_time: dict[str, float] = {}
    for o in outcomes:
        per_robot_time[o.robot] = per_robot_time.get(o.robot, 0.0) + o.time_s
    cov = [o.coverage_permille for o in outcomes]
    cs = cost_sums(allocation.contracts, outcomes, problem.costs)
    f = cs.factors()
    priced_d = sum(c.bid.distance_m for c in allocation.contracts)
    priced_e = sum(c.bid.energy_j for c in allocation.contracts)
    driven = sum(o.distance_m for o in outcomes)
    energy = sum(o.energy_j for o in outcomes)
    chain = allocation.chain
    fullstack = chain is not None or allocation.outcomes is not None
    return RunRecord(
        method=allocation.method,
        k=len(problem.hexagons),
        hexagons=" ".join(problem.hexagons),
        routes=_routes_text(allocation),
        unallocated=len(allocation.unallocated),
        robots_used=sum(1 for q in allocation.routes.values() if q),
        planned_distance_m=decision.planned_distance_m,
        priced_distance_m=priced_d,
        planned_makespan_s=decision.planned_makespan_s,
        distance_m=driven,
        makespan_s=max(per_robot_time.values(), default=0.0),
        robot_time_s=sum(per_robot_time.values()),
        energy_j=energy,
        coverage_mean_permille=sum(cov) / len(cov) if cov else math.nan,
        coverage_min_permille=min(cov, default=math.nan),
        jobs_incomplete=sum(1 for o in outcomes if not o.complete),
        contracted_microalgo=round(cs.paid),
        bid_microalgo=round(cs.bid),
        real_cost_microalgo=round(cs.real),
        contracted_to_real=cs.ratio,
        cost_before_margin_microalgo=cs.cost,
        cost_without_buffer_microalgo=cs.cost_no_buffer,
        planned_energy_microalgo=cs.planned_energy,
        driven_energy_at_assumed_ed_microalgo=cs.driven_energy_assumed,
        measured_energy_microalgo=cs.measured_energy,
        f_pricing_rule=f["pricing_rule"],
        f_margin=f["margin"],
        f_uncertainty=f["uncertainty"],
        f_lifespan=f["lifespan"],
        f_distance=f["distance"],
        f_energy_per_m=f["energy_per_m"],
        ed_assumed_j_per_m=_ratio(priced_e, priced_d),
        ed_measured_j_per_m=_ratio(energy, driven),
        ratio_to_optimal_planned=math.nan,
        ratio_to_optimal_measured=math.nan,
        ratio_to_best_planned=math.nan,
        makespan_ratio_to_optimal_planned=math.nan,
        sim_run=sim_run,
        decide_wall_s=allocation.wall_s,
        sim_wall_s=sim_wall_s,
        seed=problem.seed,
        mode="fullstack" if fullstack else "offchain",
        chain_transactions=chain.transactions if chain else None,
        chain_fees_microalgo=chain.fees_microalgo if chain else None,
        chain_rounds=chain.rounds if chain else None,
        chain_deposits_microalgo=chain.deposits_microalgo if chain else None,
    )


def with_ratios(records: Sequence[RunRecord]) -> list[RunRecord]:
    """Fill each record's ratios to the optimum (and to the best method) of the same draw."""
    by = {r.method: r for r in records}
    opt, opt_ms = by.get("optimal"), by.get("optimal_makespan")
    best = min((r.planned_distance_m for r in records), default=math.nan)
    out = []
    for r in records:
        changes: dict[str, float] = {"ratio_to_best_planned": _ratio(r.planned_distance_m, best)}
        if opt is not None:
            changes["ratio_to_optimal_planned"] = _ratio(
                r.planned_distance_m, opt.planned_distance_m
            )
            changes["ratio_to_optimal_measured"] = _ratio(r.distance_m, opt.distance_m)
        if opt_ms is not None:
            changes["makespan_ratio_to_optimal_planned"] = _ratio(
                r.planned_makespan_s, opt_ms.planned_makespan_s
            )
        out.append(dataclasses.replace(r, **changes))
    return out


def _ratio(a: float, b: float) -> float:
    return math.nan if not b or math.isnan(b) else a / b


def run_problem(
    problem: Problem,
    methods: Sequence[Method],
    *,
    on_run: Callable[[str, float], None] | None = None,
) -> tuple[list[RunRecord], list[PlannedAllocation]]:
    """Allocate with every method that applies, drive each distinct allocation once, record.

    (One process; `experiments.protocol` does the same for many draws on several cores.)
    """
    decisions = decide(problem, methods)
    runs: dict[tuple, tuple[int, tuple[JobOutcome, ...], float]] = {}
    records = []
    for d in decisions:
        alloc = d.allocation
        if alloc.outcomes is not None:
            records.append(record(problem, d, alloc.outcomes, sim_run=-1))
            continue
        key = alloc.route_key()
        if key not in runs:
            t0 = time.perf_counter()
            done = execute(problem, alloc)
            runs[key] = (len(runs), done, time.perf_counter() - t0)
            if on_run:
                on_run(alloc.method, runs[key][2])
        sim_run, outcomes, wall = runs[key]
        records.append(record(problem, d, outcomes, sim_run=sim_run, sim_wall_s=wall))
    return with_ratios(records), decisions

"""Many draws on several cores: decide, drive each distinct allocation once, record.

A `Trial` is one draw of one configuration (a `Problem` plus labels for the CSV). Running trials
has three phases so that identical simulation runs are shared across methods and draws (the
paper's k = 1 draws, for instance, only ever produce a handful of distinct routes):

1. decide: every method allocates every trial (in worker processes);
2. drive: each distinct (scenario, routes) pair is simulated once, longest first;
3. record: one `RunRecord` per trial and method, with its ratios to the draw's optimum.

Seeds: a trial's `problem.seed` drives its random choices (the random allocation, the order of
bid commitments); it is derived from the experiment seed, k and the draw index, and recorded.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, TextIO

import numpy as np

from experiments.allocation import Allocation, JobOutcome
from experiments.executors import Executor, LocalProcesses
from experiments.methods import make_methods
from experiments.problem import Problem
from experiments.runner import (
    PlannedAllocation,
    RunRecord,
    decide,
    execute_routes,
    record,
    with_ratios,
)
from sim.scenario import Scenario, scenario_to_dict

LABEL_FIELDS = (
    "experiment",
    "config",
    "draw",
    "layout",
    "fleet",
    "n_robots",
    "n_cells",
    "scenario",
    "scenario_seed",
)


@dataclass(frozen=True)
class Trial:
    """One draw of one configuration, with the labels its CSV rows carry."""

    experiment: str
    config: str
    draw: int
    problem: Problem
    layout: str = "flower"
    fleet: str = "homogeneous"
    n_cells: int = 0  # the set T the subsets are drawn from (0: all the scenario's hexagons)
    methods: tuple[str, ...] | None = None  # None: the methods given to run_trials

    def labels(self) -> dict[str, Any]:
        s = self.problem.scenario
        return {
            "experiment": self.experiment,
            "config": self.config,
            "draw": self.draw,
            "layout": self.layout,
            "fleet": self.fleet,
            "n_robots": len(s.robots),
            "n_cells": self.n_cells or len(s.hexagons),
            "scenario": s.name,
            "scenario_seed": s.seed,
        }


def draw_seed(*key: int) -> int:
    """A 63-bit seed from integers (experiment seed, k, draw ...): stable across platforms."""
    return int(np.random.SeedSequence(list(key)).generate_state(2, np.uint64)[0] >> np.uint64(1))


def subset_trials(
    experiment: str,
    scenario: Scenario,
    costs: Mapping[str, Any],
    ks: Iterable[int],
    draws: int,
    seed: int,
    **labels: Any,
) -> list[Trial]:
    """The paper's protocol: for each k, `draws` random subsets of size k of the scenario's
    hexagons (listed in the drawn order, which is the auction order)."""
    pool = [h.id for h in scenario.hexagons]
    out = []
    for k in ks:
        if not 1 <= k <= len(pool):
            raise ValueError(f"k must be between 1 and {len(pool)} (the set T), got {k}")
        for d in range(draws):
            rng = np.random.default_rng(np.random.SeedSequence([seed, k, d]))
            subset = tuple(pool[i] for i in rng.choice(len(pool), size=k, replace=False))
            problem = Problem(scenario, dict(costs), subset, draw_seed(seed, k, d))
            out.append(Trial(experiment, f"k={k}", d, problem, **labels))
    return out


def scenario_key(scenario: Scenario) -> str:
    """A fingerprint of everything a simulation run depends on."""
    text = json.dumps(scenario_to_dict(scenario), sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# -- progress -------------------------------------------------------------------------------


@dataclass
class Progress:
    """One line per finished unit of work on stderr, with elapsed time and an estimate of the
    time left (from the work done so far, weighted by how big each unit is)."""

    stream: TextIO | None = sys.stderr
    t0: float = field(default_factory=time.perf_counter)

    def say(self, text: str) -> None:
        if self.stream is not None:
            print(text, file=self.stream, flush=True)

    def step(self, phase: str, done: int, total: int, fraction: float, phase_s: float, what: str):
        """A unit of `phase` finished; `fraction` of the phase's work is done after `phase_s`."""
        if self.stream is None:
            return
        left = phase_s * (1.0 - fraction) / fraction if fraction > 0 else 0.0
        elapsed = time.perf_counter() - self.t0
        self.say(
            f"[{phase} {done:>{len(str(total))}}/{total}] {what} | "
            f"elapsed {_hms(elapsed)}, {phase} left ~{_hms(left)}"
        )


def _hms(s: float) -> str:
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


# -- the three phases -----------------------------------------------------------------------


def _decide_task(
    problem: Problem, methods: tuple[str, ...], optimal_max_k: int
) -> list[PlannedAllocation]:
    return decide(problem, make_methods(methods, optimal_max_k))


def _drive_task(
    scenario: Scenario, routes: dict[str, tuple[str, ...]]
) -> tuple[tuple[JobOutcome, ...], float]:
    t0 = time.perf_counter()
    out = execute_routes(scenario, routes)
    return out, time.perf_counter() - t0


@dataclass
class TrialResults:
    """Everything a set of trials produced."""

    trials: list[Trial]
    decisions: list[list[PlannedAllocation]]
    records: list[list[RunRecord]]
    sim_runs: int
    wall_s: float

    def rows(self) -> list[dict[str, Any]]:
        """One CSV row per trial and method: the trial's labels, then the record."""
        return [
            {**t.labels(), **r.as_row()}
            for t, recs in zip(self.trials, self.records, strict=True)
            for r in recs
        ]

    def allocation_log(self) -> Iterable[dict[str, Any]]:
        """Every allocation with its contracts and auctions (bids and awards), for auditing."""
        for t, decisions in zip(self.trials, self.decisions, strict=True):
            for d in decisions:
                yield {**t.labels(), "seed": t.problem.seed, **allocation_to_dict(d.allocation)}


def allocation_to_dict(a: Allocation) -> dict[str, Any]:
    return {
        "method": a.method,
        "routes": {r: list(q) for r, q in a.routes.items()},
        "unallocated": list(a.unallocated),
        "contracts": [
            {
                "hexagon": c.hexagon,
                "robot": c.robot,
                "paid_microalgo": c.paid_microalgo,
                "bid_microalgo": c.bid.price_microalgo,
                "priced_distance_m": round(c.bid.distance_m, 4),
            }
            for c in a.contracts
        ],
        "auctions": [
            {
                "hexagon": x.hexagon,
                "bids": [[b.bidder, b.price_microalgo, b.commit_order] for b in x.bids],
                "winner": x.award.winner if x.award else None,
                "paid_microalgo": x.award.paid_microalgo if x.award else None,
            }
            for x in a.auctions
        ],
        "notes": dict(a.notes),
    }


def run_trials(
    trials: Sequence[Trial],
    methods: Sequence[str],
    *,
    workers: int = 1,
    executor: Executor | None = None,
    optimal_max_k: int = 8,
    progress: Progress | None = None,
) -> TrialResults:
    """Run every method on every trial (see the module docstring for the phases), on the
    executor given (default: `workers` local processes)."""
    progress = progress or Progress(None)
    executor = executor or LocalProcesses(workers)
    t0 = time.perf_counter()
    for names in {tuple(t.methods or methods) for t in trials}:
        make_methods(names, optimal_max_k)  # fail early on unknown names

    # 1. decide
    sizes = [len(t.problem.hexagons) ** 2 + 1.0 for t in trials]
    tally = _Tally(progress, "decide", sizes)

    def decided(i: int, _: Any) -> None:
        tally.done(i, _trial_name(trials[i]))

    decisions: list[list[PlannedAllocation]] = executor.map(
        _decide_task,
        [(t.problem, tuple(t.methods or methods), optimal_max_k) for t in trials],
        decided,
        lambda i: f"deciding {_trial_name(trials[i])}",
    )

    # 2. drive each distinct (scenario, routes) once, the biggest first
    keys: dict[tuple[str, tuple], int] = {}
    runs: list[tuple[Scenario, dict[str, tuple[str, ...]]]] = []
    first_use: list[str] = []  # per run: the first trial and method that drives it
    run_of: list[list[int]] = []
    scen_keys = {id(t.problem.scenario): scenario_key(t.problem.scenario) for t in trials}
    for t, ds in zip(trials, decisions, strict=True):
        idx = []
        for d in ds:
            if d.allocation.outcomes is not None:
                idx.append(-1)
                continue
            key = (scen_keys[id(t.problem.scenario)], d.allocation.route_key())
            if key not in keys:
                keys[key] = len(runs)
                runs.append((t.problem.scenario, dict(d.allocation.routes)))
                first_use.append(f"{d.allocation.method} of {_trial_name(t)}")
            idx.append(keys[key])
        run_of.append(idx)
    weight = [_run_weight(d) for ds in decisions for d in ds]
    run_weight = [0.0] * len(runs)
    for w, i in zip(weight, (i for idx in run_of for i in idx), strict=True):
        if i >= 0:
            run_weight[i] = w
    order = sorted(range(len(runs)), key=lambda i: -run_weight[i])
    progress.say(f"{len(runs)} distinct simulation runs for {sum(map(len, decisions))} records")
    drives = _Tally(progress, "drive", [run_weight[i] for i in order])

    def driven(j: int, result: tuple[tuple[JobOutcome, ...], float]) -> None:
        routes = runs[order[j]][1]
        n = sum(len(q) for q in routes.values())
        used = sum(1 for q in routes.values() if q)
        drives.done(j, f"{n} hexagons, {used} robots: {result[1]:.1f} s")

    ordered = executor.map(
        _drive_task,
        [runs[i] for i in order],
        driven,
        lambda j: f"driving the routes of {first_use[order[j]]}",
    )
    outcomes: list[tuple[tuple[JobOutcome, ...], float]] = [((), 0.0)] * len(runs)
    for j, i in enumerate(order):
        outcomes[i] = ordered[j]

    # 3. record
    records = []
    for t, ds, idx in zip(trials, decisions, run_of, strict=True):
        recs = []
        for d, i in zip(ds, idx, strict=True):
            if i < 0:
                assert d.allocation.outcomes is not None
                recs.append(record(t.problem, d, d.allocation.outcomes, sim_run=-1))
            else:
                out, wall = outcomes[i]
                recs.append(record(t.problem, d, out, sim_run=i, sim_wall_s=wall))
        records.append(with_ratios(recs))
    wall = time.perf_counter() - t0
    progress.say(f"done: {len(trials)} draws, {len(runs)} simulation runs in {_hms(wall)}")
    return TrialResults(list(trials), decisions, records, len(runs), wall)


def _trial_name(t: Trial) -> str:
    return f"{t.experiment} {t.config} draw {t.draw}"


@dataclass
class _Tally:
    """Counts finished units of one phase (weighted by their expected effort) for progress."""

    progress: Progress
    phase: str
    weights: list[float]
    count: int = 0
    weight_done: float = 0.0
    t0: float = field(default_factory=time.perf_counter)

    def done(self, i: int, what: str) -> None:
        self.count += 1
        self.weight_done += self.weights[i]
        fraction = self.weight_done / (sum(self.weights) or 1.0)
        elapsed = time.perf_counter() - self.t0
        self.progress.step(self.phase, self.count, len(self.weights), fraction, elapsed, what)


def _run_weight(d: PlannedAllocation) -> float:
    """Expected simulation effort of a run: about its planned robot-time, plus per hexagon."""
    return d.planned_makespan_s + 60.0 * sum(len(q) for q in d.allocation.routes.values())


def default_workers() -> int:
    return max(1, min(os.cpu_count() or 1, 8))

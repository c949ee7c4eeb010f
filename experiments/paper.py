"""The paper's evaluation (Section V, Fig. 4), reproduced off chain with the simulation.

    python -m experiments.paper [--quick] [--out out/experiments] [--draws 10] [--k 1-7]

One SO, two robots of two companies either side of a fixed set T of seven adjacent 4 m
hexagons (`sim.scenario.default_scenario`, as-is); for every k = 1..7, `--draws` random subsets
of T of size k (the same subset, in the same order, for every method); every method allocates,
the robots drive their routes in the simulation, and the records go to
`<out>/runs.csv`. Also written: `allocations.jsonl` (every bid and award), `fig4.png`,
`ratio_to_optimum.png`, `cost_ratio.png`, `table.md` and `summary.json`.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from experiments import plots
from experiments.analysis import (
    OPTIMUM_TOLERANCE,
    PAPER_COST_RATIO,
    PAPER_IMPROVEMENT_PCT,
    improvement_mean_of_draws_pct,
    improvement_pct,
    markdown_table,
    method_table,
    per_k_table,
    pooled_costs,
    select,
    stats,
)
from experiments.cli import (
    Parser,
    add_executor_options,
    add_report_options,
    executor_choice,
    int_list,
    name_list,
    positive_int,
    recorded_runs,
    run_cli,
    write_json,
    write_results,
)
from experiments.executors import open_executor
from experiments.methods import FULLSTACK_METHODS, METHODS, make_methods
from experiments.problem import default_costs
from experiments.protocol import Progress, run_trials, subset_trials
from sim.scenario import Scenario, default_scenario, load_scenario

AUCTION = "auction_sequential"
BASELINE = "random"
PAPER_METHODS = tuple(METHODS)
QUICK_KS = (1, 2, 3)


def build_parser() -> Parser:
    p = Parser(
        prog="python -m experiments.paper",
        description=__doc__.split("\n\n")[0],
        epilog="examples:\n  python -m experiments.paper --quick\n"
        "  python -m experiments.paper --executor dask --scheduler tcp://SCHEDULER-HOST:8786",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--quick", action="store_true", help="smoke run: k = 1, 2, 3, one draw each")
    p.add_argument("--out", type=Path, default=Path("out/experiments"), help="output folder")
    p.add_argument("--draws", type=positive_int, default=10, help="random subsets per k (10)")
    p.add_argument("--k", type=int_list, default=None, help="subset sizes, e.g. 1-7 or 2,4")
    p.add_argument("--seed", type=int, default=1, help="experiment seed (subsets, random picks)")
    p.add_argument(
        "--methods",
        type=name_list,
        default=list(PAPER_METHODS),
        help=f"comma-separated, of: {', '.join(METHODS)}; on the real market (a grid "
        f"scenario, --workers 1, --executor local): {', '.join(FULLSTACK_METHODS)}",
    )
    p.add_argument(
        "--scenario", type=Path, default=None, help="another scenario file (T = its hexagons)"
    )
    add_executor_options(p)
    add_report_options(p)
    return p


def paper_summary(rows: Sequence[dict[str, Any]], methods: Sequence[str]) -> dict[str, Any]:
    """The headline figures, their definitions, and the targets."""
    auction = select(rows, method=AUCTION)
    with_opt = [
        r for r in auction if r["ratio_to_optimal_planned"] == r["ratio_to_optimal_planned"]
    ]
    ratio = stats(r["ratio_to_optimal_planned"] for r in with_opt)
    measured = stats(r["ratio_to_optimal_measured"] for r in with_opt)
    costs = pooled_costs(auction)
    imp = improvement_pct(rows, AUCTION, BASELINE, "distance_m")
    table = method_table(rows, methods, BASELINE)
    return {
        "improvement_vs_random_pct": imp,
        "auction_to_optimal_ratio": ratio["mean"],
        "contracted_to_real_cost_ratio": costs["ratio"],
        "definitions": {
            "auction": f"{AUCTION}: one sealed-bid auction per hexagon in the SO's order, marginal-cost bids (agents.pricing.JobPricer), award = market.award.award, first price",
            "baseline": f"{BASELINE}: each hexagon to a uniformly random robot, each robot maps its hexagons nearest first",
            "improvement_vs_random_pct": "100 * (1 - sum of auction distance / sum of random distance) over all draws; distance = measured in the simulation (all robots)",
            "auction_to_optimal_ratio": "mean over draws (k <= 7) of the auction's planned total distance / the exact optimum's (DP over subsets on the robots' planner)",
            "contracted_to_real_cost_ratio": "sum of prices paid / sum of real costs (measured energy * F_E * L_U) over every auction job",
        },
        "paper": {"improvement_vs_random_pct": PAPER_IMPROVEMENT_PCT, "contracted_to_real_cost_ratio": PAPER_COST_RATIO},
        "targets": {
            "improvement_at_least_paper": imp >= PAPER_IMPROVEMENT_PCT,
            "auction_within_5pct_of_optimum": ratio["mean"] <= OPTIMUM_TOLERANCE,
        },
        "improvement_vs_random_mean_of_draws_pct": improvement_mean_of_draws_pct(rows, AUCTION, BASELINE, "distance_m"),
        "improvement_vs_random_planned_pct": improvement_pct(rows, AUCTION, BASELINE, "planned_distance_m"),
        "improvement_vs_random_given_order_pct": improvement_pct(rows, AUCTION, "random_given_order", "distance_m"),
        "makespan_improvement_vs_random_pct": improvement_pct(rows, AUCTION, BASELINE, "makespan_s"),
        "auction_to_optimal_ratio_worst_draw": ratio["max"],
        "auction_to_optimal_ratio_measured": measured["mean"],
        "auction_draws_within_5pct_of_optimum": sum(1 for r in with_opt if r["ratio_to_optimal_planned"] <= OPTIMUM_TOLERANCE),
        "auction_draws_with_optimum": len(with_opt),
        "contracted_to_real_cost_factors": {k: v for k, v in costs.items() if k != "ratio"},
        "ed_assumed_j_per_m": stats(r["ed_assumed_j_per_m"] for r in auction)["mean"],
        "ed_measured_j_per_m": stats(r["ed_measured_j_per_m"] for r in auction)["mean"],
        "driven_over_planned_distance": sum(r["distance_m"] for r in auction) / max(sum(r["planned_distance_m"] for r in auction), 1e-9),
        "methods": {t["method"]: t for t in table},
        "per_k": per_k_table(rows, methods, BASELINE),
    }  # fmt: skip


def paper_tables(rows: Sequence[dict[str, Any]], methods: Sequence[str], summary: dict) -> str:
    """table.md: per k (the two approaches of Fig. 4 and every method's ratio to the optimum),
    then every method over all draws, then the cost ratio's factors."""
    present = [m for m in methods if select(rows, method=m)]
    lines = []
    for line in summary["per_k"]:
        a, b = line.get(AUCTION), line.get(BASELINE)
        if a is None or b is None:
            continue
        lines.append(
            [
                line["k"],
                line["draws"],
                f"{b['distance_m']['mean']:.1f} ± {b['distance_m']['sd']:.1f}",
                f"{a['distance_m']['mean']:.1f} ± {a['distance_m']['sd']:.1f}",
                a["improvement_vs_random_pct"],
                f"{b['makespan_s']['mean']:.0f} ± {b['makespan_s']['sd']:.0f}",
                f"{a['makespan_s']['mean']:.0f} ± {a['makespan_s']['sd']:.0f}",
                *[
                    line[m]["ratio_to_optimal_planned"]["mean"] if m in line else float("nan")
                    for m in present
                ],
            ]
        )
    header = [
        "k",
        "draws",
        "random distance (m)",
        "auction distance (m)",
        "improvement %",
        "random time (s)",
        "auction time (s)",
        *[f"{m} / opt" for m in present],
    ]
    text = "## Per number of tasks (measured distance and time; ratios: planned distance / optimum)\n\n"
    text += markdown_table(header, lines)
    text += "\n## Every method over all draws\n\n"
    text += markdown_table(
        [
            "method",
            "runs",
            "distance (m)",
            "time (s)",
            "less distance than random %",
            "less time than random %",
            "planned / opt (mean)",
            "planned / opt (worst)",
            "measured / opt",
            "contracted / real",
        ],
        [
            [
                t["method"],
                t["runs"],
                t["distance_m"],
                t["makespan_s"],
                t["improvement_vs_random_pct"],
                t["makespan_vs_random_pct"],
                t["ratio_to_optimal_planned"],
                t["ratio_to_optimal_planned_max"],
                t["ratio_to_optimal_measured"],
                t["contracted_to_real"],
            ]
            for t in summary["methods"].values()
        ],
    )
    f = summary["contracted_to_real_cost_factors"]
    text += f"\n## Contracted / real cost of the auction: {summary['contracted_to_real_cost_ratio']:.3f} (paper: 2.18)\n\n"
    text += markdown_table(["factor", "value"], [[k, v] for k, v in f.items()])
    return text  # fmt: skip


def report(rows: Sequence[dict[str, Any]], out: Path, methods: Sequence[str], setup: dict) -> dict:
    """summary.json, table.md and the PNGs from the run records."""
    summary = paper_summary(rows, methods)
    summary["setup"] = setup
    write_json(out / "summary.json", summary)
    (out / "table.md").write_text(paper_tables(rows, methods, summary))
    present = [m for m in methods if select(rows, method=m)]
    if BASELINE in present and AUCTION in present:
        plots.fig4(rows, out / "fig4.png", (BASELINE, AUCTION))
    if "optimal" in present:
        # (the second-price auction allocates exactly like the first-price one: not drawn twice)
        shown = [m for m in present if m != "auction_sequential_2nd_price"]
        plots.ratio_to_optimum(rows, out / "ratio_to_optimum.png", shown)
    plots.cost_factors(rows, out / "cost_ratio.png", present, AUCTION)
    return summary


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.report_only:
        rows, methods, setup = recorded_runs(args.out)
        report(rows, args.out, methods, setup)
        print(f"report rewritten from {args.out / 'runs.csv'} ({len(rows)} runs)")
        return 0
    scenario: Scenario = load_scenario(args.scenario) if args.scenario else default_scenario()
    ks = args.k or (list(QUICK_KS) if args.quick else list(range(1, len(scenario.hexagons) + 1)))
    draws = 1 if args.quick and args.draws == 10 else args.draws
    make_methods(args.methods)  # unknown names fail here, before any work
    choice = executor_choice(args, args.methods)
    costs = default_costs([r.name for r in scenario.robots])
    trials = subset_trials("paper", scenario, costs, ks, draws, args.seed)
    progress = Progress(None if args.quiet else sys.stderr)
    t0 = time.perf_counter()
    with open_executor(choice) as executor:
        where = executor.describe()
        progress.say(f"paper setup: {scenario.name}; k = {ks}, {draws} draws each, {len(args.methods)} methods, on {where}")  # fmt: skip
        results = run_trials(
            trials, args.methods, executor=executor, optimal_max_k=8, progress=progress
        )
    rows = write_results(args.out, results)
    setup = {
        "scenario": scenario.name,
        "scenario_seed": scenario.seed,
        "robots": [r.name for r in scenario.robots],
        "T": [h.id for h in scenario.hexagons],
        "k": ks,
        "draws_per_k": draws,
        "seed": args.seed,
        "methods": list(args.methods),
        "workers": args.workers,
        "executor": where,
        "cpus": os.cpu_count(),
        "sim_runs": results.sim_runs,
        "runtime_s": time.perf_counter() - t0,
    }
    summary = report(rows, args.out, args.methods, setup)
    print(
        f"improvement over random: {_figure(summary['improvement_vs_random_pct'], '.1f')} % "
        f"(paper 17.5 %); auction / optimum: {_figure(summary['auction_to_optimal_ratio'], '.3f')}; "
        f"contracted / real: {_figure(summary['contracted_to_real_cost_ratio'], '.2f')} "
        f"(paper 2.18); {len(rows)} runs in {setup['runtime_s']:.0f} s -> {args.out}"
    )
    return 0


def _figure(value: float | None, spec: str) -> str:
    """A headline figure, or "n/a" when the methods it compares were not run."""
    if value is None or value != value:  # None or NaN
        return "n/a"
    return format(value, spec)


if __name__ == "__main__":
    sys.exit(run_cli(main, sys.argv[1:]))

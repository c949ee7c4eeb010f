"""Beyond the paper: more robots, more hexagons, compact against sparse sets, mixed fleets.

    python -m experiments.sweep [--quick] [--only robots,hexagons,layout,fleet] [--draws 3]
                                [--out out/experiments/sweep]

Every configuration requests all of its cells, listed in a random order per draw (the auction
order); cells are Goldberg-grid cells of the Moon at 4 m (`experiments.layouts`). Sparse draws
also draw a new set of cells each time. The optimum is computed up to 8 hexagons; above that,
ratios are to the best method of the draw. Writes runs.csv, allocations.jsonl, table.md,
summary.json and one PNG per sweep to --out.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from experiments import cli, plots
from experiments.analysis import group, markdown_table, method_table, select
from experiments.executors import open_executor
from experiments.layouts import grid_scenario
from experiments.protocol import Progress, Trial, run_trials, subset_trials

SWEEP_METHODS = (
    "random",
    "greedy_nearest",
    "auction_sequential",
    "auction_all_at_once",
    "auction_all_at_once_award_order",
    "auction_sequential_append",
    "auction_ssi",
    "optimal",
)
# where the visiting order of the random baseline matters most, it is reported both ways
LAYOUT_METHODS = ("random", "random_given_order", *SWEEP_METHODS[1:])
OPTIMAL_MAX_K = 8


@dataclass(frozen=True)
class Config:
    """One point of a sweep."""

    sweep: str
    n_cells: int
    n_robots: int
    layout: str = "compact"
    fleet: str = "homogeneous"

    @property
    def label(self) -> str:
        return f"{self.n_robots} robots, {self.n_cells} {self.layout}, {self.fleet}"


def configs(sweep: str, quick: bool) -> list[Config]:
    """The sweep's configurations (`quick`: a small version of each, for a smoke run)."""
    if sweep == "robots":
        return [Config(sweep, 6 if quick else 12, r) for r in ((2, 4) if quick else (2, 4, 6, 8))]
    if sweep == "hexagons":
        ns = (4, 8) if quick else (7, 20, 50)
        return [
            Config(sweep, n, 2 if quick else 4, lay) for lay in ("compact", "sparse") for n in ns
        ]
    if sweep == "layout":
        return [Config(sweep, 4 if quick else 7, 2, lay) for lay in ("compact", "sparse")]
    if sweep == "fleet":
        shapes = ((2, 4),) if quick else ((2, 7), (4, 12))
        return [
            Config(sweep, n, r, "compact", f)
            for r, n in shapes
            for f in ("homogeneous", "heterogeneous")
        ]
    raise ValueError(f"unknown sweep {sweep!r} (known: {', '.join(SWEEPS)})")  # fmt: skip


SWEEPS = ("robots", "hexagons", "layout", "fleet")
DEFAULT_DRAWS = {"robots": 2, "hexagons": 2, "layout": 6, "fleet": 3}


def trials_for(
    config: Config, draws: int, seed: int, methods: Sequence[str] | None = None
) -> list[Trial]:
    """`draws` trials: a new random request order each (sparse: also a new set of cells)."""
    if methods is None:
        methods = LAYOUT_METHODS if config.sweep == "layout" else SWEEP_METHODS
    out = []
    for d in range(draws):
        scenario, costs = grid_scenario(
            config.n_cells, config.n_robots, config.layout, config.fleet, layout_seed=seed + d
        )
        [trial] = subset_trials(
            config.sweep, scenario, costs, [config.n_cells], 1, seed * 1000 + d,
            layout=config.layout, fleet=config.fleet,
        )  # fmt: skip
        out.append(
            Trial(
                config.sweep, config.label, d, trial.problem, config.layout, config.fleet,
                methods=tuple(methods),
            )
        )  # fmt: skip
    return out


def sweep_summary(rows: Sequence[dict[str, Any]], methods: Sequence[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for (sweep,), srows in group(rows, "experiment").items():
        out[sweep] = {
            config: {t["method"]: t for t in method_table(crows, methods)}
            for (config,), crows in group(srows, "config").items()
        }
    return out


def sweep_tables(summary: dict[str, Any]) -> str:
    text = ""
    for sweep, configs_ in summary.items():
        text += f"## {sweep}\n\n"
        lines = []
        for config, by_method in configs_.items():
            for m, t in by_method.items():
                lines.append(
                    [config, m, t["runs"], t["distance_m"], t["makespan_s"],
                     t["improvement_vs_random_pct"], t["makespan_vs_random_pct"],
                     t["ratio_to_optimal_planned"], t["ratio_to_best_planned"],
                     t["real_cost_microalgo"] / 1e6, t["contracted_microalgo"] / 1e6, t["contracted_to_real"]]
                )  # fmt: skip
        text += markdown_table(
            ["config", "method", "runs", "distance (m)", "time (s)", "less distance than random %",
             "less time than random %", "planned / opt", "planned / best", "real cost (ALGO)",
             "contracted (ALGO)", "contracted / real"],
            lines,
        )  # fmt: skip
        text += "\n"
    return text


BAR_METRICS = (
    ("distance_m", "total distance travelled (m)", 1.0),
    ("makespan_s", "time to map all (s)", 1.0),
    ("real_cost_microalgo", "real cost to the robots (ALGO)", 1e6),
    ("contracted_microalgo", "paid by the SO (ALGO)", 1e6),
)


def plot_sweeps(rows: Sequence[dict[str, Any]], out: Path, methods: Sequence[str]) -> list[Path]:
    """robots.png and hexagons.png (lines against the swept number), layout.png and fleet.png
    (bars per configuration)."""
    shown = [m for m in methods if m != "optimal"]
    made = []
    robots = select(rows, experiment="robots")
    if robots:
        n = robots[0]["n_cells"]
        path = out / "robots.png"
        plots.sweep_panels(robots, path, "n_robots", "robots", None, shown,
                           f"More robots ({n} compact cells, all requested)")  # fmt: skip
        made.append(path)
    hexagons = select(rows, experiment="hexagons")
    if hexagons:
        r = hexagons[0]["n_robots"]
        path = out / "hexagons.png"
        series = {"column": "layout", "values": ["compact", "sparse"]}
        plots.sweep_panels(hexagons, path, "n_cells", "hexagons requested", series, shown,
                           f"More hexagons, compact (solid) and sparse (dashed), {r} robots")  # fmt: skip
        made.append(path)
    for sweep, title in (
        ("layout", "The paper's two robots and 7 cells: compact vs sparse (one in four) sets"),
        ("fleet", "Homogeneous vs heterogeneous fleets (TurtleBot + slower, cheaper crawler)"),
    ):
        srows = select(rows, experiment=sweep)
        if not srows:
            continue
        groups = [(c, {"config": c}) for c in dict.fromkeys(r["config"] for r in srows)]
        labels = [(c.replace(", ", "\n"), f) for c, f in groups]
        path = out / f"{sweep}.png"
        present = [m for m in methods if any(r["method"] == m for r in srows)]
        plots.grouped_bars(srows, path, labels, present, BAR_METRICS, title)
        made.append(path)
    return made


def build_parser() -> cli.Parser:
    p = cli.Parser(
        prog="python -m experiments.sweep",
        description=__doc__.split("\n\n")[0],
        epilog="examples:\n  python -m experiments.sweep --quick --only robots\n"
        "  python -m experiments.sweep --executor dask --workers 2   (a local Dask cluster)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--quick", action="store_true", help="a small version of every sweep")
    p.add_argument(
        "--only", type=cli.name_list, default=list(SWEEPS), help=f"of: {', '.join(SWEEPS)}"
    )
    p.add_argument("--draws", type=cli.positive_int, default=None, help="draws per configuration")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--out", type=Path, default=Path("out/experiments/sweep"))
    p.add_argument(
        "--methods", type=cli.name_list, default=None, help="override every sweep's methods"
    )
    cli.add_executor_options(p)
    cli.add_report_options(p)
    return p


def report(
    rows: Sequence[dict[str, Any]], out: Path, methods: Sequence[str], meta: dict
) -> list[Path]:
    """summary.json, table.md and the PNGs from the run records."""
    summary = sweep_summary(rows, methods)
    cli.write_json(out / "summary.json", {"setup": meta, **summary})
    (out / "table.md").write_text(sweep_tables(summary))
    return plot_sweeps(rows, out, methods)


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.report_only:
        rows, methods, meta = cli.recorded_runs(args.out)
        made = report(rows, args.out, methods, meta)
        print(f"report rewritten from {args.out / 'runs.csv'}: {', '.join(p.name for p in made)}")
        return 0
    unknown = [s for s in args.only if s not in SWEEPS]
    if unknown:
        raise ValueError(f"unknown sweep {unknown[0]!r} (known: {', '.join(SWEEPS)})")
    trials: list[Trial] = []
    for sweep in args.only:
        draws = args.draws or (1 if args.quick else DEFAULT_DRAWS[sweep])
        for c in configs(sweep, args.quick):
            trials += trials_for(c, draws, args.seed, args.methods)
    methods = list(args.methods or LAYOUT_METHODS)
    choice = cli.executor_choice(args, sorted({m for t in trials for m in t.methods or methods}))
    progress = Progress(None if args.quiet else sys.stderr)
    t0 = time.perf_counter()
    with open_executor(choice) as executor:
        where = executor.describe()
        progress.say(f"sweeps {', '.join(args.only)}: {len(trials)} draws, on {where}")
        results = run_trials(
            trials, methods, executor=executor, optimal_max_k=OPTIMAL_MAX_K, progress=progress
        )
    rows = cli.write_results(args.out, results)
    runtime = time.perf_counter() - t0
    meta = {"sweeps": args.only, "draws": len(trials), "sim_runs": results.sim_runs,
            "methods": methods, "workers": args.workers, "executor": where, "cpus": os.cpu_count(),
            "quick": args.quick, "seed": args.seed, "runtime_s": runtime}  # fmt: skip
    made = report(rows, args.out, methods, meta)
    print(f"{len(rows)} runs ({results.sim_runs} simulations) in {runtime:.0f} s -> {args.out}: "
          f"runs.csv, table.md, summary.json, {', '.join(p.name for p in made)}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(cli.run_cli(main, sys.argv[1:]))

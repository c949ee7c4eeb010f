"""Tables and summary figures from the run records (plain rows, as in runs.csv).

Conventions: "improvement over random" is 100 * (1 - sum(method) / sum(random)) over the same
draws (the paper's "less global average distance"); its mean over draws of the per-draw
improvement is reported next to it. Ratios to the optimum are per draw (method / optimum of the
same draw), then averaged. Pooled cost factors are ratios of column sums over all runs, so their
product is exactly the pooled contracted / real ratio.
"""

from __future__ import annotations

import csv
import math
from collections import defaultdict
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

Row = Mapping[str, Any]

PAPER_IMPROVEMENT_PCT = 17.5
PAPER_COST_RATIO = 2.18
OPTIMUM_TOLERANCE = 1.05  # the target: auction within 5 % of the optimum (total distance)

COST_SUM_COLUMNS = {
    "paid": "contracted_microalgo",
    "bid": "bid_microalgo",
    "cost": "cost_before_margin_microalgo",
    "cost_no_buffer": "cost_without_buffer_microalgo",
    "planned_energy": "planned_energy_microalgo",
    "driven_energy_assumed": "driven_energy_at_assumed_ed_microalgo",
    "measured_energy": "measured_energy_microalgo",
    "real": "real_cost_microalgo",
}


def read_rows(path: str | Path) -> list[dict[str, Any]]:
    """runs.csv back into rows with numbers as numbers (empty cells: None)."""
    with open(path, newline="") as fh:
        return [{k: _parse(v) for k, v in row.items()} for row in csv.DictReader(fh)]


def _parse(v: str) -> Any:
    if v == "":
        return None
    for kind in (int, float):
        try:
            return kind(v)
        except ValueError:
            pass
    return {"True": True, "False": False}.get(v, v)


def write_rows(path: str | Path, rows: Sequence[Row], fields: Sequence[str]) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(fields), extrasaction="raise")
        w.writeheader()
        for r in rows:
            w.writerow({k: _fmt(r.get(k)) for k in fields})


def _fmt(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, float):
        return "nan" if math.isnan(v) else repr(round(v, 6))
    return v


def stats(values: Iterable[float]) -> dict[str, float]:
    a = np.array([v for v in values if v is not None and not _isnan(v)], dtype=float)
    if a.size == 0:
        return {"n": 0, "mean": math.nan, "sd": math.nan, "min": math.nan, "max": math.nan}
    return {
        "n": int(a.size),
        "mean": float(a.mean()),
        "sd": float(a.std(ddof=1)) if a.size > 1 else 0.0,
        "min": float(a.min()),
        "max": float(a.max()),
    }


def _isnan(v: Any) -> bool:
    return isinstance(v, float) and math.isnan(v)


def group(rows: Iterable[Row], *keys: str) -> dict[tuple, list[Row]]:
    out: dict[tuple, list[Row]] = defaultdict(list)
    for r in rows:
        out[tuple(r[k] for k in keys)].append(r)
    return dict(out)


def draw_key(r: Row) -> tuple:
    return (r["experiment"], r["config"], r["draw"])


def paired(rows: Sequence[Row], a: str, b: str) -> list[tuple[Row, Row]]:
    """(row of method a, row of method b) for every draw that has both."""
    by = {(draw_key(r), r["method"]): r for r in rows}
    return [
        (by[(d, a)], by[(d, b)])
        for d in dict.fromkeys(map(draw_key, rows))
        if (d, a) in by and (d, b) in by
    ]


def improvement_pct(rows: Sequence[Row], method: str, baseline: str, column: str) -> float:
    """100 * (1 - sum(method) / sum(baseline)) over the draws that have both."""
    pairs = paired(rows, method, baseline)
    base = sum(p[1][column] for p in pairs)
    return (
        math.nan
        if not pairs or base == 0
        else 100.0 * (1.0 - sum(p[0][column] for p in pairs) / base)
    )


def improvement_mean_of_draws_pct(
    rows: Sequence[Row], method: str, baseline: str, column: str
) -> float:
    pairs = [p for p in paired(rows, method, baseline) if p[1][column]]
    if not pairs:
        return math.nan
    return 100.0 * float(np.mean([1.0 - p[0][column] / p[1][column] for p in pairs]))


def pooled_costs(rows: Iterable[Row]) -> dict[str, float]:
    """The contracted / real ratio and its six factors, pooled exactly over the rows."""
    from experiments.costs import CostSums

    total = CostSums()
    for r in rows:
        total += CostSums(**{k: float(r[c]) for k, c in COST_SUM_COLUMNS.items()})
    return {"ratio": total.ratio, **total.factors()}


def method_table(
    rows: Sequence[Row], methods: Sequence[str], baseline: str = "random"
) -> list[dict[str, Any]]:
    """One line per method over all the rows: means, improvement over the baseline, ratios."""
    by = group(rows, "method")
    out = []
    for m in methods:
        rs = by.get((m,), [])
        if not rs:
            continue
        costs = pooled_costs(rs)
        out.append(
            {
                "method": m,
                "runs": len(rs),
                "distance_m": stats(r["distance_m"] for r in rs)["mean"],
                "planned_distance_m": stats(r["planned_distance_m"] for r in rs)["mean"],
                "makespan_s": stats(r["makespan_s"] for r in rs)["mean"],
                "improvement_vs_random_pct": improvement_pct(rows, m, baseline, "distance_m"),
                "makespan_vs_random_pct": improvement_pct(rows, m, baseline, "makespan_s"),
                "ratio_to_optimal_planned": stats(r["ratio_to_optimal_planned"] for r in rs)[
                    "mean"
                ],
                "ratio_to_optimal_planned_max": stats(r["ratio_to_optimal_planned"] for r in rs)[
                    "max"
                ],
                "ratio_to_optimal_measured": stats(r["ratio_to_optimal_measured"] for r in rs)[
                    "mean"
                ],
                "ratio_to_best_planned": stats(r["ratio_to_best_planned"] for r in rs)["mean"],
                "contracted_to_real": costs["ratio"],
                "contracted_microalgo": stats(r["contracted_microalgo"] for r in rs)["mean"],
                "real_cost_microalgo": stats(r["real_cost_microalgo"] for r in rs)["mean"],
            }
        )
    return out


def per_k_table(
    rows: Sequence[Row], methods: Sequence[str], baseline: str = "random"
) -> list[dict[str, Any]]:
    """For each k: each method's distance and time (mean, sd), improvement, ratio to optimum."""
    out = []
    for (k,), rs in sorted(group(rows, "k").items()):
        line: dict[str, Any] = {"k": k, "draws": len({draw_key(r) for r in rs})}
        by = group(rs, "method")
        for m in methods:
            mr = by.get((m,), [])
            if not mr:
                continue
            d, t = stats(r["distance_m"] for r in mr), stats(r["makespan_s"] for r in mr)
            line[m] = {
                "distance_m": d,
                "makespan_s": t,
                "planned_distance_m": stats(r["planned_distance_m"] for r in mr),
                "ratio_to_optimal_planned": stats(r["ratio_to_optimal_planned"] for r in mr),
                "ratio_to_optimal_measured": stats(r["ratio_to_optimal_measured"] for r in mr),
                "improvement_vs_random_pct": improvement_pct(rs, m, baseline, "distance_m"),
                "makespan_vs_random_pct": improvement_pct(rs, m, baseline, "makespan_s"),
            }
        out.append(line)
    return out


def markdown_table(header: Sequence[str], lines: Iterable[Sequence[Any]]) -> str:
    def cell(v: Any) -> str:
        if isinstance(v, float):
            return "-" if math.isnan(v) else f"{v:.3f}" if abs(v) < 10 else f"{v:.1f}"
        return str(v)

    text = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    text += ["| " + " | ".join(cell(v) for v in line) + " |" for line in lines]
    return "\n".join(text) + "\n"


def finite(v: float) -> float | None:
    """JSON-safe number: NaN and infinities become None."""
    return None if v is None or not math.isfinite(v) else round(float(v), 6)


def jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    if isinstance(obj, float):
        return finite(obj)
    if isinstance(obj, np.integer | np.floating):
        return jsonable(obj.item())
    return obj


def select(rows: Iterable[Row], **where: Any) -> list[Row]:
    return [r for r in rows if all(r.get(k) == v for k, v in where.items())]


def where(rows: Iterable[Row], pred: Callable[[Row], bool]) -> list[Row]:
    return [r for r in rows if pred(r)]

"""The pictures: Fig. 4 reproduced, ratios to the optimum, the cost factors, the sweeps."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from experiments.analysis import (  # noqa: E402
    PAPER_COST_RATIO,
    Row,
    group,
    improvement_pct,
    pooled_costs,
    stats,
)

STYLE = {
    "random": ("tab:red", "random allocation"),
    "random_given_order": ("lightcoral", "random, given order"),
    "greedy_nearest": ("tab:olive", "greedy nearest robot"),
    "auction_sequential": ("tab:blue", "auction (sequential, insertion marginal cost)"),
    "auction_sequential_append": ("tab:orange", "auction (sequential, appended at the end)"),
    "auction_sequential_2nd_price": ("tab:cyan", "auction, second price"),
    "auction_all_at_once": ("tab:purple", "auction (all at once)"),
    "auction_all_at_once_award_order": ("plum", "auction (all at once), award order"),
    "auction_ssi": ("tab:green", "auction (SSI: cheapest job first)"),
    "optimal": ("black", "optimum (min total distance)"),
    "optimal_makespan": ("tab:gray", "optimum (min makespan)"),
}


def _style(m: str) -> tuple[str, str]:
    return STYLE.get(m, ("tab:green", m))


def _save(fig, path: Path, rect: tuple[float, ...] = (0, 0, 1, 1)) -> None:
    """Write the figure as the reports embed it, and free it (sweeps draw many)."""
    fig.tight_layout(rect=rect)
    fig.savefig(path, dpi=130)
    plt.close(fig)


def _save_legend_below(fig, path: Path, ax, title: str, *, max_columns: int, bottom: float) -> None:
    """One legend for every panel (taken from `ax`) under the figure, in the bottom strip."""
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), max_columns), fontsize=8)
    fig.suptitle(title, fontsize=10)
    _save(fig, path, rect=(0, bottom, 1, 1))


def fig4(
    rows: Sequence[Row], path: Path, methods: Sequence[str] = ("random", "auction_sequential")
):
    """Distance travelled by all robots and time to map the requested hexagons against the
    number of tasks: mean line, +-1 sd band, one dot per draw; the optimum dashed."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    ks = sorted({r["k"] for r in rows})
    by = group(rows, "method", "k")
    panels = (("distance_m", "total distance travelled (m)"), ("makespan_s", "time to map all (s)"))
    for ax, (col, label) in zip(axes, panels, strict=True):
        for j, m in enumerate(methods):
            color, name = _style(m)
            mean = np.array([stats(r[col] for r in by.get((m, k), []))["mean"] for k in ks])
            sd = np.array([stats(r[col] for r in by.get((m, k), []))["sd"] for k in ks])
            ax.plot(ks, mean, "-o", color=color, label=name, lw=2, ms=4)
            ax.fill_between(ks, mean - sd, mean + sd, color=color, alpha=0.18, lw=0)
            for k in ks:
                ys = [r[col] for r in by.get((m, k), [])]
                xs = k + (j - 0.5) * 0.18 + np.linspace(-0.05, 0.05, len(ys))
                ax.scatter(xs, ys, s=8, color=color, alpha=0.5, lw=0)
        if any(r["method"] == "optimal" for r in rows) and col == "distance_m":
            opt = [stats(r[col] for r in by.get(("optimal", k), []))["mean"] for k in ks]
            ax.plot(ks, opt, "--", color="black", lw=1, label="optimum of the plan, as driven")
        ax.set_xlabel("number of tasks (hexagons requested)")
        ax.set_ylabel(label)
        ax.set_xticks(ks)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="upper left")
    imp = improvement_pct(rows, methods[-1], methods[0], "distance_m")
    fig.suptitle(
        f"Paper setup, Fig. 4 reproduced: auction {imp:.1f} % less total distance than random "
        f"(paper: 17.5 %); {len({(r['config'], r['draw']) for r in rows})} draws",
        fontsize=10,
    )
    _save(fig, path)


def ratio_to_optimum(rows: Sequence[Row], path: Path, methods: Sequence[str]) -> None:
    """Each method's planned total distance over the optimum's, per k (mean and worst draw)."""
    ks = sorted({r["k"] for r in rows})
    by = group(rows, "method", "k")
    fig, ax = plt.subplots(figsize=(8, 4.2))
    for m in methods:
        if m == "optimal":
            continue
        color, name = _style(m)
        s = [stats(r["ratio_to_optimal_planned"] for r in by.get((m, k), [])) for k in ks]
        ax.plot(ks, [x["mean"] for x in s], "-o", color=color, label=name, ms=4)
        ax.plot(ks, [x["max"] for x in s], ":", color=color, lw=1)
    ax.axhline(1.05, color="k", lw=0.8, ls="--")
    ax.text(ks[0], 1.052, "target: within 5 % of the optimum", fontsize=8, va="bottom")
    ax.set_xlabel("number of tasks (hexagons requested)")
    ax.set_ylabel("planned total distance / optimum")
    ax.set_title("Ratio to the optimum (solid: mean over draws, dotted: worst draw)", fontsize=10)
    ax.set_xticks(ks)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, path)


COST_FACTOR_LABELS = {
    "margin": "margin (1 + m)",
    "uncertainty": "uncertainty buffer P_u",
    "lifespan": "lifespan L_U",
    "distance": "priced / driven distance",
    "energy_per_m": "E_d assumed / measured",
    "pricing_rule": "pricing rule (paid / bid)",
}


def cost_factors(
    rows: Sequence[Row], path: Path, methods: Sequence[str], main: str = "auction_sequential"
) -> None:
    """Left: how the contracted / real ratio of `main` builds up, factor by factor (a
    waterfall from 1); right: the pooled ratio of every method."""
    by = group(rows, "method")
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 4.2), gridspec_kw={"width_ratios": [3, 2]})
    if (main,) in by:
        pooled = pooled_costs(by[(main,)])
        level = 1.0
        for i, n in enumerate(COST_FACTOR_LABELS):
            new = level * pooled[n]
            color = "tab:green" if new >= level else "tab:red"
            ax.bar(i, new - level, bottom=level, color=color, width=0.6)
            ax.text(i, max(new, level) + 0.02, f"x{pooled[n]:.3f}", ha="center", fontsize=8)
            level = new
        ax.bar(len(COST_FACTOR_LABELS), level, color="tab:blue", width=0.6)
        ax.text(len(COST_FACTOR_LABELS), level + 0.02, f"{level:.2f}", ha="center", fontsize=9)
        ax.set_xticks(
            range(len(COST_FACTOR_LABELS) + 1),
            [*COST_FACTOR_LABELS.values(), "contracted / real"],
            rotation=25,
            ha="right",
            fontsize=8,
        )
        ax.axhline(PAPER_COST_RATIO, color="k", lw=0.8, ls="--")
        ax.text(2.5, PAPER_COST_RATIO - 0.1, "paper: 2.18", fontsize=8)
        ax.set_ylim(0, 1.15 * max(level, PAPER_COST_RATIO))
        ax.set_ylabel("cumulative factor")
        ax.set_title(f"{_style(main)[1]}: contracted price / real cost", fontsize=10)
        ax.grid(alpha=0.3, axis="y")
    present = [m for m in methods if (m,) in by]
    ratios = [pooled_costs(by[(m,)])["ratio"] for m in present]
    bx.barh(range(len(present)), ratios, color=[_style(m)[0] for m in present])
    for i, v in enumerate(ratios):
        bx.text(v + 0.02, i, f"{v:.2f}", va="center", fontsize=8)
    bx.set_yticks(range(len(present)), [_style(m)[1] for m in present], fontsize=8)
    bx.axvline(PAPER_COST_RATIO, color="k", lw=0.8, ls="--")
    bx.set_xlabel("contracted / real cost, pooled over all runs")
    bx.grid(alpha=0.3, axis="x")
    _save(fig, path)


def sweep_panels(
    rows: Sequence[Row],
    path: Path,
    x: str,
    xlabel: str,
    series: Mapping[str, Any] | None,
    methods: Sequence[str],
    title: str,
) -> None:
    """Three panels against a sweep parameter: improvement over random, total distance,
    makespan; one line per method (and per layout/fleet when `series` names the column)."""
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.6))
    methods = [m for m in methods if any(r["method"] == m for r in rows)]
    split = series["column"] if series else None
    values = series["values"] if series else [None]
    dashes = ["-", "--", ":", "-."]
    for si, sv in enumerate(values):
        sub = [r for r in rows if split is None or r[split] == sv]
        xs = sorted({r[x] for r in sub})
        for m in methods:
            color, name = _style(m)
            label = name if si == 0 else None
            pts = [[r for r in sub if r[x] == v] for v in xs]
            imp = [improvement_pct(p, m, "random", "distance_m") for p in pts]
            dist = [stats(r["distance_m"] for r in p if r["method"] == m)["mean"] for p in pts]
            mk = [stats(r["makespan_s"] for r in p if r["method"] == m)["mean"] for p in pts]
            ls = dashes[si % len(dashes)]
            if m != "random":
                axes[0].plot(xs, imp, ls, marker="o", color=color, label=label, ms=4)
            axes[1].plot(xs, dist, ls, marker="o", color=color, label=label, ms=4)
            axes[2].plot(xs, mk, ls, marker="o", color=color, label=label, ms=4)
    axes[0].set_ylabel("less total distance than random (%)")
    axes[0].axhline(17.5, color="k", lw=0.8, ls="--")
    axes[1].set_ylabel("total distance travelled (m)")
    axes[2].set_ylabel("time to map all (s)")
    for ax in axes:
        ax.set_xlabel(xlabel)
        ax.grid(alpha=0.3)
    _save_legend_below(fig, path, axes[1], title, max_columns=6, bottom=0.1)


def grouped_bars(
    rows: Sequence[Row],
    path: Path,
    groups: Sequence[tuple[str, Mapping[str, Any]]],
    methods: Sequence[str],
    metrics: Sequence[tuple[str, str, float]],
    title: str,
) -> None:
    """One panel per metric (column, label, scale); per group of rows (label, column filter)
    one cluster of bars, one bar per method (mean over draws, whisker = min..max)."""
    fig, axes = plt.subplots(1, len(metrics), figsize=(4.6 * len(metrics), 4.2))
    axes = np.atleast_1d(axes)
    width = 0.8 / max(len(methods), 1)
    for ax, (col, label, scale) in zip(axes, metrics, strict=True):
        for j, m in enumerate(methods):
            means, lo, hi = [], [], []
            for _, flt in groups:
                vals = [
                    r[col] / scale
                    for r in rows
                    if r["method"] == m and all(r[k] == v for k, v in flt.items())
                ]
                s = stats(vals)
                means.append(s["mean"])
                lo.append(max(0.0, s["mean"] - s["min"]))  # (NaN-safe: max keeps 0.0)
                hi.append(max(0.0, s["max"] - s["mean"]))
            xs = np.arange(len(groups)) + (j - (len(methods) - 1) / 2) * width
            color, name = _style(m)
            ax.bar(xs, means, width, color=color, label=name, yerr=[lo, hi], capsize=2, lw=0)
        ax.set_xticks(range(len(groups)), [g for g, _ in groups], fontsize=8)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, axis="y")
    _save_legend_below(fig, path, axes[0], title, max_columns=7, bottom=0.08)

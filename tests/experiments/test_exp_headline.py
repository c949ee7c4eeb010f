"""The results the READMEs quote are the ones the committed results give.

Every figure README.md and experiments/README.md quote about the paper run (10.7 %, 1.019, 2.21
and friends) must be the figure of the committed `docs/results/paper/summary.json` that
`experiments.paper` wrote, printed the way the README prints it. The full-stack figures are
checked the same way against their committed summary. A result that moves therefore fails here until the run
is redone and the READMEs say what it now gives (the pinned quick run in test_exp_cli.py is what
notices that the code moved a result).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from experiments import paper
from experiments.analysis import (
    PAPER_COST_RATIO,
    PAPER_IMPROVEMENT_PCT,
)

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "docs" / "results"

# The per-method table of experiments/README.md: its label for each method.
PAPER_LABELS = {
    "random": "random",
    "random_given_order": "random, given order",
    "greedy_nearest": "greedy nearest robot",
    "auction_sequential": "auction, sequential, insertion pricing (market default)",
    "auction_sequential_append": "auction, sequential, append pricing (ablation)",
    "auction_sequential_2nd_price": "auction, second price",
    "auction_all_at_once": "auction, all at once",
    "auction_all_at_once_award_order": "auction, all at once, award order",
    "auction_ssi": "auction, SSI (cheapest job first)",
    "optimal": "optimum (total distance)",
    "optimal_makespan": "optimum (makespan)",
}
FULLSTACK_LABELS = {
    "auction_sequential": "off chain: auction, sequential, insertion (market default)",
    "auction_sequential_append": "off chain: auction, sequential, append",
    "auction_all_at_once_award_order": "off chain: all at once, award order",
    "optimal": "off chain: optimum",
    "auction_fullstack": "full stack, sequential, robots drive at once",
    "auction_fullstack_parallel": "full stack, all jobs at once",
    "auction_fullstack_hold": "full stack, sequential, robots hold (`hold_rounds = 12`)",
}


def prose(path: Path) -> str:
    """A README as one line of text: no emphasis marks, every run of white space one space."""
    return re.sub(r"\s+", " ", path.read_text().replace("*", ""))


def pct(value: float) -> str:
    """A percentage as the tables print it ("0" for the baseline itself)."""
    return "0" if value == 0 else f"{value:.1f} %"


def ratio(value: float) -> str:
    return "1" if value == 1 else f"{value:.3f}"


@pytest.fixture(scope="module")
def summary() -> dict:
    """The committed summary.json (checked against the records below)."""
    return json.loads((RESULTS / "paper" / "summary.json").read_text())


def vs(summary: dict, method: str, baseline: str, column: str = "distance_m") -> float:
    """Improvement of one method over another from the summary's means: every method ran the
    same draws, so the ratio of means is the ratio of sums `analysis.improvement_pct` takes."""
    m = summary["methods"]
    return 100.0 * (1.0 - m[method][column] / m[baseline][column])


def auction_jobs(summary: dict) -> int:
    setup = summary["setup"]
    return setup["draws_per_k"] * sum(setup["k"])


def test_readme_headline_figures_are_the_summary(summary):
    s, by = summary, summary["methods"]
    f = s["contracted_to_real_cost_factors"]
    imp, given = s["improvement_vs_random_pct"], s["improvement_vs_random_given_order_pct"]
    text = prose(ROOT / "README.md")
    expected = [
        f"| auction's total distance below random allocation (random robots map nearest first) "
        f"| {imp:.1f} % | {PAPER_IMPROVEMENT_PCT} % |",
        f"| the same, random robots mapping in the SO's order | {given:.1f} % | |",
        f"| auction's planned total distance / exact optimum, k <= 7 (worst draw) "
        f"| {s['auction_to_optimal_ratio']:.3f} ({s['auction_to_optimal_ratio_worst_draw']:.3f}) | |",
        f"| contracted / real cost | {s['contracted_to_real_cost_ratio']:.2f} | {PAPER_COST_RATIO} |",
        f"{sum(m['runs'] for m in by.values())} records",
        f"met against one reading of the paper's baseline ({given:.1f} %), missed by "
        f"{PAPER_IMPROVEMENT_PCT - imp:.1f} points against the stronger one ({imp:.1f} %)",
        f"not even the exact optimum reaches {PAPER_IMPROVEMENT_PCT} % "
        f"({by['optimal']['improvement_vs_random_pct']:.1f} %)",
        f"Within 5 % of the optimum: met ({s['auction_to_optimal_ratio']:.3f})",
        "bidding as if appending to the queue gives "
        f"{by['auction_sequential_append']['ratio_to_optimal_planned']:.3f}",
        f"Contracted / real cost {s['contracted_to_real_cost_ratio']:.2f} splits into the "
        f"robots' 100 % margin (x{f['margin']:.3f}), the uncertainty buffer P_u "
        f"(x{f['uncertainty']:.3f}), the assumed {s['ed_assumed_j_per_m']:.0f} J/m against the "
        f"{s['ed_measured_j_per_m']:.1f} J/m the simulated motors used (x{f['energy_per_m']:.3f}) "
        f"and the plan against the drive (x{f['distance']:.3f})",
    ]
    for sentence in expected:
        assert sentence in text, sentence


def test_experiments_readme_figures_are_the_summary(summary):
    s, by = summary, summary["methods"]
    f = s["contracted_to_real_cost_factors"]
    draws, jobs = by[paper.AUCTION]["runs"], auction_jobs(s)
    per_k = [line[paper.AUCTION] for line in s["per_k"]]
    imp = s["improvement_vs_random_pct"]
    text = prose(ROOT / "experiments" / "README.md")
    expected = [
        f"{draws} draws (10 per k), {len(by)} methods, {sum(m['runs'] for m in by.values())} "
        f"records from {s['setup']['sim_runs']} distinct simulation runs",
        f"| `improvement_vs_random_pct`: auction's total distance below random, measured, all "
        f"{draws} draws | {imp:.1f} % (mean of per-draw improvements "
        f"{s['improvement_vs_random_mean_of_draws_pct']:.1f} %; planned "
        f"{s['improvement_vs_random_planned_pct']:.1f} %) | {PAPER_IMPROVEMENT_PCT} % |",
        f"| the same against random in the SO's order | "
        f"{s['improvement_vs_random_given_order_pct']:.1f} % | |",
        f"| `auction_to_optimal_ratio`: planned total distance / optimum, mean over draws, "
        f"k <= 7 | {s['auction_to_optimal_ratio']:.3f} (worst draw "
        f"{s['auction_to_optimal_ratio_worst_draw']:.3f}; "
        f"{s['auction_draws_within_5pct_of_optimum']} of {s['auction_draws_with_optimum']} "
        f"draws within 5 %; measured {s['auction_to_optimal_ratio_measured']:.3f}) | |",
        f"| `contracted_to_real_cost_ratio`: sum paid / sum real cost over the "
        f"{jobs} auction jobs | {s['contracted_to_real_cost_ratio']:.2f} "
        f"| {PAPER_COST_RATIO} |",
        "Per k the auction's improvement over random is "
        f"{per_k[0]['improvement_vs_random_pct']:.1f} % (k = 1), "
        + ", ".join(f"{p['improvement_vs_random_pct']:.1f}" for p in per_k[1:-1])
        + f" and {per_k[-1]['improvement_vs_random_pct']:.1f} % (k = 7); its ratio to the "
        "optimum "
        + ", ".join(f"{p['ratio_to_optimal_planned']['mean']:.3f}" for p in per_k[:-1])
        + f" and {per_k[-1]['ratio_to_optimal_planned']['mean']:.3f}",
        f"missed by {PAPER_IMPROVEMENT_PCT - imp:.1f} points against the nearest-first baseline "
        f"({imp:.1f} %), met against the baseline in the SO's order "
        f"({s['improvement_vs_random_given_order_pct']:.1f} %)",
        f"the exact optimum is {by['optimal']['improvement_vs_random_pct']:.1f} % better than "
        f"random ({vs(s, 'optimal', 'random', 'planned_distance_m'):.1f} % on "
        "the plan)",
        f"met ({s['auction_to_optimal_ratio']:.3f}). It was missed "
        f"({by['auction_sequential_append']['ratio_to_optimal_planned']:.3f})",
        f"(SSI, {by['auction_ssi']['ratio_to_optimal_planned']:.3f})",
        f"so it is {-by['optimal']['makespan_vs_random_pct']:.1f} % slower than random; the "
        f"auction is {by[paper.AUCTION]['makespan_vs_random_pct']:.0f} % faster; the makespan "
        f"optimum is {by['optimal_makespan']['makespan_vs_random_pct']:.0f} % faster for "
        f"{100 * (by['optimal_makespan']['ratio_to_optimal_planned'] - 1):.1f} % more distance",
        f"Contracted / real cost: {s['contracted_to_real_cost_ratio']:.2f} (paper "
        f"{PAPER_COST_RATIO}), pooled over the {jobs} auction jobs, "
        f"splits exactly into: margin x{f['margin']:.3f} (the robots' 100 % margin), "
        f"uncertainty buffer P_u x{f['uncertainty']:.3f}, E_d assumed / measured "
        f"x{f['energy_per_m']:.3f} (the cost model assumes {s['ed_assumed_j_per_m']:.0f} J/m, "
        f"the simulated motors used about {s['ed_measured_j_per_m']:.1f} J/m, turning "
        f"included), priced / driven distance x{f['distance']:.3f} (the drive followed the "
        f"plan to {100 * (s['driven_over_planned_distance'] - 1):.1f} %), lifespan "
        f"x{f['lifespan']:.3f} (dt << L, as the paper notes), pricing rule "
        f"x{f['pricing_rule']:.3f} (first price). Second price pays "
        f"{by['auction_sequential_2nd_price']['contracted_to_real']:.2f}x the real cost; the "
        f"all-at-once auction {by['auction_all_at_once']['contracted_to_real']:.2f}x",
    ]
    for method, label in PAPER_LABELS.items():
        m = by[method]
        vs_given = vs(s, method, "random_given_order")
        expected.append(
            f"| {label} | {pct(m['improvement_vs_random_pct'])} | {pct(vs_given)} | "
            f"{pct(m['makespan_vs_random_pct'])} | {ratio(m['ratio_to_optimal_planned'])}, "
            f"{ratio(m['ratio_to_optimal_planned_max'])} | {m['contracted_to_real']:.2f} |"
        )
    for sentence in expected:
        assert sentence in text, sentence


def test_fullstack_figures_are_its_committed_summary():
    full = json.loads((RESULTS / "fullstack" / "summary.json").read_text())["methods"]
    text = prose(ROOT / "experiments" / "README.md")
    for method, label in FULLSTACK_LABELS.items():
        m = full[method]
        row = (
            f"| {label} | {pct(m['improvement_vs_random_pct'])} | "
            f"{pct(m['makespan_vs_random_pct'])} | {ratio(m['ratio_to_optimal_planned'])}, "
            f"{ratio(m['ratio_to_optimal_planned_max'])} | {m['contracted_to_real']:.2f} |"
        )
        assert row in text, row
    held, at_once = full["auction_fullstack_hold"], full["auction_fullstack"]
    readme = prose(ROOT / "README.md")
    for sentence in (
        f"{held['improvement_vs_random_pct']:.1f} % less distance than random, "
        f"{held['ratio_to_optimal_planned']:.3f} of the optimum",
        f"only ever append: {at_once['improvement_vs_random_pct']:.1f} % and "
        f"{at_once['ratio_to_optimal_planned']:.3f}",
    ):
        assert sentence in readme, sentence

"""The protocol: draws, seeds, the CSV and the summary agree with each other."""

from __future__ import annotations

import json
import math

import pytest

from experiments.analysis import improvement_pct, read_rows
from experiments.cli import CSV_FIELDS, write_results
from experiments.layouts import grid_scenario, pick_cells
from experiments.paper import paper_summary
from experiments.problem import default_costs
from experiments.protocol import Progress, run_trials, subset_trials


def test_subsets_are_seeded_and_the_same_for_every_method(paper_scenario):
    costs = default_costs(["r1", "r2"])
    a = subset_trials("paper", paper_scenario, costs, [1, 3, 7], 4, seed=1)
    b = subset_trials("paper", paper_scenario, costs, [1, 3, 7], 4, seed=1)
    c = subset_trials("paper", paper_scenario, costs, [1, 3, 7], 4, seed=2)
    key = [(t.config, t.draw, t.problem.hexagons, t.problem.seed) for t in a]
    assert key == [(t.config, t.draw, t.problem.hexagons, t.problem.seed) for t in b]
    assert key != [(t.config, t.draw, t.problem.hexagons, t.problem.seed) for t in c]
    assert [len(t.problem.hexagons) for t in a] == [1] * 4 + [3] * 4 + [7] * 4
    assert all(len(set(t.problem.hexagons)) == len(t.problem.hexagons) for t in a)
    assert len({t.problem.seed for t in a}) == len(a)
    with pytest.raises(ValueError, match="k must be between 1 and 7"):
        subset_trials("paper", paper_scenario, costs, [8], 1, seed=1)


def test_layouts_compact_is_a_disk_and_sparse_spreads_out():
    import numpy as np

    compact = pick_cells(7, "compact", np.random.default_rng(0))
    sparse = pick_cells(7, "sparse", np.random.default_rng(0))
    assert len(set(compact)) == len(set(sparse)) == 7
    assert sparse != pick_cells(7, "sparse", np.random.default_rng(1))

    sc, _ = grid_scenario(7, 2, "compact")
    ss, _ = grid_scenario(7, 2, "sparse", layout_seed=0)
    span = [np.ptp(np.vstack([h.polygon for h in s.hexagons]), axis=0).max() for s in (sc, ss)]
    assert span[1] > 1.5 * span[0]
    sh, costs = grid_scenario(4, 4, "compact", "heterogeneous")
    assert [r.spec.max_speed_mps for r in sh.robots] == [0.22, 0.15, 0.22, 0.15]
    assert costs["r2"].params.margin == 0.5 and costs["r1"].params.margin == 1.0


def test_csv_and_summary_agree(tmp_path, open_paper_scenario):
    costs = default_costs(["r1", "r2"])
    trials = subset_trials("paper", open_paper_scenario, costs, [1, 2], 1, seed=4)
    methods = ["random", "auction_sequential", "optimal"]
    results = run_trials(trials, methods, workers=1, progress=Progress(None))
    rows = write_results(tmp_path, results)
    back = read_rows(tmp_path / "runs.csv")
    assert list(back[0]) == list(CSV_FIELDS)
    assert len(back) == len(trials) * len(methods) == len(rows)
    summary = paper_summary(back, methods)
    for key in (
        "improvement_vs_random_pct",
        "auction_to_optimal_ratio",
        "contracted_to_real_cost_ratio",
    ):
        assert math.isfinite(summary[key]), key
    auction = [r for r in back if r["method"] == "auction_sequential"]
    random_ = [r for r in back if r["method"] == "random"]
    assert summary["improvement_vs_random_pct"] == pytest.approx(
        100 * (1 - sum(r["distance_m"] for r in auction) / sum(r["distance_m"] for r in random_))
    )
    assert summary["improvement_vs_random_pct"] == pytest.approx(
        improvement_pct(rows, "auction_sequential", "random", "distance_m"), rel=1e-5
    )
    assert summary["contracted_to_real_cost_ratio"] == pytest.approx(
        sum(r["contracted_microalgo"] for r in auction)
        / sum(r["real_cost_microalgo"] for r in auction),
        rel=1e-6,
    )
    assert summary["auction_to_optimal_ratio"] >= 1.0
    log = [json.loads(line) for line in (tmp_path / "allocations.jsonl").read_text().splitlines()]
    assert len(log) == len(back)
    for entry in (e for e in log if e["method"] == "auction_sequential"):
        contracts = {c["hexagon"]: c for c in entry["contracts"]}
        for a in entry["auctions"]:
            cheapest = min(a["bids"], key=lambda b: (b[1], b[2]))
            assert a["winner"] == cheapest[0] == contracts[a["hexagon"]]["robot"]
            assert a["paid_microalgo"] == cheapest[1] == contracts[a["hexagon"]]["paid_microalgo"]

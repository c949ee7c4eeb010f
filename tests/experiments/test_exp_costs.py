"""The contracted / real cost ratio and its factors."""

from __future__ import annotations

import math

import pytest

from agents.cost import CostModel, CostParams
from experiments.allocation import Contract, JobOutcome
from experiments.costs import CostSums, cost_sums


def job(model: CostModel, robot: str, hexagon: str, planned_m: float, driven_m: float, ed: float):
    bid = model.price(planned_m)
    energy = driven_m * ed
    time_s = driven_m / 0.2
    contract = Contract(hexagon, robot, bid.price_microalgo, bid)
    return contract, JobOutcome(robot, hexagon, driven_m, time_s, energy, 1000.0, True)


def test_a_job_driven_as_planned_costs_margin_times_buffer():
    model = CostModel(CostParams())
    c, o = job(model, "r1", "h0", 40.0, 40.0, model.params.energy_j_per_m)
    sums = cost_sums([c], [o], {"r1": model})
    f = sums.factors()
    assert f["pricing_rule"] == 1.0
    assert f["margin"] == pytest.approx(2.0, rel=1e-6)
    assert f["uncertainty"] == pytest.approx(c.bid.uncertainty)
    assert f["distance"] == pytest.approx(1.0) and f["energy_per_m"] == pytest.approx(1.0)
    assert f["lifespan"] == pytest.approx(1.0, abs=1e-4)  # real cost is rounded per job
    # the agents README: a 40 m tour bids 2.07 times its real cost if it goes as planned
    assert sums.ratio == pytest.approx(2.07, abs=0.005)


def test_factors_multiply_to_the_ratio_and_pool_exactly():
    a = CostModel(CostParams())
    b = CostModel(CostParams(energy_j_per_m=32.0, speed_m_per_s=0.15, margin=0.5))
    jobs = [
        job(a, "r1", "h0", 30.0, 33.0, 45.0),
        job(a, "r1", "h1", 12.0, 11.5, 38.0),
        job(b, "r2", "h2", 25.0, 26.0, 30.0),
    ]
    costs = {"r1": a, "r2": b}
    sums = cost_sums([c for c, _ in jobs], [o for _, o in jobs], costs)
    assert math.prod(sums.factors().values()) == pytest.approx(sums.ratio, rel=1e-12)
    assert sums.factors()["distance"] < 1.0  # drove more than planned
    assert sums.factors()["energy_per_m"] < 1.0  # and used more energy per metre than assumed
    parts = [cost_sums([c], [o], costs) for c, o in jobs]
    pooled = parts[0] + parts[1] + parts[2]
    assert pooled.ratio == pytest.approx(sums.ratio, rel=1e-12)
    assert pooled.ratio == pytest.approx(
        sum(c.paid_microalgo for c, _ in jobs)
        / sum(costs[o.robot].real_cost(o.energy_j, o.time_s).cost_microalgo for _, o in jobs)
    )


def test_a_contract_without_an_outcome_is_an_error():
    model = CostModel()
    c, _ = job(model, "r1", "h0", 10.0, 10.0, 40.0)
    with pytest.raises(ValueError, match="no measured outcome for h0"):
        cost_sums([c], [], {"r1": model})
    assert math.isnan(CostSums().ratio)

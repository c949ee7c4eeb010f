"""Contracted price against the robots' real cost, and why they differ.

For each mapped hexagon the SO pays `paid` for a bid priced on the planned distance dD
(`agents.cost`: bid = ceil(dD * E_d * F_E * L_U * P_u * (1 + margin))), while the job really
cost the robot its measured energy * F_E * (1 + measured time / L). Summed over the jobs, the
ratio splits exactly into a product of factors (each a ratio of two partial sums, so the
product telescopes to paid / real):

    paid / real = pricing rule     sum paid / sum bid            (1 under first price)
                * margin           sum bid / sum C               (1 + margin, and rounding up)
                * uncertainty      sum C / sum(C / P_u)          (P_u, the odometry buffer)
                * lifespan         L_U planned / L_U measured    (~1: dt << L)
                * distance         planned dD / driven distance  (the plan vs the drive)
                * energy per m     E_d assumed / E_d measured    (the cost model vs the motors)
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields

from agents.cost import CostModel
from experiments.allocation import Contract, JobOutcome


@dataclass(frozen=True)
class CostSums:
    """Partial sums over jobs (microalgo) whose ratios are the factors; sums of runs add up, so
    factors pooled over many runs are exact too (`experiments.analysis` pools CSV columns)."""

    paid: float = 0.0  # what the SO pays
    bid: float = 0.0  # the winning bids
    cost: float = 0.0  # C = E * F_E * L_U * P_u, before the margin
    cost_no_buffer: float = 0.0  # C / P_u
    planned_energy: float = 0.0  # planned E * F_E
    driven_energy_assumed: float = 0.0  # driven distance * E_d assumed * F_E
    measured_energy: float = 0.0  # measured E * F_E
    real: float = 0.0  # measured E * F_E * L_U measured, rounded per job

    def __add__(self, other: CostSums) -> CostSums:
        return CostSums(*(getattr(self, f.name) + getattr(other, f.name) for f in fields(self)))

    @property
    def ratio(self) -> float:
        return _div(self.paid, self.real)

    def factors(self) -> dict[str, float]:
        """The six factors; their product is `ratio`."""
        return {
            "pricing_rule": _div(self.paid, self.bid),
            "margin": _div(self.bid, self.cost),
            "uncertainty": _div(self.cost, self.cost_no_buffer),
            "lifespan": _div(self.cost_no_buffer, self.planned_energy)
            * _div(self.measured_energy, self.real),
            "distance": _div(self.planned_energy, self.driven_energy_assumed),
            "energy_per_m": _div(self.driven_energy_assumed, self.measured_energy),
        }


def _div(a: float, b: float) -> float:
    return math.nan if b == 0 else a / b


def cost_sums(
    contracts: Sequence[Contract],
    outcomes: Sequence[JobOutcome],
    costs: Mapping[str, CostModel],
) -> CostSums:
    """The partial sums over these jobs (every contract needs its measured outcome)."""
    done = {(o.robot, o.hexagon): o for o in outcomes}
    total = CostSums()
    for c in contracts:
        o = done.get((c.robot, c.hexagon))
        if o is None:
            raise ValueError(f"no measured outcome for {c.hexagon} mapped by {c.robot}")
        model = costs[c.robot]
        fee = model.params.fee_microalgo_per_j
        b = c.bid
        ed_assumed = b.energy_j / b.distance_m if b.distance_m > 0 else model.params.energy_j_per_m
        total += CostSums(
            paid=c.paid_microalgo,
            bid=b.price_microalgo,
            cost=b.cost_microalgo,
            cost_no_buffer=b.cost_microalgo / b.uncertainty,
            planned_energy=b.energy_j * fee,
            driven_energy_assumed=o.distance_m * ed_assumed * fee,
            measured_energy=o.energy_j * fee,
            real=model.real_cost(o.energy_j, o.time_s).cost_microalgo,
        )
    return total

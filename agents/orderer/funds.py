"""Refuse an order the orderer's account cannot pay for, before anything is recorded or sent.

Without this, `orderer order` with an unfunded account (or a budget far beyond its balance)
exited 0 with "order placed" and then failed `create_job` on every step, forever. An order needs,
per job to have made, what `create_job` escrows (market.client.job_payment: the budget, the mint
reserve and the job box's deposit), the minimum balance of the map NFT it will hold, and the fees
of the orderer's own calls over the job's life; per map to buy, the price, the NFT's minimum
balance and the fees. Jobs of earlier orders that are not open yet are counted too.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from algokit_utils import AlgorandClient

from agents.cost import format_algo
from agents.errors import UserError
from agents.funds import spendable
from agents.make_or_buy import CellDecision, Decision
from market.client import ASSET_MBR, MIN_FEE, job_payment

# The orderer's own transactions over one job's life: create_job (payment and call), closing
# the auction, the NFT opt-in and accept with its inner transfers, settling losing bids.
FEES_PER_JOB = 10 * MIN_FEE
FEES_PER_PURCHASE = 4 * MIN_FEE  # opt-in, buy_map and its two inner transfers


@dataclass(frozen=True)
class OrderCost:
    jobs: int  # this order's jobs and earlier orders' jobs not open yet
    per_job: int
    purchases: int  # the listed maps bought now, all together

    @property
    def total(self) -> int:
        return self.jobs * self.per_job + self.purchases


def order_cost(
    decisions: Sequence[CellDecision],
    max_price: int,
    pending_jobs: int = 0,
    made: tuple[Decision, ...] = (Decision.MAKE,),
) -> OrderCost:
    """`made`: the decisions that open a job (with "order anyway", UNSERVED too)."""
    makes = sum(1 for d in decisions if d.decision in made)
    buys = sum(
        d.listing.price_microalgo + ASSET_MBR + FEES_PER_PURCHASE
        for d in decisions
        if d.decision is Decision.BUY and d.listing is not None
    )
    per_job = job_payment(max_price) + ASSET_MBR + FEES_PER_JOB
    return OrderCost(jobs=makes + pending_jobs, per_job=per_job, purchases=buys)


def check_order_funds(
    algorand: AlgorandClient,
    name: str,
    address: str,
    decisions: Sequence[CellDecision],
    max_price: int,
    pending_jobs: int = 0,
    made: tuple[Decision, ...] = (Decision.MAKE,),
) -> OrderCost:
    """The order's cost if the account can cover it; else UserError saying by how much not."""
    cost = order_cost(decisions, max_price, pending_jobs, made)
    have = spendable(algorand, address)
    if cost.total <= have:
        return cost
    parts = []
    if cost.jobs:
        earlier = f", {pending_jobs} of them from earlier orders" if pending_jobs else ""
        parts.append(
            f"{cost.jobs} job(s){earlier} x {format_algo(cost.per_job)} (max price "
            f"{format_algo(max_price)} escrowed, deposits and fees)"
        )
    if cost.purchases:
        parts.append(f"{format_algo(cost.purchases)} for the maps to buy")
    raise UserError(
        f"{name}'s account {address} cannot pay for this order: it has {format_algo(max(0, have))} to "
        f"spend, the order needs {format_algo(cost.total)} ({' + '.join(parts)}), "
        f"{format_algo(cost.total - have)} short; fund the account, order fewer cells or "
        "lower the max price"
    )

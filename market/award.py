"""The market's award rule, for planning and for the off-chain experiments.

The MappingMarket contract applies this rule on chain (`close_auction`); this is the same rule in
plain Python, so that the fast off-chain experiments allocate exactly as the market would, and an
orderer can predict what a set of revealed bids will award:

- only bids at most max_price count (a robot priced above it does not bid; a committed bid above
  it cannot be revealed, and so is unopened);
- a commitment left unopened (never revealed, or revealed wrongly) voids the auction: nobody wins;
- the lowest price wins; ties go to the earliest commitment;
- first price: the winner is paid its own price.

Second price (Vickrey: the second-lowest valid price, or max_price for a single bid) is kept here
for the experiments' ablation only. The market does not offer it: with public, sequential reveals
whoever holds several commitments (an orderer's shill accounts) can open just the one that sets
the second price after seeing the others, so the rule pays the orderer for shilling
(contracts/mapping_market/README.md, attack 5).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum


class PricingRule(IntEnum):
    FIRST_PRICE = 0
    SECOND_PRICE = 1


@dataclass(frozen=True)
class SealedBid:
    bidder: str
    price_microalgo: int
    commit_order: int  # position of the commitment on chain (earlier = smaller)


@dataclass(frozen=True)
class Award:
    winner: str
    winning_bid_microalgo: int
    paid_microalgo: int  # what the winner is paid under the pricing rule


def award(
    bids: Sequence[SealedBid],
    max_price_microalgo: int,
    rule: PricingRule = PricingRule.FIRST_PRICE,
    unopened: int = 0,
) -> Award | None:
    """Who wins and what they are paid, or None when the job expires: no valid bid, or
    `unopened` commitments that were never validly revealed (any one voids the auction)."""
    valid = [b for b in bids if 0 <= b.price_microalgo <= max_price_microalgo]
    if not valid or unopened > 0:
        return None
    ranked = sorted(valid, key=lambda b: (b.price_microalgo, b.commit_order))
    best = ranked[0]
    if rule is PricingRule.FIRST_PRICE:
        paid = best.price_microalgo
    else:
        paid = ranked[1].price_microalgo if len(ranked) > 1 else max_price_microalgo
    return Award(best.bidder, best.price_microalgo, paid)

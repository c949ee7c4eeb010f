"""The auction and settlement rules of the MappingMarket, restated as plain Python.

A test oracle written from the rules, not from the contract: given the bids, what each bidder does
in the reveal window, the pricing rule and how the job ends, it says who wins, what the winner is
paid, and how many microalgos each party is up or down once every bid and the job are settled.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

ASSET_MBR = 100_000
REGISTRY_BOX_MBR = 2_500 + 400 * (9 + 8)


class Reveal(Enum):
    VALID = "valid"  # reveals the committed price in the window
    NEVER = "never"
    WRONG_SALT = "wrong_salt"  # tries with the wrong salt, then gives up
    LATE = "late"  # tries after the reveal window


class Ending(Enum):
    ACCEPT = "accept"  # the winner delivers, the orderer accepts
    CLAIM = "claim"  # the winner delivers, the orderer is silent, the winner claims
    MISS = "miss"  # the winner never delivers, the orderer reclaims


@dataclass(frozen=True)
class Plan:
    price: int
    reveal: Reveal


@dataclass(frozen=True)
class Outcome:
    winner: int | None  # index into the plans
    price: int  # paid to the winner (0 if none)
    net: dict[str, int]  # "orderer" and "bidder<i>": received from the app minus paid into it
    app_keeps: int  # minimum balance of the minted NFT (and a new registry entry)


def revealed(plans: list[Plan], max_price: int) -> list[int]:
    """Bids that count: revealed in time with the committed price, not above max_price."""
    return [i for i, p in enumerate(plans) if p.reveal is Reveal.VALID and p.price <= max_price]


def award(plans: list[Plan], max_price: int, second_price: bool) -> tuple[int | None, int]:
    """Lowest price wins; ties go to the earliest commitment (the lower index)."""
    valid = revealed(plans, max_price)
    if not valid:
        return None, 0
    ranked = sorted(valid, key=lambda i: (plans[i].price, i))
    winner = ranked[0]
    if not second_price:
        return winner, plans[winner].price
    return winner, plans[ranked[1]].price if len(ranked) > 1 else max_price


def outcome(
    plans: list[Plan],
    max_price: int,
    second_price: bool,
    ending: Ending,
    bond: int,
    new_cell: bool,
) -> Outcome:
    winner, price = award(plans, max_price, second_price)
    valid = set(revealed(plans, max_price))
    net = {"orderer": 0} | {f"bidder{i}": 0 for i in range(len(plans))}
    for i in range(len(plans)):
        if i not in valid:  # an unrevealed bond goes to the orderer
            net[f"bidder{i}"] -= bond
            net["orderer"] += bond
    app_keeps = 0
    if winner is not None:
        if ending is Ending.MISS:
            net[f"bidder{winner}"] -= bond
            net["orderer"] += bond
        else:
            app_keeps = ASSET_MBR + (REGISTRY_BOX_MBR if new_cell else 0)
            net[f"bidder{winner}"] += price
            net["orderer"] -= price + app_keeps
    return Outcome(winner, price if winner is not None else 0, net, app_keeps)

"""The auction and settlement rules of the MappingMarket, restated as plain Python.

A test oracle written from the rules, not from the contract: given the bids, what each bidder does
in the reveal window, how the job ends and the cell's current map, it says who wins, what the
winner is paid, how many microalgos each party is up or down once every bid and the job are
settled, what is burned, and whether the job's map becomes the cell's registry entry.

The rules: first price only; a commitment not validly opened (never revealed, revealed wrongly or
late, or for more than max_price) voids the auction; the lowest price wins, ties to the earliest
commitment; an unopened bid's bond and a late winner's bond are burned, never paid to anyone; a
paid map replaces the cell's entry only if it is no worse on coverage and on resolution.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

ASSET_MBR = 100_000
REGISTRY_BOX_MBR = 2_500 + 400 * (9 + 32)  # b"c" + cell id -> MapRecord, four uint64s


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
class Figures:
    """What a delivered map declares."""

    coverage: int
    resolution_mm: int


@dataclass(frozen=True)
class Outcome:
    winner: int | None  # index into the plans
    price: int  # paid to the winner (0 if none)
    net: dict[str, int]  # "orderer" and "bidder<i>": received from the app minus paid into it
    burned: int  # bonds lost, kept in the app for good
    app_keeps: int  # minimum balance of the minted NFT (and a new registry entry)
    recorded: bool  # the job's map became the cell's registry entry


def opened(plan: Plan, max_price: int) -> bool:
    """Whether a commitment was validly opened: revealed in time, as committed, within budget."""
    return plan.reveal is Reveal.VALID and plan.price <= max_price


def leader(plans: list[Plan], revealed: list[int]) -> int | None:
    """The lowest of the bids revealed so far (in any order), ties to the earliest commitment:
    whom the job names as its winner-to-be after those reveals."""
    return min(revealed, key=lambda i: (plans[i].price, i), default=None)


def award(plans: list[Plan], max_price: int) -> tuple[int | None, int]:
    """Lowest price wins at its own price; ties go to the earliest commitment (the lower
    index). Nobody wins when there is no bid or any commitment was left unopened."""
    if not plans or not all(opened(p, max_price) for p in plans):
        return None, 0
    winner = min(range(len(plans)), key=lambda i: (plans[i].price, i))
    return winner, plans[winner].price


def no_worse(new: Figures, current: Figures) -> bool:
    return new.coverage >= current.coverage and new.resolution_mm <= current.resolution_mm


def outcome(
    plans: list[Plan],
    max_price: int,
    ending: Ending,
    bond: int,
    current: Figures | None,
    delivered: Figures,
) -> Outcome:
    """`current` is the cell's registry entry before the job (None: the cell has none)."""
    winner, price = award(plans, max_price)
    net = {"orderer": 0} | {f"bidder{i}": 0 for i in range(len(plans))}
    burned = 0
    for i, plan in enumerate(plans):
        if not opened(plan, max_price):
            net[f"bidder{i}"] -= bond
            burned += bond
    app_keeps = 0
    recorded = False
    if winner is not None:
        if ending is Ending.MISS:
            net[f"bidder{winner}"] -= bond
            burned += bond
        else:
            recorded = current is None or no_worse(delivered, current)
            app_keeps = ASSET_MBR + (REGISTRY_BOX_MBR if current is None else 0)
            net[f"bidder{winner}"] += price
            net["orderer"] -= price + app_keeps
    return Outcome(winner, price, net, burned, app_keeps, recorded)

"""What both agents do the same way: say a chain error in one line, and remember the market's
recent winning prices (the evidence a robot asks by and an orderer decides make-or-buy by)."""

from __future__ import annotations

from collections.abc import Iterable

from market.client import MarketEvent

# How many of the market's latest winning prices an agent keeps.
RECENT_PRICES = 50


def short_error(exc: BaseException) -> str:
    """One line of an exception (algod and algokit errors can span many): the AVM's own line
    when there is one, else the first; at most 300 characters."""
    lines = str(exc).strip().splitlines()
    line = lines[0] if lines else type(exc).__name__
    for candidate in lines:
        if "logic eval error" in candidate or "assert failed" in candidate:
            line = candidate
            break
    return line[:300]


def learn_award_prices(prices: list[int], events: Iterable[MarketEvent]) -> list[int]:
    """`prices` with the winning prices of the Awarded events among `events` added, the last
    RECENT_PRICES of them."""
    prices = prices + [int(e.args["price"]) for e in events if e.name == "Awarded"]
    return prices[-RECENT_PRICES:]


def median_price(prices: list[int]) -> int | None:
    return sorted(prices)[len(prices) // 2] if prices else None

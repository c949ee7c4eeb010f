"""A write sent without waiting for its block (`Market.submit`), followed from the next reads.

An agent with many writes due in one round sends them all into that round, instead of one a
round behind each confirmation. The record of a step (a robot's job entry, an orderer's job)
keeps the transaction id and a round until which it waits for the write to show on chain;
past that round it asks the node, and sends again only when the node refused or forgot it.
Both are in the ledger, so a restart neither sends twice nor waits for a write that is lost.
"""

from __future__ import annotations

from typing import Any, Protocol

# A write sent is looked after again this many rounds later: sent again if the node refused
# or forgot it, else waited for (as a send that waits for its block gives up after 5).
IN_FLIGHT_ROUNDS = 5


class SentWrite(Protocol):
    in_flight_tx: str  # "" when nothing of this step is in flight
    in_flight_until: int


def mark_sent(record: SentWrite, submitted: Any, current: int) -> None:
    """`submitted` (a `Submitted`) went out in round `current`: wait for it a few rounds."""
    record.in_flight_tx = submitted.tx_ids[0]
    record.in_flight_until = current + IN_FLIGHT_ROUNDS


def clear_sent(record: SentWrite) -> bool:
    """The step's effect is on chain: forget the send; whether one of ours was in flight."""
    was_sent = bool(record.in_flight_tx)
    record.in_flight_tx, record.in_flight_until = "", 0
    return was_sent


def may_still_land(market: Any, record: SentWrite, current: int) -> tuple[bool, str]:
    """Whether the last send of this step may still land: yes until `in_flight_until`, and
    after that for as long as the node holds it unrefused. If not: why (the node's pool error,
    or that it does not know the transaction), and the record is cleared for a new send."""
    if not record.in_flight_tx:
        return False, ""
    if current <= record.in_flight_until:
        return True, ""
    pending, why = market.in_flight(record.in_flight_tx)
    if pending:
        record.in_flight_until = current + IN_FLIGHT_ROUNDS
        return True, ""
    record.in_flight_tx = ""
    return False, why

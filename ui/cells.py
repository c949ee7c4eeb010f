"""The state of each cell on the map, derived from the market's history and the orderer's queue.

One state per cell, the most pressing first: a job's auction or delivery in progress, then a
map for sale, then a map that exists, then a cell queued in an order (sequential orders open their
jobs one after another), else unmapped. The legend and the colours live in the front end; this
module only says which state and why.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from ui.history import (
    ACTIVE,
    AWARDED,
    CLOSING,
    COMMIT,
    DELIVERED,
    EXPIRED,
    PAID,
    RECLAIMED,
    REVEAL,
    MarketHistory,
)

UNMAPPED, LISTED, QUEUED, ACCEPTED_MAP = "unmapped", "listed", "queued", "accepted"
JOB_OPEN = "open"  # the auction's windows are over; it waits to be closed

# Every state the map can show, in legend order, with its label.
STATES: dict[str, str] = {
    UNMAPPED: "unmapped",
    LISTED: "map listed for sale",
    QUEUED: "ordered, job not open yet",
    COMMIT: "job open: sealed bids (commit)",
    REVEAL: "job open: bids revealed (reveal)",
    JOB_OPEN: "job open: auction closing",
    AWARDED: "awarded, being mapped",
    DELIVERED: "delivered, awaiting acceptance",
    ACCEPTED_MAP: "accepted: map NFT exists",
}


@dataclass(frozen=True)
class CellState:
    cell_id: int
    state: str
    job_id: int | None = None
    asset: int | None = None  # the cell's newest map NFT
    listing_price: int | None = None  # the cheapest listing
    note: str = ""

    def to_json(self) -> dict:
        return {
            "state": self.state,
            "label": STATES[self.state],
            "job_id": self.job_id,
            "asset": self.asset,
            "listing_price": self.listing_price,
            "note": self.note,
        }


def cell_state(
    history: MarketHistory, cell_id: int, last_round: int, queued: bool = False
) -> CellState:
    job = history.latest_job_of_cell(cell_id)
    maps = history.maps_of_cell(cell_id)
    newest_map = maps[-1].asset_id if maps else None
    listings = history.listings_of_cell(cell_id)
    cheapest = listings[0].price if listings else None
    if job is not None and job.outcome in ACTIVE:
        phase = job.phase(last_round)
        state = {
            COMMIT: COMMIT,
            REVEAL: REVEAL,
            CLOSING: JOB_OPEN,
            AWARDED: AWARDED,
            DELIVERED: DELIVERED,
            PAID: DELIVERED,
        }[phase]
        note = "the winner claimed payment; the NFT waits for the orderer" if phase == PAID else ""
        return CellState(cell_id, state, job.job_id, newest_map, cheapest, note)
    note = ""
    if job is not None and job.outcome in (EXPIRED, RECLAIMED):
        note = f"job {job.job_id} ended without a map ({job.outcome})"
    if listings:
        return CellState(cell_id, LISTED, None, newest_map, cheapest, note)
    if newest_map is not None:
        return CellState(cell_id, ACCEPTED_MAP, maps[-1].job_id, newest_map, None, note)
    if queued:
        return CellState(cell_id, QUEUED, None, None, None, note)
    return CellState(cell_id, UNMAPPED, None, None, None, note)


def cell_states(
    history: MarketHistory, last_round: int, queued: Iterable[int] = ()
) -> Mapping[int, CellState]:
    """The state of every cell the market or the orderer's queue mentions (others: unmapped)."""
    waiting = set(queued)
    cells = history.cells() | waiting | {ls.cell_id for ls in history.listings.values()}
    return {c: cell_state(history, c, last_round, c in waiting) for c in sorted(cells)}

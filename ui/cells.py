"""The state of each cell on the map, derived from the market's history and the orderer's queue.

One state per cell, the most pressing first: a job's auction or delivery in progress, then a
map for sale, then a map that exists, then a cell queued in an order (sequential orders open their
jobs one after another), else unmapped. The legend and the colours live in the front end; this
module only says which state and why.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from enum import StrEnum

from ui.history import AuctionPhase, MarketHistory, Outcome


class MapState(StrEnum):
    """Every state the map can show, in legend order (labels in STATES)."""

    UNMAPPED = "unmapped"
    LISTED = "listed"
    QUEUED = "queued"
    COMMIT = "commit"
    REVEAL = "reveal"
    JOB_OPEN = "open"  # the auction's windows are over; it waits to be closed
    AWARDED = "awarded"
    DELIVERED = "delivered"
    ACCEPTED = "accepted"


STATES: dict[str, str] = {
    MapState.UNMAPPED: "unmapped",
    MapState.LISTED: "map listed for sale",
    MapState.QUEUED: "ordered, job not open yet",
    MapState.COMMIT: "job open: sealed bids (commit)",
    MapState.REVEAL: "job open: bids revealed (reveal)",
    MapState.JOB_OPEN: "job open: auction closing",
    MapState.AWARDED: "awarded, being mapped",
    MapState.DELIVERED: "delivered, awaiting acceptance",
    MapState.ACCEPTED: "accepted: map NFT exists",
}


@dataclass(frozen=True)
class CellState:
    cell_id: int
    state: MapState
    job_id: int | None = None
    asset: int | None = None  # the cell's newest map NFT
    listing_price: int | None = None  # the cheapest listing
    note: str = ""
    job_price: int | None = None  # the winning bid once awarded, else the job's budget
    job_price_of: str = ""  # "winning bid" or "budget"
    disputed: bool = False  # a delivery rejected, its dispute not resolved

    def to_json(self) -> dict:
        return {
            "state": self.state,
            "label": STATES[self.state],
            "job_id": self.job_id,
            "asset": self.asset,
            "listing_price": self.listing_price,
            "note": self.note,
            "job_price": self.job_price,
            "job_price_of": self.job_price_of,
            "disputed": self.disputed,
        }


def cell_state(
    history: MarketHistory, cell_id: int, last_round: int, queued: bool = False
) -> CellState:
    job = history.latest_job_of_cell(cell_id)
    maps = history.maps_of_cell(cell_id)
    newest_map = maps[-1].asset_id if maps else None
    listings = history.listings_of_cell(cell_id)
    cheapest = listings[0].price if listings else None
    if job is not None and job.outcome.active:
        phase = job.phase(last_round)
        state = {
            AuctionPhase.COMMIT: MapState.COMMIT,
            AuctionPhase.REVEAL: MapState.REVEAL,
            AuctionPhase.CLOSING: MapState.JOB_OPEN,
            Outcome.AWARDED: MapState.AWARDED,
            Outcome.DELIVERED: MapState.DELIVERED,
            Outcome.PAID: MapState.DELIVERED,
            Outcome.DISPUTED: MapState.DELIVERED,  # the map's legend marks the dispute
            Outcome.FOUND_GOOD: MapState.DELIVERED,
        }[phase]
        paid = phase == Outcome.PAID
        note = "the winner claimed payment; the NFT waits for the orderer" if paid else ""
        disputed = phase == Outcome.DISPUTED
        if disputed:
            note = "delivery rejected: in dispute"
        elif phase == Outcome.FOUND_GOOD:
            note = "the dispute found the map good: the NFT waits for the orderer"
        price, of = (job.price, "winning bid") if job.price else (job.max_price, "budget")
        return CellState(
            cell_id, state, job.job_id, newest_map, cheapest, note, price, of, disputed
        )
    note = ""
    if job is not None and job.outcome in (Outcome.EXPIRED, Outcome.RECLAIMED, Outcome.REFUNDED):
        note = f"job {job.job_id} ended without a map ({job.outcome})"
    if listings:
        return CellState(cell_id, MapState.LISTED, None, newest_map, cheapest, note)
    if newest_map is not None:
        made = history.jobs.get(maps[-1].job_id) if maps[-1].job_id else None
        price = made.price if made is not None and made.price else None
        return CellState(
            cell_id, MapState.ACCEPTED, maps[-1].job_id, newest_map, None, note,
            price, "winning bid" if price else "",
        )  # fmt: skip
    if queued:
        return CellState(cell_id, MapState.QUEUED, None, None, None, note)
    return CellState(cell_id, MapState.UNMAPPED, None, None, None, note)


def cell_states(
    history: MarketHistory, last_round: int, queued: Iterable[int] = ()
) -> Mapping[int, CellState]:
    """The state of every cell the market or the orderer's queue mentions (others: unmapped)."""
    waiting = set(queued)
    cells = history.cells() | waiting | {ls.cell_id for ls in history.listings.values()}
    return {c: cell_state(history, c, last_round, c in waiting) for c in sorted(cells)}

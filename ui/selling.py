"""Selling in the dashboard: the orderer's own maps, and List, Change price and Delist.

The same market calls as `orderer sell` and `orderer delist`, checked the same way (the NFT held,
or listed by us). They touch only the chain, never the orderer's state file, so the dashboard and
the CLI can both sell without sharing a writer; the agent's lock keeps the dashboard's own calls
one at a time. A price change is a delist and a new listing (the contract has no repricing
call): between the two the map is back with the orderer, so nobody can buy it at either price.
"""

from __future__ import annotations

from typing import Any, Protocol

from agents.market_view import fetch_map, held_assets
from market.client import MIN_LISTING_PRICE


class Dashboard(Protocol):
    """What selling needs of the dashboard (ui.dashboard.Dashboard), named here so that the
    dashboard imports this module and not the other way round."""

    agent: Any  # the orderer agent: its account and state
    algorand: Any
    lock: Any  # one thread at a time in the agent
    market: Any
    store: Any

    def note(self, text: str) -> None: ...


MICRO = 1_000_000


class SellError(Exception):
    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status


def listings(dash: Dashboard) -> dict[int, tuple[int, Any]]:
    """Our listings on chain, asset -> (cell, listing), read from the listing boxes (the history may lag)."""
    me = dash.agent.address
    out = {}
    for cell in sorted(dash.market.listed_cells()):
        for asset_id, listing in dash.market.listings_for_cell(cell).items():
            if str(listing.seller) == me:
                out[int(asset_id)] = (cell, listing)
    return out


def my_maps(dash: Dashboard) -> list[dict[str, Any]]:
    """Every map NFT of this market the orderer holds or has listed, newest first."""
    held = {a for a, n in held_assets(dash.algorand, dash.agent.address).items() if n >= 1}
    listed = listings(dash)
    out = []
    for asset_id in sorted(held | set(listed), reverse=True):
        info = fetch_map(dash.algorand, dash.market, dash.store, asset_id)
        if info is None:
            continue  # another asset the account holds
        listing = listed[asset_id][1] if asset_id in listed else None
        q = info.metadata.quality if info.metadata else None
        out.append(
            {
                "asset_id": asset_id,
                "cell_id": info.cell_id,
                "state": "listed" if listing else "held",
                "price_microalgo": int(listing.price) if listing else None,
                "expires_round": int(listing.expires_round) if listing else None,
                "ok": info.ok,
                "coverage_permille": q.coverage_permille if q else None,
                "resolution_m": q.resolution_m if q else None,
                "preview": f"/api/maps/{asset_id}/preview.png",
            }
        )
    return out


def _price(price_algo: float) -> int:
    price = round(price_algo * MICRO)
    if price < MIN_LISTING_PRICE:
        raise SellError(400, f"a listing asks at least {MIN_LISTING_PRICE / MICRO:g} ALGO")
    return price


def list_map(dash: Dashboard, asset_id: int, price_algo: float) -> dict[str, Any]:
    price = _price(price_algo)
    with dash.lock:
        if asset_id in listings(dash):
            raise SellError(409, f"NFT {asset_id} is already listed: change its price instead")
        if held_assets(dash.algorand, dash.agent.address).get(asset_id, 0) < 1:
            raise SellError(404, f"{dash.agent.config.name} holds no map NFT {asset_id}")
        if fetch_map(dash.algorand, dash.market, dash.store, asset_id) is None:
            raise SellError(404, f"asset {asset_id} is not a map NFT of this market")
        dash.market.list_map(dash.agent.address, asset_id, price=price)
        dash.note(f"NFT {asset_id} listed for {price / MICRO:g} ALGO")
    return {"asset_id": asset_id, "state": "listed", "price_microalgo": price,
            "tx_id": _tx(dash, asset_id, "list")}  # fmt: skip


def delist_map(dash: Dashboard, asset_id: int) -> dict[str, Any]:
    with dash.lock:
        if asset_id not in listings(dash):
            raise SellError(409, f"NFT {asset_id} is not listed by {dash.agent.config.name}")
        dash.market.delist_map(dash.agent.address, asset_id)
        dash.note(f"NFT {asset_id} delisted: back with {dash.agent.config.name}")
    return {"asset_id": asset_id, "state": "held", "price_microalgo": None,
            "tx_id": _tx(dash, asset_id, "delist")}  # fmt: skip


def change_price(dash: Dashboard, asset_id: int, price_algo: float) -> dict[str, Any]:
    price = _price(price_algo)
    with dash.lock:
        cell_listing = listings(dash).get(asset_id)
        if cell_listing is None:
            raise SellError(409, f"NFT {asset_id} is not listed by {dash.agent.config.name}")
        if int(cell_listing[1].price) == price:
            raise SellError(409, f"NFT {asset_id} is already listed at {price / MICRO:g} ALGO")
        dash.market.delist_map(dash.agent.address, asset_id)
        dash.market.list_map(dash.agent.address, asset_id, price=price)
        dash.note(f"NFT {asset_id}: price changed to {price / MICRO:g} ALGO")
    return {"asset_id": asset_id, "state": "listed", "price_microalgo": price,
            "tx_id": _tx(dash, asset_id, "list")}  # fmt: skip


def _tx(dash: Dashboard, asset_id: int, action: str) -> str:
    """The id of the call just sent for the NFT ("" when the agent keeps no book)."""
    book = getattr(dash.agent, "txbook", None)
    return book.of_asset(asset_id).get(action, "") if book is not None else ""

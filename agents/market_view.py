"""Reading the market's maps from the chain and the content store: what exists, who holds it,
what is for sale, and whether an NFT really is the map its metadata says.

Everything here is derived from the chain (asset parameters, boxes, events) plus content fetched
by CID and verified; the orderer agent and the web UI both read the market through it.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

from algokit_utils import AlgorandClient
from algosdk.error import AlgodHTTPError

from agents.make_or_buy import ListingOffer, OwnedMap
from agents.reputation import from_reputation_box
from market.client import Market, cell_of_asset_name
from market.content import ContentStore, ContentStoreError
from market.metadata import (
    HexMapMetadata,
    check_arc19_asset,
    resolve_arc19,
)


@dataclass(frozen=True)
class MapInfo:
    """A map NFT of the market, checked against its content."""

    asset_id: int
    cell_id: int
    params: dict
    metadata: HexMapMetadata | None
    problems: tuple[str, ...]

    @property
    def ok(self) -> bool:
        return self.metadata is not None and not self.problems


def asset_params(algorand: AlgorandClient, asset_id: int) -> dict | None:
    try:
        return algorand.client.algod.asset_info(asset_id)["params"]
    except AlgodHTTPError as exc:
        if exc.code == 404:
            return None
        raise


def fetch_map(
    algorand: AlgorandClient, market: Market, store: ContentStore, asset_id: int
) -> MapInfo | None:
    """The NFT's metadata, fetched by the CID its ARC-19 reserve names and verified: None if the
    asset is not a map NFT of this market."""
    params = asset_params(algorand, asset_id)
    if params is None or params.get("creator") != market.address:
        return None
    cell = cell_of_asset_name(params.get("name", ""))
    if cell is None:
        return None
    try:
        cid = resolve_arc19(params.get("url", ""), params.get("reserve", ""))
        data = store.get(cid)
    except (ValueError, ContentStoreError) as exc:
        return MapInfo(asset_id, cell, params, None, (f"metadata not available: {exc}",))
    check = check_arc19_asset(params, data)
    problems = list(check.problems)
    if check.metadata is not None and check.metadata.cell_id != cell:
        problems.append(f"metadata names cell {check.metadata.cell_id}, the NFT cell {cell}")
    return MapInfo(asset_id, cell, params, check.metadata, tuple(problems))


def verify_map_content(store: ContentStore, info: MapInfo, content_hash: bytes | None) -> list[str]:
    """Fetch the map itself (the PGM) by CID; check it against the hash recorded on chain."""
    if info.metadata is None:
        return ["no metadata"]
    try:
        pgm = store.get(info.metadata.files.pgm)
    except ContentStoreError as exc:
        return [f"map file not available: {exc}"]
    problems = []
    digest = hashlib.sha256(pgm).digest()
    if digest.hex() != info.metadata.files.pgm_sha256:
        problems.append("the PGM does not match the metadata's content hash")
    if content_hash is not None and digest != bytes(content_hash):
        problems.append("the PGM does not match the content hash delivered on chain")
    return problems


def held_assets(algorand: AlgorandClient, address: str) -> dict[int, int]:
    """Asset id -> amount held by an account."""
    info = algorand.client.algod.account_info(address)
    return {int(a["asset-id"]): int(a["amount"]) for a in info.get("assets", []) or []}


def owned_maps(
    algorand: AlgorandClient, market: Market, store: ContentStore, address: str
) -> list[OwnedMap]:
    """Map NFTs of this market that `address` holds, with their quality from the metadata."""
    owned = []
    for asset_id, amount in held_assets(algorand, address).items():
        if amount < 1:
            continue
        info = fetch_map(algorand, market, store, asset_id)
        if info is None or info.metadata is None:
            continue
        q = info.metadata.quality
        owned.append(OwnedMap(info.cell_id, asset_id, q.resolution_m, q.coverage_permille))
    return owned


def listings_for_cell(
    algorand: AlgorandClient, market: Market, store: ContentStore, cell_id: int
) -> list[ListingOffer]:
    """Maps of the cell listed for sale whose content checks out (others are not offered)."""
    offers = []
    for asset_id, listing in sorted(market.listings_for_cell(cell_id).items()):
        info = fetch_map(algorand, market, store, asset_id)
        if info is None or not info.ok:
            continue
        q = info.metadata.quality
        offers.append(
            ListingOffer(
                cell_id=cell_id,
                listing_id=asset_id,
                asset_id=asset_id,
                seller=str(listing.seller),
                price_microalgo=int(listing.price),
                resolution_m=q.resolution_m,
                coverage_permille=q.coverage_permille,
                seller_score=seller_score(market, str(listing.seller)),
            )
        )
    return offers


def seller_score(market: Market, seller: str) -> float:
    """The seller's provider score from its reputation box (agents.reputation)."""
    return from_reputation_box(market.reputation(seller)).score

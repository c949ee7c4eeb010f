"""The ARC-4 structs of the MappingMarket: stored records (ARC-56 structs) and ARC-28 events.

Every record is a fixed-size ARC-4 struct (except `Provider`, whose name varies), so a box's
size, and therefore its minimum balance, is known before it is created.
"""

from typing import Literal

from algopy import arc4

Hash32 = arc4.StaticArray[arc4.Byte, Literal[32]]


class Grid(arc4.Struct):
    """The Goldberg polyhedron GP(m, n) over a sphere of `radius_m` metres that numbers cells."""

    m: arc4.UInt64
    n: arc4.UInt64
    radius_m: arc4.UInt64


class Detail(arc4.Struct):
    """What the delivered map must reach: map-cell size at most `resolution_mm` millimetres,
    at least `min_coverage` per mille of the hexagon observed."""

    resolution_mm: arc4.UInt64
    min_coverage: arc4.UInt64


class JobRequest(arc4.Struct):
    """One job: map one hexagon (the paper's "Job Request"), kept in box ``j`` + job id.

    Rounds are absolute: commits while round <= commit_end, reveals while
    commit_end < round <= reveal_end, delivery while round <= delivery_end, acceptance while
    round <= accept_end (set at delivery). `escrow` is what the app holds for the job besides the
    job box's own minimum balance and the bid bonds.
    """

    orderer: arc4.Address
    cell_id: arc4.UInt64
    grid: Grid
    detail: Detail
    max_price: arc4.UInt64
    pricing: arc4.UInt8  # 0 first-price, 1 second-price (Vickrey)
    status: arc4.UInt8  # see contract.py: OPEN, AWARDED, DELIVERED, PAID, EXPIRED, SETTLED
    created_round: arc4.UInt64
    commit_end: arc4.UInt64
    reveal_end: arc4.UInt64
    delivery_end: arc4.UInt64
    accept_rounds: arc4.UInt64
    accept_end: arc4.UInt64
    escrow: arc4.UInt64
    bids: arc4.UInt64  # commitments received (the next bid's sequence number)
    open_bids: arc4.UInt64  # bid boxes not yet settled
    reveals: arc4.UInt64  # valid reveals
    winner: arc4.Address  # the lowest revealed bid so far; the winner once awarded
    best_price: arc4.UInt64
    best_seq: arc4.UInt64
    second_price: arc4.UInt64  # second-lowest revealed price, max_price while there is none
    price: arc4.UInt64  # what the winner is paid, set by close_auction
    asset: arc4.UInt64  # the map NFT, set by deliver
    content_hash: Hash32
    coverage: arc4.UInt64
    resolution_mm: arc4.UInt64


class BidKey(arc4.Struct):
    job_id: arc4.UInt64
    bidder: arc4.Address


class Bid(arc4.Struct):
    """A sealed bid, kept in box ``b`` + job id + bidder; `seq` orders commitments in time."""

    commitment: Hash32
    seq: arc4.UInt64
    revealed: arc4.Bool
    price: arc4.UInt64


class Provider(arc4.Struct):
    """A registered robot account, kept in box ``p`` + address."""

    name: arc4.String
    registered_round: arc4.UInt64


class ListingKey(arc4.Struct):
    """Listings are keyed cell first, so the box names alone find every listing of a cell."""

    cell_id: arc4.UInt64
    asset: arc4.UInt64


class Listing(arc4.Struct):
    seller: arc4.Address
    price: arc4.UInt64


# ARC-28 events: enough for an agent to follow the whole market from the chain alone.


class ProviderRegistered(arc4.Struct):
    provider: arc4.Address
    name: arc4.String


class JobCreated(arc4.Struct):
    job_id: arc4.UInt64
    orderer: arc4.Address
    cell_id: arc4.UInt64
    max_price: arc4.UInt64
    pricing: arc4.UInt8
    commit_end: arc4.UInt64
    reveal_end: arc4.UInt64
    delivery_end: arc4.UInt64


class BidCommitted(arc4.Struct):
    job_id: arc4.UInt64
    bidder: arc4.Address
    seq: arc4.UInt64


class BidRevealed(arc4.Struct):
    job_id: arc4.UInt64
    bidder: arc4.Address
    price: arc4.UInt64


class Awarded(arc4.Struct):
    job_id: arc4.UInt64
    winner: arc4.Address
    price: arc4.UInt64


class Expired(arc4.Struct):
    job_id: arc4.UInt64
    orderer: arc4.Address  # who may now reclaim the escrow


class Delivered(arc4.Struct):
    job_id: arc4.UInt64
    winner: arc4.Address
    asset: arc4.UInt64
    cell_id: arc4.UInt64
    cid_digest: Hash32
    content_hash: Hash32
    coverage: arc4.UInt64
    resolution_mm: arc4.UInt64


class Paid(arc4.Struct):
    job_id: arc4.UInt64
    winner: arc4.Address
    amount: arc4.UInt64  # price plus the returned bond


class Accepted(arc4.Struct):
    job_id: arc4.UInt64
    orderer: arc4.Address
    asset: arc4.UInt64


class Reclaimed(arc4.Struct):
    job_id: arc4.UInt64
    orderer: arc4.Address
    amount: arc4.UInt64  # escrow plus any forfeited winner's bond


class BidSettled(arc4.Struct):
    job_id: arc4.UInt64
    bidder: arc4.Address
    refunded: arc4.UInt64  # bond returned to the bidder
    forfeited: arc4.UInt64  # bond paid to the orderer (the bid was never revealed)


class Published(arc4.Struct):
    """A provider's own survey minted as a map NFT (and listed in the same call)."""

    asset: arc4.UInt64
    cell_id: arc4.UInt64
    publisher: arc4.Address
    cid_digest: Hash32
    content_hash: Hash32
    coverage: arc4.UInt64
    resolution_mm: arc4.UInt64


class Listed(arc4.Struct):
    asset: arc4.UInt64
    cell_id: arc4.UInt64
    seller: arc4.Address
    price: arc4.UInt64


class Sold(arc4.Struct):
    asset: arc4.UInt64
    cell_id: arc4.UInt64
    seller: arc4.Address
    buyer: arc4.Address
    price: arc4.UInt64


class Delisted(arc4.Struct):
    asset: arc4.UInt64
    cell_id: arc4.UInt64
    seller: arc4.Address

"""The ARC-4 structs of the MappingMarket: its rules, stored records (ARC-56 structs) and ARC-28
events.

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
    """What the orderer requires. Of the delivered map: map-cell size at most `resolution_mm`
    millimetres, at least `min_coverage` per mille of the hexagon observed. Of a bidder (the
    gate, checked by commit_bid): at least `min_jobs` paid jobs on its record and a score of at
    least `min_score_bps` (see contract.gate_figures); 0 and 0 let any registered robot bid."""

    resolution_mm: arc4.UInt64
    min_coverage: arc4.UInt64
    min_jobs: arc4.UInt64
    min_score_bps: arc4.UInt64


class Bounds(arc4.Struct):
    """The least and the most rounds a window may last."""

    min_rounds: arc4.UInt64
    max_rounds: arc4.UInt64


class Rules(arc4.Struct):
    """The protocol, fixed when the market is created and the same for every job: no orderer
    chooses a window outside these bounds, and no bidder's bond is set by the orderer alone.

    bond of a job = max(bond_floor, bond_bps / 10,000 x max_price); registering a robot locks
    `provider_stake` until it leaves with nothing open; every map (delivered or surveyed) claims
    at least `min_coverage` per mille at map cells of at most `max_resolution_mm`; a listing can
    be bought for `listing_rounds` rounds."""

    commit: Bounds
    reveal: Bounds
    delivery: Bounds  # counted from the award (close_auction), not from the job's creation
    accept: Bounds  # counted from the delivery
    bond_floor: arc4.UInt64
    bond_bps: arc4.UInt64
    provider_stake: arc4.UInt64
    min_coverage: arc4.UInt64
    max_resolution_mm: arc4.UInt64
    listing_rounds: arc4.UInt64


class Windows(arc4.Struct):
    """The rounds an orderer gives each window of its job (each within the market's bounds)."""

    commit: arc4.UInt64
    reveal: arc4.UInt64
    delivery: arc4.UInt64
    accept: arc4.UInt64


class JobRequest(arc4.Struct):
    """One job: map one hexagon (the paper's "Job Request"), kept in box ``j`` + job id.

    Commits while round <= commit_end, reveals while commit_end < round <= reveal_end (both
    fixed at creation); delivery while round <= delivery_end = award round + windows.delivery;
    acceptance while round <= accept_end = delivery round + windows.accept. `escrow` is what the
    app holds for the job besides the job box's own minimum balance and the bid bonds.
    """

    orderer: arc4.Address
    cell_id: arc4.UInt64
    grid: Grid
    detail: Detail
    max_price: arc4.UInt64
    bond: arc4.UInt64  # each bid's bond, from the market's rules and max_price
    windows: Windows
    status: arc4.UInt8  # see contract.py: OPEN, AWARDED, DELIVERED, PAID, EXPIRED, SETTLED
    created_round: arc4.UInt64
    commit_end: arc4.UInt64
    reveal_end: arc4.UInt64
    delivery_end: arc4.UInt64  # 0 until the award
    accept_end: arc4.UInt64  # 0 until the delivery
    escrow: arc4.UInt64
    bids: arc4.UInt64  # commitments received (the next bid's sequence number)
    open_bids: arc4.UInt64  # bid boxes not yet settled
    reveals: arc4.UInt64  # valid reveals
    winner: arc4.Address  # the lowest revealed bid so far; the winner once awarded
    best_price: arc4.UInt64
    best_seq: arc4.UInt64
    price: arc4.UInt64  # what the winner is paid (its own price), set by close_auction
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
    """A registered robot account, kept in box ``p`` + address. `open_bids` counts its bids not
    yet settled: it may leave (and take back its stake) only when that is zero."""

    registered_round: arc4.UInt64
    open_bids: arc4.UInt64
    name: arc4.String


class MapRecord(arc4.Struct):
    """A cell's current map, kept in box ``c`` + cell id: the NFT of the best map accepted (or
    paid) through a job, with the figures its delivery declared."""

    asset: arc4.UInt64
    job_id: arc4.UInt64
    coverage: arc4.UInt64
    resolution_mm: arc4.UInt64


class ListingKey(arc4.Struct):
    """Listings are keyed cell first, so the box names alone find every listing of a cell."""

    cell_id: arc4.UInt64
    asset: arc4.UInt64


class Listing(arc4.Struct):
    """A map for sale until `expires_round`; after that only its seller can take it back."""

    seller: arc4.Address
    price: arc4.UInt64
    expires_round: arc4.UInt64


# ARC-28 events: enough for an agent to follow the whole market from the chain alone.


class ProviderRegistered(arc4.Struct):
    provider: arc4.Address
    name: arc4.String
    stake: arc4.UInt64


class ProviderLeft(arc4.Struct):
    provider: arc4.Address
    refunded: arc4.UInt64  # stake plus box deposit


class JobCreated(arc4.Struct):
    job_id: arc4.UInt64
    orderer: arc4.Address
    cell_id: arc4.UInt64
    max_price: arc4.UInt64
    bond: arc4.UInt64
    commit_end: arc4.UInt64
    reveal_end: arc4.UInt64
    windows: Windows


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
    delivery_end: arc4.UInt64


class Expired(arc4.Struct):
    """No award: no valid reveal, or a commitment left unrevealed (which voids the auction)."""

    job_id: arc4.UInt64
    orderer: arc4.Address  # who is refunded the escrow by reclaim
    bids: arc4.UInt64
    reveals: arc4.UInt64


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
    amount: arc4.UInt64  # price plus the returned bond and bid deposit, as paid
    burned: arc4.UInt64  # all of it, if the winner's account could not take it


class Accepted(arc4.Struct):
    job_id: arc4.UInt64
    orderer: arc4.Address
    asset: arc4.UInt64


class Recorded(arc4.Struct):
    """A cell's registry entry now names this map."""

    cell_id: arc4.UInt64
    asset: arc4.UInt64
    job_id: arc4.UInt64


class Reclaimed(arc4.Struct):
    job_id: arc4.UInt64
    orderer: arc4.Address
    amount: arc4.UInt64  # the escrow refunded
    burned: arc4.UInt64  # a late winner's bond (and its deposit, if it cannot be paid)


class BidSettled(arc4.Struct):
    job_id: arc4.UInt64
    bidder: arc4.Address
    refunded: arc4.UInt64  # bond returned to the bidder
    burned: arc4.UInt64  # a sealed bid's bond, and anything the bidder's account cannot take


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
    expires_round: arc4.UInt64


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


# ---------------------------------------------------------------------- disputes and reputation


class DisputeRules(arc4.Struct):
    """The dispute protocol, fixed at creation beside `Rules` and the arbiter account (which
    is kept apart: a global value holds 128 bytes at most). Every window is in rounds, counted
    from the event that opens it; every amount in microalgo).

    challenge bond of a rejection = max(challenge_floor, challenge_bps / 10,000 x price), at least
    the audit fee, which it pays if the orderer loses. A defence prepays `audit_fee`. A map passes
    its audit when at least `spots_needed` of the `spots` sample spots agree by `spot_pass` per
    mille or more. `burn_bps` of the part of a loser's challenge bond left after the audit is
    burned, the rest goes to the winner; a winner that loses a dispute loses its whole bid bond to
    the burn."""

    answer_rounds: arc4.UInt64  # winner: concede or defend after a rejection
    seed_rounds: arc4.UInt64  # orderer: reveal its seed after the defence
    audit_rounds: arc4.UInt64  # auditor: report after being drawn
    appeal_rounds: arc4.UInt64  # either side: appeal after the report
    arbiter_rounds: arc4.UInt64  # arbiter: rule after an appeal
    challenge_floor: arc4.UInt64
    challenge_bps: arc4.UInt64
    audit_fee: arc4.UInt64
    audit_stake: arc4.UInt64  # locked by each auditor of the pool, burned when it is silent
    appeal_fee: arc4.UInt64  # paid by the appellant, to the arbiter when it rules
    burn_bps: arc4.UInt64
    spots: arc4.UInt64  # k: sample spots an auditor re-surveys (1 to 32)
    spot_pass: arc4.UInt64  # per mille agreement a spot needs
    spots_needed: arc4.UInt64  # spots that must pass for the map to pass
    max_draws: arc4.UInt64  # auditor draws (ineligible or silent) before the arbiter decides


class Dispute(arc4.Struct):
    """A rejected delivery, kept in box ``d`` + job id until it is resolved. `stage` is one of
    contract.py's REJECTED, DEFENDED, DRAWING, AUDIT, REPORTED, APPEALED; `deadline` is the
    current stage's last round (DRAWING has none: anyone draws)."""

    stage: arc4.UInt8
    deadline: arc4.UInt64
    bond: arc4.UInt64  # the orderer's challenge bond
    defence: arc4.UInt64  # the audit fee the winner prepaid (0 until it defends)
    attempts: arc4.UInt64  # auditors drawn so far (ineligible or silent ones included)
    evidence: Hash32  # CID digest of the orderer's reasons
    seed_commitment: Hash32  # sha256 of the orderer's secret seed
    defender_seed: Hash32  # the winner's seed, given with its defence
    mix: Hash32  # sha256(orderer's seed || winner's seed || job id), once the orderer revealed
    auditor: arc4.Address
    reported: arc4.Bool
    passed: arc4.Bool
    passes: arc4.UInt64  # spots that passed
    report: Hash32  # CID digest of the auditor's evidence (its grids and scores)
    appellant: arc4.Address
    appeal_fee: arc4.UInt64  # paid by the appellant (0 without an appeal)


class Auditor(arc4.Struct):
    """A member of the audit pool, kept in box ``a`` + address; ``q`` + index names it."""

    index: arc4.UInt64
    busy: arc4.UInt64  # audits it was drawn for and has not reported: it cannot leave
    company: Hash32  # sha256 of its registered company name


class Reputation(arc4.Struct):
    """A provider's record, kept in box ``r`` + address for good (it outlives a registration)."""

    won: arc4.UInt32
    delivered: arc4.UInt32  # on time
    accepted: arc4.UInt32  # by the orderer
    accepted_by_timeout: arc4.UInt32
    conceded: arc4.UInt32
    disputes_won: arc4.UInt32
    disputes_lost: arc4.UInt32
    defaults: arc4.UInt32  # awarded, never delivered
    unrevealed: arc4.UInt32  # sealed bids left unopened
    audits_done: arc4.UInt32
    audits_overturned: arc4.UInt32
    audits_missed: arc4.UInt32


class OrdererRecord(arc4.Struct):
    """An orderer's record, kept in box ``o`` + address for good from its first rejection."""

    rejections: arc4.UInt32
    rejections_upheld: arc4.UInt32  # the map was bad (conceded, failed its audit, or ruled so)
    rejections_overturned: arc4.UInt32  # the map was good


class Rejected(arc4.Struct):
    job_id: arc4.UInt64
    orderer: arc4.Address
    evidence: Hash32
    bond: arc4.UInt64
    deadline: arc4.UInt64


class Defended(arc4.Struct):
    job_id: arc4.UInt64
    winner: arc4.Address
    deadline: arc4.UInt64


class SeedRevealed(arc4.Struct):
    job_id: arc4.UInt64
    mix: Hash32  # the sample spots and the auditor draws derive from it


class AuditorDrawn(arc4.Struct):
    job_id: arc4.UInt64
    auditor: arc4.Address  # the zero address when the candidate was ineligible
    attempt: arc4.UInt64
    deadline: arc4.UInt64


class Reported(arc4.Struct):
    job_id: arc4.UInt64
    auditor: arc4.Address
    passes: arc4.UInt64
    passed: arc4.Bool
    report: Hash32


class Appealed(arc4.Struct):
    job_id: arc4.UInt64
    appellant: arc4.Address  # the zero address when no auditor could be drawn
    deadline: arc4.UInt64


class AuditorMissed(arc4.Struct):
    job_id: arc4.UInt64
    auditor: arc4.Address
    burned: arc4.UInt64


class Resolved(arc4.Struct):
    """A dispute's end: outcome 0 the map was bad, 1 good, 2 void (no audit and no ruling)."""

    job_id: arc4.UInt64
    outcome: arc4.UInt8
    to_winner: arc4.UInt64
    to_orderer: arc4.UInt64
    to_auditor: arc4.UInt64
    burned: arc4.UInt64

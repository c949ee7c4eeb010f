"""What the orderer remembers across restarts: its orders, and every job it opened with the state
the job is in (written after every step, read back on start)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from enum import StrEnum
from typing import Any


class JobState(StrEnum):
    """An orderer's job: OPEN (auction running) --> AWARDED --> DELIVERED --> ACCEPTED; or
    EXPIRED (no valid bid) --> RECLAIMED; COLLECTED (the winner was paid after the deadline or
    won the dispute: we took the NFT and closed the job).

    A delivery that fails validation inside the review window: REJECTING (the secret seed and
    the evidence are on disk; the rejection may or may not have landed) --> DISPUTED (the
    market's dispute runs) --> REFUNDED (the map was found bad, or the dispute void: escrow and
    bond back) or COLLECTED (found good). REJECTED: failed validation when it could no longer
    be rejected (the winner may claim)."""

    OPEN = "open"
    AWARDED = "awarded"
    DELIVERED = "delivered"
    ACCEPTED = "accepted"
    REJECTED = "rejected"
    RECLAIMED = "reclaimed"
    EXPIRED = "expired"
    COLLECTED = "collected"
    REJECTING = "rejecting"
    DISPUTED = "disputed"
    REFUNDED = "refunded"

    @property
    def final(self) -> bool:
        return self in (
            JobState.ACCEPTED,
            JobState.RECLAIMED,
            JobState.COLLECTED,
            JobState.REFUNDED,
        )


@dataclass
class OrderedJob:
    job_id: int
    cell_id: int
    order_id: int
    state: JobState = JobState.OPEN
    winner: str = ""
    price: int = 0
    asset: int = 0
    max_price: int = 0
    created_round: int = 0
    created_time: float = 0.0
    awarded_round: int = 0
    closed_round: int = 0
    finished_time: float = 0.0
    bids: int = 0
    reveals: int = 0
    notes: list[str] = field(default_factory=list)
    bids_settled: bool = False
    seed: str = ""  # hex: the secret behind the rejection's seed commitment (revealed later)
    evidence_cid: str = ""  # the JSON of our reasons, in the content store
    refund_round: int = 0  # when a job without a map gave the escrow back
    in_flight_tx: str = ""  # our close_auction sent, not yet seen on chain (agents.in_flight)
    in_flight_until: int = 0

    def __post_init__(self) -> None:
        self.state = JobState(self.state)  # a ledger stores the value


@dataclass
class OrderRecord:
    order_id: int
    cells: list[int]
    mode: str
    resolution_m: float
    min_coverage_permille: int
    max_price_microalgo: int
    windows: dict[str, int]
    created_time: float
    decisions: list[dict[str, Any]] = field(default_factory=list)
    to_make: list[int] = field(default_factory=list)  # cells whose job is not open yet
    creating: dict[str, int] = field(default_factory=dict)  # cell -> round: create_job sent
    jobs: dict[str, int] = field(default_factory=dict)  # cell -> job id
    purchases: dict[str, dict[str, int]] = field(default_factory=dict)  # cell -> asset, price
    done: bool = False


@dataclass
class OrdererState:
    address: str
    app_id: int
    orders: list[OrderRecord] = field(default_factory=list)
    jobs: dict[str, OrderedJob] = field(default_factory=dict)
    events_round: int = 0  # the next block to read for events (0: not started)
    award_prices: list[int] = field(default_factory=list)  # the market's recent winning prices
    genesis_hash: str = ""  # the chain the ledger belongs to (agents.ledger_key)
    genesis_digest: str = ""

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> OrdererState:
        data = dict(data)
        orders = [_known(OrderRecord, o) for o in data.pop("orders", [])]
        jobs = {k: _known(OrderedJob, v) for k, v in data.pop("jobs", {}).items()}
        return cls(orders=orders, jobs=jobs, **data)


def _known(cls: type, values: dict[str, Any]) -> Any:
    """A record from a ledger written by an older version: fields it no longer has are dropped
    (an order's "pricing", say: the market pays first price only)."""
    names = {f.name for f in fields(cls)}
    return cls(**{k: v for k, v in values.items() if k in names})

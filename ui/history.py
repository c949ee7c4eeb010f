"""The market's history, rebuilt from its ARC-28 events: providers, jobs, bids, map NFTs, listings.

The dashboard shows settled jobs too, whose boxes the contract has deleted; their story is only in
the events each state change logged on chain. `MarketHistory.apply` folds one event at a time, in
chain order, into plain records. Nothing here talks to a network: `ui.dashboard` feeds it the
events an `market.events.EventFollower` reads from blocks.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

ZERO_ADDRESS = "AAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAY5HFKQ"  # no auditor drawn


class Outcome(StrEnum):
    """What became of a job, from its events (the contract's `Status`, plus how it ended)."""

    OPEN = "open"
    AWARDED = "awarded"
    EXPIRED = "expired"
    DELIVERED = "delivered"
    PAID = "paid"  # the winner claimed after the acceptance deadline; the NFT still waits
    ACCEPTED = "accepted"
    RECLAIMED = "reclaimed"
    DISPUTED = "disputed"  # the orderer rejected the delivery; the dispute decides
    REFUNDED = "refunded"  # the dispute found the map bad (or was void): the NFT destroyed
    FOUND_GOOD = "found_good"  # the dispute found the map good: paid, the NFT waits

    @property
    def active(self) -> bool:
        return self in (
            Outcome.OPEN, Outcome.AWARDED, Outcome.DELIVERED, Outcome.PAID, Outcome.DISPUTED,
            Outcome.FOUND_GOOD,
        )  # fmt: skip


class AuctionPhase(StrEnum):
    """An open job's auction, by round (the contract's window checks: a transaction sent after
    round r is evaluated in round r + 1)."""

    COMMIT = "commit"
    REVEAL = "reveal"
    CLOSING = "closing"


def auction_phase(last_round: int, commit_end: int, reveal_end: int) -> str:
    """Which window an open job is in, seen from the chain's last round."""
    if last_round < commit_end:
        return AuctionPhase.COMMIT
    if last_round < reveal_end:
        return AuctionPhase.REVEAL
    return AuctionPhase.CLOSING


@dataclass
class ProviderRecord:
    address: str
    name: str  # the company
    registered_round: int


@dataclass
class BidRecord:
    bidder: str
    seq: int
    committed_round: int
    revealed_round: int | None = None
    price: int | None = None  # known only once revealed
    refunded: int | None = None  # set when the bid is settled
    burned: int | None = None  # the bond of a bid left sealed


@dataclass
class JobRecord:
    job_id: int
    orderer: str
    cell_id: int
    max_price: int
    bond: int  # each bid's bond
    created_round: int
    commit_end: int
    reveal_end: int
    delivery_end: int = 0  # set by the award
    outcome: Outcome = Outcome.OPEN
    bids: dict[str, BidRecord] = field(default_factory=dict)
    winner: str = ""
    price: int = 0
    awarded_round: int | None = None
    asset: int = 0
    delivered_round: int | None = None
    coverage_permille: int | None = None
    resolution_mm: int | None = None
    metadata_digest: str = ""  # hex sha256 of the metadata (the ARC-19 reserve)
    content_hash: str = ""  # hex sha256 of the map (PGM)
    paid_round: int | None = None
    finished_round: int | None = None
    refund: int | None = None  # what a reclaim returned to the orderer
    dispute: DisputeRecord | None = None  # set by a rejection

    def phase(self, last_round: int) -> str:
        """The auction window for an open job, else its outcome."""
        if self.outcome == Outcome.OPEN:
            return auction_phase(last_round, self.commit_end, self.reveal_end)
        return self.outcome

    @property
    def reveals(self) -> int:
        return sum(1 for b in self.bids.values() if b.revealed_round is not None)


@dataclass
class DisputeRecord:
    """A rejected delivery's dispute, as its events told it (the box holds only the live
    part, and is deleted at the end)."""

    job_id: int
    orderer: str
    evidence: str  # hex CID digest of the orderer's reasons (a CIDv0 in the content store)
    bond: int
    rejected_round: int
    deadline: int  # the current stage's, as the last event set it
    stage: str = "rejected"  # market.client.DisputeStage's name, lower case, or "resolved"
    defended_round: int | None = None
    mix: str = ""  # hex, once the orderer revealed its seed: the sample spots follow from it
    attempts: int = 0  # auditor draws made
    auditor: str = ""  # the drawn auditor ("" until one is drawn)
    missed: list[str] = field(default_factory=list)  # auditors drawn who stayed silent
    reported_round: int | None = None
    passes: int | None = None
    passed: bool | None = None
    report: str = ""  # hex CID digest of the auditor's evidence
    appellant: str = ""
    outcome: str = ""  # "map_bad", "map_good", "void" once resolved
    resolved_round: int | None = None
    to_winner: int | None = None
    to_orderer: int | None = None
    to_auditor: int | None = None
    burned: int | None = None


@dataclass
class MapAsset:
    asset_id: int
    cell_id: int
    job_id: int  # 0 for a robot's own survey (published, not ordered)
    maker: str  # the robot that delivered or published it
    minted_round: int
    holder: str  # an address, or "" while the market holds it (delivered, or listed)
    state: str  # "awaiting acceptance", "held", "listed"


@dataclass
class ListingRecord:
    asset_id: int
    cell_id: int
    seller: str
    price: int
    listed_round: int


@dataclass
class SaleRecord:
    asset_id: int
    cell_id: int
    seller: str
    buyer: str
    price: int
    round: int


@dataclass
class MarketHistory:
    """Everything the events have said so far; `apply` them in chain order."""

    providers: dict[str, ProviderRecord] = field(default_factory=dict)
    jobs: dict[int, JobRecord] = field(default_factory=dict)
    assets: dict[int, MapAsset] = field(default_factory=dict)
    listings: dict[int, ListingRecord] = field(default_factory=dict)
    sales: list[SaleRecord] = field(default_factory=list)
    events_seen: int = 0

    def apply(self, rnd: int, name: str, args: dict[str, Any]) -> None:
        handler = getattr(self, f"_on_{name}", None)
        if handler is not None:
            handler(rnd, args)
            self.events_seen += 1

    # ---- queries

    def jobs_of_cell(self, cell_id: int) -> list[JobRecord]:
        return sorted((j for j in self.jobs.values() if j.cell_id == cell_id), key=_job_id)

    def latest_job_of_cell(self, cell_id: int) -> JobRecord | None:
        jobs = self.jobs_of_cell(cell_id)
        return jobs[-1] if jobs else None

    def listings_of_cell(self, cell_id: int) -> list[ListingRecord]:
        return sorted(
            (ls for ls in self.listings.values() if ls.cell_id == cell_id),
            key=lambda ls: (ls.price, ls.asset_id),
        )

    def maps_of_cell(self, cell_id: int) -> list[MapAsset]:
        return sorted(
            (a for a in self.assets.values() if a.cell_id == cell_id), key=lambda a: a.asset_id
        )

    def cells(self) -> set[int]:
        """Every cell the market has seen a job or a map of."""
        return {j.cell_id for j in self.jobs.values()} | {a.cell_id for a in self.assets.values()}

    # ---- one handler per event

    def _on_ProviderRegistered(self, rnd: int, a: dict[str, Any]) -> None:
        self.providers[a["provider"]] = ProviderRecord(a["provider"], a["name"], rnd)

    def _on_JobCreated(self, rnd: int, a: dict[str, Any]) -> None:
        job_id = int(a["job_id"])
        self.jobs[job_id] = JobRecord(
            job_id=job_id,
            orderer=a["orderer"],
            cell_id=int(a["cell_id"]),
            max_price=int(a["max_price"]),
            bond=int(a["bond"]),
            created_round=rnd,
            commit_end=int(a["commit_end"]),
            reveal_end=int(a["reveal_end"]),
        )

    def _job(self, a: dict[str, Any]) -> JobRecord | None:
        return self.jobs.get(int(a["job_id"]))  # None: created before the history starts

    def _on_BidCommitted(self, rnd: int, a: dict[str, Any]) -> None:
        job = self._job(a)
        if job is not None:
            job.bids[a["bidder"]] = BidRecord(a["bidder"], int(a["seq"]), rnd)

    def _on_BidRevealed(self, rnd: int, a: dict[str, Any]) -> None:
        job = self._job(a)
        if job is not None and a["bidder"] in job.bids:
            bid = job.bids[a["bidder"]]
            bid.revealed_round, bid.price = rnd, int(a["price"])

    def _on_Awarded(self, rnd: int, a: dict[str, Any]) -> None:
        job = self._job(a)
        if job is not None:
            job.outcome, job.winner, job.price = Outcome.AWARDED, a["winner"], int(a["price"])
            job.awarded_round, job.delivery_end = rnd, int(a["delivery_end"])

    def _on_Expired(self, rnd: int, a: dict[str, Any]) -> None:
        job = self._job(a)
        if job is not None:
            job.outcome, job.finished_round = Outcome.EXPIRED, rnd

    def _on_BidSettled(self, rnd: int, a: dict[str, Any]) -> None:
        job = self._job(a)
        if job is not None and a["bidder"] in job.bids:
            bid = job.bids[a["bidder"]]
            bid.refunded, bid.burned = int(a["refunded"]), int(a["burned"])

    def _on_Delivered(self, rnd: int, a: dict[str, Any]) -> None:
        asset = int(a["asset"])
        job = self._job(a)
        if job is not None:
            job.outcome, job.asset, job.delivered_round = Outcome.DELIVERED, asset, rnd
            job.coverage_permille = int(a["coverage"])
            job.resolution_mm = int(a["resolution_mm"])
            job.metadata_digest = bytes(a["cid_digest"]).hex()
            job.content_hash = bytes(a["content_hash"]).hex()
        self.assets[asset] = MapAsset(
            asset_id=asset,
            cell_id=int(a["cell_id"]),
            job_id=int(a["job_id"]),
            maker=a["winner"],
            minted_round=rnd,
            holder="",
            state="awaiting acceptance",
        )

    def _on_Published(self, rnd: int, a: dict[str, Any]) -> None:
        """A robot's own survey, minted and listed at once (no job; `Listed` follows)."""
        asset = int(a["asset"])
        self.assets[asset] = MapAsset(
            asset_id=asset,
            cell_id=int(a["cell_id"]),
            job_id=0,
            maker=a["publisher"],
            minted_round=rnd,
            holder="",
            state="listed",
        )

    def _on_Paid(self, rnd: int, a: dict[str, Any]) -> None:
        job = self._job(a)
        if job is not None:
            job.paid_round = rnd
            if job.outcome == Outcome.DELIVERED:
                job.outcome = Outcome.PAID

    def _on_Accepted(self, rnd: int, a: dict[str, Any]) -> None:
        job = self._job(a)
        if job is not None:
            job.outcome, job.finished_round = Outcome.ACCEPTED, rnd
        asset = self.assets.get(int(a["asset"]))
        if asset is not None:
            asset.holder, asset.state = a["orderer"], "held"

    def _on_Reclaimed(self, rnd: int, a: dict[str, Any]) -> None:
        job = self._job(a)
        if job is not None:
            job.outcome, job.finished_round, job.refund = Outcome.RECLAIMED, rnd, int(a["amount"])

    def _on_Listed(self, rnd: int, a: dict[str, Any]) -> None:
        asset_id = int(a["asset"])
        self.listings[asset_id] = ListingRecord(
            asset_id, int(a["cell_id"]), a["seller"], int(a["price"]), rnd
        )
        asset = self.assets.get(asset_id)
        if asset is not None:
            asset.holder, asset.state = "", "listed"

    def _on_Sold(self, rnd: int, a: dict[str, Any]) -> None:
        asset_id = int(a["asset"])
        self.listings.pop(asset_id, None)
        self.sales.append(
            SaleRecord(asset_id, int(a["cell_id"]), a["seller"], a["buyer"], int(a["price"]), rnd)
        )
        asset = self.assets.get(asset_id)
        if asset is not None:
            asset.holder, asset.state = a["buyer"], "held"

    def _on_Delisted(self, rnd: int, a: dict[str, Any]) -> None:
        asset_id = int(a["asset"])
        self.listings.pop(asset_id, None)
        asset = self.assets.get(asset_id)
        if asset is not None:
            asset.holder, asset.state = a["seller"], "held"

    # ---- disputes (contracts/mapping_market/README.md, "Disputes")

    def _dispute(self, a: dict[str, Any]) -> DisputeRecord | None:
        job = self._job(a)
        return job.dispute if job is not None else None

    def _on_Rejected(self, rnd: int, a: dict[str, Any]) -> None:
        job = self._job(a)
        if job is not None:
            job.outcome = Outcome.DISPUTED
            job.dispute = DisputeRecord(
                job_id=job.job_id,
                orderer=a["orderer"],
                evidence=bytes(a["evidence"]).hex(),
                bond=int(a["bond"]),
                rejected_round=rnd,
                deadline=int(a["deadline"]),
            )

    def _on_Defended(self, rnd: int, a: dict[str, Any]) -> None:
        d = self._dispute(a)
        if d is not None:
            d.stage, d.defended_round, d.deadline = "defended", rnd, int(a["deadline"])

    def _on_SeedRevealed(self, rnd: int, a: dict[str, Any]) -> None:
        d = self._dispute(a)
        if d is not None:
            d.stage, d.mix = "drawing", bytes(a["mix"]).hex()

    def _on_AuditorDrawn(self, rnd: int, a: dict[str, Any]) -> None:
        d = self._dispute(a)
        if d is None:
            return
        d.attempts = int(a["attempt"]) + 1
        if a["auditor"] != ZERO_ADDRESS:  # the zero address: an ineligible draw, draw again
            d.stage, d.auditor, d.deadline = "audit", a["auditor"], int(a["deadline"])

    def _on_AuditorMissed(self, rnd: int, a: dict[str, Any]) -> None:
        d = self._dispute(a)
        if d is not None:
            d.missed.append(a["auditor"])
            d.stage, d.auditor = "drawing", ""

    def _on_Reported(self, rnd: int, a: dict[str, Any]) -> None:
        d = self._dispute(a)
        if d is not None:
            d.stage, d.reported_round = "reported", rnd
            d.passes, d.passed, d.report = (
                int(a["passes"]),
                bool(a["passed"]),
                bytes(a["report"]).hex(),
            )

    def _on_Appealed(self, rnd: int, a: dict[str, Any]) -> None:
        d = self._dispute(a)
        if d is not None:
            d.stage, d.appellant, d.deadline = "appealed", a["appellant"], int(a["deadline"])

    def _on_Resolved(self, rnd: int, a: dict[str, Any]) -> None:
        job = self._job(a)
        if job is None or job.dispute is None:
            return
        d = job.dispute
        d.stage, d.resolved_round = "resolved", rnd
        d.outcome = ("map_bad", "map_good", "void")[int(a["outcome"])]
        d.to_winner, d.to_orderer = int(a["to_winner"]), int(a["to_orderer"])
        d.to_auditor, d.burned = int(a["to_auditor"]), int(a["burned"])
        if d.outcome == "map_good":
            job.outcome, job.paid_round = Outcome.FOUND_GOOD, rnd  # the orderer collects it
        else:
            job.outcome, job.finished_round = Outcome.REFUNDED, rnd
            self.assets.pop(job.asset, None)  # the NFT is destroyed

    def disputes(self) -> list[DisputeRecord]:
        """Every dispute the events told of, newest first."""
        return sorted(
            (j.dispute for j in self.jobs.values() if j.dispute is not None),
            key=lambda d: -d.job_id,
        )


def _job_id(job: JobRecord) -> int:
    return job.job_id

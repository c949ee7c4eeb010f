"""Reputation from the chain alone: who rejected what, whose rejections stood, whose maps passed.

Two routes give the same record, so that anybody can check the other:

* the market's counter boxes (`Market.reputation`, `Market.orderer_record`), one box read per
  party, which is what a robot deciding on a bid can afford (`from_reputation_box`,
  `from_orderer_box`);
* the market's ARC-28 events (`Market.events`, `EventFollower`), replayed by `standings`, which
  also give what no counter holds: refunds per orderer, audits passed and failed per provider,
  and every figure summed per company (the name a provider registered under, which is what the
  auditor draw keeps apart).

Scores are Beta(1, 1) means, so a new identity scores 0.5 (neither trusted nor distrusted) and a
record moves the score only as far as its length warrants:

* an orderer's score is the share of its settled rejections that stood (upheld, not
  overturned): an orderer that rejects honest maps to get them free sinks toward 0, one that
  only rejects junk rises toward 1, one that never rejects stays at 0.5;
* a provider's score is `market.client.reputation_score`'s rule: good outcomes (paid without a
  rejection, disputes won, audits done) against bad ones (conceded, disputes lost, defaults,
  unrevealed bids, audits overturned or missed).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field, fields
from typing import Any

from market.client import Outcome

NEUTRAL = 0.5  # the score of an identity with no record


def beta_mean(*, good: int, bad: int) -> float:
    """The mean of Beta(1 + good, 1 + bad): 0.5 for no record."""
    return (good + 1) / (good + bad + 2)


@dataclass
class OrdererStanding:
    """What an orderer did with the maps delivered to it."""

    jobs: int = 0  # jobs it created
    accepted: int = 0  # deliveries paid without a rejection (accepted, or let time out)
    rejections: int = 0
    rejections_upheld: int = 0  # the map was bad (conceded, failed its audit, ruled bad)
    rejections_overturned: int = 0  # the map was good after all (audit, silence or ruling)
    refunds: int = 0  # jobs whose escrow came back: a bad map, no award, no delivery
    refunded_microalgo: int = 0

    @property
    def overturned_rate(self) -> float:
        """Overturned among settled rejections (0 with none settled)."""
        settled = self.rejections_upheld + self.rejections_overturned
        return self.rejections_overturned / settled if settled else 0.0

    @property
    def score(self) -> float:
        return beta_mean(good=self.rejections_upheld, bad=self.rejections_overturned)


@dataclass
class ProviderStanding:
    """What a provider's (or a whole company's) robots delivered and audited."""

    won: int = 0
    delivered: int = 0
    accepted: int = 0  # paid without a rejection
    rejected: int = 0
    conceded: int = 0
    disputes_won: int = 0
    disputes_lost: int = 0
    defaults: int = 0  # won and never delivered
    unrevealed: int = 0  # sealed bids left sealed (their bonds burned)
    audits_passed: int = 0  # its delivered maps that an auditor passed
    audits_failed: int = 0
    audits_done: int = 0  # as the auditor
    audits_overturned: int = 0  # its reports the arbiter ruled against
    audits_missed: int = 0  # drawn, and silent

    @property
    def score(self) -> float:
        good = self.accepted + self.disputes_won + self.audits_done
        bad = (
            self.conceded
            + self.disputes_lost
            + self.defaults
            + self.unrevealed
            + self.audits_overturned
            + self.audits_missed
        )
        return beta_mean(good=good, bad=bad)

    @property
    def audit_score(self) -> float:
        """As an auditor: its reports that stood against those overturned or never made."""
        stood = self.audits_done - self.audits_overturned
        return beta_mean(good=stood, bad=self.audits_overturned + self.audits_missed)

    def add(self, other: ProviderStanding) -> None:
        for f in fields(self):
            setattr(self, f.name, getattr(self, f.name) + getattr(other, f.name))


@dataclass
class Standings:
    """Every party's record as the events tell it."""

    orderers: dict[str, OrdererStanding] = field(default_factory=dict)
    providers: dict[str, ProviderStanding] = field(default_factory=dict)
    company_of: dict[str, str] = field(default_factory=dict)  # provider -> registered name

    def orderer(self, address: str) -> OrdererStanding:
        """The orderer's record (a throwaway one for a job whose start the events missed)."""
        if not address:
            return OrdererStanding()
        return self.orderers.setdefault(address, OrdererStanding())

    def provider(self, address: str) -> ProviderStanding:
        """The provider's record (a throwaway one for a job whose award the events missed)."""
        if not address:
            return ProviderStanding()
        return self.providers.setdefault(address, ProviderStanding())

    def companies(self) -> dict[str, ProviderStanding]:
        """The providers' records summed per registered company name (an unnamed provider
        counts as a company of its own, under its address)."""
        out: dict[str, ProviderStanding] = {}
        for address, record in self.providers.items():
            out.setdefault(self.company_of.get(address, address), ProviderStanding()).add(record)
        return out


@dataclass
class _Job:
    orderer: str = ""
    winner: str = ""
    rejected: bool = False
    defended: bool = False
    reported: bool | None = None  # the auditor's verdict (passed), once it reported
    auditor: str = ""


def _name_args(event: Any) -> tuple[str, dict[str, Any]]:
    """An `Event` or a `MarketEvent` (both have name and args)."""
    return event.name, event.args


def standings(events: Iterable[Any]) -> Standings:
    """Replay the market's events (in chain order) into every party's record."""
    out, jobs = Standings(), {}
    for event in events:
        name, args = _name_args(event)
        job = jobs.setdefault(int(args["job_id"]), _Job()) if "job_id" in args else None
        if name == "ProviderRegistered":
            out.company_of[args["provider"]] = args["name"]
        elif name == "JobCreated":
            job.orderer = args["orderer"]
            out.orderer(job.orderer).jobs += 1
        elif name == "Awarded":
            job.winner = args["winner"]
            out.provider(job.winner).won += 1
        elif name == "Delivered":
            out.provider(args["winner"]).delivered += 1
        elif name == "Paid" and not job.rejected:
            out.provider(args["winner"]).accepted += 1
            out.orderer(job.orderer).accepted += 1
        elif name == "Rejected":
            job.rejected = True
            out.orderer(args["orderer"]).rejections += 1
            out.provider(job.winner).rejected += 1
        elif name == "Defended":
            job.defended = True
        elif name == "Reported":
            job.reported, job.auditor = bool(args["passed"]), args["auditor"]
            out.provider(job.auditor).audits_done += 1
            mine = out.provider(job.winner)
            if job.reported:
                mine.audits_passed += 1
            else:
                mine.audits_failed += 1
        elif name == "AuditorMissed":
            out.provider(args["auditor"]).audits_missed += 1
        elif name == "Resolved":
            _resolved(out, job, Outcome(int(args["outcome"])), int(args["to_orderer"]))
        elif name == "Reclaimed":
            record = out.orderer(args["orderer"])
            record.refunds += 1
            record.refunded_microalgo += int(args["amount"])
            if int(args["burned"]) > 0:  # the winner let the delivery deadline pass
                out.provider(job.winner).defaults += 1
        elif name == "BidSettled" and int(args["burned"]) > 0:
            out.provider(args["bidder"]).unrevealed += 1
    return out


def _resolved(out: Standings, job: _Job, outcome: Outcome, to_orderer: int) -> None:
    orderer, winner = out.orderer(job.orderer), out.provider(job.winner)
    if outcome is Outcome.MAP_GOOD:
        orderer.rejections_overturned += 1
        winner.disputes_won += 1
    elif outcome is Outcome.MAP_BAD:
        orderer.rejections_upheld += 1
        orderer.refunds += 1
        orderer.refunded_microalgo += to_orderer
        if job.defended:
            winner.disputes_lost += 1
        else:
            winner.conceded += 1
    ruled_against = job.reported is not None and job.reported != (outcome is Outcome.MAP_GOOD)
    if ruled_against and outcome is not Outcome.VOID:  # the arbiter overturned the report
        out.provider(job.auditor).audits_overturned += 1


# ------------------------------------------------------------------ the counter boxes


def from_orderer_box(record: Any | None) -> OrdererStanding:
    """An orderer's standing from its `o` box (`Market.orderer_record`; None: never rejected).
    The box holds the rejection counters only: jobs, acceptances and refunds stay 0."""
    if record is None:
        return OrdererStanding()
    return OrdererStanding(
        rejections=int(record.rejections),
        rejections_upheld=int(record.rejections_upheld),
        rejections_overturned=int(record.rejections_overturned),
    )


def from_reputation_box(record: Any | None) -> ProviderStanding:
    """A provider's standing from its `r` box (`Market.reputation`; None: never registered).
    The box does not split audits of its maps into passed and failed, nor count rejections."""
    if record is None:
        return ProviderStanding()
    return ProviderStanding(
        won=int(record.won),
        delivered=int(record.delivered),
        accepted=int(record.accepted) + int(record.accepted_by_timeout),
        conceded=int(record.conceded),
        disputes_won=int(record.disputes_won),
        disputes_lost=int(record.disputes_lost),
        defaults=int(record.defaults),
        unrevealed=int(record.unrevealed),
        audits_done=int(record.audits_done),
        audits_overturned=int(record.audits_overturned),
        audits_missed=int(record.audits_missed),
    )


# ------------------------------------------------------------------ using it


def orderer_problem(standing: OrdererStanding, *, min_score: float) -> str | None:
    """Why a robot with this minimum skips the orderer's job (None: it bids).

    A robot skips rather than prices up: the contract already makes an honest robot whole after
    an overturned rejection (paid, its defence back, most of the orderer's bond), so what a
    greedy orderer costs it is time and capital locked in disputes and the small chance that an
    audit wrongs an honest map (agents.audit's false rejections). A markup would not price that
    in a reverse auction (the robot that does not mark up wins the job), and it would be paid by
    the orderer only when it behaves; declining to serve is what a record is for.

    Only an orderer with an overturned rejection is judged: a new one (0.5) or one whose
    rejections all stood is served whatever the minimum, so a robot with a minimum above 0.5
    does not starve newcomers (who could never build a record) and the minimum only says how
    much evidence of good rejections outweighs the overturned ones."""
    if min_score <= 0 or standing.rejections_overturned == 0 or standing.score >= min_score:
        return None  # an orderer none of whose rejections was overturned is not suspect
    return (
        f"the orderer's rejections were overturned {standing.rejections_overturned} of "
        f"{standing.rejections_upheld + standing.rejections_overturned} times (score "
        f"{standing.score:.2f}, below our minimum {min_score:.2f})"
    )

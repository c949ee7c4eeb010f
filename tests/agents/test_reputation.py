"""agents.reputation over hand-built event histories: each party's record reads as a person
would tally it from the chain, and the counter boxes' route gives the same scores."""

from __future__ import annotations

import pytest

from agents.reputation import (
    NEUTRAL,
    OrdererStanding,
    from_orderer_box,
    from_reputation_box,
    standings,
)
from market import client as mk
from market.client import Event, Outcome

HONEST_SO, GREEDY_SO = "SO-HONEST", "SO-GREEDY"
ALPHA_1, ALPHA_2, JUNK, AUDITOR = "ALPHA-1", "ALPHA-2", "JUNK-1", "AUD-1"


def registered(provider: str, company: str) -> Event:
    return Event("ProviderRegistered", {"provider": provider, "name": company, "stake": 1})


def delivered_job(job: int, orderer: str, winner: str) -> list[Event]:
    return [
        Event("JobCreated", {"job_id": job, "orderer": orderer, "cell_id": job}),
        Event("Awarded", {"job_id": job, "winner": winner, "price": 1_000_000}),
        Event("Delivered", {"job_id": job, "winner": winner, "asset": 100 + job}),
    ]


def paid(job: int, winner: str) -> Event:
    return Event("Paid", {"job_id": job, "winner": winner, "amount": 1, "burned": 0})


def rejected(job: int, orderer: str) -> Event:
    return Event("Rejected", {"job_id": job, "orderer": orderer, "bond": 500_000})


def audited(job: int, winner: str, auditor: str, *, passed: bool) -> list[Event]:
    return [
        Event("Defended", {"job_id": job, "winner": winner}),
        Event("AuditorDrawn", {"job_id": job, "auditor": auditor, "attempt": 0}),
        Event("Reported", {"job_id": job, "auditor": auditor, "passes": 8, "passed": passed}),
    ]


def resolved(job: int, outcome: Outcome, to_orderer: int = 0) -> Event:
    args = {"job_id": job, "outcome": int(outcome), "to_winner": 0, "to_orderer": to_orderer}
    return Event("Resolved", {**args, "to_auditor": 0, "burned": 0})


def history() -> list[Event]:
    """Alpha (two robots) maps honestly; Junk delivers junk; the greedy orderer rejects
    Alpha's good maps; the auditor passes one junk map and is ruled against on appeal."""
    return [
        registered(ALPHA_1, "Alpha"),
        registered(ALPHA_2, "Alpha"),
        registered(JUNK, "Junk"),
        registered(AUDITOR, "Audit Co"),
        *delivered_job(1, HONEST_SO, ALPHA_1),
        paid(1, ALPHA_1),
        *delivered_job(2, HONEST_SO, JUNK),  # junk: rejected, conceded
        rejected(2, HONEST_SO),
        resolved(2, Outcome.MAP_BAD, to_orderer=1_750_000),
        *delivered_job(3, GREEDY_SO, ALPHA_2),  # a good map rejected: audited, passes
        rejected(3, GREEDY_SO),
        *audited(3, ALPHA_2, AUDITOR, passed=True),
        resolved(3, Outcome.MAP_GOOD),
        *delivered_job(4, GREEDY_SO, ALPHA_1),  # again
        rejected(4, GREEDY_SO),
        *audited(4, ALPHA_1, AUDITOR, passed=True),
        resolved(4, Outcome.MAP_GOOD),
        *delivered_job(5, HONEST_SO, JUNK),  # junk defended; the auditor passes it; appealed
        rejected(5, HONEST_SO),
        *audited(5, JUNK, AUDITOR, passed=True),
        Event("Appealed", {"job_id": 5, "appellant": HONEST_SO}),
        resolved(5, Outcome.MAP_BAD, to_orderer=1_750_000),
    ]


def test_orderers_rejections_that_stood_and_that_were_overturned() -> None:
    record = standings(history())
    honest, greedy = record.orderers[HONEST_SO], record.orderers[GREEDY_SO]
    assert (honest.jobs, honest.accepted, honest.rejections) == (3, 1, 2)
    assert (honest.rejections_upheld, honest.rejections_overturned) == (2, 0)
    assert (honest.refunds, honest.refunded_microalgo) == (2, 3_500_000)
    assert (greedy.jobs, greedy.rejections, greedy.rejections_overturned) == (2, 2, 2)
    assert (greedy.refunds, greedy.overturned_rate, honest.overturned_rate) == (0, 1.0, 0.0)
    assert honest.score == pytest.approx(3 / 4) and greedy.score == pytest.approx(1 / 4)


def test_providers_deliveries_and_the_audits_of_their_maps() -> None:
    record = standings(history())
    a1, a2, junk = (record.providers[p] for p in (ALPHA_1, ALPHA_2, JUNK))
    assert (a1.won, a1.delivered, a1.accepted, a1.rejected, a1.disputes_won) == (2, 2, 1, 1, 1)
    assert (a2.rejected, a2.audits_passed, a2.audits_failed, a2.disputes_won) == (1, 1, 0, 1)
    assert (junk.delivered, junk.rejected, junk.conceded, junk.disputes_lost) == (2, 2, 1, 1)
    assert junk.audits_passed == 1  # the lazy pass is on record, and so is its reversal
    auditor = record.providers[AUDITOR]
    assert (auditor.audits_done, auditor.audits_overturned) == (3, 1)
    assert auditor.audit_score == pytest.approx(3 / 5)  # 2 stood, 1 overturned
    assert a1.score > NEUTRAL > junk.score


def test_a_company_is_the_sum_of_its_robots() -> None:
    companies = standings(history()).companies()
    assert set(companies) == {"Alpha", "Junk", "Audit Co"}
    alpha = companies["Alpha"]
    assert (alpha.won, alpha.accepted, alpha.disputes_won, alpha.audits_passed) == (3, 1, 2, 2)
    assert companies["Junk"].score == pytest.approx(1 / 4)  # 0 good, 2 bad


def test_defaults_unrevealed_bids_and_refunds_of_undelivered_jobs() -> None:
    events = [
        Event("JobCreated", {"job_id": 7, "orderer": HONEST_SO}),
        Event("Awarded", {"job_id": 7, "winner": JUNK, "price": 5}),
        Event("BidSettled", {"job_id": 7, "bidder": ALPHA_1, "refunded": 0, "burned": 250_000}),
        Event("Reclaimed", {"job_id": 7, "orderer": HONEST_SO, "amount": 900, "burned": 250_000}),
        Event("JobCreated", {"job_id": 8, "orderer": HONEST_SO}),
        Event("Expired", {"job_id": 8, "orderer": HONEST_SO, "bids": 0, "reveals": 0}),
        Event("Reclaimed", {"job_id": 8, "orderer": HONEST_SO, "amount": 1_000, "burned": 0}),
    ]
    record = standings(events)
    assert record.providers[JUNK].defaults == 1
    assert record.providers[ALPHA_1].unrevealed == 1
    so = record.orderers[HONEST_SO]
    assert (so.refunds, so.refunded_microalgo, so.rejections) == (2, 1_900, 0)


def test_events_of_a_job_whose_start_was_missed_are_not_booked_to_nobody() -> None:
    record = standings([paid(9, ALPHA_1), rejected(10, GREEDY_SO)])
    assert set(record.orderers) == {GREEDY_SO} and set(record.providers) == {ALPHA_1}


def test_the_counter_boxes_give_the_same_scores() -> None:
    box = mk.Reputation(
        won=5, delivered=5, accepted=2, accepted_by_timeout=1, conceded=1, disputes_won=1,
        disputes_lost=0, defaults=0, unrevealed=1, audits_done=2, audits_overturned=1,
        audits_missed=0,
    )  # fmt: skip
    assert from_reputation_box(box).score == pytest.approx(mk.reputation_score(box))
    assert from_reputation_box(None).score == NEUTRAL == mk.reputation_score(None)
    greedy = from_orderer_box(mk.OrdererRecord(3, 1, 2))
    assert greedy.score == pytest.approx(2 / 5) and greedy.overturned_rate == pytest.approx(2 / 3)
    assert from_orderer_box(None) == OrdererStanding() and OrdererStanding().score == NEUTRAL


# ---------------------------------------------------------------- a robot's minimum


class MarketStub:
    """What `RobotAgent._consider` asks of the market: orderers' records, and a commitment
    composed and submitted (sent without waiting for its block)."""

    def __init__(self, records: dict[str, mk.OrdererRecord]) -> None:
        self.records, self.commits = records, []

    def orderer_record(self, orderer: str) -> mk.OrdererRecord | None:
        return self.records.get(orderer)

    def bid(self, job_id: int, bidder: str) -> None:
        return None

    def compose_commit_bid(self, sender: str, job_id: int, *, price: int, salt: bytes, **_):
        return job_id

    def spendable(self, address: str) -> int:
        return 100_000_000

    def submit(self, composed: int) -> mk.Submitted:
        self.commits.append(composed)
        return mk.Submitted(tx_ids=[f"tx{composed}"], last_valid=100)


def robot_with_minimum(tmp_path, minimum: float, market: MarketStub):
    """A robot agent whose chain, site and planner are stand-ins: only the bid decision runs."""
    from types import SimpleNamespace

    from agents.robot.agent import RobotAgent
    from agents.robot.config import load_robot_config
    from agents.robot.readiness import ChainPace, Smoothed
    from agents.robot.state import RobotState

    path = tmp_path / "r1.toml"
    path.write_text(
        f'name = "r1"\ncompany = "Acme"\nsite = "site.toml"\n[bidding]\n'
        f'min_orderer_score = {minimum}\n[account]\nmnemonic_env = "X"\n'
    )
    robot = object.__new__(RobotAgent)
    robot.config = load_robot_config(path)
    robot.address, robot.market = "ROBOT", market
    robot.state = RobotState(robot="r1", address="ROBOT", app_id=1)
    robot.ledger = SimpleNamespace(save=lambda state: None)
    robot.site = SimpleNamespace(hexagon_of=lambda cell: "h4")
    quote = SimpleNamespace(price_microalgo=400_000, reachable=True, as_dict=lambda: {})
    robot.planner = SimpleNamespace(quote=lambda hexagon: quote)
    robot.pace, robot.send_time, robot.mapping_time = ChainPace(), Smoothed(0.5), Smoothed(10.0)
    return robot


def job_of(orderer: str):
    from types import SimpleNamespace

    windows = SimpleNamespace(commit=20, reveal=50, delivery=5_000, accept=100)
    return SimpleNamespace(
        status=mk.Status.OPEN, commit_end=100, reveal_end=150, cell_id=4, orderer=orderer,
        max_price=1_000_000, bond=100_000, windows=windows,
        detail=mk.Detail(resolution_mm=50, min_coverage=900),  # no bidders' gate
    )  # fmt: skip


def test_a_robot_with_a_minimum_skips_a_greedy_orderer_and_bids_for_the_others(tmp_path) -> None:
    market = MarketStub(
        {GREEDY_SO: mk.OrdererRecord(3, 0, 3), HONEST_SO: mk.OrdererRecord(2, 2, 0)}
    )
    robot = robot_with_minimum(tmp_path, 0.4, market)
    said = robot._consider(1, job_of(GREEDY_SO), current=10)
    assert said == (
        "job 1: pass (the orderer's rejections were overturned 3 of 3 times "
        "(score 0.20, below our minimum 0.40))"
    )
    robot._consider(2, job_of(HONEST_SO), current=10)
    robot._consider(3, job_of("SO-NEW"), current=10)  # no record: 0.5, neutral
    assert market.commits == [2, 3]


def test_a_minimum_above_one_half_still_serves_newcomers_and_clean_records(tmp_path) -> None:
    market = MarketStub(
        {GREEDY_SO: mk.OrdererRecord(5, 3, 2), HONEST_SO: mk.OrdererRecord(1, 1, 0)}
    )  # greedy: 4/7 = 0.57 with two overturned; honest: one rejection, upheld
    robot = robot_with_minimum(tmp_path, 0.6, market)
    assert "overturned 2 of 5 times (score 0.57" in robot._consider(1, job_of(GREEDY_SO), 10)
    robot._consider(2, job_of(HONEST_SO), current=10)
    robot._consider(3, job_of("SO-NEW"), current=10)
    assert market.commits == [2, 3]
    assert robot.state.entry(1).phase.value == "passed"


def test_without_a_minimum_every_orderer_gets_a_bid(tmp_path) -> None:
    market = MarketStub({GREEDY_SO: mk.OrdererRecord(3, 0, 3)})
    robot = robot_with_minimum(tmp_path, 0.0, market)
    robot._consider(1, job_of(GREEDY_SO), current=10)
    assert market.commits == [1]

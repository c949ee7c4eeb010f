"""The dispute path's parts that need no chain: a dispute's story from its events, the cell it
paints, the rejection's reason rules, and how a reputation is labelled."""

from __future__ import annotations

import pytest

from market import client as mk
from ui.cells import cell_state
from ui.disputes import REASON_LIMIT, STAGE_TEXT, evidence_cid, reason_problem
from ui.history import ZERO_ADDRESS, MarketHistory, Outcome
from ui.standing import orderer_json, provider_json

SO, ALPHA, BETA, AUDITOR = "SO" * 29, "AL" * 29, "BE" * 29, "AU" * 29
CELL, ASSET = 1149015056628, 1050


def delivered_job() -> MarketHistory:
    h = MarketHistory()
    h.apply(4, "JobCreated", {
        "job_id": 1, "orderer": SO, "cell_id": CELL, "max_price": 1_000_000, "bond": 250_000,
        "commit_end": 10, "reveal_end": 15,
    })  # fmt: skip
    h.apply(16, "Awarded", {"job_id": 1, "winner": BETA, "price": 400_000, "delivery_end": 416})
    h.apply(20, "Delivered", {
        "job_id": 1, "winner": BETA, "asset": ASSET, "cell_id": CELL, "cid_digest": b"\x01" * 32,
        "content_hash": b"\x02" * 32, "coverage": 990, "resolution_mm": 50,
    })  # fmt: skip
    return h


def test_a_disputes_story_from_its_events_to_a_map_found_bad():
    h = delivered_job()
    h.apply(25, "Rejected", {
        "job_id": 1, "orderer": SO, "evidence": b"\x0e" * 32, "bond": 500_000, "deadline": 2025,
    })  # fmt: skip
    job, d = h.jobs[1], h.jobs[1].dispute
    assert job.outcome is Outcome.DISPUTED and job.outcome.active
    assert (d.stage, d.deadline, d.bond, d.evidence) == ("rejected", 2025, 500_000, "0e" * 32)
    assert cell_state(h, CELL, 26).disputed and cell_state(h, CELL, 26).state == "delivered"
    h.apply(30, "Defended", {"job_id": 1, "winner": BETA, "deadline": 2030})
    h.apply(31, "SeedRevealed", {"job_id": 1, "mix": b"\x07" * 32})
    assert (d.stage, d.mix) == ("drawing", "07" * 32)
    h.apply(32, "AuditorDrawn", {"job_id": 1, "auditor": ZERO_ADDRESS, "attempt": 0, "deadline": 0})
    assert (d.stage, d.auditor, d.attempts) == ("drawing", "", 1)  # ineligible: draw again
    h.apply(33, "AuditorDrawn", {"job_id": 1, "auditor": AUDITOR, "attempt": 1, "deadline": 9})
    assert (d.stage, d.auditor, d.deadline, d.attempts) == ("audit", AUDITOR, 9, 2)
    h.apply(40, "Reported", {
        "job_id": 1, "auditor": AUDITOR, "passes": 3, "passed": False, "report": b"\x0f" * 32,
    })  # fmt: skip
    assert (d.stage, d.passes, d.passed, d.reported_round) == ("reported", 3, False, 40)
    h.apply(60, "Resolved", {
        "job_id": 1, "outcome": mk.Outcome.MAP_BAD, "to_winner": 0, "to_orderer": 1_700_000,
        "to_auditor": 300_000, "burned": 250_000,
    })  # fmt: skip
    assert (d.stage, d.outcome, d.to_orderer, d.to_auditor) == (
        "resolved", "map_bad", 1_700_000, 300_000
    )  # fmt: skip
    assert job.outcome is Outcome.REFUNDED and ASSET not in h.assets  # the NFT is destroyed
    state = cell_state(h, CELL, 61)
    assert state.state == "unmapped" and "without a map" in state.note
    assert [x.job_id for x in h.disputes()] == [1]


def test_a_dispute_found_good_leaves_the_nft_for_the_orderer_to_collect():
    h = delivered_job()
    h.apply(25, "Rejected", {
        "job_id": 1, "orderer": SO, "evidence": b"\x0e" * 32, "bond": 500_000, "deadline": 2025,
    })  # fmt: skip
    h.apply(26, "AuditorMissed", {"job_id": 1, "auditor": AUDITOR, "burned": 1_000_000})
    h.apply(27, "Appealed", {"job_id": 1, "appellant": BETA, "deadline": 99})
    assert h.jobs[1].dispute.missed == [AUDITOR] and h.jobs[1].dispute.stage == "appealed"
    h.apply(28, "Resolved", {
        "job_id": 1, "outcome": mk.Outcome.MAP_GOOD, "to_winner": 1_000_000, "to_orderer": 0,
        "to_auditor": 0, "burned": 0,
    })  # fmt: skip
    assert (
        h.jobs[1].outcome is Outcome.FOUND_GOOD and h.assets[ASSET].state == "awaiting acceptance"
    )
    assert (
        cell_state(h, CELL, 28).state == "delivered"
        and "found the map good" in cell_state(h, CELL, 28).note
    )
    h.apply(29, "Accepted", {"job_id": 1, "orderer": SO, "asset": ASSET})
    assert h.jobs[1].outcome is Outcome.ACCEPTED and h.assets[ASSET].holder == SO


def test_every_contract_stage_has_plain_words():
    assert {s.name.lower() for s in mk.DisputeStage} | {"resolved"} == set(STAGE_TEXT)


@pytest.mark.parametrize(
    "reason, words",
    [
        (None, "give a 'reason'"),
        ("", "give a 'reason'"),
        ("  ", "give a 'reason'"),
        (42, "give a 'reason'"),
        ("two\nlines", "one line"),
        ("a\tb", "one line"),
        ("x" * (REASON_LIMIT + 1), f"at most {REASON_LIMIT}"),
    ],
)
def test_a_rejections_reason_is_required_one_line_and_limited(reason, words):
    assert words in reason_problem(reason)


def test_a_fine_reason_passes():
    assert reason_problem("x" * REASON_LIMIT) is None
    assert reason_problem("rocks missing in the north-east") is None


def test_the_cid_a_digest_names_is_the_stores_form():
    from market.content import content_cid
    from market.content.cid import parse_cid

    cid = content_cid(b'{"problems":["bad"]}')
    assert evidence_cid(bytes(parse_cid(cid).raw_digest).hex()) == str(cid)


def test_a_new_identity_shows_as_new_not_as_a_score():
    assert provider_json(None)["label"] == "new (0.5)"
    blank = mk.Reputation(*([0] * 12))
    assert provider_json(blank)["label"] == "new (0.5)" and provider_json(blank)["new"]
    won_only = mk.Reputation(2, 2, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)  # won, delivered, unsettled
    assert provider_json(won_only)["label"] == "new (0.5)"  # nothing settled yet
    record = mk.Reputation(3, 3, 3, 0, 1, 0, 0, 0, 0, 0, 0, 0)  # 3 accepted, 1 conceded
    shown = provider_json(record)
    assert shown["label"] == "0.67" and shown["score"] == mk.reputation_score(record)
    assert shown["counters"]["conceded"] == 1 and not shown["new"]
    assert orderer_json(None)["label"] == "new (0.5)"
    rejected = orderer_json(mk.OrdererRecord(3, 1, 1))
    assert rejected["label"] == "0.50" and not rejected["new"]  # 1 upheld, 1 overturned
    assert (rejected["rejections"], rejected["rejections_overturned"]) == (3, 1)

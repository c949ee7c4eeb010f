"""experiments.disputes: the market's rule scaled to k, a bad argument's one-line error, and the
parties run (experiments.dispute_market): who gains and loses, and what the records show."""

from __future__ import annotations

import pytest

from agents.reputation import from_orderer_box
from deploy.market import DEFAULT_DISPUTE_RULES
from experiments.dispute_market import (
    GREEDY_SO,
    HONEST_SO,
    Population,
    party_rows,
    reject_rate_rows,
    run,
    scenario_runs,
)
from experiments.disputes import main, market_needed


def test_the_market_rule_scales_seven_of_eight() -> None:
    assert [market_needed(k) for k in (1, 2, 4, 8, 16, 32)] == [1, 2, 4, 7, 14, 28]


def test_a_bad_mix_count_is_one_error_line(capsys) -> None:
    assert main(["--mixes", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: --mixes must be at least 1"]


# ---------------------------------------------------------------- parties (dispute_market)

FEE, APPEAL = int(DEFAULT_DISPUTE_RULES.audit_fee), int(DEFAULT_DISPUTE_RULES.appeal_fee)


@pytest.fixture(scope="module")
def scenarios():
    return dict(scenario_runs(Population()))


def rows_of(result) -> dict[str, dict]:
    return {r["party"]: r for r in party_rows(result)}


def test_with_appeals_no_cheat_gains_and_no_honest_party_loses(scenarios) -> None:
    """Seed 14, 400 jobs: the README's first table, pinned."""
    result = scenarios["appeals; robots bid for every orderer"]
    t = result.tally
    assert (t.junk_paid, t.honest_maps_lost, t.collusion_draws) == (0, 0, 0)
    assert (t.lazy_passes, t.appeals) == (69, 53)
    assert sum(result.chain.values()) == 0  # every microalgo goes somewhere
    rows = rows_of(result)
    assert rows["Alpha"]["net"] > 0 and rows["Beta"]["net"] > 0  # paid, and paid for disputes
    assert rows["Junk"]["chain"] < 0 and rows["Junk"]["net"] < rows["Junk"]["chain"]
    # the greedy orderer got no map free: it paid for every real map and lost a bond per
    # overturned rejection; what its own (right) appeals won back is the audit fee less the
    # appeal fee
    greedy = result.standings().orderers[GREEDY_SO]

    def appeals_by(orderer: str) -> int:
        return sum(
            1 for e in result.events if e.name == "Appealed" and e.args["appellant"] == orderer
        )

    assert rows["SO greedy"]["net"] <= (
        -greedy.rejections_overturned * 500_000 + appeals_by(GREEDY_SO) * (FEE - APPEAL)
    )
    # the honest orderer, beyond its maps: each appeal against a wrong pass costs the appeal
    # fee and brings back the overturned auditor's fee
    assert rows["SO honest"]["net"] == appeals_by(HONEST_SO) * (FEE - APPEAL) == 2_600_000
    # the lazy auditor is paid only for the passes that stood (good maps it never looked at):
    # each pass the arbiter overturned earned it nothing
    assert rows["Lazy"]["chain"] == (69 - 46) * FEE and rows["Lazy"]["drive"] == 0


def test_reputation_separates_the_cheats_when_wrongs_are_appealed(scenarios) -> None:
    rows = rows_of(scenarios["appeals; robots bid for every orderer"])
    assert rows["SO greedy"]["score"] < 0.6 < 0.9 < rows["SO honest"]["score"]
    assert rows["Junk"]["score"] < 0.2 < 0.9 < min(rows["Alpha"]["score"], rows["Beta"]["score"])
    honest_auditors = [rows[c]["audit_score"] for c in ("Alpha", "Beta", "Junk")]
    assert rows["Lazy"]["audit_score"] < 0.4 < 0.8 < min(honest_auditors)
    # without appeals nobody overturns the lazy auditor: its record looks perfect, junk is paid
    quiet = scenarios["no appeals"]
    assert rows_of(quiet)["Lazy"]["audit_score"] > 0.98 and quiet.tally.junk_paid == 53


def test_robots_with_a_minimum_stop_serving_the_greedy_orderer(scenarios) -> None:
    gated = scenarios["appeals; Alpha and Beta skip orderers scoring below 0.6"]
    assert gated.tally.skipped[HONEST_SO] == 0 and gated.tally.skipped[GREEDY_SO] == 21
    assert gated.tally.maps[GREEDY_SO] < scenarios["no appeals"].tally.maps[GREEDY_SO]


def test_the_greedier_the_orderer_the_more_it_loses_and_the_lower_it_scores() -> None:
    rows = reject_rate_rows(Population())
    assert [r["p"] for r in rows] == [0.1, 0.25, 0.5, 1.0]
    nets, scores = [r["net"] for r in rows], [round(r["score"], 2) for r in rows]
    assert nets == sorted(nets, reverse=True) and nets[-1] < nets[0] < 0
    assert scores == [0.83, 0.68, 0.54, 0.31]
    assert all(r["honest_score"] > 0.95 for r in rows)  # the honest orderer's record is apart
    assert {(r["junk_paid"], r["honest_maps_lost"]) for r in rows} == {(0, 0)}


def test_the_events_and_the_counter_boxes_tell_the_same_record() -> None:
    result = run(Population(jobs=120, seed=3))
    for so, box in result.counters.items():
        from_events = result.standings().orderers[so]
        from_box = from_orderer_box(box)
        assert (from_events.rejections, from_events.rejections_upheld) == (
            from_box.rejections,
            from_box.rejections_upheld,
        )
        assert from_events.rejections_overturned == from_box.rejections_overturned


def test_parties_cli_writes_its_table_and_refuses_a_bad_rate(tmp_path, capsys) -> None:
    assert main(["--parties", "--jobs", "30", "--out", str(tmp_path)]) == 0
    table = (tmp_path / "parties.md").read_text()
    assert "| SO greedy |" in table and "30 jobs, seed 14" in table
    assert "**The greedy orderer against its rate p**" in table
    capsys.readouterr()
    assert main(["--parties", "--reject-rate", "1.5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: --reject-rate is a probability, 0..1 (got 1.5)"]

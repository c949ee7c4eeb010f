"""benchmarks/market_scale.py at its quick size (2 robots of 2 companies, 1 orderer, 2 jobs, on a
devnet of its own, as the benchmark runs every size), and the rules its figures are read by."""

from __future__ import annotations

import contextlib
import io
import json
import re
import struct
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from benchmarks import market_scale as ms  # noqa: E402
from market.client import Event, MarketEvent  # noqa: E402

# One worker runs the quick size once (the module fixture) and every test reads it.
pytestmark = pytest.mark.xdist_group("market_scale")

QUICK = ["--sizes", "2", "--companies", "2", "--orderers", "1", "--jobs", "2", "--timeout", "300"]


@pytest.fixture(scope="module")
def quick(tmp_path_factory) -> tuple[int, str, Path]:
    """(exit code, what it printed, its --out folder) of one quick-size run."""
    out = tmp_path_factory.mktemp("market_scale")
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        code = ms.main([*QUICK, "--out", str(out)])
    return code, printed.getvalue(), out


def figures(out: Path) -> dict:
    def no_nan(text: str) -> None:
        raise AssertionError(f"{text} in the JSON")

    return json.loads((out / "robots-002.json").read_text(), parse_constant=no_nan)


def printed_value(text: str, label: str) -> str:
    """The first number printed after `label` on its line."""
    match = re.search(rf"^\s*{re.escape(label)}\s+(-?[\d.]+)", text, re.MULTILINE)
    assert match, f"no line {label!r} in:\n{text}"
    return match.group(1)


@pytest.mark.devnet
def test_every_job_settles_with_nothing_expired_or_forfeited(quick) -> None:
    code, text, out = quick
    f = figures(out)
    assert code == 0, text
    assert (f["jobs_created"], f["jobs_awarded"], f["jobs_settled"]) == (2, 2, 2)
    assert f["expired"] == {"total": 0, "no_timely_bid": 0, "voided": 0}
    assert f["forfeits"]["honest_count"] == f["forfeits"]["cheater_count"] == 0
    assert f["burned_microalgo"] == 0
    assert f["robot_processes_alive"] == 2
    assert "FAILED" not in text


@pytest.mark.devnet
def test_conservation_is_exact_to_the_microalgo(quick) -> None:
    _, text, out = quick
    f = figures(out)
    assert f["conservation_gap_microalgo"] == 0
    # 2 robots, 1 orderer and the app; every job's groups paid fees (at least create and accept)
    assert f["accounts"] == 4 and f["fees_microalgo"] >= 2 * 2 * 1000
    assert re.search(r"conservation\s+exact \(4 accounts", text)


@pytest.mark.devnet
def test_the_figures_printed_are_the_ones_written(quick) -> None:
    _, text, out = quick
    f = figures(out)
    assert float(printed_value(text, "jobs settled per minute")) == f["jobs_settled_per_min"]
    assert float(printed_value(text, "rounds per settled job")) == f["rounds_per_settled_job"]
    assert (
        float(printed_value(text, "algod requests per agent per round"))
        == f["requests_per_agent_per_round"]
    )
    assert int(printed_value(text, "jobs expired")) == 0
    assert int(printed_value(text, "bonds forfeited, honest")) == 0
    assert int(printed_value(text, "bonds forfeited, cheaters")) == 0
    assert f"median {f['algod_status_ms']['median']} ms" in text
    assert f"RSS {f['robot_rss_mib']:.0f} MiB" in text
    assert "[2 robots]" in text and "2/2 jobs settled" in text  # the progress, per size
    for kind in ("commit", "reveal"):  # every bid landed inside its window
        lag = f["bid_lag_rounds"][kind]
        assert lag["count"] >= 2 and 0 <= lag["median"] <= lag["max"] <= lag["window"], kind


@pytest.mark.devnet
def test_the_figures_are_measured_not_assumed(quick) -> None:
    f = figures(quick[2])
    # a job needs its commit and reveal windows (8 + 8 rounds) before it can be awarded
    assert f["rounds"] > 16 and f["rounds_per_settled_job"] == round(f["rounds"] / 2, 1)
    assert f["jobs_settled_per_min"] == pytest.approx(2 / (f["wall_s"] / 60), rel=0.01)
    assert f["agents"] == 3 and f["agent_requests"] > f["rounds"]  # every agent reads each round
    assert f["requests_by_route"]["POST /v2/transactions"] >= 2 * 2  # create + accept per job
    assert not any(route in f["requests_by_route"] for route in ms.OWN_ROUTES)
    assert 20 < f["robot_rss_mib"] <= f["robot_rss_max_mib"] < 2000
    assert f["robot_cpu_s"] > 0 and f["devnet_cpu_pct"] > 0
    assert 0 < f["algod_status_ms"]["median"] <= f["algod_status_ms"]["p95"]
    reaction = f["robot_reaction"]  # the robots' ticks that acted (bids, deliveries) were read
    assert reaction["ticks"] >= 2 and 0 <= reaction["median_s"] <= reaction["max_s"] < f["wall_s"]
    assert f["algod_status_ms"]["count"] >= 3  # its polls through the ordering, each timed
    evaluator = f["evaluator_ms"]  # the devnet's own time a block, at each progress line
    assert evaluator["samples"] and all(ms > 0 for _, ms in evaluator["samples"])
    assert evaluator["first"] > 0 and evaluator["last"] > 0


@pytest.mark.devnet
def test_the_progress_lines_name_the_devnets_time_a_block(quick) -> None:
    _, text, out = quick
    f = figures(out)
    assert re.search(r"jobs settled, .* the devnet's blocks \d+ ms each", text)
    assert f"the devnet's evaluator, a block    {f['evaluator_ms']['first']} ms" in text


@pytest.mark.devnet
def test_the_growth_plot_is_drawn(quick) -> None:
    _, text, out = quick
    png = (out / "growth.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = struct.unpack(">II", png[16:24])
    assert (width, height) == (1700, 700)  # eight panels, 17 x 7 in at 100 dpi
    assert f"growth plots of 1 size(s) (2 robots): {out / 'growth.png'}" in text


@pytest.mark.devnet
def test_the_run_as_it_went_is_kept_and_drawn(quick, tmp_path) -> None:
    """Each progress line is a point of the timeline (JSON), drawn as the run's picture; and
    `--draw-timelines` draws saved runs together."""
    _, text, out = quick
    f = figures(out)
    timeline = f["timeline"]
    assert len(timeline) >= 2
    assert [p["s"] for p in timeline] == sorted(p["s"] for p in timeline)
    assert [p["round"] for p in timeline] == sorted(p["round"] for p in timeline)
    assert timeline[-1]["settled"] == f["jobs_settled"] == 2 and timeline[0]["settled"] <= 2
    assert all(p["expired"] == 0 for p in timeline)
    lines = re.findall(r"\[2 robots\] +\d+ s, round (\d+): (\d+)/2 jobs settled", text)
    assert [(p["round"], p["settled"]) for p in timeline] == [(int(r), int(n)) for r, n in lines]
    picture = out / "timeline-002.png"
    assert picture.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"the run as it went                 {picture}" in text

    json_path = out / "robots-002.json"
    assert (
        ms.main(["--draw-timelines", str(json_path), str(json_path), "--out", str(tmp_path)]) == 0
    )
    png = (tmp_path / "timelines.png").read_bytes()
    assert struct.unpack(">II", png[16:24]) == (1700, 480)  # three panels, 17 x 4.8 in


def test_drawing_timelines_of_a_run_without_one_is_one_clear_error(tmp_path, capsys) -> None:
    old = tmp_path / "robots-100.json"
    old.write_text(json.dumps({"size": {"robots": 100, "jobs": 1000}}))
    assert ms.main(["--draw-timelines", str(old), "--out", str(tmp_path)]) == 2
    assert (
        capsys.readouterr().out
        == f"error: {old} has no timeline (a run before the benchmark kept one)\n"
    )
    missing = tmp_path / "nowhere.json"
    assert ms.main(["--draw-timelines", str(missing), "--out", str(tmp_path)]) == 2
    assert capsys.readouterr().out.startswith(f"error: {missing}: ")
    assert not (tmp_path / "timelines.png").exists()


# ------------------------------------------------------------------ the rules, without a chain


def event(rnd: int, name: str, **args) -> MarketEvent:
    return MarketEvent(rnd, Event(name, args))


def test_expired_jobs_tell_a_missing_bid_from_a_voided_auction() -> None:
    events = [
        event(5, "Expired", job_id=1, bids=0, reveals=0),  # nobody bid in time
        event(6, "Expired", job_id=2, bids=2, reveals=0),  # bids committed, none revealed
        event(7, "Expired", job_id=3, bids=3, reveals=2),  # one left sealed: voided
        event(8, "Awarded", job_id=4, winner="W", price=1, delivery_end=99),
    ]
    assert ms.expired_jobs(events) == {"total": 3, "no_timely_bid": 2, "voided": 1}


def test_bid_timing_counts_rounds_into_each_window() -> None:
    events = [
        event(10, "JobCreated", job_id=1, commit_end=18, reveal_end=26),
        event(12, "BidCommitted", job_id=1, bidder="A", seq=0),  # 2 rounds after creation
        event(18, "BidCommitted", job_id=1, bidder="B", seq=1),  # the window's last round
        event(19, "BidRevealed", job_id=1, bidder="A", price=1),  # the reveal window's first
        event(25, "BidRevealed", job_id=1, bidder="B", price=2),
    ]
    assert ms.bid_timing(events) == {
        "commit": {"count": 2, "median": 5, "max": 8, "window": 8},
        "reveal": {"count": 2, "median": 3, "max": 6, "window": 7},
    }


def local_ts(hms: str) -> int:
    """Today's timestamp of a local time of day, as the robots' logs write it."""
    day = time.localtime()
    h, m, s = map(int, hms.split(":"))
    return int(time.mktime((day.tm_year, day.tm_mon, day.tm_mday, h, m, s, 0, 0, -1)))


def test_reaction_is_the_time_from_the_block_a_tick_read_to_its_last_action() -> None:
    log = "\n".join(
        [
            "00:49:00 r001: r001 of Company 1 starting: account ABC",
            "00:49:08 r001: round 57: job 5: commit failed, will retry",
            "00:49:08 r001: round 57: job 6: commit failed, will retry",
            "00:49:21 r001: round 64: job 5: commit window closed before the commitment landed",
            "00:49:30 r001: round 70: watching the market",  # a round before the ordering
        ]
    )
    blocks = {57: local_ts("00:48:55"), 64: local_ts("00:49:18")}
    assert sorted(ms.reaction_seconds(log, blocks)) == [3, 13]
    # a tick across midnight
    late = {9: local_ts("23:59:58")}
    assert ms.reaction_seconds("00:00:03 r002: round 9: job 1: revealed our bid", late) == [5]
    figures = ms.reaction_figures([3, 13], round_interval_s=2.0)
    assert figures == {"ticks": 2, "median_s": 8.0, "p95_s": 13, "max_s": 13, "max_rounds": 6.5}


def test_forfeits_are_named_by_whose_bond_it_was() -> None:
    events = [
        event(1, "JobCreated", job_id=1, orderer="SO"),
        event(1, "JobCreated", job_id=2, orderer="SO"),
        event(3, "Awarded", job_id=1, winner="HONEST", price=1, delivery_end=9),
        event(3, "Awarded", job_id=2, winner="CHEAT", price=1, delivery_end=9),
        event(4, "BidSettled", job_id=1, bidder="CHEAT", refunded=0, burned=100),
        event(4, "BidSettled", job_id=1, bidder="OTHER", refunded=5, burned=0),
        event(9, "Reclaimed", job_id=1, orderer="SO", amount=7, burned=200),  # late winner
        event(9, "Resolved", job_id=2, outcome=0, burned=30),  # map bad: the winner's bond
        event(9, "Resolved", job_id=1, outcome=1, burned=4),  # map good: the orderer's part
    ]
    burns = ms.forfeits_by_party(events)
    assert sorted(burns) == [("CHEAT", 30), ("CHEAT", 100), ("HONEST", 200), ("SO", 4)]
    assert ms.forfeit_figures(burns, cheaters={"CHEAT"}, total_burned=340) == {
        "honest_count": 2,
        "honest_microalgo": 204,
        "cheater_count": 2,
        "cheater_microalgo": 130,
        "unattributed_microalgo": 6,  # burned, but no event says whose
    }


def passing() -> dict:
    return {
        "size": {"robots": 8, "companies": 8, "orderers": 4, "jobs": 40},
        "timed_out": False,
        "jobs_settled": 40,
        "expired": {"total": 0},
        "forfeits": {"honest_count": 0, "unattributed_microalgo": 0, "cheater_count": 3},
        "conservation_gap_microalgo": 0,
        "robot_processes_alive": 8,
    }


@pytest.mark.parametrize(
    ("change", "named"),
    [
        ({"timed_out": True}, "timed out"),
        ({"jobs_settled": 38}, "2 job(s) not settled"),
        ({"expired": {"total": 1}}, "1 job(s) expired"),
        ({"forfeits": {"honest_count": 1, "unattributed_microalgo": 0}}, "honest bonds forfeited"),
        ({"forfeits": {"honest_count": 0, "unattributed_microalgo": 5}}, "honest bonds forfeited"),
        ({"conservation_gap_microalgo": -1}, "conservation off"),
        ({"robot_processes_alive": 7}, "1 robot(s) exited"),
    ],
)
def test_a_failed_run_names_what_failed(change: dict, named: str) -> None:
    assert ms.failures(passing()) == []  # a cheater's forfeit fails nothing
    assert ms.failures({**passing(), **change}) == [named]


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["--sizes", "8,x"], "--sizes must be whole numbers"),
        (["--sizes", "8,0"], "--sizes must be at least 1"),
        (["--sizes", "8,32", "--jobs", "1,2,3"], "--jobs names 3 counts for 2 sizes"),
        (["--robots", "2", "--companies", "3"], "--companies cannot exceed --robots"),
        (["--round-s", "0"], "--round-s positive"),
        (["--delivery-rounds", "19"], "--delivery-rounds must be 20 to 200000"),
    ],
)
def test_bad_options_are_one_error_line(argv: list[str], says: str, capsys, tmp_path) -> None:
    assert ms.main([*argv, "--out", str(tmp_path / "out")]) == 2
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and says in lines[0], lines
    assert not (tmp_path / "out").exists()  # refused before anything ran


def test_sizes_share_the_jobs_and_cap_the_companies() -> None:
    args = ms.argparse.Namespace(
        sizes="2,8,16",
        robots=4,
        jobs="40",
        companies=8,
        orderers=4,
        block_ms=100,
        round_s=0.5,
        delivery_rounds=400,
        batch=0,
        steady=False,
        reach_m=0.0,
    )
    assert ms.sizes_from(args) == [
        ms.Size(2, 2, 4, 40),
        ms.Size(8, 8, 4, 40),
        ms.Size(16, 8, 4, 40),
    ]
    args.jobs = "10,40,80"
    assert [s.jobs for s in ms.sizes_from(args)] == [10, 40, 80]

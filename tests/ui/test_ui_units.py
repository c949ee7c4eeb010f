"""The dashboard's parts that need no chain: the market history from events, cell states, the
area's geometry, the robots' status files, the acceptance policy, the server's guards, the CLI's
errors and the colours' contrast."""

from __future__ import annotations

import json
import re
import threading
import urllib.error
import urllib.request
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from agents.orderer.state import JobState, OrderedJob
from agents.robot.status import parse_status
from sim.grid import GoldbergGrid, GridError
from sim.scenario import scenario_from_dict
from ui.__main__ import main
from ui.area import MAX_RINGS, area_around, site_area, site_frame
from ui.cells import STATES, cell_state, cell_states
from ui.history import MarketHistory, Outcome, auction_phase
from ui.orderer import AcceptancePolicy, DashboardOrderer
from ui.robots import read_robots
from ui.server import make_server

MOON = GoldbergGrid(302_078, 0, 1_737_400.0)
SO, ALPHA, BETA, BUYER = "SO" * 29, "AL" * 29, "BE" * 29, "BU" * 29
CELL, OTHER = 1149015056628, 1149015056629


def created(job_id: int, cell: int = CELL, commit_end: int = 10, reveal_end: int = 15) -> dict:
    return {
        "job_id": job_id,
        "orderer": SO,
        "cell_id": cell,
        "max_price": 1_000_000,
        "bond": 250_000,
        "commit_end": commit_end,
        "reveal_end": reveal_end,
    }


def delivered(job_id: int, asset: int, cell: int = CELL, winner: str = BETA) -> dict:
    return {
        "job_id": job_id,
        "winner": winner,
        "asset": asset,
        "cell_id": cell,
        "cid_digest": b"\x01" * 32,
        "content_hash": b"\x02" * 32,
        "coverage": 990,
        "resolution_mm": 50,
    }


def one_auction() -> MarketHistory:
    h = MarketHistory()
    h.apply(3, "ProviderRegistered", {"provider": ALPHA, "name": "Alpha Robotics"})
    h.apply(4, "JobCreated", created(1))
    h.apply(5, "BidCommitted", {"job_id": 1, "bidder": ALPHA, "seq": 0})
    h.apply(6, "BidCommitted", {"job_id": 1, "bidder": BETA, "seq": 1})
    return h


# ---------------------------------------------------------------------- history and cell states


def test_auction_phases_follow_the_contracts_window_checks():
    # A transaction sent after round r runs in round r + 1: a commit lands while r + 1 <= end.
    assert [auction_phase(r, 10, 15) for r in (4, 9, 10, 14, 15, 40)] == [
        "commit",
        "commit",
        "reveal",
        "reveal",
        "closing",
        "closing",
    ]


def test_a_jobs_story_from_its_events():
    h = one_auction()
    job = h.jobs[1]
    assert job.phase(8) == "commit" and job.reveals == 0
    assert all(b.price is None for b in job.bids.values())  # sealed: no price known
    h.apply(11, "BidRevealed", {"job_id": 1, "bidder": BETA, "price": 140_000})
    h.apply(12, "BidRevealed", {"job_id": 1, "bidder": ALPHA, "price": 190_000})
    assert job.phase(12) == "reveal" and job.reveals == 2
    h.apply(16, "Awarded", {"job_id": 1, "winner": BETA, "price": 140_000, "delivery_end": 416})
    h.apply(16, "BidSettled", {"job_id": 1, "bidder": ALPHA, "refunded": 250_000, "burned": 0})
    assert (job.outcome, job.winner, job.price, job.awarded_round) == (
        Outcome.AWARDED,
        BETA,
        140_000,
        16,
    )
    assert job.bids[ALPHA].refunded == 250_000 and job.bids[BETA].refunded is None
    h.apply(20, "Delivered", delivered(1, 1050))
    assert job.phase(21) == "delivered" and job.asset == 1050 and job.coverage_permille == 990
    assert h.assets[1050].state == "awaiting acceptance" and h.assets[1050].holder == ""
    h.apply(22, "Paid", {"job_id": 1, "winner": BETA, "amount": 140_000})
    h.apply(22, "Accepted", {"job_id": 1, "orderer": SO, "asset": 1050})
    assert job.outcome is Outcome.ACCEPTED and job.finished_round == 22
    assert (h.assets[1050].holder, h.assets[1050].state) == (SO, "held")
    assert h.providers[ALPHA].name == "Alpha Robotics"
    assert h.events_seen == 11


def test_listings_sales_and_surveys_from_events():
    h = MarketHistory()
    h.apply(2, "Published", {**delivered(0, 1020, OTHER, ALPHA), "publisher": ALPHA})
    h.apply(2, "Listed", {"asset": 1020, "cell_id": OTHER, "seller": ALPHA, "price": 90_000})
    assert h.assets[1020].job_id == 0 and h.assets[1020].state == "listed"
    assert h.listings_of_cell(OTHER)[0].price == 90_000
    h.apply(5, "Sold", {"asset": 1020, "cell_id": OTHER, "seller": ALPHA, "buyer": BUYER,
                        "price": 90_000})  # fmt: skip
    assert h.listings == {} and h.assets[1020].holder == BUYER
    assert [(s.buyer, s.price) for s in h.sales] == [(BUYER, 90_000)]
    h.apply(6, "Listed", {"asset": 1020, "cell_id": OTHER, "seller": BUYER, "price": 70_000})
    h.apply(7, "Delisted", {"asset": 1020, "cell_id": OTHER, "seller": BUYER})
    assert h.listings == {} and h.assets[1020].holder == BUYER
    h.apply(8, "BidCommitted", {"job_id": 99, "bidder": ALPHA, "seq": 0})  # before the history
    h.apply(9, "SomethingNew", {"x": 1})
    assert 99 not in h.jobs and h.events_seen == 6


def test_cell_states_most_pressing_first():
    h = one_auction()
    assert cell_state(h, CELL, 8).state == "commit"
    assert cell_state(h, CELL, 12).state == "reveal"
    assert cell_state(h, CELL, 15).state == "open"  # windows over, not closed yet
    h.apply(9, "Listed", {"asset": 1020, "cell_id": CELL, "seller": ALPHA, "price": 90_000})
    assert cell_state(h, CELL, 12).state == "reveal"  # the running auction beats the listing
    h.apply(16, "Awarded", {"job_id": 1, "winner": BETA, "price": 140_000, "delivery_end": 416})
    h.apply(20, "Delivered", delivered(1, 1050))
    assert cell_state(h, CELL, 21).state == "delivered"
    h.apply(22, "Accepted", {"job_id": 1, "orderer": SO, "asset": 1050})
    listed = cell_state(h, CELL, 23)
    assert (listed.state, listed.listing_price, listed.asset) == ("listed", 90_000, 1050)
    h.apply(24, "Delisted", {"asset": 1020, "cell_id": CELL, "seller": ALPHA})
    assert cell_state(h, CELL, 25).state == "accepted"
    h.apply(30, "JobCreated", created(2, OTHER, 40, 45))
    h.apply(46, "Expired", {"job_id": 2, "orderer": SO, "bids": 0, "reveals": 0})
    h.apply(47, "Reclaimed", {"job_id": 2, "orderer": SO, "amount": 1_000_000})
    assert h.jobs[2].outcome is Outcome.RECLAIMED
    states = cell_states(h, 50, queued=[CELL + 7])
    assert states[OTHER].state == "unmapped" and "ended without a map" in states[OTHER].note
    assert states[CELL + 7].state == "queued"
    assert set(STATES) >= {s.state for s in states.values()}
    assert states[CELL].to_json()["label"] == STATES["accepted"]


# ---------------------------------------------------------------------- area geometry


def test_site_area_uses_the_frame_the_robots_poses_are_in():
    cells = [int(c) for c in MOON.disk(CELL, 2)]
    scenario = scenario_from_dict(
        {
            "hexagons": {"layout": "grid", "body": "moon", "edge_m": 4.0, "cells": cells},
            "robots": [{"name": "r", "start": [0.0, 0.0, 0.0]}],
        }
    )
    area = site_area(MOON, cells, rings=1)
    assert len(area.cells) == 37 and area.site_cells == frozenset(cells)
    polygons = {int(c): p for c, p in zip(area.cells, area.polygons, strict=True)}
    for hexagon in scenario.hexagons:
        np.testing.assert_allclose(polygons[int(hexagon.id)], hexagon.polygon, atol=1e-9)
    data = area.to_json()
    assert sum(c["in_site"] for c in data["cells"]) == 19
    assert data["bbox"][0] < -15 and data["bbox"][2] > 15  # metres, around the origin


def test_an_area_around_a_pentagon_and_robot_positions_carried_between_frames():
    pentagon = int(MOON.pentagons()[7])
    area = area_around(MOON, pentagon, 1)
    polys = dict(zip((int(c) for c in area.cells), area.polygons, strict=True))
    assert len(polys) == 6 and len(polys[pentagon]) == 5
    cells = [int(c) for c in MOON.disk(CELL, 2)]
    site = site_frame(MOON, cells)
    around = area_around(MOON, OTHER, 2, cells)
    xy = np.array([[3.0, -2.0], [-7.5, 4.25]])
    moved = around.project_from(site, xy)
    lat, lon = site.to_latlon(xy[:, 0], xy[:, 1])
    x, y = around.frame.to_local(lat, lon)
    np.testing.assert_allclose(moved, np.stack([x, y], axis=1), atol=1e-6)
    assert site_area(MOON, cells).project_from(site, xy) is not None
    far = area_around(MOON, int(MOON.pentagons()[11]), 0)  # the other side of the Moon
    assert far.project_from(site, xy) is None


@pytest.mark.parametrize("rings", [-1, MAX_RINGS + 1, 1.5, True])
def test_area_rings_are_bounded(rings):
    with pytest.raises(GridError, match="rings"):
        area_around(MOON, CELL, rings)


def test_area_around_an_invalid_cell_is_refused():
    with pytest.raises(GridError, match="not a cell"):
        area_around(MOON, 7, 1)


# ---------------------------------------------------------------------- robots' status files


def status(**over) -> dict:
    base = {
        "robot": "alpha-1",
        "company": "Alpha Robotics",
        "address": ALPHA,
        "app_id": 1001,
        "round": 50,
        "updated": 1000.0,
        "pose": [1.5, -2.0, 0.3],
        "queue": [4],
        "last_path": [[0.0, 0.0], [1.5, -2.0]],
        "jobs": {"4": {"cell_id": CELL, "phase": "won", "price": 1, "asset": 0}},
    }
    return base | over


def test_a_status_file_is_read_as_published():
    r = parse_status(status())
    assert (r.name, r.x, r.y, r.heading_rad, r.queue) == ("alpha-1", 1.5, -2.0, 0.3, [4])
    assert r.last_path == [[0.0, 0.0], [1.5, -2.0]] and r.age_s(now=1004.0) == 4.0


@pytest.mark.parametrize(
    ("bad", "words"),
    [
        ({"pose": [1.0, 2.0]}, "pose"),
        ({"pose": [1.0, "x", 0.0]}, "pose"),
        ({"pose": [1.0, float("nan"), 0.0]}, "pose"),
        ({"last_path": [[1.0]]}, "last_path"),
        ({"robot": ""}, "name"),
    ],
)
def test_a_bad_status_file_says_what_is_wrong(bad, words):
    with pytest.raises(ValueError, match=words):
        parse_status(status(**bad))


def test_robots_folder_reports_unreadable_files_and_skips_other_markets(tmp_path: Path):
    for name, content in {
        "alpha-1": json.dumps(status()),
        "beta-1": json.dumps(status(robot="beta-1", address=BETA, app_id=9999)),
        "gamma-1": "{half a file",
    }.items():
        (tmp_path / name).mkdir()
        (tmp_path / name / "status.json").write_text(content)
    report = read_robots(tmp_path, 1001)
    assert [r.name for r in report.robots] == ["alpha-1"]
    assert len(report.problems) == 1 and "gamma-1" in report.problems[0]
    missing = read_robots(tmp_path / "nope", 1001)
    assert missing.robots == [] and "does not exist" in missing.problems[0]
    assert read_robots(None, 1001).problems == []


# ---------------------------------------------------------------------- acceptance policy


class _RefusingMarket:
    def accept(self, sender, job_id):
        raise RuntimeError("logic eval error: not delivered")


def test_a_manual_order_holds_its_validated_deliveries_until_accept_now(tmp_path: Path):
    agent = DashboardOrderer.__new__(DashboardOrderer)  # no chain: only the policy is exercised
    agent.policy = AcceptancePolicy(tmp_path / "dashboard.json")
    agent.market, agent.address = _RefusingMarket(), SO
    agent.save = lambda: None
    agent.policy.hold(2)
    held = OrderedJob(job_id=7, cell_id=CELL, order_id=2, state=JobState.DELIVERED)
    assert agent.accept_delivery(held) == ""  # nothing sent: the person decides
    assert agent.awaiting_acceptance(held) and held.state is JobState.DELIVERED
    automatic = OrderedJob(job_id=8, cell_id=OTHER, order_id=1, state=JobState.DELIVERED)
    assert "accept failed" in agent.accept_delivery(automatic)  # the agent's own acceptance
    assert not agent.awaiting_acceptance(automatic)
    assert "accept failed" in agent.accept_now(held)  # the click goes to the chain
    reloaded = AcceptancePolicy(tmp_path / "dashboard.json")
    assert reloaded.manual_orders == {2} and reloaded.waiting == {7}  # survives a restart
    reloaded.release(7)
    assert AcceptancePolicy(tmp_path / "dashboard.json").waiting == set()


# ---------------------------------------------------------------------- the server's guards


@pytest.fixture(scope="module")
def bare_server():
    """The server with a dashboard that must never be reached by these requests."""
    server = make_server(SimpleNamespace(), "127.0.0.1", 0)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield server
    server.shutdown()
    server.server_close()


def request(server, method, path, body=None, headers=None):
    req = urllib.request.Request(server.url.rstrip("/") + path, data=body, method=method)
    for k, v in (headers or {}).items():
        req.add_header(k, v)
    try:
        with urllib.request.urlopen(req, timeout=10) as resp:
            return resp.status, dict(resp.headers), resp.read()
    except urllib.error.HTTPError as err:
        return err.code, dict(err.headers), err.read()


def test_pages_are_served_with_a_strict_content_security_policy(bare_server):
    status, headers, body = request(bare_server, "GET", "/")
    assert status == 200 and b'<script src="/static/app.js" defer>' in body
    assert "script-src 'self'" in headers["Content-Security-Policy"]
    assert headers["X-Content-Type-Options"] == "nosniff"
    status, headers, _ = request(bare_server, "GET", "/static/app.js")
    assert status == 200 and headers["Content-Type"].startswith("text/javascript")
    status, headers, body = request(bare_server, "HEAD", "/static/style.css")
    assert status == 200 and body == b"" and int(headers["Content-Length"]) > 1000


def test_no_external_resources_in_the_front_end():
    static = Path(__file__).resolve().parents[2] / "ui" / "static"
    for file in static.iterdir():
        text = file.read_text()
        assert not re.search(r"https?://(?!www\.w3\.org/2000/svg)", text), file.name
        assert "@import" not in text and "@font-face" not in text


@pytest.mark.parametrize(
    ("method", "path", "body", "headers", "status"),
    [
        ("GET", "/api/network", None, {"Host": "attacker.example"}, 403),
        ("POST", "/api/quote", b"{}", {"Content-Type": "text/plain"}, 415),
        (
            "POST",
            "/api/quote",
            b"{}",
            {"Content-Type": "application/json", "Origin": "http://attacker.example"},
            403,
        ),  # fmt: skip
        ("GET", "/api/none", None, None, 404),
        ("PUT", "/api/orders", b"{}", None, 405),
        ("GET", "/static/missing.js", None, None, 404),
    ],
)
def test_requests_a_page_of_ours_could_not_make_are_refused(
    bare_server, method, path, body, headers, status
):
    got, _, payload = request(bare_server, method, path, body, headers)
    assert got == status
    assert set(json.loads(payload)) == {"error"}


# ---------------------------------------------------------------------- colours and the CLI


def _luminance(hex_colour: str) -> float:
    rgb = [int(hex_colour[i : i + 2], 16) / 255 for i in (1, 3, 5)]
    lin = [c / 12.92 if c <= 0.03928 else ((c + 0.055) / 1.055) ** 2.4 for c in rgb]
    return 0.2126 * lin[0] + 0.7152 * lin[1] + 0.0722 * lin[2]


def test_cell_labels_keep_aa_contrast_on_every_state_colour():
    css = (Path(__file__).resolve().parents[2] / "ui" / "static" / "style.css").read_text()
    colours = dict(re.findall(r"--([\w-]+):\s*(#[0-9a-fA-F]{6})", css))
    ink = _luminance(colours["ink"])
    states = {k[2:]: v for k, v in colours.items() if k.startswith("s-")}
    assert set(states) == set(STATES)  # one colour per state the map can show
    for name, colour in states.items():
        ratio = (max(ink, _luminance(colour)) + 0.05) / (min(ink, _luminance(colour)) + 0.05)
        assert ratio >= 4.5, f"{name}: contrast {ratio:.2f}"


def test_cli_errors_are_one_line_and_a_non_zero_exit(tmp_path, capsys, monkeypatch):
    with pytest.raises(SystemExit) as exc:
        main([])
    assert exc.value.code == 2 and "--orderer-config" in capsys.readouterr().err
    assert main(["--orderer-config", str(tmp_path / "none.toml")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "does not exist" in err
    monkeypatch.setenv("ALGOD_SERVER", "http://127.0.0.1")
    monkeypatch.setenv("ALGOD_PORT", "9")  # discard: nothing listens
    (tmp_path / "so.toml").write_text('name = "so"\n[account]\nmnemonic_env = "NONE"\n')
    assert main(["--orderer-config", str(tmp_path / "so.toml")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot reach algod" in err
    with pytest.raises(SystemExit):
        main(["--orderer-config", "so.toml", "--port", "70000"])

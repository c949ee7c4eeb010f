"""The dashboard's dispute path and reputation against the chain (issue 14).

A rejection from the dashboard goes through the orderer agent's own rejection on the sandbox
market (a real robot's delivery). The rest of a dispute (defence, seed, draw, report, appeal,
ruling) takes the market's real windows, hours long, so it is driven with `market.client.Market`
calls on a second market of the same devnet with short windows and an arbiter of the test's, and
its own dashboard: the panel's stage, deadline, spots, scores, outcome and reputation must be what
the boxes, the blocks and the events say. A second market keeps the sandbox's two providers the
only ones there (other tests count them).
"""

from __future__ import annotations

import hashlib
import json
import re
import threading
import time
import urllib.request
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pytest
import test_ui_browser as browser_tests
from algosdk import mnemonic
from deadlines import seconds
from playwright.sync_api import expect

from agents.accounts import write_mnemonic_file
from agents.audit import sample_spots
from deploy.market import DEFAULT_RULES, MarketConfig, deploy_market, dispute_rules
from deploy.network import dispenser, new_funded_account
from fleet.folder import toml_text
from market import client as mk
from market.content import LocalContentStore, content_cid
from market.content.cid import parse_cid
from sim.external_map import cell_polygon
from ui.__main__ import build_dashboard
from ui.disputes import REASON_LIMIT
from ui.server import make_server

pytestmark = [pytest.mark.devnet, pytest.mark.slow]

ALGO = 1_000_000


def dispute_cell(live) -> int:
    """A site cell only this test orders (see test_ui_workflow.money_cell: others[0..3] and
    the last two are other tests')."""
    others = [
        c for c in live.box.site_cells if c not in live.box.seven and c != live.box.listed_cell
    ]
    return others[4]


def _job_of(live, order_id: int, cell: int) -> dict | None:
    _, orders = live.call("GET", "/api/orders")
    order = next(o for o in orders["orders"] if o["order_id"] == order_id)
    return next(c for c in order["cells"] if c["cell_id"] == cell).get("job")


def _raw(url: str, path: str) -> bytes:
    """The bytes the dashboard serves at `path` (its JSON helper would parse them)."""
    with urllib.request.urlopen(url.rstrip("/") + path, timeout=30) as resp:
        assert resp.status == 200
        return resp.read()


def _dispute_of(call, job_id: int) -> dict | None:
    status, body = call("GET", "/api/disputes")
    assert status == 200, body
    return next((d for d in body["disputes"] if d["job_id"] == job_id), None)


def test_a_rejection_from_the_dashboard_lands_on_chain_with_its_evidence(live):
    cell = dispute_cell(live)
    status, placed = live.call(
        "POST", "/api/orders", {"cells": [cell], "commit_rounds": 8, "reveal_rounds": 5}
    )
    assert status == 200, placed
    order_id = placed["order"]["order_id"]
    job = live.wait_for(
        "the delivery to wait for acceptance",
        lambda: (j := _job_of(live, order_id, cell)) and j["awaiting_acceptance"] and j,
    )
    job_id = job["job_id"]
    onchain = live.market.job(job_id)

    # the bond at stake is shown before the click: the contract's rule on the winning price
    status, detail = live.call("GET", f"/api/jobs/{job_id}")
    assert status == 200
    terms = detail["rejection"]
    rules = live.market.dispute_rules
    assert terms["bond"] == mk.challenge_bond(rules, int(onchain.price))
    first = live.market.orderer_record(live.dashboard.agent.address) is None
    assert terms["payment"] == mk.rejection_payment(rules, int(onchain.price), first)
    assert terms["review_end"] == int(onchain.accept_end)
    assert terms["bond"] + terms["dispute_deposit"] + terms["record_deposit"] == terms["payment"]

    # a reason is required, one line, limited; each mistake is one line and nothing is sent
    for body, words in (
        ({}, "give a 'reason'"),
        ({"reason": "   "}, "give a 'reason'"),
        ({"reason": "bad\nmap"}, "one line"),
        ({"reason": "x" * (REASON_LIMIT + 1)}, f"at most {REASON_LIMIT}"),
        ({"reason": "ok", "force": True}, "force"),
    ):
        status, err = live.call("POST", f"/api/jobs/{job_id}/reject", body)
        assert status == 400 and words in err["error"] and "\n" not in err["error"], err
    assert live.market.dispute(job_id) is None

    reason = "rocks at the north-east corner are missing from the map"
    status, done = live.call("POST", f"/api/jobs/{job_id}/reject", {"reason": reason})
    assert status == 200, done
    box = live.market.dispute(job_id)
    assert box is not None and live.market.job(job_id).status == mk.Status.DISPUTED
    assert bytes(box.evidence) == bytes(parse_cid(done["evidence_cid"]).raw_digest)
    assert int(box.bond) == done["bond"] == terms["bond"]
    evidence = json.loads(live.dashboard.store.get(done["evidence_cid"]))
    assert evidence["problems"] == [reason] and evidence["job_id"] == job_id

    status, again = live.call("POST", f"/api/jobs/{job_id}/reject", {"reason": reason})
    assert status == 409 and "already rejected" in again["error"]
    status, accept = live.call("POST", f"/api/jobs/{job_id}/accept", {})
    assert status == 409 and "dispute" in accept["error"]

    # the panel: the evidence served is the bytes of the CID the chain names
    served = _raw(live.url, f"/api/disputes/{job_id}/evidence.json")
    assert str(content_cid(served)) == done["evidence_cid"]
    shown = live.wait_for("the rejection in the panel", lambda: _dispute_of(live.call, job_id))
    assert shown["evidence"]["cid"] == done["evidence_cid"]
    assert shown["evidence"]["problems"] == [reason]
    for _ in range(10):  # the robot defends and the agent follows: compare a still snapshot
        before = live.market.dispute(job_id)
        shown = _dispute_of(live.call, job_id)
        if live.market.dispute(job_id) == before:
            break
    assert shown["stage"] == mk.DisputeStage(int(before.stage)).name.lower()
    assert shown["deadline"] == int(before.deadline)
    status, state = live.call("GET", "/api/state")
    shown_cell = state["cells"][str(cell)]
    assert shown_cell["disputed"] and shown_cell["note"] == "delivery rejected: in dispute"

    # The agent follows the dispute as it follows its own rejections: the robot defends, so-1
    # reveals its seed and draws; the sandbox has no audit pool, so the arbiter decides. The
    # arbiter (the market's deployer) rules the map bad, so that so-1's order ends (other tests
    # wait for so-1 to have nothing under way), and so-1's agent books the refund.
    live.wait_for(
        "the agent's dispute to reach the arbiter",
        lambda: (
            (d := live.market.dispute(job_id)) is not None and d.stage == mk.DisputeStage.APPEALED
        ),
    )
    live.wait_for(  # the sandbox has no audit pool: the panel says why the arbiter decides
        "the escalation in the panel", lambda: _dispute_of(live.call, job_id).get("escalated"), 30
    )
    arbiter = dispenser(live.box.algorand, live.box.env)
    assert arbiter.address == live.market.arbiter
    resolved = next(
        e.args for e in live.market.rule(arbiter.address, job_id, False).events
        if e.name == "Resolved"
    )  # fmt: skip
    ours = live.dashboard.agent.state.jobs[str(job_id)]
    live.wait_for("so-1's refund", lambda: ours.state.final, 30)
    assert ours.state == "refunded"
    outcome = live.wait_for(
        "the outcome in the panel", lambda: _dispute_of(live.call, job_id)["outcome"], 30
    )
    assert outcome["outcome"] == "map_bad" and outcome["to_orderer"] == int(resolved["to_orderer"])
    status, detail = live.call("GET", f"/api/jobs/{job_id}")
    assert status == 200 and detail["asset_destroyed"] and detail["dispute"]["stage"] == "resolved"
    status, gone = live.call("GET", f"/api/maps/{detail['asset']}")
    assert status == 404  # the market destroyed the NFT of a map found bad


# ---------------------------------------------------------------- a dispute driven by hand


@dataclass
class Side:
    """A second market on the sandbox's devnet, its parties, and a dashboard of its orderer."""

    market: mk.Market
    orderer: object
    winner: object
    auditor: object
    newcomer: object
    arbiter: object
    store: LocalContentStore
    call: object
    dashboard: object
    url: str


@pytest.fixture(scope="module")
def side(live, tmp_path_factory) -> Side:
    algorand = live.box.algorand
    root: Path = tmp_path_factory.mktemp("side-market")
    arbiter = new_funded_account(algorand, 5 * ALGO)
    terms = dispute_rules(
        answer_rounds=200, seed_rounds=200, audit_rounds=200, appeal_rounds=200, arbiter_rounds=200
    )
    config = MarketConfig(
        rules=DEFAULT_RULES, name=f"UiDisputes{root.name}", disputes=terms, arbiter=arbiter.address
    )
    deployed = deploy_market(
        algorand, dispenser(algorand, live.box.env), config, path=root / "d.json"
    )
    market = mk.Market(algorand, deployed.deployment.app_id)
    orderer = new_funded_account(algorand, 30 * ALGO)
    key = root / "keys" / "so-side.mnemonic"
    write_mnemonic_file(key, mnemonic.from_private_key(orderer.private_key))
    (root / "content").mkdir()
    config_path = root / "so-side.toml"
    config_path.write_text(
        toml_text(
            {
                "name": "so-side",
                "account": {"mnemonic_file": "keys/so-side.mnemonic"},
                "market": {"app_id": market.app_id},
                "content": {"store": "local", "dir": "content"},
                "agent": {"state_dir": "state/so-side", "poll_s": 0.2},
            }
        )
    )
    parties = {}
    for name, company in (
        ("winner", "Crater Co"),
        ("auditor", "Ridge Audits"),
        ("newcomer", "New Co"),
    ):
        parties[name] = new_funded_account(algorand, 20 * ALGO)
        market.register_provider(parties[name].address, company)
    market.join_audit_pool(parties["auditor"].address)
    dashboard = build_dashboard(config_path, None, None, algorand)
    server = make_server(dashboard, "127.0.0.1", 0)
    dashboard.start()
    thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.1})
    thread.start()
    view = type(live)(live.box, dashboard, server, market, [])  # the same HTTP helper
    try:
        yield Side(
            market, orderer, parties["winner"], parties["auditor"], parties["newcomer"], arbiter,
            LocalContentStore(root / "content"), view.call, dashboard, view.url,
        )  # fmt: skip
    finally:
        server.shutdown()
        thread.join(timeout=10)
        server.server_close()
        dashboard.stop()


def _delivered_job(live, side: Side, cell: int) -> int:
    """A job of the side market's orderer, won by `side.winner` and delivered."""
    m, w = side.market, side.winner.address
    windows = mk.Windows(commit=10, reveal=10, delivery=100, accept=300)
    job_id = m.create_job(
        side.orderer.address, cell, max_price=2 * ALGO, detail=mk.Detail(50, 900), windows=windows
    ).value
    salt = mk.new_salt()
    m.commit_bid(w, job_id, price=ALGO, salt=salt)
    job = m.job(job_id)
    live.wait_for("the reveal window", lambda: live.last_round() >= int(job.commit_end), 30, 0.1)
    m.reveal_bid(w, job_id, price=ALGO, salt=salt)
    live.wait_for("the auction's end", lambda: live.last_round() >= int(job.reveal_end), 30, 0.1)
    m.close_auction(side.orderer.address, job_id)
    m.deliver(
        w, job_id, cid_digest=b"\x21" * 32, content_hash=b"\x22" * 32, coverage=950,
        resolution_mm=40,
    )  # fmt: skip
    return job_id


def _put(store: LocalContentStore, doc: dict) -> bytes:
    """The CID digest of a JSON document put in the store (what goes on chain)."""
    cid = store.put(json.dumps(doc, sort_keys=True).encode())
    return bytes(parse_cid(str(cid)).raw_digest)


def _settled(side: Side, job_id: int, predicate) -> dict:
    """The panel's entry once the dashboard has read the events that make `predicate` true."""
    deadline = time.monotonic() + seconds(30)
    while time.monotonic() < deadline:
        entry = _dispute_of(side.call, job_id)
        if entry is not None and predicate(entry):
            return entry
        time.sleep(0.1)
    raise AssertionError(f"the panel never showed job {job_id} as expected: {entry}")


def _spots(live, side: Side, cell: int, job_id: int, predicate) -> dict:
    """The job's sample spots on the main map around `cell`, once `predicate` holds."""

    def drawn():
        status, state = side.call("GET", f"/api/state?centre={cell}&rings=1")
        assert status == 200, state
        found = [s for s in state["audit_spots"] if s["job_id"] == job_id]
        return found[0] if found and predicate(found[0]) else None

    return live.wait_for(f"the sample spots of job {job_id}", drawn, 30, 0.1)


def test_the_disputes_panel_follows_a_dispute_to_its_outcome(live, side):
    m, grid = side.market, side.market.goldberg_grid()
    cell = int(grid.latlon_to_cell(-10.0, 30.0))
    job_id = _delivered_job(live, side, cell)
    price = int(m.job(job_id).price)
    reason = ["the map is painted free: no rocks anywhere"]
    orderer_seed = hashlib.sha256(b"orderer seed").digest()
    m.reject(
        side.orderer.address, job_id, evidence=_put(side.store, {"problems": reason}),
        seed=orderer_seed,
    )  # fmt: skip
    entry = _settled(side, job_id, lambda e: e["stage"] == "rejected")
    box = m.dispute(job_id)
    assert entry["deadline"] == int(box.deadline) and entry["bond"] == int(box.bond)
    assert entry["bond"] == mk.challenge_bond(m.dispute_rules, price)
    assert entry["evidence"]["problems"] == reason and entry["outcome"] is None

    m.defend(side.winner.address, job_id, hashlib.sha256(b"winner seed").digest())
    assert _settled(side, job_id, lambda e: e["stage"] == "defended")["deadline"] == int(
        m.dispute(job_id).deadline
    )
    m.reveal_seed(side.orderer.address, job_id, orderer_seed)
    _settled(side, job_id, lambda e: e["stage"] == "drawing")

    # the sample spots are fixed now: agents.audit's, from the mix on chain, in the cell
    mix = bytes(m.dispute(job_id).mix)
    k = int(m.dispute_rules.spots)
    expected = sample_spots(mix, cell_polygon(grid, cell), k)
    drawn = _spots(live, side, cell, job_id, lambda d: True)
    got = np.array([[p["x"], p["y"]] for p in drawn["spots"]])
    assert got.shape == (k, 2) and np.allclose(got, expected, atol=2e-3)
    assert all(p["passed"] is None for p in drawn["spots"])

    m.draw_auditor(side.orderer.address, job_id)
    entry = _settled(side, job_id, lambda e: e["stage"] == "audit")
    assert entry["auditor"] == side.auditor.address == str(m.dispute(job_id).auditor)
    assert entry["deadline"] == int(m.dispute(job_id).deadline)

    scores = [950, 900, 880, 820, 760, 710, 300, 120]  # 6 of 8 at 700 or more: fails (7 needed)
    report = _put(side.store, {"job_id": job_id, "scores": scores})
    m.report(side.auditor.address, job_id, scores, report)
    entry = _settled(side, job_id, lambda e: e["stage"] == "reported" and e["audit"])
    box = m.dispute(job_id)
    audit = entry["audit"]
    assert audit["scores"] == scores and audit["passes"] == int(box.passes) == 6
    assert audit["passed"] is bool(box.passed) is False
    assert audit["spot_passed"] == [s >= int(m.dispute_rules.spot_pass) for s in scores]
    assert entry["deadline"] == int(box.deadline)
    served = _raw(side.url, f"/api/disputes/{job_id}/report.json")
    assert bytes(parse_cid(str(content_cid(served))).raw_digest) == report
    drawn = _spots(live, side, cell, job_id, lambda d: d["spots"][0]["score"] is not None)
    assert [p["score"] for p in drawn["spots"]] == scores
    assert [p["passed"] for p in drawn["spots"]] == audit["spot_passed"]

    # the winner appeals, the arbiter overturns the report: the panel's outcome is the chain's
    m.appeal(side.winner.address, job_id)
    _settled(side, job_id, lambda e: e["stage"] == "appealed")
    algod = live.box.algorand.client.algod
    before = {
        a: int(algod.account_info(a)["amount"]) for a in (side.winner.address, side.auditor.address)
    }
    ruled = m.rule(side.arbiter.address, job_id, True)
    resolved = next(e.args for e in ruled.events if e.name == "Resolved")
    entry = _settled(side, job_id, lambda e: e["outcome"] is not None)
    outcome = entry["outcome"]
    assert entry["stage"] == "resolved" and outcome["outcome"] == "map_good"
    for key in ("to_winner", "to_orderer", "to_auditor", "burned"):
        assert outcome[key] == int(resolved[key]), key
    after = {a: int(algod.account_info(a)["amount"]) for a in before}
    assert after[side.winner.address] - before[side.winner.address] == outcome["to_winner"]
    assert after[side.auditor.address] - before[side.auditor.address] == outcome["to_auditor"] == 0

    # reputation shown is the counters on chain, and a newcomer shows as new
    status, view = side.call("GET", "/api/market")
    assert status == 200
    providers = {p["address"]: p["reputation"] for p in view["providers"]}
    for account in (side.winner, side.auditor, side.newcomer):
        record = m.reputation(account.address)
        shown = providers[account.address]
        assert shown["counters"] == {k: int(v) for k, v in asdict(record).items()}
        assert shown["score"] == pytest.approx(mk.reputation_score(record))
    assert providers[side.winner.address]["counters"]["disputes_won"] >= 1
    assert providers[side.auditor.address]["counters"]["audits_overturned"] >= 1
    assert providers[side.newcomer.address]["label"] == "new (0.5)"
    assert (
        providers[side.winner.address]["label"]
        == f"{mk.reputation_score(m.reputation(side.winner.address)):.2f}"
    )
    orderers = {o["address"]: o["reputation"] for o in view["orderers"]}
    record = m.orderer_record(side.orderer.address)
    shown = orderers[side.orderer.address]
    assert (shown["rejections"], shown["rejections_upheld"], shown["rejections_overturned"]) == (
        int(record.rejections),
        int(record.rejections_upheld),
        int(record.rejections_overturned),
    )
    assert shown["rejections_overturned"] >= 1 and shown["label"] == f"{shown['score']:.2f}"
    bids = [b for b in view["bids"] if b["job_id"] == job_id]
    assert bids and all(b["reputation"] == providers[b["bidder"]] for b in bids)


# ---------------------------------------------------------------- what a person sees

browser = browser_tests.browser  # the browser tests' chromium (Debian's, headless)


def test_the_page_shows_the_dispute_its_spots_and_the_reputations(browser, live, side):
    m = side.market
    cell = int(m.goldberg_grid().latlon_to_cell(-10.0, 30.001))
    job_id = _delivered_job(live, side, cell)
    seed = hashlib.sha256(b"browser test orderer").digest()
    evidence = _put(side.store, {"problems": ["the rocks of the crater rim are missing"]})
    m.reject(side.orderer.address, job_id, evidence=evidence, seed=seed)
    m.defend(side.winner.address, job_id)
    m.reveal_seed(side.orderer.address, job_id, seed)
    m.draw_auditor(side.orderer.address, job_id)
    scores = [900, 880, 990, 720, 750, 800, 910, 200]  # 7 of 8 pass: the map passes
    m.report(side.auditor.address, job_id, scores, _put(side.store, {"scores": scores}))
    _settled(side, job_id, lambda e: e["stage"] == "reported" and e["audit"])
    side.dashboard.default_centre = cell  # no site: the page opens around the disputed cell
    gated = m.create_job(  # a job only robots with a record may bid on
        side.orderer.address,
        int(m.goldberg_grid().latlon_to_cell(-10.0, 30.2)),
        max_price=ALGO,
        detail=mk.Detail(50, 900, min_jobs=2, min_score_bps=6000),
        windows=mk.Windows(commit=10, reveal=10, delivery=100, accept=300),
    ).value
    status, shown = side.call("GET", f"/api/jobs/{gated}")
    assert status == 200, shown
    box = m.job(gated)
    assert (
        (shown["chain"]["min_jobs"], shown["chain"]["min_score_bps"])
        == (
            int(box.detail.min_jobs),
            int(box.detail.min_score_bps),
        )
        == (2, 6000)
    )

    page = browser.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    page.on("console", lambda msg: msg.type == "error" and errors.append(msg.text))
    try:
        page.goto(side.url)
        spots = page.locator(f'#spot-layer circle[data-job="{job_id}"]')
        expect(spots).to_have_count(len(scores))
        expect(page.locator(f'#spot-layer circle.spot-fail[data-job="{job_id}"]')).to_have_count(1)
        expect(page.locator(f'#spot-layer circle.spot-pass[data-job="{job_id}"]')).to_have_count(7)
        expect(page.locator(f'#map .cell[data-cell="{cell}"]')).to_have_class(
            re.compile(r"\bdisputed\b")
        )
        browser_tests.OUT.mkdir(parents=True, exist_ok=True)
        page.click("#tab-market")
        row = page.locator(f'#disputes-table tr[data-job="{job_id}"]')
        expect(row).to_contain_text("audit reported")
        expect(row).to_contain_text("7 of 8 spots passed")
        newcomer = page.locator(f'#providers-table tr[data-provider="{side.newcomer.address}"]')
        expect(newcomer.locator("td.score")).to_have_text("new (0.5)")
        orderer_row = page.locator(f'#orderers-table tr[data-orderer="{side.orderer.address}"]')
        expect(orderer_row).to_be_visible()
        page.screenshot(
            path=str(browser_tests.OUT / "dashboard-disputes-market.png"), full_page=True
        )
        page.locator(f'#jobs-table tr[data-job="{gated}"] button').click()
        expect(page.locator("#job-gate")).to_contain_text("at least 2 paid job(s)")
        expect(page.locator("#job-gate")).to_contain_text("scoring at least 0.60")
        page.click("#tab-market")
        row.locator("button").click()
        expect(page.locator("#dispute-stage")).to_have_attribute("data-stage", "reported")
        expect(page.locator("#dispute-audit")).to_contain_text("7 of 8 spots agree")
        expect(page.locator("#dispute-audit .spot-scores li")).to_have_count(len(scores))
        expect(page.locator("#dispute-deadline .window-left")).to_contain_text("rounds left")
        page.locator("#dispute-stage").scroll_into_view_if_needed()
        page.screenshot(path=str(browser_tests.OUT / "dashboard-dispute.png"), full_page=True)
    finally:
        page.close()
    assert errors == []

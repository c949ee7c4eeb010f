"""The dashboard's JSON API against a live market: what it says must be what the chain, the
content store and the robots' status files say; bad input gets a clear 4xx JSON error."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
from algosdk import mnemonic

from agents.market_view import held_assets
from agents.site import load_site
from market.client import Status
from market.content import content_cid
from ui.sandbox import LISTING_PRICE

pytestmark = [pytest.mark.devnet, pytest.mark.slow]


def test_network_names_the_market_and_the_orderer(live):
    status, net = live.call("GET", "/api/network")
    assert status == 200
    so1 = live.box.folder.orderer("so-1").account.address
    assert net["app_id"] == live.box.app_id
    assert net["orderer"]["name"] == "so-1" and net["orderer"]["address"] == so1
    assert _shown_balance_settles_on_the_chains(live, so1)
    g = live.market.grid
    assert net["grid"] == {"m": int(g.m), "n": int(g.n), "radius_m": float(g.radius_m)}
    assert sorted(net["site_cells"]) == sorted(live.box.site_cells)
    assert net["defaults"]["commit_rounds"] == 10  # the orderer config's [order] table


def _shown_balance_settles_on_the_chains(live, address: str, tries: int = 8) -> bool:
    """The orderer's agent may still be settling an earlier test's order, and the dashboard
    reads the balance at most once a second: so the shown figure must equal the chain's at a
    moment when the chain's stands still (the same before and after the call)."""
    algod = live.box.algorand.client.algod
    for _ in range(tries):
        before = int(algod.account_info(address)["amount"])
        _, net = live.call("GET", "/api/network")
        after = int(algod.account_info(address)["amount"])
        if before == after == net["orderer"]["balance_microalgo"]:
            return True
        time.sleep(1.1)  # past the dashboard's one-second balance cache
    return False


def test_area_is_the_site_plus_a_ring_in_the_sites_frame(live):
    status, area = live.call("GET", "/api/area")
    assert status == 200
    cells = {c["id"]: c for c in area["cells"]}
    assert len(cells) == 37  # 19 site cells (a disk of radius 2) and the ring around them
    assert {c for c, v in cells.items() if v["in_site"]} == set(live.box.site_cells)
    site = load_site(live.box.folder.site_path)
    for hexagon in site.scenario.hexagons:  # the frame the robots' poses are in
        np.testing.assert_allclose(cells[int(hexagon.id)]["polygon"], hexagon.polygon, atol=1e-3)
    assert not any(c["pentagon"] for c in cells.values())


def test_area_around_a_pentagon_draws_five_corners(live):
    g = live.dashboard.grid
    pentagon = int(g.pentagons()[4])
    status, area = live.call("GET", f"/api/area?centre={pentagon}&rings=2")
    assert status == 200
    by_id = {c["id"]: c for c in area["cells"]}
    assert by_id[pentagon]["pentagon"] and len(by_id[pentagon]["polygon"]) == 5
    assert len(by_id) == 1 + 5 + 10  # a pentagon has 5 neighbours, then a ring of 10
    assert all(len(c["polygon"]) == 6 for i, c in by_id.items() if i != pentagon)
    status, near = live.call("GET", "/api/area?near=10,20&rings=1")
    assert status == 200 and len(near["cells"]) == 7


def test_state_shows_the_listed_cell_and_the_robots_where_they_say_they_are(live):
    status, state = live.call("GET", "/api/state")
    assert status == 200
    listed = state["cells"][str(live.box.listed_cell)]
    chain_listings = live.market.listings_for_cell(live.box.listed_cell)
    if chain_listings:  # still for sale (the browser test buys it later)
        assert listed["state"] == "listed" and listed["listing_price"] == LISTING_PRICE
        assert set(chain_listings) == {live.box.listed_asset}
    robots = {r["name"]: r for r in state["robots"]["robots"]}
    assert set(robots) == {"alpha-1", "beta-1"}
    for name, r in robots.items():
        published = json.loads((live.box.robots_dir / name / "status.json").read_text())
        assert r["address"] == published["address"]
        # the robot may have moved between the two reads only if it mapped a job meanwhile
        assert (r["x"], r["y"]) == pytest.approx(tuple(published["pose"][:2]), abs=1e-3)
        assert not r["stale"]


def test_quote_is_make_for_an_unmapped_cell_and_follows_the_chain_for_the_listed_one(live):
    # a site cell no test orders (the browser test orders the seven's centre, in any order)
    others = [
        c for c in live.box.site_cells if c not in live.box.seven and c != live.box.listed_cell
    ]
    unmapped = others[0]
    orders_before = len(live.dashboard.agent.state.orders)
    status, quote = live.call("POST", "/api/quote", {"cells": [unmapped, live.box.listed_cell]})
    assert status == 200
    make, other = quote["decisions"]
    assert make["cell_id"] == unmapped and make["decision"] == "make"
    steps = [r.split(":")[0] for r in make["reasons"]]
    assert steps == ["own maps", "supply", "cost", "decision"]
    if live.market.listings_for_cell(live.box.listed_cell):
        assert other["decision"] == "buy"
        assert other["listing"]["asset_id"] == live.box.listed_asset
        assert other["listing"]["price_microalgo"] == LISTING_PRICE
    assert len(live.dashboard.agent.state.orders) == orders_before  # a quote orders nothing


def _job_of(live, order_id: int, cell: int) -> dict | None:
    _, orders = live.call("GET", "/api/orders")
    order = next(o for o in orders["orders"] if o["order_id"] == order_id)
    entry = next(c for c in order["cells"] if c["cell_id"] == cell)
    return entry.get("job")


def api_cell(live) -> int:
    """A site cell the browser test leaves alone: outside the seven, not the listed one."""
    return [c for c in live.box.site_cells if c not in live.box.seven][-1]


def test_an_order_with_auto_accept_off_waits_for_the_accept_call(live):
    cell = api_cell(live)
    status, placed = live.call(
        "POST",
        "/api/orders",
        {"cells": [cell], "mode": "parallel", "commit_rounds": 8, "reveal_rounds": 5},
    )
    assert status == 200, placed
    order = placed["order"]
    assert order["auto_accept"] is False and order["mode"] == "parallel"
    job = live.wait_for(
        "the delivery to wait for acceptance",
        lambda: (j := _job_of(live, order["order_id"], cell)) and j["awaiting_acceptance"] and j,
    )
    job_id = job["job_id"]
    live.wait_rounds(8)  # several steps of the orderer agent: none of them may accept
    onchain = live.market.job(job_id)
    assert onchain.status == Status.DELIVERED
    so1 = live.box.folder.orderer("so-1").account.address
    assert held_assets(live.box.algorand, so1).get(int(onchain.asset), 0) == 0

    status, detail = live.call("GET", f"/api/jobs/{job_id}")
    assert status == 200 and detail["phase"] == "delivered" and detail["ours"]
    assert detail["winner"] == onchain.winner and detail["price"] == int(onchain.price)
    assert len(detail["bids"]) == int(onchain.bids) >= 1
    revealed = [b for b in detail["bids"] if b["revealed"]]
    assert min(b["price"] for b in revealed) == int(onchain.price)  # first price: lowest wins
    assert [b["bidder"] for b in detail["bids"] if b["winner"]] == [onchain.winner]

    status, nft = live.call("GET", f"/api/maps/{onchain.asset}")
    assert status == 200 and nft["ok"], nft["problems"]
    assert nft["cell_id"] == cell and nft["metadata"]["job_id"] == job_id
    status, png = live.call("GET", nft["preview"])
    assert status == 200 and png[:8] == b"\x89PNG\r\n\x1a\n"
    assert str(content_cid(png)) == nft["metadata"]["files"]["png"]  # the bytes of that CID

    status, accepted = live.call("POST", f"/api/jobs/{job_id}/accept", {})
    assert status == 200, accepted
    assert accepted["state"] == "accepted" and accepted["asset"] == int(onchain.asset)
    assert held_assets(live.box.algorand, so1)[int(onchain.asset)] == 1
    after = live.market.job(job_id)
    assert after is None or after.status == Status.SETTLED
    status, again = live.call("POST", f"/api/jobs/{job_id}/accept", {})
    assert status == 409 and "already accepted" in again["error"]
    live.wait_for(
        "the cell to show as accepted",
        lambda: live.call("GET", "/api/state")[1]["cells"][str(cell)]["state"] == "accepted",
        timeout_s=10,
    )


def _chain_listings(market) -> dict[int, tuple[int, str]]:
    return {
        asset: (int(ls.price), ls.seller)
        for cell in market.listed_cells()
        for asset, ls in market.listings_for_cell(cell).items()
    }


def _quiet_market_view(live) -> dict:
    """The dashboard's market view, taken while the chain's jobs and listings stood still (the
    sandbox's robots survey and list in the background): read the chain before and after."""
    for _ in range(10):
        before = (live.market.job_count(), _chain_listings(live.market))
        status, m = live.call("GET", "/api/market")
        assert status == 200
        if (live.market.job_count(), _chain_listings(live.market)) == before:
            return m
    pytest.fail("the market kept changing under ten reads of its view")


def test_market_view_agrees_with_the_chain(live):
    m = _quiet_market_view(live)
    robots = {p.account.address for p in live.box.folder.robots}
    assert {p["address"] for p in m["providers"]} == robots
    for p in m["providers"]:
        assert live.market.provider(p["address"]).name == p["name"]
    assert {j["job_id"] for j in m["jobs"]} == set(range(1, live.market.job_count() + 1))
    for j in m["jobs"]:
        box = live.market.job(j["job_id"])
        if box is not None:
            assert j["cell_id"] == int(box.cell_id) and j["bids"] == int(box.bids)
    cells = {ls["cell_id"] for ls in m["listings"]} | {live.box.listed_cell}
    chain_listed = {a: ls for c in cells for a, ls in live.market.listings_for_cell(c).items()}
    assert {ls["asset_id"] for ls in m["listings"]} == set(chain_listed)
    for ls in m["listings"]:
        assert ls["price"] == int(chain_listed[ls["asset_id"]].price)
        assert ls["seller"] == chain_listed[ls["asset_id"]].seller
    for n in m["nfts"]:
        params = live.box.algorand.client.algod.asset_info(n["asset_id"])["params"]
        assert params["name"] == f"HexMap {n['cell_id']}@arc3"


BAD = [
    # method, path, body (None: no body; bytes: raw), headers, status, words in the error
    ("POST", "/api/quote", b"{not json", None, 400, "not valid JSON"),
    ("POST", "/api/quote", [], None, 400, "JSON object"),
    ("POST", "/api/quote", {}, None, 400, "'cells'"),
    ("POST", "/api/quote", {"cells": []}, None, 400, "non-empty"),
    ("POST", "/api/quote", {"cells": ["abc"]}, None, 400, "integers"),
    ("POST", "/api/quote", {"cells": [-1]}, None, 400, "integers"),
    ("POST", "/api/quote", {"cells": [True]}, None, 400, "integers"),
    ("POST", "/api/quote", {"cells": [2**70]}, None, 400, "integers"),
    ("POST", "/api/quote", {"cells": [7]}, None, 400, "not a cell of the market's grid"),
    ("POST", "/api/quote", {"cells": "SEVEN+1"}, None, 400, "list of cell ids"),
    ("POST", "/api/quote", {"cells": list(range(51))}, None, 400, "at most 50"),
    ("POST", "/api/quote", {"cells": "DUP"}, None, 400, "once"),
    ("POST", "/api/quote", {"cells": "SEVEN", "resolution_m": 0}, None, 400, "resolution_m"),
    (
        "POST",
        "/api/quote",
        {"cells": "SEVEN", "min_coverage_permille": 1001},
        None,
        400,
        "0 to 1000",
    ),
    ("POST", "/api/quote", {"cells": "SEVEN", "max_price_algo": -1}, None, 400, "max_price_algo"),
    ("POST", "/api/quote", {"cells": "SEVEN", "max_price_algo": "1"}, None, 400, "a number"),
    (
        "POST",
        "/api/quote",
        {"cells": "SEVEN", "colour": "red"},
        None,
        400,
        "unknown field 'colour'",
    ),
    (
        "POST",
        "/api/quote",
        {"cells": "SEVEN", "mode": "parallel"},
        None,
        400,
        "unknown field 'mode'",
    ),
    ("POST", "/api/orders", {"cells": "SEVEN", "mode": "fast"}, None, 400, "'mode' must be one of"),
    ("POST", "/api/orders", {"cells": "SEVEN", "pricing": "second"}, None, 400, "'pricing'"),
    ("POST", "/api/orders", {"cells": "SEVEN", "reveal_rounds": 1}, None, 400, "from 4 to 2000"),
    ("POST", "/api/orders", {"cells": "SEVEN", "commit_rounds": 0}, None, 400, "commit_rounds"),
    ("POST", "/api/orders", {"cells": "SEVEN", "reveal_rounds": 1.5}, None, 400, "integer"),
    ("POST", "/api/orders", {"cells": "SEVEN", "auto_accept": "yes"}, None, 400, "true or false"),
    (
        "POST",
        "/api/orders",
        {"cells": "SEVEN", "max_price_algo": 999999},
        None,
        409,
        "not enough funds",
    ),
    ("POST", "/api/quote", {"cells": "SEVEN"}, {"Content-Type": "text/plain"}, 415, "JSON"),
    ("POST", "/api/quote", b"x" * 70_000, None, 413, "over"),
    ("POST", "/api/quote", {"cells": "SEVEN"}, {"Origin": "http://evil.example"}, 403, "origins"),
    ("GET", "/api/network", None, {"Host": "evil.example:8000"}, 403, "127.0.0.1"),
    ("GET", "/api/nothing", None, None, 404, "no API endpoint"),
    ("DELETE", "/api/orders", None, None, 405, "not allowed"),
    ("POST", "/api/market", {}, None, 405, "not allowed"),
    ("GET", "/api/jobs/abc", None, None, 404, "no job"),
    ("GET", "/api/jobs/999999", None, None, 404, "not known"),
    ("POST", "/api/jobs/999999/accept", {}, None, 404, "not one of so-1's jobs"),
    ("POST", "/api/jobs/1/accept", {}, None, 404, "not one of so-1's jobs"),  # so-2's job
    ("POST", "/api/jobs/1/accept", {"force": "yes"}, None, 400, "true or false"),
    ("POST", "/api/jobs/1/accept", {"please": True}, None, 400, "unknown field"),
    ("GET", "/api/maps/1", None, None, 404, "not a map NFT"),
    ("GET", "/api/maps/xyz/preview.png", None, None, 404, "no map NFT"),
    ("GET", "/api/area?rings=99", None, None, 400, "rings"),
    ("GET", "/api/area?rings=-1", None, None, 400, "non-negative integer"),
    ("GET", "/api/area?centre=abc", None, None, 400, "non-negative integer"),
    ("GET", "/api/area?centre=7", None, None, 400, "not a cell"),
    ("GET", "/api/area?near=100,0", None, None, 400, "out of range"),
    ("GET", "/api/area?near=north", None, None, 400, "LAT,LON"),
    ("GET", "/api/area?zoom=2", None, None, 400, "unknown query parameter"),
    ("GET", "/api/state?centre=1&near=1,1", None, None, 400, "not both"),
    ("GET", "/static/../pyproject.toml", None, None, 404, "no page"),
    ("POST", "/", {}, None, 405, "not allowed"),
]


@pytest.mark.parametrize(("method", "path", "body", "headers", "status", "words"), BAD)
def test_bad_input_gets_one_clear_json_error(live, method, path, body, headers, status, words):
    seven = live.box.seven
    if isinstance(body, dict) and body.get("cells") in ("SEVEN", "DUP", "SEVEN+1"):
        body = dict(body)
        body["cells"] = {"SEVEN": [seven[1]], "DUP": [seven[1], seven[1]]}.get(
            body["cells"], f"{seven[1]}"
        )
    raw = body if isinstance(body, bytes) else None
    got, data = live.call(method, path, None if raw else body, headers, raw)
    assert got == status, data
    assert isinstance(data, dict) and set(data) <= {"error", "details", "field"}
    assert words in data["error"], data["error"]
    if "field" in data:  # the page shows the error on that field of its form
        assert f"'{data['field']}'" in data["error"]
    assert "\n" not in data["error"] and "Traceback" not in data["error"]


def test_the_orderers_key_is_never_served(live):
    """Every kind of response the dashboard gives, this test's own (pages, state, a quote, a
    refused order, every job and map) and those of the tests before it, if any."""
    pages = [live.call("GET", path)[1] for path in ("/", "/static/app.js", "/static/style.css")]
    for path in ("/api/network", "/api/state", "/api/market", "/api/orders"):
        live.call("GET", path)
    cells = [live.box.seven[1], live.box.listed_cell]
    assert live.call("POST", "/api/quote", {"cells": cells})[0] == 200
    refused = {"cells": cells[:1], "max_price_algo": 999999}
    assert live.call("POST", "/api/orders", refused)[0] == 409  # not enough funds
    _, market = live.call("GET", "/api/market")
    for job in market["jobs"]:
        live.call("GET", f"/api/jobs/{job['job_id']}")
    for nft in market["nfts"]:
        live.call("GET", f"/api/maps/{nft['asset_id']}")
    phrase = (live.box.root / "keys" / "so-1.mnemonic").read_text().split()
    key = mnemonic.to_private_key(" ".join(phrase))
    served = "\n".join([*live.responses, *(p.decode() for p in pages)])
    assert market["nfts"] and str(market["nfts"][0]["asset_id"]) in served
    assert " ".join(phrase[:3]) not in served and key not in served
    assert "mnemonic" not in served

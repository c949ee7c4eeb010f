"""The orderer's maps in the dashboard, and `orderer export-site` on the same market: a delivered
map opens full size with zoom, pan and its files (verified against their CIDs); the main map draws
maps inside their hexagons with so-1's own set apart; "Export site map" returns one map_server map
that agrees with the source map inside its hexagon; My maps lists, reprices and delists; ids link
to an explorer when one is configured; job windows count down.

so-1 holds one map of a cell no other test orders (the `held` fixture orders it once if needed,
with auto-accept), so each test stands alone in any order; the selling test leaves it held."""

from __future__ import annotations

import io
import re
from pathlib import Path

import numpy as np
import pytest
import test_ui_browser as browser_tests
from deadlines import seconds
from page_waits import wait_for_js
from playwright.sync_api import expect
from site_map_reader import agreement, export_frame, load_as_map_server, load_files

from agents.errors import run_cli
from agents.market_view import held_assets
from agents.orderer.__main__ import main as orderer_main
from market.content import content_cid
from sim.grid import frame_for_cells

pytestmark = [pytest.mark.devnet, pytest.mark.slow]

# The browser tests' chromium, page and page-error check, for this module's own page.
browser = browser_tests.browser
page = browser_tests.page
no_page_errors = browser_tests.no_page_errors
cell = browser_tests.cell


def outside_cell(live) -> int:
    """A cell drawn on the map but outside the robots' site: nobody can have a map of it."""
    return next(int(c) for c in live.dashboard.area().cells if int(c) not in live.box.site_cells)


def held_cell_of(live) -> int:
    """A site cell outside the seven, not the listed one, not the API test's (the last)."""
    others = [
        c for c in live.box.site_cells if c not in live.box.seven and c != live.box.listed_cell
    ]
    return others[-2]


@pytest.fixture(scope="module")
def held(live) -> tuple[int, int]:
    """(cell, asset): a map NFT of `held_cell_of` that so-1 holds."""
    cell = held_cell_of(live)
    so1 = live.box.folder.orderer("so-1").account.address

    def holding() -> int | None:
        assets = held_assets(live.box.algorand, so1)
        for a in live.dashboard.history.maps_of_cell(cell):
            if assets.get(a.asset_id) == 1:
                return a.asset_id
        return None

    if holding() is None:
        body = {"cells": [cell], "mode": "parallel", "auto_accept": True, "commit_rounds": 8,
                "reveal_rounds": 5}  # fmt: skip
        status, placed = live.call("POST", "/api/orders", body)
        assert status == 200, placed
    asset = live.wait_for("so-1 to hold a map of the cell", holding, timeout_s=120)
    return cell, asset


def test_a_map_nfts_files_download_as_the_bytes_of_their_cids(live, held):
    _, asset = held
    status, nft = live.call("GET", f"/api/maps/{asset}")
    assert status == 200 and nft["ok"], nft
    files = nft["metadata"]["files"]
    for kind in ("pgm", "yaml"):
        status, data = live.call("GET", f"/api/maps/{asset}/map.{kind}")
        assert status == 200 and str(content_cid(data)) == files[kind]
    status, data = live.call("GET", f"/api/maps/{asset}/map.png")
    assert status == 200 and str(content_cid(data)) == files["png"]
    status, err = live.call("GET", f"/api/maps/{asset}/map.txt")
    assert status == 404 and "pgm, yaml, png" in err["error"]


def _export_agrees_with_the_nft(live, cell: int, asset: int, yaml_text: str, pgm: bytes) -> None:
    meta, site = load_as_map_server(yaml_text, pgm)
    frame = export_frame(live.dashboard.grid, yaml_text)
    src_meta, src = load_as_map_server(
        live.call("GET", f"/api/maps/{asset}/map.yaml")[1].decode(),
        live.call("GET", f"/api/maps/{asset}/map.pgm")[1],
    )
    site_frame = frame_for_cells(live.dashboard.grid, np.asarray(live.box.site_cells, np.uint64))
    poly = frame.polygons([cell])[0]
    shift = site_frame.polygons([cell])[0].mean(axis=0) - poly.mean(axis=0)  # robots' frame
    a = agreement(meta, site, poly, src_meta, src, shift)
    assert a.covered and a.pixels > 3000
    assert a.unexplained == 0 and a.differ < 0.01 and a.known > 0.9, a


def test_export_site_map_api_returns_one_map_server_map_of_the_held_maps(live, held):
    cell, asset = held
    status, export = live.call("POST", "/api/site-map", {})
    assert status == 200, export
    assert cell in export["cells"]
    files = {}
    for name in ("site.pgm", "site.yaml", "site.png"):
        status, files[name] = live.call("GET", export["files"][name])
        assert status == 200
    assert files["site.png"][:8] == b"\x89PNG\r\n\x1a\n"
    text = files["site.yaml"].decode()
    assert f"{cell}" in text and "image: site.pgm" in text
    _export_agrees_with_the_nft(live, cell, asset, text, files["site.pgm"])
    unheld = outside_cell(live)
    status, err = live.call("POST", "/api/site-map", {"cells": [unheld]})
    assert status == 409 and f"holds no map of cell {unheld}" in err["error"]


def test_orderer_export_site_writes_the_files_and_names_a_cell_it_has_no_map_of(
    live, held, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
):
    cell, asset = held
    for key, value in live.box.env.items():
        monkeypatch.setenv(key, value)
    config = str(live.box.orderer_config)
    argv = ["export-site", "--config", config, "--cells", str(cell), "--out", str(tmp_path)]
    assert run_cli(orderer_main, argv) == 0
    out = capsys.readouterr().out
    assert "site map of 1 cell(s)" in out and str(tmp_path / "site.yaml") in out
    meta, site = load_files(tmp_path / "site.yaml")
    _export_agrees_with_the_nft(
        live,
        cell,
        asset,
        (tmp_path / "site.yaml").read_text(),
        (tmp_path / "site.pgm").read_bytes(),
    )
    nowhere = outside_cell(live)
    argv = [
        "export-site",
        "--config",
        config,
        "--cells",
        f"{cell},{nowhere}",
        "--out",
        str(tmp_path),
    ]
    assert run_cli(orderer_main, argv) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and err[0].startswith(f"error: so-1 holds no map of cell {nowhere}")


def test_the_main_map_draws_maps_in_their_cells_with_mine_set_apart(page, live, held):
    cell_id, asset = held
    page.reload()
    page.wait_for_selector("#map .cell polygon")
    mine = cell(page, cell_id)
    expect(mine).to_have_class(re.compile(r"\bmine\b"), timeout=15_000)
    image = mine.locator("image.overlay")
    expect(image).to_have_attribute("data-asset", str(asset))
    assert "my map" in mine.locator("text.state").text_content()
    assert f"map NFT {asset} (yours)" in mine.get_attribute("aria-label")
    png = page.request.get(live.url.rstrip("/") + image.get_attribute("href")).body()
    from PIL import Image

    with Image.open(io.BytesIO(png)) as im:
        rgba = np.asarray(im.convert("RGBA"))
    n = rgba.shape[0]
    assert rgba[0, 0, 3] == 0 and rgba[n // 2, n // 2, 3] == 255, "opaque in the cell only"
    browser_tests.shot(page, "dashboard-maps-in-cells.png")
    legend = page.locator("#map-legend").inner_text()
    assert "my map" in legend and "another's map" in legend
    listed = live.box.listed_cell
    if live.market.listings_for_cell(listed):  # so-2's map, still for sale
        expect(cell(page, listed)).to_have_class(re.compile(r"\btheirs\b"))
        assert cell(page, listed).locator("image.overlay").count() == 1


def test_a_delivered_map_opens_full_size_with_zoom_pan_and_downloads(page, live, held):
    _, asset = held
    page.locator("#tab-market").click()
    button = page.locator(f'#nfts-table button.open-map[data-asset="{asset}"]')
    button.click()
    dialog = page.locator("#map-viewer")
    expect(dialog).to_be_visible()
    expect(page.locator("#viewer-title")).to_contain_text(f"Map NFT {asset}")
    img = page.locator("#viewer-img")
    wait_for_js(page, "document.getElementById('viewer-img').naturalWidth > 0")
    page.locator("#zoom-full").click()
    expect(page.locator("#zoom-level")).to_have_text("100%")
    natural = page.evaluate("document.getElementById('viewer-img').naturalWidth")
    assert img.bounding_box()["width"] == pytest.approx(natural, abs=1)  # full size
    page.locator("#zoom-in").click()
    expect(page.locator("#zoom-level")).to_have_text("150%")
    stage = page.locator("#viewer-stage")
    box = stage.bounding_box()
    page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    page.mouse.wheel(0, -100)  # wheel up: zoom in about the pointer
    expect(page.locator("#zoom-level")).to_have_text("188%")
    page.locator("#zoom-in").click()
    page.locator("#zoom-in").click()  # larger than the stage, so there is room to pan
    expect(page.locator("#zoom-level")).to_have_text("422%")
    before = page.evaluate("document.getElementById('viewer-stage').scrollLeft")
    page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    page.mouse.down()
    page.mouse.move(box["x"] + box["width"] / 2 - 120, box["y"] + box["height"] / 2, steps=4)
    page.mouse.up()
    after = page.evaluate("document.getElementById('viewer-stage').scrollLeft")
    assert after == pytest.approx(before + 120, abs=2), "dragging pans the picture"
    links = page.locator("#viewer-downloads a")
    expect(links).to_have_count(3)
    status, nft = live.call("GET", f"/api/maps/{asset}")
    for i, kind in enumerate(("pgm", "yaml", "png")):
        href = links.nth(i).get_attribute("href")
        assert links.nth(i).get_attribute("download").endswith(f".{kind}")
        data = page.request.get(live.url.rstrip("/") + href).body()
        assert str(content_cid(data)) == nft["metadata"]["files"][kind]
    browser_tests.shot(page, "map-viewer.png")
    page.locator("#viewer-close").click()
    expect(dialog).to_be_hidden()
    page.locator("#tab-order").click()


def test_export_site_map_button_shows_the_export_and_refuses_a_cell_without_a_map(page, live, held):
    cell_id, _ = held
    page.locator("#btn-clear").click()
    page.locator("#btn-export").click()
    dialog = page.locator("#map-viewer")
    # the server fetches, verifies and stitches every map so-1 holds (more when other tests ran)
    expect(dialog).to_be_visible(timeout=seconds(60) * 1000)
    expect(page.locator("#viewer-title")).to_contain_text("Site map of")
    links = page.locator("#viewer-downloads a")
    expect(links).to_have_count(3)
    text = page.request.get(live.url.rstrip("/") + links.nth(1).get_attribute("href")).text()
    assert "mode: trinary" in text and str(cell_id) in text
    wait_for_js(page, "document.getElementById('viewer-img').naturalWidth > 0")
    page.locator("#viewer-close").click()
    unheld = outside_cell(live)
    cell(page, unheld).click()
    page.locator("#btn-export").click()
    expect(page.locator("#export-error")).to_contain_text(
        f"holds no map of cell {unheld}", timeout=seconds(60) * 1000
    )
    page.errors[:] = [e for e in page.errors if "409 (Conflict)" not in e]  # the refusal itself
    page.locator("#btn-clear").click()


def test_my_maps_lists_reprices_and_delists_a_held_map(page, live, held):
    cell_id, asset = held
    so1 = live.box.folder.orderer("so-1").account.address
    try:
        page.locator("#tab-mine").click()
        card = page.locator(f'#mine .map-card[data-asset="{asset}"]')
        expect(card.locator(".map-state")).to_have_text("held by you")
        page.fill(f"#price-{asset}", "0.05")
        page.locator(f"#list-{asset}").click()
        expect(card.locator(".error")).to_contain_text("at least 0.1 ALGO")
        page.errors[:] = [e for e in page.errors if "400 (Bad Request)" not in e]  # refused
        assert not live.market.listings_for_cell(cell_id)

        page.fill(f"#price-{asset}", "0.5")
        page.locator(f"#list-{asset}").click()
        expect(card.locator(".map-state")).to_contain_text(
            "listed at 0.500000 ALGO", timeout=seconds(30) * 1000
        )
        listing = live.market.listings_for_cell(cell_id)[asset]
        assert str(listing.seller) == so1 and int(listing.price) == 500_000
        assert held_assets(live.box.algorand, so1).get(asset, 0) == 0  # escrowed by the market
        status, quote = live.call("POST", "/api/quote", {"cells": [cell_id]})
        assert status == 200
        assert any("you have listed your map" in n for n in quote["decisions"][0]["notes"])

        page.fill(f"#price-{asset}", "0.7")
        page.locator(f"#reprice-{asset}").click()
        expect(card.locator(".map-state")).to_contain_text(
            "listed at 0.700000 ALGO", timeout=seconds(30) * 1000
        )
        assert int(live.market.listings_for_cell(cell_id)[asset].price) == 700_000

        page.locator(f"#delist-{asset}").click()
        expect(card.locator(".map-state")).to_have_text("held by you", timeout=seconds(30) * 1000)
        assert not live.market.listings_for_cell(cell_id)
        assert held_assets(live.box.algorand, so1)[asset] == 1
        status, err = live.call("POST", f"/api/maps/{asset}/delist", {})
        assert status == 409 and "is not listed by so-1" in err["error"]
    finally:  # the other tests of this module need so-1 to hold the map
        if asset in live.market.listings_for_cell(cell_id):
            live.market.delist_map(so1, asset)
        page.locator("#tab-order").click()


def test_ids_link_to_the_explorer_when_one_is_configured(page, live, held):
    _, asset = held
    base = "https://lora.example/localnet"
    assert page.locator("#net-app a").count() == 0, "no explorer configured: plain ids"
    live.dashboard.network["explorer"] = base
    try:
        page.reload()
        page.wait_for_selector("#map .cell polygon")
        expect(page.locator("#net-app a")).to_have_attribute(
            "href", f"{base}/application/{live.box.app_id}"
        )
        so1 = live.box.folder.orderer("so-1").account.address
        expect(page.locator("#net-orderer a")).to_have_attribute("href", f"{base}/account/{so1}")
        page.locator("#tab-market").click()
        link = page.locator(f'#nfts-table a.ex[href="{base}/asset/{asset}"]')
        expect(link).to_have_count(1)
        assert link.get_attribute("rel") == "noopener noreferrer"
        robots = {p.account.address for p in live.box.folder.robots}
        hrefs = page.locator("#providers-table a.ex").evaluate_all("els => els.map(e => e.href)")
        assert {f"{base}/account/{a}" for a in robots} <= set(hrefs)
    finally:
        live.dashboard.network["explorer"] = None
        page.locator("#tab-order").click()
        page.reload()
        page.wait_for_selector("#map .cell polygon")


def test_job_windows_count_down_and_nothing_reads_undefined(page):
    """The job panel as the page draws it: polling paused, a job given as the API gives it."""
    page.evaluate("() => { S.paused = true; }")  # poll() returns at once
    wait_for_js(page, "!polling")  # a poll under way has drawn its job
    page.evaluate("() => { S.rendered.job = null; }")
    try:
        page.evaluate("() => { CLOCK.samples = [[100, 0], [110, 5]]; }")  # 0.5 s per round
        job = {
            "job_id": 999, "cell_id": 1, "round": 105, "phase": "commit", "created_round": 100,
            "commit_end": 110, "reveal_end": 116, "delivery_end": 500, "delivered_round": 0,
            "finished_round": 0, "bids": [], "max_price": 1_000_000, "bond": 250_000,
            "winner": "", "asset": 0, "chain": {}, "orderer_job": None,
        }  # fmt: skip
        page.evaluate("j => renderJob(j)", job)
        commit = page.locator('#job li[data-window="commit"]')
        assert commit.get_attribute("class") == "now"
        bar = commit.locator("progress.window-bar")
        assert (bar.get_attribute("max"), bar.evaluate("b => b.value")) == ("10", 5)
        assert commit.locator(".window-left").inner_text() == "5 rounds left, about 3 s"
        page.evaluate("j => renderJob(j)", {**job, "round": 108})  # the next poll: in place
        assert commit.locator(".window-left").inner_text() == "2 rounds left, about 1 s"
        assert bar.evaluate("b => b.value") == 8
        # right after ordering the job box may not be read yet: no "undefined" or "NaN"
        fresh = {k: v for k, v in job.items() if k not in ("commit_end", "reveal_end")}
        page.evaluate("j => renderJob(j)", {**fresh, "delivery_end": None, "job_id": 998})
        text = page.locator("#job").inner_text()
        assert "undefined" not in text and "NaN" not in text and "until round …" in text
    finally:
        page.evaluate("() => { S.paused = false; S.rendered.job = null; }")

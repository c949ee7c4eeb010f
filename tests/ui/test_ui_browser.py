"""The dashboard in a real browser (Debian's chromium, headless, driven by Playwright): a person
selects hexagons, asks for quotes, orders, watches the sealed auction, sees the delivered map and
accepts it; the chain must agree with what the page shows. Screenshots go to out/ui/."""

from __future__ import annotations

import json
import re
import shutil
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from deadlines import seconds
from playwright.sync_api import expect

from agents.market_view import held_assets
from market.client import Status
from ui.sandbox import LISTING_PRICE

pytestmark = [pytest.mark.devnet, pytest.mark.slow]

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
]
OUT = Path(__file__).resolve().parents[2] / "out" / "ui"


@pytest.fixture(scope="module")
def browser(tmp_path_factory: pytest.TempPathFactory) -> Iterator:
    from playwright.sync_api import sync_playwright

    if shutil.which(CHROMIUM) is None:
        pytest.fail(f"{CHROMIUM} is missing: scripts/system-deps.sh installs Debian's chromium")
    OUT.mkdir(parents=True, exist_ok=True)
    with sync_playwright() as p:
        context = p.chromium.launch_persistent_context(
            str(tmp_path_factory.mktemp("chromium-profile")),  # a fresh user data dir
            executable_path=CHROMIUM,
            headless=True,
            args=CHROMIUM_ARGS,
            viewport={"width": 1280, "height": 900},
        )
        context.set_default_timeout(seconds(30) * 1000)
        yield context
        context.close()


@pytest.fixture(scope="module")
def page(browser, live):
    page = browser.new_page()
    page.errors = []
    page.on("pageerror", lambda exc: page.errors.append(str(exc)))
    page.on("console", lambda m: m.type == "error" and page.errors.append(m.text))
    page.goto(live.url)
    page.wait_for_selector("#map .cell polygon")
    expect(page.locator("#robot-legend li")).to_have_count(2)
    yield page
    page.close()


@pytest.fixture(autouse=True)
def no_page_errors(page):
    """Each test leaves the page without script or console errors (checked after each test,
    so that none has to run after the others to be checked)."""
    yield
    errors, page.errors[:] = list(page.errors), []
    assert errors == []


def cell(page, cell_id: int):
    return page.locator(f'#map .cell[data-cell="{cell_id}"]')


def shot(page, name: str) -> None:
    page.screenshot(path=str(OUT / name), full_page=True)


def test_the_map_draws_the_site_cell_states_and_the_robots_from_their_status(page, live):
    assert page.locator("#map .cell").count() == 37
    assert page.locator("#map .cell.outside").count() == 37 - 19
    assert page.locator("#legend li").count() == 9
    assert "map listed for sale" in page.locator("#legend").inner_text()
    listed = cell(page, live.box.listed_cell)
    if live.market.listings_for_cell(live.box.listed_cell):  # so-2's map is still for sale
        expect(listed.locator("polygon")).to_have_attribute("class", "s-listed")
        assert f"listed at {LISTING_PRICE / 1e6:.6f} ALGO" in listed.get_attribute("aria-label")
    else:  # the browser test has bought it already: so-1 holds it
        so1 = live.box.folder.orderer("so-1").account.address
        assert held_assets(live.box.algorand, so1).get(live.box.listed_asset) == 1
        expect(listed.locator("polygon")).to_have_attribute("class", "s-accepted")
    for name in ("alpha-1", "beta-1"):
        published = json.loads((live.box.robots_dir / name / "status.json").read_text())
        dot = page.locator(f'#map .robot[data-robot="{name}"] circle')
        x, y = float(dot.get_attribute("cx")), -float(dot.get_attribute("cy"))
        # the position the robot published (it may have moved only by mapping a job)
        assert (x, y) == pytest.approx(tuple(published["pose"][:2]), abs=0.01)
    shot(page, "dashboard-laptop.png")


def _phase(page) -> str | None:
    el = page.locator("#job-phase")
    return el.get_attribute("data-phase") if el.count() else None


def _wait_phase(page, phases: set[str], timeout_s: float = 60) -> str:
    deadline = time.monotonic() + seconds(timeout_s)
    while time.monotonic() < deadline:
        phase = _phase(page)
        if phase in phases:
            return phase
        page.wait_for_timeout(150)
    raise AssertionError(f"the job never reached {sorted(phases)} (last: {_phase(page)})")


def test_select_quote_order_watch_the_auction_and_accept_the_map(page, live):
    market, so1 = live.market, live.box.folder.orderer("so-1").account.address
    centre, listed = live.box.seven[0], live.box.listed_cell
    assert market.listings_for_cell(listed), "so-2's map should still be for sale"

    # Select: one cell by mouse, its east neighbour by keyboard, the listed cell by mouse.
    cell(page, centre).click()
    assert cell(page, centre).get_attribute("aria-checked") == "true"
    page.keyboard.press("ArrowRight")
    east = int(page.evaluate("document.activeElement.dataset.cell"))
    assert east in {int(c) for c in live.dashboard.grid.neighbors(centre)}
    page.keyboard.press("Space")
    assert cell(page, east).get_attribute("aria-checked") == "true"
    cell(page, listed).click()
    assert page.locator("#selected li").count() == 3

    # Quote: make or buy, with the reasons of each step.
    page.click("#btn-quote")
    expect(page.locator("#quotes .quote")).to_have_count(3)
    decisions = {
        int(q.get_attribute("data-cell")): q.locator(".badge").get_attribute("data-decision")
        for q in page.locator("#quotes .quote").all()
    }
    assert decisions == {centre: "make", east: "make", listed: "buy"}
    reasons = page.locator(f'#quotes .quote[data-cell="{listed}"] li').all_inner_texts()
    assert [r.split(":")[0] for r in reasons] == ["own maps", "supply", "cost", "decision"]
    assert f"{LISTING_PRICE / 1e6:.6f} ALGO" in " ".join(reasons)
    shot(page, "quotes.png")

    # Order: a longer commit window to watch it, and the maps accepted by hand.
    page.fill('input[name="commit_rounds"]', "15")
    page.fill('input[name="reveal_rounds"]', "8")
    assert not page.is_checked('input[name="auto_accept"]')
    earlier = page.locator(".order").evaluate_all("els => els.map(e => e.dataset.order)")
    page.click("#btn-order")
    # other tests' orders may be listed too (the sandbox is shared): ours is the new one
    fresh = ",".join(f'[data-order="{o}"]' for o in earlier)
    order = page.locator(f".order:not({fresh})" if earlier else ".order").first
    order.wait_for()
    assert "you accept each map" in order.inner_text()
    bought = order.locator(f'li[data-cell="{listed}"]')
    assert "bought" in bought.inner_text()
    assert held_assets(live.box.algorand, so1).get(live.box.listed_asset) == 1

    # The auction: sealed commitments first (no prices), then the revealed prices.
    _wait_phase(page, {"commit"}, timeout_s=15)
    page.locator("#bids-table tbody tr[data-bidder]").first.wait_for()
    job_id = int(re.search(r"Job (\d+)", page.locator("#job h3").inner_text()).group(1))
    rows = page.locator("#bids-table tbody tr[data-bidder]").all()
    for row in rows:
        bidder = row.get_attribute("data-bidder")
        assert row.locator("td").nth(3).inner_text() == "sealed"
        prefix = row.locator("td").nth(2).inner_text().rstrip("…")
        onchain = market.bid(job_id, bidder)
        assert bytes(onchain.commitment).hex().startswith(prefix) and len(prefix) == 16
        assert not onchain.revealed
    shot(page, "auction-commit.png")
    _wait_phase(page, {"awarded", "delivered"})
    job = market.job(job_id)
    winner_row = page.locator(f'#bids-table tr[data-bidder="{job.winner}"]')
    assert "winner" in winner_row.inner_text()
    assert winner_row.locator("td").nth(3).inner_text() == f"{int(job.price) / 1e6:.6f} ALGO"
    for row in page.locator("#bids-table tbody tr[data-bidder]").all():
        price = row.locator("td").nth(3).get_attribute("data-price")
        assert price and int(price) >= int(job.price)  # first price: the lowest bid won
    shot(page, "auction-revealed.png")

    # The delivery: the map fetched by CID, verified, waiting for the person's click.
    page.locator("#btn-accept").wait_for(timeout=seconds(60) * 1000)
    image = page.locator("#map-image")
    image.wait_for()
    deadline = time.monotonic() + seconds(10)
    while image.evaluate("img => img.naturalWidth") == 0 and time.monotonic() < deadline:
        page.wait_for_timeout(100)  # the PNG, fetched by CID by the server, has loaded
    assert image.evaluate("img => img.naturalWidth") > 0
    assert "verified" in page.locator("#map-check.ok").inner_text()
    job = market.job(job_id)
    assert job.status == Status.DELIVERED  # not accepted behind the person's back
    shot(page, "delivered.png")
    page.click("#btn-accept")
    page.locator("#job-accepted").wait_for()
    assert held_assets(live.box.algorand, so1).get(int(job.asset)) == 1
    after = market.job(job_id)
    assert after is None or after.status == Status.SETTLED

    # The second job opened once the first was awarded (sequential): accept it from the list.
    # (the list may still show the first job's button for a poll or two after it was accepted)
    button = order.locator(f"button[id^=accept-]:not(#accept-{job_id})")
    button.wait_for(timeout=seconds(60) * 1000)
    second = int(button.get_attribute("id").split("-")[1])
    assert second != job_id
    button.click()
    expect(order.locator("[data-phase=accepted]")).to_have_count(2)
    second_job = next(j for j in live.dashboard.agent.state.jobs.values() if j.job_id == second)
    assert held_assets(live.box.algorand, so1).get(second_job.asset) == 1
    for c in (centre, east, listed):
        expect(cell(page, c).locator("polygon")).to_have_attribute("class", "s-accepted")
    shot(page, "accepted.png")

    # The market view shows the purchase: so-1 bought so-2's map.
    page.click("#tab-market")
    expect(page.locator("#sales-table tbody")).to_contain_text(str(live.box.listed_asset))
    page.click("#tab-order")


def test_tablet_width_stacks_the_panels_without_sideways_scrolling(page):
    page.set_viewport_size({"width": 768, "height": 1024})
    try:
        page.wait_for_timeout(300)
        assert page.evaluate("document.documentElement.scrollWidth") <= 768
        map_box = page.locator(".map-panel").bounding_box()
        side_box = page.locator(".side").bounding_box()
        assert map_box["width"] > 600 and side_box["y"] >= map_box["y"] + map_box["height"]
        shot(page, "dashboard-tablet.png")
    finally:
        page.set_viewport_size({"width": 1280, "height": 900})


def test_market_view_lists_providers_jobs_bids_nfts_listings_and_sales(page, live):
    page.click("#tab-market")
    page.locator("#jobs-table").wait_for()
    assert page.get_attribute("#tab-market", "aria-selected") == "true"
    assert page.locator("#view-order").is_hidden() and page.locator("#view-market").is_visible()
    providers = page.locator("#providers-table tbody tr").all_inner_texts()
    assert len(providers) == 2
    assert any("Alpha Robotics" in p for p in providers)
    assert any("Beta Mapping" in p for p in providers)
    expect(page.locator("#jobs-table tbody tr[data-job]")).to_have_count(live.market.job_count())
    # NFTs, listings and sales: whatever the chain's events say so far (so-2's listed map at
    # least, from the sandbox's set-up), not what other tests may have added.
    history = live.dashboard.history
    nfts = page.locator("#nfts-table tbody tr").count()
    assert nfts == len(history.assets) >= 1
    assert str(live.box.listed_asset) in page.locator("#nfts-table tbody").inner_text()
    sales = page.locator("#sales-table tbody").inner_text()
    for sale in history.sales:
        assert str(sale.asset_id) in sales
    shot(page, "market.png")
    page.click("#tab-order")
    assert page.locator("#view-market").is_hidden() and page.locator("#map").is_visible()


def test_an_area_around_a_pentagon(page, live):
    pentagon = int(live.dashboard.grid.pentagons()[2])
    page.fill("#goto-input", str(pentagon))
    page.select_option("#goto-rings", "2")
    page.click("#goto button[type=submit]")
    expect(page.locator("#map .cell")).to_have_count(16)
    points = cell(page, pentagon).locator("polygon").get_attribute("points").split()
    assert len(points) == 5
    assert "1 pentagon" in page.locator("#area-caption").inner_text()
    assert "pentagon" in cell(page, pentagon).get_attribute("aria-label")
    shot(page, "pentagon.png")
    page.click("#goto-site")
    expect(page.locator("#map .cell")).to_have_count(37)


def test_controls_are_labelled(page):
    unlabelled = page.evaluate(
        "[...document.querySelectorAll('input, select')].filter(e => !e.labels.length)"
        ".map(e => e.name || e.id)"
    )
    assert unlabelled == []
    nameless = page.evaluate(
        "[...document.querySelectorAll('button')].filter(b => !(b.innerText.trim() ||"
        " b.getAttribute('aria-label'))).length"
    )
    assert nameless == 0
    roles = page.evaluate(
        "[...document.querySelectorAll('#map .cell')].every(c => c.getAttribute('role') ==="
        " 'checkbox' && c.getAttribute('aria-label').startsWith('Cell '))"
    )
    assert roles

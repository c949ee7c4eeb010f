"""The orderer's workflow in the browser, on the shared sandbox market, as a person checks it.

Money: the quote's total is what so-1's balance falls by when it orders (within the fees the
quote states); the header's available and locked agree with algod and the job boxes; a cell
nobody serves is ordered only after a dialog naming it (a cancel sends nothing). Words: another
orderer's job never reads as the reader's, and a form error shows on its field in the form's
words, gone once fixed or resent. Links: the ids of the transactions the dashboard sent are
explorer links, each a transaction the chain confirmed. The map: a scale bar true to the cells'
size, a tooltip per cell, the legend beside the cells, and on a 390 px phone a bar keeping
"N selected · Quote · Order" at the bottom of the screen.

Each test uses cells no other test orders, so any order of the tests works."""

from __future__ import annotations

import re

import pytest
import test_ui_browser as browser_tests
import test_ui_site_map as site_map_tests
from deadlines import seconds
from page_waits import wait_for_js
from playwright.sync_api import expect

from market.client import JOB_BOX_MBR, MINT_RESERVE
from ui.sandbox import LISTING_PRICE

pytestmark = [pytest.mark.devnet, pytest.mark.slow]

browser = browser_tests.browser
page = browser_tests.page
no_page_errors = browser_tests.no_page_errors
cell = browser_tests.cell
held = site_map_tests.held


# ---------------------------------------------------------------------- money


def forget_refusals(page, status: str = "409 (Conflict)") -> None:
    """Chromium logs every 4xx answer as a console error: drop those the test expects."""
    page.errors[:] = [e for e in page.errors if status not in e]


def money_cell(live) -> int:
    """A site cell outside the seven that no other test orders (others[0] is only quoted, the
    last two are the API test's and the held map's)."""
    others = [
        c for c in live.box.site_cells if c not in live.box.seven and c != live.box.listed_cell
    ]
    return others[1]


def outside_cells(live) -> list[int]:
    """Cells drawn on the map outside the robots' site, from the last (the site-map test uses
    the first)."""
    area = live.dashboard.area()
    return [int(c) for c in reversed(area.cells) if int(c) not in live.box.site_cells]


def so1(live) -> str:
    return live.box.folder.orderer("so-1").account.address


def account(live) -> dict:
    return live.box.algorand.client.algod.account_info(so1(live))


def quiet(live) -> None:
    """Wait until so-1 has nothing under way (its agent sends nothing meanwhile)."""
    agent = live.dashboard.agent
    live.wait_for(
        "so-1's orders to finish",
        lambda: (
            all(o.done for o in agent.state.orders)
            and all(j.state.final for j in agent.state.jobs.values())
        ),
        timeout_s=120,
    )


def algo_text(micro: int) -> str:
    return f"{micro / 1e6:.6f} ALGO"


def select_only(page, cells: list[int]) -> None:
    page.click("#btn-clear")
    for c in cells:
        cell(page, c).click()


def test_the_quote_total_is_what_the_balance_falls_by_and_the_header_adds_up(page, live):
    target = money_cell(live)
    quiet(live)
    select_only(page, [target])
    page.select_option('select[name="mode"]', "parallel")
    page.check('input[name="auto_accept"]')  # the job finishes by itself
    page.click("#btn-quote")
    quote = page.locator(f'#quotes .quote[data-cell="{target}"]')
    expect(quote.locator(".badge")).to_have_attribute("data-decision", "make")
    budget = round(float(page.input_value('input[name="max_price_algo"]')) * 1e6)
    # per cell: the make estimate says where it comes from; escrow, deposit, fees, MBR in ALGO
    assert quote.locator(".make-estimate").get_attribute("data-source") in ("robots", "market")
    assert "est., from the robots' own positions" in quote.inner_text() or (
        "est., the current estimate" in quote.inner_text()
    )
    assert algo_text(budget + MINT_RESERVE) in quote.locator("tr.cost-escrow").inner_text()
    assert algo_text(JOB_BOX_MBR) in quote.locator("tr.cost-deposit").inner_text()
    assert "ALGO" in quote.locator("tr.cost-fees").inner_text()
    assert "NFT opt-in" in quote.locator("tr.cost-mbr").inner_text()
    total = int(page.get_attribute("#total-pay", "data-micro"))
    fees = int(page.get_attribute("#total-fees", "data-micro"))
    assert page.locator("#total-pay").inner_text() == algo_text(total)

    before = int(account(live)["amount"])
    with page.expect_response("**/api/orders") as placed:
        page.click("#btn-order")
    after = int(account(live)["amount"])  # read at once: the agent sends nothing else yet
    assert placed.value.status == 200
    drop = before - after
    assert total - fees <= drop <= total, (total, fees, drop)
    assert drop == int(page.get_attribute("#total-now", "data-micro"))  # to the microalgo

    # The header: available = amount - min-balance; locked = min-balance + the open job's box.
    job = next(j for j in live.dashboard.agent.state.jobs.values() if j.cell_id == target)
    for _ in range(20):
        page.wait_for_timeout(1100)  # past the server's 1 s cache of the account
        page.evaluate("async () => showHoldings((await api('/api/network')).orderer)")
        info, box = account(live), live.market.job(job.job_id)
        escrow = 0 if box is None else int(box.escrow) + JOB_BOX_MBR
        available = page.locator("#net-available").inner_text()
        locked = page.locator("#net-locked").inner_text()
        if available == algo_text(int(info["amount"]) - int(info["min-balance"])):
            break  # else so-1 moved (its job closed meanwhile): read both again
    assert available == algo_text(int(info["amount"]) - int(info["min-balance"]))
    assert locked.startswith(algo_text(int(info["min-balance"]) + escrow))
    assert f"min. balance {algo_text(int(info['min-balance']))}" in locked
    page.select_option('select[name="mode"]', "sequential")
    page.uncheck('input[name="auto_accept"]')


def parallel_cells(live) -> list[int]:
    """Two site cells outside the seven that only the parallel-order test orders (others[2:4];
    see money_cell)."""
    others = [
        c for c in live.box.site_cells if c not in live.box.seven and c != live.box.listed_cell
    ]
    return others[2:4]


def test_a_parallel_order_shows_every_job_at_once_and_counts_its_cells_done(page, live):
    """Item 8: a parallel order's jobs are all on show from the start, none queued behind
    another, each with its own state; the order's bar counts the cells done until all are."""
    cells = parallel_cells(live)
    select_only(page, cells)
    page.select_option('select[name="mode"]', "parallel")
    page.check('input[name="auto_accept"]')
    try:
        with page.expect_response("**/api/orders") as placed:
            page.click("#btn-order")
        assert placed.value.status == 200
        order_id = placed.value.json()["order"]["order_id"]
    finally:
        page.select_option('select[name="mode"]', "sequential")
        page.uncheck('input[name="auto_accept"]')
    order = page.locator(f'#orders .order[data-order="{order_id}"]')
    for c in cells:  # both auctions open at once: a job each, neither queued
        expect(order.locator(f'li[data-cell="{c}"] button[id^="watch-"]')).to_be_visible()
    assert order.locator(".s-queued").count() == 0
    job_ids = {
        int(order.locator(f'li[data-cell="{c}"] button[id^="watch-"]').inner_text().split()[-1])
        for c in cells
    }
    assert len(job_ids) == 2 and all(live.market.job(j) is not None for j in job_ids)
    expect(order.locator(".progress-text")).to_have_text(
        "all 2 cells done", timeout=seconds(150) * 1000
    )
    for c in cells:
        expect(order.locator(f'li[data-cell="{c}"] .badge')).to_have_attribute(
            "data-phase", re.compile("accepted|collected")
        )


def test_ordering_a_cell_nobody_serves_asks_first_and_cancel_sends_nothing(page, live):
    target = outside_cells(live)[1]
    orders = len(live.dashboard.agent.state.orders)
    select_only(page, [target])
    page.click("#btn-order")
    dialog = page.locator("#unserved-dialog")
    expect(dialog).to_be_visible()
    text = dialog.inner_text()
    assert str(target) in text and "No robot serves" in text
    assert "refunded if no robot bids" in text
    page.click("#unserved-cancel")
    expect(dialog).to_be_hidden()
    forget_refusals(page)  # the first POST's 409 (it names the cells), logged by chromium
    assert len(live.dashboard.agent.state.orders) == orders
    assert not [j for j in live.dashboard.agent.state.jobs.values() if j.cell_id == target]
    assert page.locator("#form-error").is_hidden()


def test_ordering_a_cell_nobody_serves_anyway_opens_its_job_after_the_confirmation(page, live):
    target = outside_cells(live)[0]
    select_only(page, [target])
    page.click("#btn-quote")
    expect(page.locator(f'#quotes .quote[data-cell="{target}"] .badge')).to_have_attribute(
        "data-decision", "unserved"
    )
    page.click("#btn-order")
    expect(page.locator("#unserved-dialog")).to_be_visible()
    with page.expect_response("**/api/orders") as placed:
        page.click("#unserved-confirm")
    assert placed.value.status == 200
    assert placed.value.request.post_data_json["anyway"] is True
    expect(page.locator("#unserved-dialog")).to_be_hidden()
    forget_refusals(page)
    job = live.wait_for(
        "a job for the cell nobody serves",
        lambda: next(
            (j for j in live.dashboard.agent.state.jobs.values() if j.cell_id == target), None
        ),
        timeout_s=20,
    )
    onchain = live.market.job(job.job_id)
    if onchain is not None:  # (gone only if it already expired and was reclaimed)
        assert (
            int(onchain.cell_id) == target and int(onchain.escrow) == job.max_price + MINT_RESERVE
        )


# ---------------------------------------------------------------------- words


def test_another_orderers_accepted_job_reads_neutrally(page, live):
    so2 = live.box.folder.orderer("so-2").account.address
    theirs = [j for j in live.dashboard.history.jobs.values() if j.orderer == so2 and j.asset]
    assert theirs, "so-2 had a cell mapped in the sandbox's set-up"
    job_id = theirs[0].job_id
    page.click("#tab-market")
    try:
        row = page.locator(f'#jobs-table tr[data-job="{job_id}"]')
        expect(row.locator("td[data-phase]")).to_have_attribute("data-phase", "accepted")
        assert "the orderer holds the map NFT" in row.inner_text()
        assert _yours_only_on_so1s_rows(page, live)
        row.locator("button").click()  # opens it in the job panel
        expect(page.locator("#job-phase")).to_contain_text("the orderer holds the map NFT")
        assert "yours" not in page.locator("#job").inner_text()
    finally:
        page.evaluate("() => { S.jobPinned = false; }")
        page.click("#tab-order")


def _yours_only_on_so1s_rows(page, live) -> bool:
    """Every "yours" in the jobs table is on a row of so-1's own jobs."""
    so1 = live.box.folder.orderer("so-1").account.address
    ours = {str(j.job_id) for j in live.dashboard.history.jobs.values() if j.orderer == so1}
    rows = page.locator("#jobs-table tbody tr[data-job]").all()
    return all(r.get_attribute("data-job") in ours for r in rows if "yours" in r.inner_text())


def test_a_form_error_is_on_its_field_in_the_forms_words_and_goes_when_fixed(page, live):
    page.click("#btn-clear")
    cell(page, live.box.seven[1]).click()  # quoted only: nothing is ordered here
    coverage = page.locator('input[name="min_coverage_permille"]')
    budget = page.locator('input[name="max_price_algo"]')
    old_coverage, old_budget = coverage.input_value(), budget.input_value()
    try:
        coverage.fill("2000")
        page.click("#btn-quote")
        error = page.locator("#err-min_coverage_permille")
        expect(error).to_be_visible()
        assert error.inner_text() == "Minimum coverage, ‰ must be from 0 to 1000, got 2000"
        assert coverage.get_attribute("aria-invalid") == "true"
        assert page.locator("#form-error").is_hidden()
        coverage.fill("900")  # fixed: the error goes at once
        expect(error).to_be_hidden()
        assert coverage.get_attribute("aria-invalid") is None

        coverage.fill("2000")
        page.click("#btn-quote")
        expect(error).to_be_visible()
        # sent again with that field right (set without typing) and another one wrong
        page.evaluate(
            "() => { const f = document.getElementById('order-form').elements;"
            " f.min_coverage_permille.value = '900'; f.max_price_algo.value = '2000000'; }"
        )
        page.click("#btn-quote")
        budget_error = page.locator("#err-max_price_algo")
        expect(budget_error).to_be_visible()
        assert error.is_hidden()
        assert budget_error.inner_text().startswith("Budget per cell, ALGO must be from")
        assert "max_price_algo" not in budget_error.inner_text()
        page.errors[:] = [e for e in page.errors if "400 (Bad Request)" not in e]  # expected
    finally:
        coverage.fill(old_coverage)
        budget.fill(old_budget)
        page.click("#btn-clear")


# ---------------------------------------------------------------------- links

BASE = "https://lora.example/localnet"


def redraw_with_network(page) -> None:
    """The page reads /api/network again (the explorer setting) and redraws its panels."""
    page.evaluate("async () => { await loadNetwork(); S.rendered = {}; await poll(); }")


def confirmed_app_call(live, tx_id: str) -> dict:
    info = live.box.algorand.client.algod.pending_transaction_info(tx_id)
    assert int(info.get("confirmed-round", 0)) > 0, info
    assert int(info["txn"]["txn"]["apid"]) == live.box.app_id
    return info


def held_job(live, cell: int) -> dict:
    """The accepted job of the held map, once the agent's ledger says so (the NFT may reach
    so-1 a moment before the agent's step that sent the accept has ended)."""

    def accepted() -> dict | None:
        _, orders = live.call("GET", "/api/orders")
        entries = [c for o in orders["orders"] for c in o["cells"] if c["cell_id"] == cell]
        jobs = [c["job"] for c in entries if c.get("job") and c["job"]["state"] == "accepted"]
        return jobs[0] if jobs else None

    return live.wait_for("the held map's job to read accepted", accepted, timeout_s=30)


def test_transaction_ids_link_to_the_explorer(page, live, held):
    cell, asset = held
    job = held_job(live, cell)  # ordered and accepted through this dashboard
    assert set(job["tx"]) >= {"order", "accept"}
    for tx_id in job["tx"].values():
        confirmed_app_call(live, tx_id)
    _, detail = live.call("GET", f"/api/jobs/{job['job_id']}")
    assert detail["tx"] == job["tx"]
    live.dashboard.network["explorer"] = BASE
    try:
        redraw_with_network(page)
        line = page.locator(f'.order li[data-cell="{cell}"]').first
        for what in ("order", "accept"):
            link = line.locator(f'.tx[data-tx="{what}"] a.ex')
            expect(link).to_have_attribute("href", f"{BASE}/transaction/{job['tx'][what]}")
        line.locator(f"#watch-{job['job_id']}").click()
        expect(
            page.locator(f'#job-txs a[href="{BASE}/transaction/{job["tx"]["order"]}"]')
        ).to_have_count(1)

        # My maps: the listing's and the delisting's transactions
        page.click("#tab-mine")
        card = page.locator(f'.map-card[data-asset="{asset}"]')
        card.locator(f"#list-{asset}").click()
        listed = card.locator('.tx[data-tx="list"] a.ex')
        expect(listed).to_have_count(1)
        confirmed_app_call(live, listed.get_attribute("href").rsplit("/", 1)[1])
        card.locator(f"#delist-{asset}").click()
        delisted = card.locator('.tx[data-tx="delist"] a.ex')
        expect(delisted).to_have_count(1)
        confirmed_app_call(live, delisted.get_attribute("href").rsplit("/", 1)[1])
    finally:  # so-1 holds the map again, for the other tests
        if asset in live.market.listings_for_cell(cell):
            live.market.delist_map(live.box.folder.orderer("so-1").account.address, asset)
        live.dashboard.network["explorer"] = None
        page.locator("#tab-order").click()
        page.evaluate("() => { S.jobPinned = false; }")
        redraw_with_network(page)


# ---------------------------------------------------------------------- the map


SCREEN_WIDTHS_JS = """selectors => {
    // the on-screen distance between the leftmost and rightmost points of each shape's geometry
    // (strokes, focus and selection outlines left out), all in one turn of the page's script:
    // the map redraws on its own polls, and a shape found in one call may be replaced by the next
    const width = (el) => {
        const ctm = el.getScreenCTM(), b = el.getBBox(), svg = el.ownerSVGElement;
        const at = (x, y) => { const p = svg.createSVGPoint(); p.x = x; p.y = y; return p.matrixTransform(ctm); };
        const a = at(b.x, b.y), z = at(b.x + b.width, b.y);
        return Math.hypot(z.x - a.x, z.y - a.y);
    };
    return selectors.map((sel) => width(document.querySelector(sel)));
}"""


def test_the_scale_bar_measures_the_cells_as_drawn(page, live):
    page.click("#goto-site")  # the site's area, as /api/area gives it
    wait_for_js(page, "S.area && S.area.centre === null && S.areaQuery === ''")
    bar = page.locator("#scale-bar")
    metres = float(bar.get_attribute("data-metres"))
    assert bar.locator("text").text_content() == f"{metres:g} m"
    # a cell's width on screen against its width in metres (the area's polygons, from the API)
    area = {c["id"]: c for c in live.call("GET", "/api/area")[1]["cells"]}
    centre = live.box.seven[0]
    xs = [p[0] for p in area[centre]["polygon"]]
    expect(cell(page, centre)).to_be_visible()
    bar_px, cell_px = page.evaluate(
        SCREEN_WIDTHS_JS, ["#scale-bar path", f'#map .cell[data-cell="{centre}"] polygon']
    )
    assert bar_px / metres == pytest.approx(cell_px / (max(xs) - min(xs)), rel=0.01)
    assert bar_px > 40  # a bar a person can read


def test_hovering_a_cell_shows_its_id_position_state_and_price(page, live):
    area = {c["id"]: c for c in live.call("GET", "/api/area")[1]["cells"]}
    outside = outside_cells(live)[3]
    cell(page, outside).hover()
    tip = page.locator("#map-tip")
    expect(tip).to_be_visible()
    expect(tip).to_have_attribute("data-cell", str(outside))
    text = tip.inner_text()
    c = area[outside]
    assert f"Cell {outside}" in text
    assert f"{c['lat']:.5f}°, {c['lon']:.5f}°" in text
    assert "outside the robots' site" in text
    listed = live.box.listed_cell
    cell(page, listed).hover()
    expect(tip).to_have_attribute("data-cell", str(listed))
    text = tip.inner_text()
    state = live.call("GET", "/api/state")[1]["cells"][str(listed)]
    assert state["label"] in text
    if state["listing_price"]:  # so-2's map still for sale
        assert f"for sale at {LISTING_PRICE / 1e6:.6f} ALGO" in text
    else:  # bought by so-1 by now: the price its maker won the auction at
        assert f"winning bid {state['job_price'] / 1e6:.6f} ALGO" in text
    page.mouse.move(0, 0)
    expect(tip).to_be_hidden()


def test_the_legend_is_laid_on_the_map(page):
    legend = page.locator("#map-legend-box").bounding_box()
    svg = page.locator("#map").bounding_box()
    assert svg["x"] <= legend["x"] and legend["x"] + legend["width"] <= svg["x"] + svg["width"]
    assert svg["y"] <= legend["y"] and legend["y"] + legend["height"] <= svg["y"] + svg["height"]
    assert page.locator("#map-legend-box #legend li").count() == 9
    covered = page.evaluate(
        """box => [...document.querySelectorAll('#map .cell')].filter(g => {
            const b = g.querySelector('polygon').getBoundingClientRect();
            return b.right > box.x && b.bottom > box.y && b.y < box.y + box.height;
        }).map(g => g.dataset.cell)""",
        legend,
    )
    assert covered == [], "the legend lies beside the cells, over none"
    assert page.locator("#sel-bar").is_hidden()  # a laptop has the form's own buttons


def test_a_phone_keeps_selected_quote_order_at_the_bottom_of_the_screen(page, live):
    page.set_viewport_size({"width": 390, "height": 844})
    try:
        page.click("#btn-clear")
        page.evaluate("window.scrollTo(0, 0)")
        bar = page.locator("#sel-bar")
        expect(bar).to_be_visible()
        assert "0 selected" in bar.inner_text() and page.locator("#bar-quote").is_disabled()
        quoted = live.box.seven[1]  # quoted only
        cell(page, quoted).click()
        expect(page.locator("#sel-count")).to_have_text("1 selected")
        for scroll in ("0", "document.body.scrollHeight"):
            page.evaluate(f"window.scrollTo(0, {scroll})")
            box = bar.bounding_box()
            assert box["y"] + box["height"] == pytest.approx(844, abs=1)
        assert page.evaluate("document.documentElement.scrollWidth") <= 390
        page.click("#bar-quote")
        expect(page.locator(f'#quotes .quote[data-cell="{quoted}"]')).to_be_visible()
        assert page.locator("#quotes").bounding_box()["y"] < 844  # brought into view

        page.click("#btn-clear")
        outside = outside_cells(live)[2]
        cell(page, outside).click()
        orders = len(live.dashboard.agent.state.orders)
        page.click("#bar-order")  # the form's order path: it asks about the unserved cell
        expect(page.locator("#unserved-dialog")).to_contain_text(str(outside))
        page.click("#unserved-cancel")
        assert len(live.dashboard.agent.state.orders) == orders
        page.errors[:] = [e for e in page.errors if "409 (Conflict)" not in e]  # the refusal
        browser_tests.shot(page, "dashboard-phone.png")
    finally:
        page.click("#btn-clear")
        page.set_viewport_size({"width": 1280, "height": 900})

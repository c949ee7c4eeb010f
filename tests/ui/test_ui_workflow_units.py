"""The order's money without a chain: what each decision costs, the totals, where the orderer's
ALGO sits, and the per-cell make estimate from the robots' positions and past prices; and the
book of the transaction ids the dashboard sends (for explorer links)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from agents.make_or_buy import Decision
from market.client import ASSET_MBR, JOB_BOX_MBR, MINT_RESERVE, CallResult, Event, job_payment
from ui.money import (
    BUY_FEES,
    CREATE_FEES,
    Delivery,
    RobotAt,
    cell_cost,
    holdings,
    price_per_metre,
    robot_guess,
    totals,
    tour_m,
)
from ui.txbook import TxBook, recording


def hexagon(cx: float, cy: float, edge: float = 4.0) -> np.ndarray:
    a = np.radians(np.arange(6) * 60.0)
    return np.stack([cx + edge * np.cos(a), cy + edge * np.sin(a)], axis=1)


def test_a_made_cell_pays_what_create_job_checks_plus_fees():
    c = cell_cost(1, Decision.MAKE, budget=1_000_000, buy_price=None)
    assert c.ordered
    assert c.escrow + c.deposit == job_payment(1_000_000)  # the payment create_job requires
    assert (c.escrow, c.deposit) == (1_000_000 + MINT_RESERVE, JOB_BOX_MBR)
    assert c.now == job_payment(1_000_000) + CREATE_FEES
    assert c.total == job_payment(1_000_000) + c.fees and c.fees >= c.fees_now
    assert c.mbr == ASSET_MBR and c.price == 0


def test_a_bought_cell_pays_its_price_and_fees_and_locks_the_opt_in():
    c = cell_cost(2, Decision.BUY, budget=1_000_000, buy_price=100_000)
    assert (c.price, c.escrow, c.deposit, c.fees, c.mbr) == (100_000, 0, 0, BUY_FEES, ASSET_MBR)
    assert c.total == c.now == 100_000 + BUY_FEES


@pytest.mark.parametrize("decision", [Decision.OWNED, Decision.IN_PROGRESS, Decision.NONE])
def test_cells_not_ordered_cost_nothing(decision):
    c = cell_cost(3, decision, budget=1_000_000, buy_price=50_000)
    assert not c.ordered and c.total == 0 and c.mbr == 0


def test_an_unserved_cell_costs_only_when_ordered_anyway():
    assert cell_cost(4, Decision.UNSERVED, budget=500_000, buy_price=None).total == 0
    anyway = cell_cost(4, Decision.UNSERVED, budget=500_000, buy_price=None, anyway=True)
    assert anyway.total == cell_cost(4, Decision.MAKE, budget=500_000, buy_price=None).total


def test_totals_add_the_cells_up():
    costs = [
        cell_cost(1, Decision.MAKE, budget=1_000_000, buy_price=None),
        cell_cost(2, Decision.BUY, budget=1_000_000, buy_price=100_000),
        cell_cost(3, Decision.OWNED, budget=1_000_000, buy_price=None),
    ]
    t = totals(costs)
    assert t["cells"] == 2
    assert t["total"] == costs[0].total + costs[1].total
    assert t["total"] == t["escrow"] + t["deposit"] + t["price"] + t["fees"]
    assert t["mbr"] == 2 * ASSET_MBR


def test_locked_is_the_minimum_balance_plus_what_open_jobs_hold():
    h = holdings({"amount": 99_000_000, "min-balance": 300_000}, [1_200_000, 700_000])
    assert h.available == 99_000_000 - 300_000
    assert h.locked == 300_000 + 1_900_000 + 2 * JOB_BOX_MBR
    assert h.to_json()["open_jobs"] == 2
    assert holdings({"amount": 5, "min-balance": 0}, []).locked == 0


def test_price_per_metre_is_the_median_per_robot_and_over_the_market():
    rates, market, count = price_per_metre(
        [
            Delivery("A", 100, 10.0),
            Delivery("A", 300, 10.0),
            Delivery("B", 50, 10.0),
            Delivery("B", 0, 10.0),
        ]  # fmt: skip
    )
    assert rates == {"A": 20.0, "B": 5.0} and market == 10.0 and count == 3


def test_the_make_estimate_differs_by_cell_with_the_robots_distance():
    robots = [RobotAt("alpha-1", "A", 0.0, 0.0)]
    deliveries = [Delivery("A", 40_000, 20.0)]  # 2,000 microalgo per metre
    near, far = hexagon(8.0, 0.0), hexagon(40.0, 0.0)
    g_near = robot_guess(near, robots, deliveries)
    g_far = robot_guess(far, robots, deliveries)
    assert g_near.source == g_far.source == "robots"
    assert g_far.price_microalgo > g_near.price_microalgo
    assert g_near.price_microalgo == pytest.approx(2_000 * tour_m(near, (0.0, 0.0)), abs=1)
    assert f"alpha-1 is cheapest, {tour_m(near, (0.0, 0.0)):.1f} m to drive" in g_near.method


def test_the_cheapest_robot_sets_the_estimate_and_a_robot_without_deliveries_uses_the_market():
    robots = [RobotAt("far", "A", 100.0, 0.0), RobotAt("new", "N", 10.0, 0.0)]
    guess = robot_guess(hexagon(10.0, 0.0), robots, [Delivery("A", 10_000, 10.0)])
    assert "new is cheapest" in guess.method and "the market's price per metre" in guess.method


def test_no_robot_position_or_no_delivery_gives_no_robot_estimate():
    cell = hexagon(0.0, 0.0)
    assert robot_guess(cell, [], [Delivery("A", 1, 1.0)]) is None
    assert robot_guess(cell, [RobotAt("a", "A", 0, 0)], []) is None
    assert robot_guess(None, [RobotAt("a", "A", 0, 0)], [Delivery("A", 1, 1.0)]) is None


# ---------------------------------------------------------------------- transaction ids


def call(tx_ids: list[str], *events: tuple[str, dict]) -> CallResult:
    return CallResult(None, [Event(n, a) for n, a in events], 2000, 10, tx_ids)


def test_the_tx_book_keeps_each_calls_app_transaction_by_what_it_did():
    book = TxBook()
    book.record(call(["PAY1", "CREATE1"], ("JobCreated", {"job_id": 7, "cell_id": 1})))
    book.record(call(["OPTIN", "ACCEPT"], ("Accepted", {"job_id": 7, "asset": 30})))
    book.record(call(["OPTIN2", "PAY2", "BUY"], ("Sold", {"asset": 31, "price": 5})))
    book.record(call(["PAY3", "AXFER", "LIST"], ("Listed", {"asset": 30, "price": 9})))
    book.record(call(["DELIST"], ("Delisted", {"asset": 30})))
    book.record(call(["SETTLE"], ("BidSettled", {"job_id": 7})))  # not one the page links
    assert book.of_job(7) == {"order": "CREATE1", "accept": "ACCEPT"}
    assert book.of_asset(31) == {"buy": "BUY"}
    assert book.of_asset(30) == {"list": "LIST", "delist": "DELIST"}
    assert book.of_job(8) == {} and book.of_asset(99) == {}


def test_recording_books_what_the_market_sends_and_returns_its_result():
    sent = call(["X", "Y"], ("JobCreated", {"job_id": 3}))
    market = SimpleNamespace(send=lambda group, populate=False: sent)
    book = TxBook()
    recording(market, book)
    assert market.send("group") is sent
    assert book.of_job(3) == {"order": "Y"}

"""A robot bids only on jobs it can honour: the bond it accepts to risk, reveal and delivery
windows long enough for the chain's measured pace and its own measured work."""

from __future__ import annotations

import pytest

from agents.robot.readiness import Capacity, ChainPace, Smoothed, bid_problem, too_busy

ROBOT = Capacity(
    round_s=2.8, send_s=1.0, poll_s=0.25, mapping_s=10.0, queue_ahead=0, bids_open=0,
    hold_rounds=0,
    max_bond=2_000_000,
)  # fmt: skip


def problem(capacity: Capacity = ROBOT, bond: int = 250_000, reveal: int = 8, delivery: int = 600):
    return bid_problem(capacity, bond=bond, reveal_rounds=reveal, delivery_rounds=delivery)


def test_a_job_within_the_robots_means_is_bid_on() -> None:
    assert problem() == ""


def test_a_bond_above_the_robots_limit_is_refused() -> None:
    assert problem(bond=2_000_001) == "bond 2000001 above the 2000000 microalgo we accept to risk"
    assert problem(bond=2_000_000) == ""


def test_a_reveal_window_shorter_than_the_robots_latency_is_refused() -> None:
    fast_chain = Capacity(**{**ROBOT.__dict__, "round_s": 0.25})
    # a poll, a send and a round to spare = 1.5 s: 6 rounds of 0.25 s are just enough, 5 are not.
    assert problem(fast_chain, reveal=6) == ""
    assert "reveal window of 5 rounds (1.2 s) is shorter than the 1.5 s" in problem(
        fast_chain, reveal=5
    )


def test_the_delivery_window_must_hold_the_queue_ahead_and_the_hold() -> None:
    busy = Capacity(**{**ROBOT.__dict__, "round_s": 1.0, "queue_ahead": 3, "hold_rounds": 5})
    need = 4 * 10.0 + 5 * 1.0 + 2 * 0.25 + 1.0  # four mappings, the hold, noticing, the send
    assert problem(busy, delivery=int(need) + 1) == ""
    why = problem(busy, delivery=int(need) - 1)
    assert why.startswith("delivery window of 45 rounds (45 s) is shorter than the 46 s")
    assert "after 3 queued job(s) and 0 open bid(s)" in why


def test_every_open_bid_counts_as_a_job_the_robot_may_have_to_map() -> None:
    """A burst of auctions all see an empty queue: the robot plans for winning every bid it
    has open, so it never owes more maps than the delivery window holds."""
    bidding = Capacity(**{**ROBOT.__dict__, "round_s": 1.0, "queue_ahead": 1, "bids_open": 2})
    need = 4 * 10.0 + 2 * 0.25 + 1.0  # one won, two open, this one; noticing, the send
    assert problem(bidding, delivery=int(need) + 1) == ""
    why = problem(bidding, delivery=int(need) - 1)
    assert "after 1 queued job(s) and 2 open bid(s)" in why
    # Too busy for this window now, but an idle robot would make it: look again, not a pass.
    assert too_busy(bidding, delivery_rounds=int(need) - 1)
    assert not too_busy(bidding, delivery_rounds=int(need) + 1)  # it fits: bid
    assert not too_busy(bidding, delivery_rounds=5)  # not even idle: a pass for good


def test_the_chain_pace_is_measured_from_the_rounds_seen() -> None:
    pace = ChainPace(assumed_round_s=2.8, span_s=60.0)
    assert pace.round_s() == 2.8  # nothing seen yet: the prior
    for i in range(5):
        pace.observe(100 + 2 * i, now=1_000.0 + i)  # two rounds a second
        pace.observe(100 + 2 * i, now=1_000.2 + i)  # the same round again changes nothing
    assert pace.round_s() == pytest.approx(0.5)
    for i in range(5, 200):  # the pace changes: one round every 2 s, and the window slides
        pace.observe(100 + 8 + (i - 4), now=1_000.0 + 4 + 2 * (i - 4))
    assert pace.round_s() == pytest.approx(2.0)


def test_measured_durations_are_smoothed_from_a_prior() -> None:
    mapping = Smoothed(prior=10.0, weight=0.5)
    mapping.add(2.0)
    assert mapping.value == 6.0
    mapping.add(2.0)
    assert mapping.value == 4.0

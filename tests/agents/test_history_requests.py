"""A robot's requests per round do not grow with the market's history (issue 19): a job it has
passed over for good (closed, or its windows gone by without a bid of ours) is looked at once,
when it is new, and never read again. Counted by the devnet's router, on the agents' shared
market; the history is jobs of the robot's own site whose auctions ended unclosed, the kind
that kept the robot's old scan re-reading every later job each round."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import pytest
from market_harness import TWO_ROBOTS, live_market, wait_until
from test_round_wait import _idle_robot, sent_in_rounds
from test_tick_requests import BOX, request_counts

from deploy.market import DEFAULT_RULES, Bounds, MarketConfig, deploy_market
from market import client as mk
from market.client import Market

pytestmark = pytest.mark.devnet

DETAIL = mk.Detail(resolution_mm=50, min_coverage=900)


def add_history(live, orderer, jobs: int) -> list[int]:
    """`jobs` jobs on the site's cells with the shortest windows the market allows, then rounds
    until their reveal windows are over: auctions nobody bid in and nobody closed."""
    rules = live.market.rules
    windows = mk.Windows(
        commit=int(rules.commit.min_rounds),
        reveal=int(rules.reveal.min_rounds),
        delivery=int(rules.delivery.min_rounds),
        accept=int(rules.accept.min_rounds),
    )
    ids = []
    for i in range(jobs):
        cell = live.cells[i % len(live.cells)]
        created = live.market.create_job(
            orderer.address, cell, max_price=100_000, detail=DETAIL, windows=windows
        )
        ids.append(int(created.value))
    live.chain.advance_rounds(int(windows.commit) + int(windows.reveal) + 1)
    return ids


def per_round(live, robot, seconds: float) -> tuple[float, float]:
    """(all requests, box reads) per round over `seconds` of the robot's own loop."""
    sent, rounds = sent_in_rounds(live, robot, seconds)
    return sum(sent.values()) / rounds, sent.get(BOX, 0) / rounds


def test_an_idle_robots_requests_per_round_stay_flat_as_history_grows(
    chain, market, tmp_path
) -> None:
    orderer = chain.new_account(100)
    with live_market(chain, market, tmp_path, robots=TWO_ROBOTS[:1], clock_s=1.0) as live:
        robot = _idle_robot(live, round_wait_s=3.0)
        wait_until(lambda: robot.tick() and robot.state.registered, 60, "the robot registered")
        figures = {}
        history = 0
        for size in (5, 40):
            add_history(live, orderer, size - history)
            history = size
            robot.tick()  # the new jobs, each looked at once
            assert robot.state.seen_to == market.job_count()
            assert robot.state.watching == []  # nothing in the history can need the robot
            figures[size] = per_round(live, robot, 4.0)
        (small, _), (large, boxes) = figures[5], figures[40]
        assert boxes == 0, figures  # no job of the history is read again
        assert large <= 5, figures  # a wait, the round's status and the app's globals
        assert large <= small + 1.0, figures  # flat: 35 more jobs cost nothing a round


def test_a_robot_joining_a_market_with_a_history_does_not_read_it_all(chain, tmp_path) -> None:
    """A new robot's first tick finds the first job that may still be in its auction by
    bisection on the ids, instead of reading every job of the history once. (A market of its
    own, whose longest commit and reveal windows are short enough to outlive on the devnet.)"""
    short = replace(DEFAULT_RULES, commit=Bounds(4, 8), reveal=Bounds(4, 8))
    deployed = deploy_market(
        chain.algorand,
        chain.dispenser,
        MarketConfig(name="HistoryJoinMarket", rules=short),
        tmp_path / "deployments.json",
    )
    market = Market(chain.algorand, deployed.deployment.app_id)
    orderer = chain.new_account(100)
    with live_market(chain, market, tmp_path / "live", robots=TWO_ROBOTS, clock_s=1.0) as live:
        history = len(add_history(live, orderer, 40))
        chain.advance_rounds(8 + 8 + 1)  # every job of the history out of its auction's reach
        robot = _idle_robot(live, round_wait_s=3.0)
        before = request_counts(chain)
        wait_until(lambda: robot.tick() and robot.state.registered, 60, "the robot registered")
        robot.tick()
        boxes = request_counts(chain).get(BOX, 0) - before.get(BOX, 0)
        assert robot.state.seen_to == market.job_count() == history
        saved = json.loads((robot.config.state_dir / "state.json").read_text())
        assert saved["seen_to"] == history  # found once: a restart does not search again
        assert robot.state.watching == []
        assert boxes <= 12 + 2 * math.log2(history), boxes  # not one per job

"""An idle agent waits for the next round instead of polling for it (issue 19): one long poll
(algod's status/wait-for-block-after) per round, whose status is the next tick's first read.
Counted by the devnet's router (its stats endpoint), on the agents' shared market."""

from __future__ import annotations

import threading
import time
from dataclasses import replace

import pytest
from market_harness import TWO_ROBOTS, live_market, wait_until
from test_tick_requests import APP, STATUS, request_counts, spent_by

from agents.robot.agent import RobotAgent
from agents.robot.config import load_robot_config
from agents.site import load_site
from market import client as mk
from market.client import Market
from market.content import content_store_from_config

pytestmark = pytest.mark.devnet

WAIT = "GET /v2/status/wait-for-block-after/{round}"
CLOCK = "POST /v2/devnet/advance/{rounds}"


def test_a_wait_at_the_tip_ends_at_its_limit_and_the_round_is_unchanged(chain, market) -> None:
    tip = chain.last_round()
    began = time.monotonic()
    spent = spent_by(chain, lambda: market.wait_for_round_after(tip, max_wait_s=0.5))
    waited = time.monotonic() - began
    assert spent == {WAIT: 1}
    assert 0.4 <= waited < 5.0
    assert chain.last_round() == tip  # nobody made a block: the chain is where it was


def test_a_wait_ends_with_the_next_block_and_the_tick_after_it_reads_no_status(
    chain, market: Market
) -> None:
    tip = chain.last_round()
    maker = threading.Timer(0.3, lambda: chain.advance_rounds(1))
    maker.start()
    began = time.monotonic()
    try:
        seen = market.wait_for_round_after(tip, max_wait_s=30)
    finally:
        maker.join()
    assert seen == tip + 1
    assert time.monotonic() - began < 10  # the block, not the limit, ended the wait

    def one_tick() -> None:
        with market.tick():
            assert market.last_round() == tip + 1
            market.job_count()

    assert spent_by(chain, one_tick) == {APP: 1}  # the round came with the wait
    assert spent_by(chain, one_tick) == {STATUS: 1}  # the next tick asks again, as before


def _idle_robot(live, round_wait_s: float) -> RobotAgent:
    participant = live.folder.robot(TWO_ROBOTS[0].name)
    config = replace(load_robot_config(participant.config_path), round_wait_s=round_wait_s)
    store = content_store_from_config(config.content, base_dir=config.content_base)
    live.chain.algorand.account.set_signer_from_account(participant.account)
    market = mk.Market(live.chain.algorand, live.market.app_id)
    return RobotAgent(
        config, live.chain.algorand, participant.account, market, store, load_site(config.site_path)
    )


def sent_in_rounds(live, robot: RobotAgent, seconds: float) -> tuple[dict[str, int], int]:
    """The requests by route over `seconds` of the robot's own loop, and the rounds they took;
    the block clock's own requests are left out."""
    before, first = request_counts(live.chain), live.chain.last_round()
    robot.run(until=time.time() + seconds)
    after, last = request_counts(live.chain), live.chain.last_round()
    sent = {k: n - before.get(k, 0) for k, n in after.items() if k != CLOCK}
    rounds = last - first
    assert rounds >= 2, "the block clock stood still"
    return sent, rounds


def _requests_per_round(live, robot: RobotAgent, seconds: float) -> tuple[float, float]:
    """(all requests, requests for the round) per round, with nothing to bid on."""
    sent, rounds = sent_in_rounds(live, robot, seconds)
    return sum(sent.values()) / rounds, (sent.get(WAIT, 0) + sent.get(STATUS, 0)) / rounds


def test_an_idle_robot_sends_a_few_requests_a_round_not_one_per_poll(
    chain, market, tmp_path
) -> None:
    # A block a second, as a slow public network's rounds; the robot polls every 0.1 s.
    with live_market(chain, market, tmp_path, robots=TWO_ROBOTS[:1], clock_s=1.0) as live:
        robot = _idle_robot(live, round_wait_s=3.0)
        wait_until(lambda: robot.tick() and robot.state.registered, 60, "the robot registered")
        everything, for_the_round = _requests_per_round(live, robot, 4.0)
        assert for_the_round <= 2  # one wait a round (two if a block is late)
        assert everything <= 6  # and the new round's reads: the app, a box or two
        _, polled = _requests_per_round(live, _idle_robot(live, round_wait_s=0.0), 4.0)
        assert polled >= 2 * for_the_round, (polled, for_the_round)  # before: one per poll

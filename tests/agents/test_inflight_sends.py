"""A robot's commitments and reveals are sent without waiting for their blocks (issue 19: writes
don't queue behind confirmations): the ones due in a tick all go out in that tick, and the robot
learns that they landed from its next reads. Counted by the devnet's router, on the agents'
shared market."""

from __future__ import annotations

import pytest
from algokit_utils import AlgoAmount, PaymentParams
from market_harness import TWO_ROBOTS, live_market, wait_until
from test_round_wait import _idle_robot
from test_tick_requests import request_counts

from agents.robot.agent import BID_FEES
from agents.robot.state import JobPhase
from market import client as mk
from market.client import MIN_FEE

pytestmark = pytest.mark.devnet

SEND = "POST /v2/transactions"
PENDING = "GET /v2/transactions/pending/{txid}"
DETAIL = mk.Detail(resolution_mm=50, min_coverage=900)
WINDOWS = mk.Windows(commit=12, reveal=12, delivery=300, accept=100)


def spent(chain, work) -> dict[str, int]:
    before = request_counts(chain)
    work()
    after = request_counts(chain)
    return {k: n - before.get(k, 0) for k, n in after.items() if n != before.get(k, 0)}


def two_jobs(market, orderer, cells) -> list[int]:
    """Two jobs on the site's first two cells, open for the robot's bids."""
    return [
        int(
            market.create_job(
                orderer.address, cell, max_price=1_000_000, detail=DETAIL, windows=WINDOWS
            ).value
        )
        for cell in cells[:2]
    ]


def test_the_commitments_of_a_tick_go_out_together_and_land(chain, market, tmp_path) -> None:
    orderer = chain.new_account(50)
    with live_market(chain, market, tmp_path, robots=TWO_ROBOTS[:1], clock_s=0.5) as live:
        robot = _idle_robot(live, round_wait_s=3.0)
        wait_until(lambda: robot.tick() and robot.state.registered, 60, "the robot registered")
        jobs = two_jobs(market, orderer, live.cells)
        ticks = []
        sent = spent(chain, lambda: ticks.append(robot.tick()))
        assert sent.get(SEND) == 2, sent  # both sealed bids in one tick
        assert PENDING not in sent, sent  # and no wait for either block
        assert {robot.state.entry(j).phase for j in jobs} == {JobPhase.COMMITTING}
        assert all(robot.state.entry(j).in_flight_until > 0 for j in jobs)
        wait_until(
            lambda: (
                robot.tick() and all(robot.state.entry(j).phase is JobPhase.COMMITTED for j in jobs)
            ),
            30,
            "both commitments to be read back from the chain",
        )
        bids = [market.bid(j, robot.address) for j in jobs]
        assert all(b is not None and not b.revealed for b in bids)
        assert all(robot.state.entry(j).in_flight_until == 0 for j in jobs)
        # The reveal window: both reveals go out in one tick too, and land.
        opens = max(int(market.job(j).commit_end) for j in jobs)
        chain.advance_rounds(max(0, opens - chain.last_round()))
        sent = spent(chain, lambda: ticks.append(robot.tick()))
        assert sent.get(SEND) == 2, (sent, ticks[-1])
        assert PENDING not in sent, sent
        wait_until(
            lambda: (
                robot.tick() and all(robot.state.entry(j).phase is JobPhase.REVEALED for j in jobs)
            ),
            30,
            "both reveals to be read back from the chain",
        )
        assert all(market.bid(j, robot.address).revealed for j in jobs)


def test_a_robot_sends_only_the_commitments_its_balance_pays_for(chain, market, tmp_path) -> None:
    """Not waiting for each commitment, the robot counts what its sends in flight will lock:
    with the means for one bid and two jobs open, it sends one commitment, not two that the
    block would refuse (leaving nothing for the reveal's fee)."""
    orderer = chain.new_account(50)
    with live_market(chain, market, tmp_path, robots=TWO_ROBOTS[:1], clock_s=0.5) as live:
        robot = _idle_robot(live, round_wait_s=3.0)
        wait_until(lambda: robot.tick() and robot.state.registered, 60, "the robot registered")
        jobs = two_jobs(market, orderer, live.cells)
        need = mk.bid_payment(int(market.job(jobs[0]).bond)) + BID_FEES
        keep = need + need // 2
        chain.algorand.send.payment(
            PaymentParams(
                sender=robot.address,
                receiver=orderer.address,
                amount=AlgoAmount(micro_algo=market.spendable(robot.address) - keep - MIN_FEE),
            )
        )
        sent = spent(chain, robot.tick)
        assert sent.get(SEND) == 1, sent
        in_flight = [j for j in jobs if robot.state.entry(j).in_flight_tx]
        assert len(in_flight) == 1
        wait_until(
            lambda: robot.tick() and robot.state.entry(in_flight[0]).phase is JobPhase.COMMITTED,
            30,
            "the one commitment to land",
        )
        other = next(j for j in jobs if j != in_flight[0])
        assert market.bid(other, robot.address) is None
        assert market.spendable(robot.address) >= 0


def test_a_robot_that_lost_auctions_settles_all_its_bids_in_one_tick(
    chain, market, tmp_path
) -> None:
    """The settlements of lost bids go out without waiting for their blocks: a robot that lost
    two auctions at once sends both in one tick, and gets both bonds and bid boxes back."""
    orderer, rival = chain.new_account(50), chain.new_account(20)
    market.register_provider(rival.address, "Rival Robotics")
    salt = b"r" * 32
    with live_market(chain, market, tmp_path, robots=TWO_ROBOTS[:1], clock_s=0.5) as live:
        robot = _idle_robot(live, round_wait_s=3.0)
        wait_until(lambda: robot.tick() and robot.state.registered, 60, "the robot registered")
        jobs = two_jobs(market, orderer, live.cells)
        for j in jobs:  # the rival asks less than any quote of ours
            market.commit_bid(rival.address, j, price=1_000, salt=salt)
        wait_until(
            lambda: (
                robot.tick() and all(robot.state.entry(j).phase is JobPhase.COMMITTED for j in jobs)
            ),
            30,
            "our commitments to land",
        )
        opens = max(int(market.job(j).commit_end) for j in jobs)
        chain.advance_rounds(max(0, opens - chain.last_round()))
        for j in jobs:
            market.reveal_bid(rival.address, j, price=1_000, salt=salt)
        wait_until(
            lambda: (
                robot.tick() and all(robot.state.entry(j).phase is JobPhase.REVEALED for j in jobs)
            ),
            30,
            "our reveals to land",
        )
        ends = max(int(market.job(j).reveal_end) for j in jobs)
        chain.advance_rounds(max(0, ends + 1 - chain.last_round()))
        for j in jobs:
            market.close_auction(orderer.address, j)
        locked = sum(mk.bid_payment(int(market.job(j).bond)) for j in jobs)
        before = market.spendable(robot.address)
        sent = spent(chain, robot.tick)
        assert {robot.state.entry(j).phase for j in jobs} == {JobPhase.LOST}
        assert sent.get(SEND) == 2, sent  # both settlements in one tick
        assert PENDING not in sent, sent  # and no wait for either block
        wait_until(
            lambda: all(market.bid(j, robot.address) is None for j in jobs),
            30,
            "both bid boxes to be settled",
        )
        # Each bond and bid box deposit back, less each settlement's fee and its refund's.
        assert market.spendable(robot.address) - before == locked - 2 * 2 * MIN_FEE


def test_an_orderer_closes_the_auctions_that_end_together_in_one_step(
    chain, market, tmp_path
) -> None:
    """The auctions of a parallel order end in one round. Each close that waited for its block
    held up the next (50 jobs: 50 rounds before the last winner could start driving); now all
    go out in one step, and a close the node forgot is sent again once its rounds are up. No
    bid came, so every escrow comes back: the orderer is out only its fees."""
    from market_harness import fees_since, step_until

    from agents.in_flight import IN_FLIGHT_ROUNDS
    from agents.make_or_buy import Order
    from agents.orderer.state import JobState

    with live_market(chain, market, tmp_path, robots=TWO_ROBOTS[:1], clock_s=0.5) as live:
        so = live.orderer()
        first_round, before = chain.last_round() + 1, market.spendable(so.address)
        cells = live.cells[:3]
        order = Order(tuple(cells), resolution_m=0.05, min_coverage_permille=900,
                      max_price_microalgo=1_000_000)  # fmt: skip
        windows = mk.Windows(commit=4, reveal=4, delivery=300, accept=100)
        record, _ = so.place_order(order, "parallel", windows, anyway=True)
        so.step()
        jobs = [record.jobs[str(c)] for c in cells]
        ends = max(int(market.job(j).reveal_end) for j in jobs)
        chain.advance_rounds(max(0, ends - chain.last_round()))
        # The first job's close is lost on its way (the node never saw it) ...
        real_submit, lost = market.submit, []

        def lose_the_first(group):
            if not lost:
                lost.append(group)
                return mk.Submitted(tx_ids=["LOST" + "A" * 48], last_valid=chain.last_round())
            return real_submit(group)

        so.market.submit = lose_the_first
        try:
            actions: list[str] = []
            sent = spent(chain, lambda: actions.extend(so.step()))
        finally:
            so.market.submit = real_submit
        assert sent.get(SEND) == 2, (sent, actions)  # the other two in this one step
        assert PENDING not in sent, sent  # and no wait for their blocks
        assert sum("auction closing" in a for a in actions) == 3, actions
        wait_until(
            lambda: sum(market.job(j).status == mk.Status.EXPIRED for j in jobs) == 2,
            30,
            "the two closes sent to land",
        )
        lost_job = next(j for j in jobs if market.job(j).status == mk.Status.OPEN)
        assert so.state.jobs[str(lost_job)].in_flight_tx.startswith("LOST")
        first_closed = so.state.jobs[str(lost_job)].closed_round
        # ... and is sent again once its rounds are up and the node says it does not know it.
        step_until(
            so,
            lambda: all(so.state.jobs[str(j)].state is JobState.RECLAIMED for j in jobs),
            60,
            "every job closed and its escrow reclaimed",
        )
        assert all(so.state.jobs[str(j)].in_flight_tx == "" for j in jobs)
        assert so.state.jobs[str(lost_job)].closed_round > first_closed + IN_FLIGHT_ROUNDS
        fees = fees_since(chain, {so.address}, first_round)
        assert market.spendable(so.address) == before - fees  # every escrow back, to the microalgo

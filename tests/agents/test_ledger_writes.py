"""What a robot's tick writes to its ledger: every change a send depends on before the send, and
the rest (passes, the jobs looked at) once, when the tick ends."""

from __future__ import annotations

import time

import pytest
from market_harness import live_market

from agents.make_or_buy import Order
from agents.robot.state import JobPhase
from fleet.folder import RobotSpecEntry
from market import client as mk

# Bids only within 1 m of its depot: every hexagon of the test's order lies beyond its reach.
NEARSIGHTED = (
    RobotSpecEntry("west", "West Robotics", (-11.0, 0.0, 0.0), bidding={"reach_m": 1.0}),
)


@pytest.mark.devnet
def test_a_tick_that_passes_many_jobs_writes_the_ledger_once(chain, market, tmp_path) -> None:
    """A company host ran its robots' ticks minutes behind over 50-cell orders: each pass of a
    job beyond a robot's reach wrote and fsynced its whole ledger (a few hundred kB after 800
    jobs), and then the jobs looked at were written again. Now a tick that passes every job of
    an order writes once; the ledger on disk then holds every pass, and a robot built again
    from it does not look at those jobs again."""
    from agents.robot.company import SharedClients, build_robot

    with live_market(chain, market, tmp_path, NEARSIGHTED) as live:
        robot = build_robot(live.folder.robots[0].config_path, SharedClients(live.chain.algorand))
        for _ in range(50):  # registered first (a registration waits for its block)
            robot.tick()
            if robot.state.registered:
                break
            time.sleep(0.1)
        so = live.orderer()
        cells = live.cells[:5]
        order = Order(tuple(cells), resolution_m=0.05, min_coverage_permille=900,
                      max_price_microalgo=1_000_000)  # fmt: skip
        record, _ = so.place_order(order, "parallel", mk.Windows(commit=40, reveal=8,
                                   delivery=300, accept=100), anyway=True)  # fmt: skip
        so.step()
        jobs = [int(record.jobs[str(c)]) for c in cells]
        writes: list[int] = []
        real_save = robot.ledger.save
        robot.ledger.save = lambda state: writes.append(len(state.jobs)) or real_save(state)
        try:
            tick = robot.tick()
        finally:
            robot.ledger.save = real_save
        passes = [a for a in tick.actions if "beyond our 1 m reach" in a]
        assert len(passes) == 5, tick.actions
        assert writes == [len(robot.state.jobs)], writes  # once, with every pass in it
        again = build_robot(live.folder.robots[0].config_path, SharedClients(live.chain.algorand))
        assert {int(k) for k, e in again.state.jobs.items() if e.phase is JobPhase.PASSED} >= set(
            jobs
        )
        assert again.state.seen_to >= max(jobs)
        assert not [a for a in again.tick().actions if "pass" in a], "passed for good"

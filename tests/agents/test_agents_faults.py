"""The robot and orderer agents under faults, as separate processes on a live chain.

A robot killed with SIGKILL at the worst moments, a robot away for a whole auction, and (in
test_agents_devnet_restart.py) the chain itself restarted: after each, the jobs end as the rules
say and every microalgo of every account involved is accounted for (balances plus fees constant).
"""

from __future__ import annotations

import time

import pytest
from market_harness import fees_since, live_market, step_until, wait_until

from agents.make_or_buy import Decision, Order
from agents.orderer.state import JobState
from agents.robot.state import JobPhase
from fleet.processes import orderer_process
from market.client import Status, Windows

pytestmark = [pytest.mark.devnet, pytest.mark.slow, pytest.mark.timeout(240)]


def _order(agent, cells, **windows):
    w = {"commit": 12, "reveal": 12, "delivery": 300, "accept": 100} | windows
    record, decisions = agent.place_order(
        Order(tuple(cells), resolution_m=0.05, min_coverage_permille=900,
              max_price_microalgo=1_000_000),
        "sequential",
        Windows(**w),
    )  # fmt: skip
    assert [d.decision.value for d in decisions] == ["make"] * len(cells)
    return record


def _conserved(live, before: dict[str, int], first_round: int) -> None:
    after = live.balances()
    fees = fees_since(live.chain, set(live.addresses()), first_round)
    assert sum(before.values()) == sum(after.values()) + fees, (before, after, fees)


def _until_won(live, so, record, robot: str) -> int:
    """Step the orderer until `robot` has won the order's first job; its id."""
    cell = str(live.cells[0])

    def won() -> int | None:
        so.step()
        job_id = record.jobs.get(cell)
        return job_id if live.robot_phase(robot, job_id) is JobPhase.WON else None

    return wait_until(won, 90, f"{robot} to win the first job")


def _west_alone(live, chain, market, **windows):
    """Start only the west robot, wait for its registration, and have the orderer order the
    first cell: the orderer, the order's record, and the first round and the balances the
    conservation check starts from."""
    live.start_robot("west")
    wait_until(lambda: market.provider(live.folder.robot("west").account.address), 60,
               "west to register")  # fmt: skip
    first_round, before = chain.last_round() + 1, live.balances()
    so = live.orderer()
    return so, _order(so, live.cells[:1], **windows), first_round, before


def _both_registered(live) -> None:
    for name in ("west", "east"):
        live.start_robot(name)
    wait_until(lambda: _registered(live), 60, "both robots to register")


def _settled_phase(live, robot: str, job_id: int) -> str:
    """The robot's last word on a job once it has seen the job end (it notices the payment or
    the award a tick after the orderer does)."""

    def settled() -> str | None:
        phase = live.robot_phase(robot, job_id)
        return phase if phase in (JobPhase.DONE, JobPhase.LOST) else None

    return wait_until(settled, 60, f"{robot} to see job {job_id} settled")


def _registered(live) -> bool:
    return all(live.market.provider(p.account.address) for p in live.folder.robots)


def test_robot_killed_in_the_commit_window_reveals_after_restart(chain, market, tmp_path):
    with live_market(chain, market, tmp_path) as live:
        _both_registered(live)
        first_round, before = chain.last_round() + 1, live.balances()
        so = live.orderer()
        record = _order(so, live.cells[:1], commit=40, reveal=20)
        so.step()
        job_id = record.jobs[str(live.cells[0])]
        wait_until(
            lambda: live.robot_phase("west", job_id) is JobPhase.COMMITTED,
            30,
            "west to commit",
        )
        live.kill_robot("west")  # SIGKILL: the salt lives only in its ledger file now
        assert market.job(job_id).status == Status.OPEN
        live.start_robot("west")
        step_until(so, lambda: so.state.orders[0].done, 120, "the order to finish")
        assert _settled_phase(live, "west", job_id) in ("done", "lost")
        assert "revealed" in live.log("west")
        job = so.state.jobs[str(job_id)]
        assert job.state is JobState.ACCEPTED and job.reveals == 2, job
        live.stop_all()
        _conserved(live, before, first_round)


def test_robot_killed_while_mapping_delivers_after_restart(chain, market, tmp_path):
    with live_market(chain, market, tmp_path) as live:
        so, record, first_round, before = _west_alone(live, chain, market)
        job_id = _until_won(live, so, record, "west")
        live.kill_robot("west")  # mid-mapping (or just before): nothing delivered yet
        assert market.job(job_id).status == Status.AWARDED
        live.start_robot("west")
        step_until(so, lambda: so.state.orders[0].done, 120, "the delivery after restart")
        assert so.state.jobs[str(job_id)].state is JobState.ACCEPTED
        assert _settled_phase(live, "west", job_id) == "done"
        live.stop_all()
        _conserved(live, before, first_round)


def test_winner_that_never_delivers_loses_its_bond_to_the_burn(chain, market, tmp_path):
    with live_market(chain, market, tmp_path) as live:
        # a window the robot accepts (it bids only on what it can deliver), short for the test
        so, record, first_round, before = _west_alone(live, chain, market, delivery=100)
        burned_before = market.burned()
        job_id = _until_won(live, so, record, "west")
        live.kill_robot("west")  # and it never comes back
        so_address = live.folder.orderer("so-1").account.address
        step_until(so, lambda: so.state.orders[0].done, 120, "the orderer to reclaim")
        job = so.state.jobs[str(job_id)]
        assert job.state is JobState.RECLAIMED and "did not deliver" in " ".join(job.notes)
        after = live.balances()
        fees_so = fees_since(chain, {so_address}, first_round)
        # The orderer got its whole escrow back, and nothing of the winner's bond: it is burned.
        assert after[so_address] + fees_so - before[so_address] == 0
        assert market.burned() - burned_before == market.bond_for(1_000_000)
        _conserved(live, before, first_round)


def test_robot_offline_for_a_whole_auction_loses_nothing_but_that_job(chain, market, tmp_path):
    with live_market(chain, market, tmp_path) as live:
        _both_registered(live)
        live.processes["east"].stop()  # away (a clean stop; its ledger is intact)
        east = live.folder.robot("east").account.address
        first_round, before = chain.last_round() + 1, live.balances()
        so = live.orderer()
        _order(so, live.cells[:2])  # sequential: the second opens once the first is awarded
        first_job = None

        def first_awarded() -> bool:
            nonlocal first_job
            so.step()
            first_job = so.state.orders[0].jobs.get(str(live.cells[0]))
            return bool(first_job) and so.state.jobs[str(first_job)].state is not JobState.OPEN

        wait_until(first_awarded, 90, "the first auction to close")
        assert live.balances()[east] == before[east]  # east did nothing, paid nothing
        back = time.time()
        live.start_robot("east")
        # back before the orderer opens the second job (the orderer acts only when stepped)
        wait_until(lambda: live.robot_ticked_since("east", back), 60, "east to be back")
        step_until(so, lambda: so.state.orders[0].done, 150, "the order to finish")
        jobs = so.state.orders[0].jobs
        second_job = jobs[str(live.cells[1])]
        assert so.state.jobs[str(first_job)].winner == live.folder.robot("west").account.address
        assert live.robot_job("east", first_job) is None  # never saw it open
        assert _settled_phase(live, "east", second_job) in (JobPhase.DONE, JobPhase.LOST)
        assert so.state.jobs[str(second_job)].bids == 2
        live.stop_all()
        _conserved(live, before, first_round)


def test_winner_claims_payment_when_the_orderer_does_not_accept(chain, market, tmp_path):
    with live_market(chain, market, tmp_path) as live:
        so, record, first_round, before = _west_alone(live, chain, market, accept=20)
        job_id = None

        def delivered() -> bool:
            nonlocal job_id
            job_id = record.jobs.get(str(live.cells[0]))
            if not job_id or so.state.jobs[str(job_id)].state != "awarded":
                so.step()  # the orderer runs until the award, then goes silent
                return False
            job = market.job(job_id)
            return job is not None and job.status == Status.DELIVERED

        wait_until(delivered, 90, "the delivery")
        wait_until(lambda: live.robot_phase("west", job_id) is JobPhase.DONE, 60, "west to claim")
        assert "claimed" in live.robot_job("west", job_id).reason
        assert market.job(job_id).status == Status.PAID
        step_until(so, lambda: so.state.orders[0].done, 60, "the orderer to collect the NFT")
        assert so.state.jobs[str(job_id)].state in (JobState.COLLECTED, JobState.ACCEPTED)
        live.stop_all()
        _conserved(live, before, first_round)


def test_a_cell_with_a_job_under_way_is_not_ordered_twice(chain, market, tmp_path):
    """A second order (another tab, a reload, a retry) of a cell whose job is still open opens no
    second job and escrows nothing; the cells not under way are made as usual."""
    with live_market(chain, market, tmp_path) as live:
        so = live.orderer()
        first = _order(so, live.cells[:1])
        step_until(so, lambda: first.jobs, 30, "the first job to open")
        jobs_before, escrow_before = market.job_count(), live.balances()[so.address]
        record, decisions = so.place_order(
            Order(tuple(live.cells[:2]), resolution_m=0.05, min_coverage_permille=900,
                  max_price_microalgo=1_000_000),
            "sequential",
            Windows(commit=12, reveal=12, delivery=300, accept=100),
        )  # fmt: skip
        assert [d.decision for d in decisions] == [Decision.IN_PROGRESS, Decision.MAKE]
        job_id = first.jobs[str(live.cells[0])]
        assert f"your job {job_id} for this cell is open" in decisions[0].reasons[-2]
        assert record.to_make == [live.cells[1]]
        assert market.job_count() == jobs_before  # nothing opened, nothing escrowed yet
        assert live.balances()[so.address] == escrow_before
        # and the cell queued by the first order is under way too, until that order is done
        _, again = so.place_order(
            Order((live.cells[1],), resolution_m=0.05, min_coverage_permille=900),
            "sequential",
            Windows(commit=12, reveal=12, delivery=300, accept=100),
        )
        assert again[0].decision is Decision.IN_PROGRESS


def test_following_an_order_that_cannot_finish_says_what_it_waits_for(chain, market, tmp_path):
    """No robot runs: `orderer order --timeout` keeps saying what it waits for, and when the
    time is up it ends with one error line naming what is left (exit 3), not in silence."""
    with live_market(chain, market, tmp_path, order={"commit_rounds": 2000}) as live:
        lines: list[str] = []
        cell = str(live.cells[0])
        so = orderer_process(
            live.folder, "so-1", ["order", "--cells", cell, "--timeout", "14"], live.env,
            lambda _, line: lines.append(line),
        ).start()  # fmt: skip
        assert so.proc.wait(timeout=90) == 3
        so.stop()
        text = "\n".join(lines)
        assert "waiting: job" in text and " open" in text, text  # said while it waited
        errors = [line for line in lines if line.startswith("error:")]
        assert len(errors) == 1 and "1 order(s) unfinished" in errors[0], text
        assert "resume with `orderer follow`" in errors[0] and "Traceback" not in text

"""One process for every robot of a company (agents/robot/company.py), on a live chain.

Two robots of one company in one host process end an order exactly as the same two robots do
as two robot processes (same winners, prices, payments and maps, money conserved); a SIGTERM
in the middle of an auction leaves both ledgers whole and a restarted host finishes the order.
A robot whose tick fails with a bug is rebuilt from its ledger while the other keeps ticking.
"""

from __future__ import annotations

import logging
import re
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import pytest
from market_harness import fees_since, live_market, step_until, wait_until
from test_tick_requests import request_counts

from agents.make_or_buy import Order
from agents.orderer.state import JobState
from agents.robot.company import CompanyHost, RobotSlot
from agents.robot.state import JobPhase
from agents.robot.status import read_status
from fleet.folder import RobotSpecEntry
from fleet.processes import company_process
from market.client import Windows

WAIT = "GET /v2/status/wait-for-block-after/{round}"
COMPANY = "Twin Robotics"
TWINS = (
    RobotSpecEntry("west", COMPANY, (-11.0, 0.0, 0.0)),
    RobotSpecEntry("east", COMPANY, (11.0, 0.0, 180.0), cost={"margin": 1.1}),
)
# Two cells on opposite sides of the seven (the ring's second and fifth): one nearer each depot.
ORDERED = (1, 4)


def _order(live, mode: str, **windows):
    so = live.orderer()
    cells = tuple(live.cells[i] for i in ORDERED)
    # (parallel orders lengthen the windows with the jobs opened together: here x2)
    w = {"commit": 8, "reveal": 8, "delivery": 300, "accept": 100} | windows
    record, decisions = so.place_order(
        Order(cells, resolution_m=0.05, min_coverage_permille=900, max_price_microalgo=1_000_000),
        mode,
        Windows(**w),
    )
    assert [d.decision.value for d in decisions] == ["make", "make"]
    return so, record


def _registered(live) -> bool:
    return all(live.market.provider(p.account.address) for p in live.folder.robots)


def _phases(live) -> dict[str, dict[str, str]]:
    """Each robot's ledger phases by job (what a timeout names)."""
    return {
        r.name: {j: str(e.phase) for j, e in live.folder.robot_state(r.name).jobs.items()}
        for r in live.folder.robots
    }


def _wait_settled(live) -> None:
    try:
        wait_until(lambda: _settled(live), 60, "both robots to book the order's end")
    except AssertionError as exc:
        raise AssertionError(f"{exc}; their ledgers: {_phases(live)}") from None


def _settled(live) -> bool:
    """Every robot has booked the end of every job it bid on (it sees the payment a tick
    after the orderer does). Jobs it passed (other tests' jobs on the session's market, which
    a robot looks at once) are no part of the order."""
    ends = (JobPhase.DONE, JobPhase.LOST)
    for robot in live.folder.robots:
        entries = live.folder.robot_state(robot.name).jobs.values()
        bid_on = [e for e in entries if e.phase is not JobPhase.PASSED]
        if not bid_on or any(e.phase not in ends for e in bid_on):
            return False
    return True


def _conserved(live, before: dict[str, int], first_round: int) -> None:
    after = live.balances()
    fees = fees_since(live.chain, set(live.addresses()), first_round)
    assert sum(before.values()) == sum(after.values()) + fees, (before, after, fees)


def _outcome(live, so) -> dict[int, dict]:
    """Per ordered cell: who won at what price, and what each robot's ledger says of it."""
    by_address = {p.account.address: p.name for p in live.folder.robots}
    outcome = {}
    for job_id, job in so.state.jobs.items():
        ledgers = {}
        for robot in live.folder.robots:
            entry = live.folder.robot_state(robot.name).entry(int(job_id))
            ledgers[robot.name] = (
                entry.phase,
                entry.price,
                entry.paid,
                entry.result.coverage_permille if entry.result else None,
                round(entry.result.distance_m, 6) if entry.result else None,
            )
        outcome[job.cell_id] = {
            "state": job.state,
            "winner": by_address.get(job.winner),
            "price": job.price,
            "robots": ledgers,
        }
    return outcome


def _run_order(live, start) -> dict[int, dict]:
    """Start the robots with `start`, order the two cells, follow the order to its end, and
    check the money: the outcome per cell."""
    start()
    wait_until(lambda: _registered(live), 60, "both robots to register")
    first_round, before = live.chain.last_round() + 1, live.balances()
    so, _ = _order(live, "parallel")  # both priced from the depots: no race with a drive
    step_until(so, lambda: so.state.orders[0].done, 150, "the order to finish")
    _wait_settled(live)
    live.stop_all()
    _conserved(live, before, first_round)
    return _outcome(live, so)


@pytest.mark.devnet
@pytest.mark.slow
@pytest.mark.timeout(300)
def test_two_robots_in_one_company_process_end_an_order_as_two_robot_processes(
    chain, market, tmp_path
):
    # The same cells and site for both runs: the folders' names pick the site (site_of).
    with live_market(chain, market, tmp_path / "processes" / tmp_path.name, TWINS) as live:
        apart = _run_order(live, lambda: [live.start_robot(r.name) for r in TWINS])
    with live_market(chain, market, tmp_path / "host" / tmp_path.name, TWINS) as live:

        def start_host():
            live.processes["host"] = company_process(live.folder, COMPANY, live.env).start()

        together = _run_order(live, start_host)
        host_log = live.folder.root / "logs" / "company-twin-robotics.log"
        text = host_log.read_text()

    assert together == apart
    assert {o["winner"] for o in together.values()} == {"west", "east"}, together
    for o in together.values():
        assert o["state"] is JobState.ACCEPTED
        winner = o["robots"][o["winner"]]
        assert winner[0] is JobPhase.DONE and winner[2] == o["price"], o
    assert "hosting 2 robot(s) of Twin Robotics in one process" in text
    for robot in live.folder.robots:  # each robot's own lines and status, in its own name
        assert re.search(rf" {robot.name}: round \d+: job \d+: WON cell", text), text
        status = read_status(live.folder.root / "state" / robot.name)
        assert (status.name, status.address) == (robot.name, robot.account.address)


@pytest.mark.devnet
@pytest.mark.slow
@pytest.mark.timeout(240)
def test_sigterm_mid_auction_saves_both_ledgers_and_a_restarted_host_finishes(
    chain, market, tmp_path
):
    with live_market(chain, market, tmp_path, TWINS) as live:
        host = live.processes["host"] = company_process(live.folder, COMPANY, live.env).start()
        wait_until(lambda: _registered(live), 60, "both robots to register")
        time.sleep(1.0)  # past the registrations' ticks: both robots idle at the tip
        counts, tip = request_counts(chain), chain.last_round()
        time.sleep(3.0)
        waits = request_counts(chain).get(WAIT, 0) - counts.get(WAIT, 0)
        rounds = chain.last_round() - tip
        assert rounds >= 5, "the block clock stood still"
        assert waits <= rounds + 2, (waits, rounds)  # one long poll a round for both robots

        first_round, before = chain.last_round() + 1, live.balances()
        so, record = _order(live, "parallel", commit=20, reveal=12)
        so.step()
        jobs = [record.jobs[str(live.cells[i])] for i in ORDERED]

        def both_committed() -> bool:
            return all(
                live.robot_phase(r.name, j) is JobPhase.COMMITTED for r in TWINS for j in jobs
            )

        wait_until(both_committed, 40, "both robots to commit to both jobs")
        assert host.stop() == 0  # SIGTERM: a clean exit, not the SIGKILL after 5 s
        assert "every robot's ledger is saved (2 robots)" in host.log_path.read_text()
        for r in TWINS:  # the salts live only in the ledgers now
            state = live.folder.robot_state(r.name)
            assert {state.entry(j).phase for j in jobs} == {JobPhase.COMMITTED}
            assert all(state.entry(j).salt for j in jobs)

        live.processes["host"] = company_process(live.folder, COMPANY, live.env).start()
        step_until(so, lambda: so.state.orders[0].done, 150, "the order to finish")
        _wait_settled(live)
        for j in jobs:
            job = so.state.jobs[str(j)]
            assert job.state is JobState.ACCEPTED and job.reveals == 2, job
        live.stop_all()
        _conserved(live, before, first_round)


# ---------------------------------------------------------------- the loop, off chain


class _Robot:
    """What the host reads of a robot agent: tick(), its ledger's save(), its config, its
    state; `fail` makes its next tick raise a bug."""

    def __init__(self, name: str, ticks: list[str], fail: bool = False) -> None:
        self.config = SimpleNamespace(name=name, poll_s=0.01, round_wait_s=0.0)
        self.state = SimpleNamespace(queue=[], registered=True, jobs={})
        self.market = None
        self.ticks, self.fail, self.saved = ticks, fail, 0
        self._auctions: dict = {}
        from concurrent.futures import ThreadPoolExecutor

        self._executor = ThreadPoolExecutor(max_workers=1)

    def tick(self):
        if self.fail:
            raise KeyError("a bug")
        self.ticks.append(self.config.name)
        return SimpleNamespace(round=1, actions=[])

    def save(self) -> None:
        self.saved += 1

    def watching(self) -> str:
        return "watching"


@pytest.mark.devnet
def test_the_robots_of_one_host_read_a_job_in_its_auction_once(chain, market, tmp_path):
    """The first robot of a host to see a job reads its box; the others take that copy while
    the auction runs (what a bidder decides on does not change until the reveal window ends),
    so a burst of new jobs costs one read each per company, not per robot."""
    from agents.robot.company import SharedClients, build_robot
    from market import client as mk

    with live_market(chain, market, tmp_path, TWINS) as live:
        shared = SharedClients(live.chain.algorand)
        west, east = (build_robot(r.config_path, shared) for r in live.folder.robots)
        assert west._auctions is east._auctions and west.market is east.market
        orderer = live.chain.new_account(10)
        job_id = int(
            west.market.create_job(
                orderer.address,
                live.cells[0],
                max_price=1_000_000,
                detail=mk.Detail(resolution_mm=50, min_coverage=900),
                windows=Windows(commit=40, reveal=40, delivery=300, accept=100),
            ).value
        )
        reads: list[int] = []
        read_job = west.market.job
        west.market.job = lambda j: reads.append(j) or read_job(j)
        current = live.chain.last_round()
        seen = west._job_in_auction(job_id, current)
        assert seen is not None and seen.status == mk.Status.OPEN
        assert east._job_in_auction(job_id, current + 1) is seen  # the same copy, not read
        assert reads == [job_id]
        # Leave no auction open on the session's market for the tests that follow.
        live.chain.advance_rounds(int(seen.reveal_end) + 1 - live.chain.last_round())
        west.market.close_auction(orderer.address, job_id)
        assert read_job(job_id).status == mk.Status.EXPIRED


@pytest.mark.devnet
def test_the_busy_robots_of_one_host_read_the_round_once_per_poll(chain, market, tmp_path):
    """Each busy robot ticks every poll_s, and each tick starts from the round: a host of 13
    busy robots read it 13 times per poll_s. They now share one read, at most poll_s old, as
    a robot process's view of the round is between two of its ticks."""
    from agents.robot.company import SharedClients, build_robot

    with live_market(chain, market, tmp_path, TWINS) as live:
        shared = SharedClients(live.chain.algorand)
        west, east = (build_robot(r.config_path, shared) for r in live.folder.robots)
        poll_s = west.config.poll_s
        assert west.market.status_max_age_s == poll_s
        for _ in range(50):  # registered first: a registration waits for its block
            west.tick(), east.tick()
            if west.state.registered and east.state.registered:
                break
            time.sleep(0.1)
        algod = shared.algorand.client.algod
        reads: list[float] = []
        plain = algod.status
        algod.status = lambda *a, **k: reads.append(time.monotonic()) or plain(*a, **k)
        try:
            time.sleep(poll_s)
            started = time.monotonic()
            first = {west.tick().round, east.tick().round}
            took = time.monotonic() - started
            time.sleep(poll_s)
            second = {west.tick().round, east.tick().round}
        finally:
            algod.status = plain
        if took < poll_s:  # (a loaded runner may take longer: then each reads its own)
            assert len(reads) == 2, reads  # one read for both robots' ticks, twice
        assert len(first) == len(second) == 1 and max(first) <= max(second)


def test_a_robot_that_raises_is_rebuilt_and_the_other_keeps_ticking(caplog):
    ticks: list[str] = []
    built: list[str] = []
    first = {"west": _Robot("west", ticks, fail=True), "east": _Robot("east", ticks)}

    def build(path: Path) -> _Robot:
        built.append(path.name)
        return _Robot(path.name, ticks)  # built again from its config: healthy

    slots = [RobotSlot(Path(n), n, first[n]) for n in ("west", "east")]
    host = CompanyHost(slots, build)
    caplog.set_level(logging.INFO, logger="robot")
    stopper = threading.Timer(1.5, host.stop)
    stopper.start()
    started = time.monotonic()
    host.run()
    host.close()
    assert time.monotonic() - started < 3
    assert built == ["west"]  # rebuilt once, after RESTART_FIRST_S
    assert ticks.count("east") > 20  # never held up by west's failure
    assert ticks.count("west") > 5  # the rebuilt west ticks on
    assert "failed (KeyError: 'a bug'); restarting it from its ledger" in caplog.text
    assert slots[0].crashes == 1 and slots[0].agent is not first["west"]
    assert slots[0].agent.saved == 1 and slots[1].agent.saved == 1  # close() saved both


# ---------------------------------------------------------------- the command's refusals


def _robot(folder: Path, name: str, company: str) -> None:
    (folder / "robots").mkdir(parents=True, exist_ok=True)
    (folder / "robots" / f"{name}.toml").write_text(
        f'name = "{name}"\ncompany = "{company}"\nsite = "../site.toml"\n'
        f'[account]\nmnemonic_file = "../keys/{name}.mnemonic"\n'
    )


@pytest.mark.parametrize(
    ("args", "said"),
    [
        (["--folder", "{missing}", "--company", "Acme"], "no robots/ folder of robot configs"),
        (["--folder", "{f}", "--company", "Nope"], "no robot of company 'Nope' (companies: Acme, Beta, Twins)"),
        (["--folder", "{f}", "--robots", "a1,ghost"], "no config for robot(s) ghost (has a1, a2, b1, t1, t1-copy)"),
        (["--folder", "{f}", "--robots", "a1,b1"], "one host runs one company's robots; these belong to Acme, Beta"),
        (["--folder", "{f}"], "name the robots to run: --company NAME or --robots A,B"),
        (["--folder", "{f}", "--company", "Twins"], "give one name (t1): each robot needs its own ledger"),
        (["--folder", "{f}", "--robots", ","], "--robots: give robot names separated by commas"),
    ],
)  # fmt: skip
def test_the_company_command_refuses_a_mistake_in_one_line(tmp_path, capsys, args, said):
    from agents.errors import run_cli
    from agents.robot.__main__ import main

    for name, company in (("a1", "Acme"), ("a2", "Acme"), ("b1", "Beta")):
        _robot(tmp_path, name, company)
    _robot(tmp_path, "t1", "Twins")
    (tmp_path / "robots" / "t1-copy.toml").write_text(  # another file, the same robot
        (tmp_path / "robots" / "t1.toml").read_text()
    )
    argv = [a.format(f=tmp_path, missing=tmp_path / "nowhere") for a in args]
    assert run_cli(main, ["company", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and said in err[0], err

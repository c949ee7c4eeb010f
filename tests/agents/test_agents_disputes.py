"""The dispute path between the agents on a live chain (issue 14): a robot that delivers junk is
rejected by the orderer agent, answers by its own check of what went on chain, concedes, and
the orderer gets its money back; every account involved is booked to the microalgo.

The robot runs in the test's process (like the orderer), so that its delivery can be tampered
with: its operator swaps the NFT's metadata digest for 32 random bytes and declares a perfect
map, the junk an independent audit found paid before the dispute path existed.
"""

from __future__ import annotations

import os
import time
from dataclasses import replace

import pytest
from market_harness import TWO_ROBOTS, fees_since, live_market, wait_until

from agents.make_or_buy import Order
from agents.orderer.state import JobState
from agents.reputation import from_orderer_box, from_reputation_box, standings
from agents.robot.agent import RobotAgent
from agents.robot.config import AuditPolicy, load_robot_config
from agents.robot.state import AuditPhase, JobPhase
from agents.site import load_site
from market import client as mk
from market.content import LocalContentStore, content_store_from_config
from market.content.cid import parse_cid

pytestmark = [pytest.mark.devnet, pytest.mark.timeout(240)]


def in_process_robot(live, name: str, audit: bool = False) -> RobotAgent:
    participant = live.folder.robot(name)
    config = replace(load_robot_config(participant.config_path), audit=AuditPolicy(audit))
    store = content_store_from_config(config.content, base_dir=config.content_base)
    live.chain.algorand.account.set_signer_from_account(participant.account)
    market = mk.Market(live.chain.algorand, live.market.app_id)  # its own: tampered below
    site = load_site(config.site_path)
    return RobotAgent(config, live.chain.algorand, participant.account, market, store, site)


def tamper(robot: RobotAgent) -> None:
    """The operator's change: every delivery names random bytes as its metadata and claims a
    full map (the robot's ledger still holds the map it really stored)."""
    honest = robot.market.deliver

    def junk(sender, job_id, *, cid_digest, content_hash, coverage, resolution_mm):
        return honest(
            sender,
            job_id,
            cid_digest=os.urandom(32),
            content_hash=content_hash,
            coverage=1000,
            resolution_mm=resolution_mm,
        )

    robot.market.deliver = junk


class SlowWhenMissing(LocalContentStore):
    """The orderer's store as an IPFS node sees content nobody serves: it looks for a peer
    until its timeout, here 18 rounds of the test's block clock, before it gives up (a
    timeout long against the review window, as 20 s are against the demo's 25 s)."""

    def __init__(self, directory, chain, rounds: int) -> None:
        super().__init__(directory)
        self.chain, self.rounds = chain, rounds

    def get(self, cid):
        if not self.has(cid):
            until = self.chain.last_round() + self.rounds
            deadline = time.monotonic() + 60
            while self.chain.last_round() < until and time.monotonic() < deadline:
                time.sleep(0.05)
        return super().get(cid)


def test_a_junk_delivery_is_rejected_and_the_orderer_refunded(chain, market, tmp_path) -> None:
    """Also when every fetch of the junk waits out a timeout: the orderer does not start a
    fetch that would end past half the review window (it used to, rejected too late, and the
    junk was paid by its silence)."""
    with live_market(chain, market, tmp_path, robots=TWO_ROBOTS[:1]) as live:
        robot = in_process_robot(live, "west")
        tamper(robot)
        wait_until(lambda: robot.tick() and robot.state.registered, 60, "the robot to register")
        so = live.orderer()
        so.store = SlowWhenMissing(so.store.directory, chain, rounds=18)
        first_round, before = chain.last_round() + 1, live.balances()
        burned_before = market.burned()
        record, _ = so.place_order(
            Order(
                (live.cells[0],),
                resolution_m=0.05,
                min_coverage_permille=900,
                max_price_microalgo=1_000_000,
            ),
            "sequential",
            mk.Windows(commit=12, reveal=12, delivery=300, accept=40),
        )  # the orderer retries a missing map for half the review window (20 rounds)
        cell = str(live.cells[0])
        bond: dict[str, int] = {}
        said: list[str] = []

        def settled() -> bool:
            said.extend(so.step())
            said.extend(robot.tick().actions)
            job_id = record.jobs.get(cell)
            if job_id is None:
                return False
            onchain = market.job(job_id)
            if onchain is not None:
                bond["bond"] = int(onchain.bond)
            entry = robot.state.entry(job_id)
            return (
                so.state.jobs[str(job_id)].state is JobState.REFUNDED
                and entry is not None
                and entry.phase is JobPhase.CONCEDED
            )

        try:
            wait_until(settled, 150, "the rejection and the concession")
        except AssertionError:
            print("\n".join(said[-40:]))  # what the agents last did
            raise
        job_id = record.jobs[cell]
        ledger = so.state.jobs[str(job_id)]
        assert any("not available" in note for note in ledger.notes), ledger.notes
        assert ledger.evidence_cid and ledger.seed  # the reasons are stored, the seed kept
        evidence = so.store.get(ledger.evidence_cid)
        assert b"not available" in evidence
        entry = robot.state.entry(job_id)
        assert "NFT's metadata CID is not the one we stored" in entry.reason

        after = live.balances()
        orderer = live.folder.orderer("so-1").account.address
        west = live.folder.robot("west").account.address
        app = market.address

        def fees(address: str) -> int:
            return fees_since(chain, {address}, first_round)

        # the orderer: all its money back but fees and its record box (kept for good)
        assert after[orderer] - before[orderer] == -mk.ORDERER_BOX_MBR - fees(orderer)
        # the junk robot: nothing paid, its bid bond burned
        assert after[west] - before[west] == -bond["bond"] - fees(west)
        assert after[app] - before[app] == bond["bond"] + mk.ORDERER_BOX_MBR
        assert market.burned() - burned_before == bond["bond"]
        assert sum(before.values()) == sum(after.values()) + fees_since(
            chain, set(live.addresses()), first_round
        )
        assert market.map_of_cell(live.cells[0]) is None  # the registry never names the junk
        assert market.reputation(west).conceded == 1
        assert market.orderer_record(orderer).rejections_upheld == 1
        # the same record from the market's events alone, with what no counter box holds
        record = standings(market.events(min_round=first_round))
        so_record, west_record = record.orderers[orderer], record.providers[west]
        assert (so_record.rejections, so_record.rejections_upheld, so_record.refunds) == (1, 1, 1)
        # the whole budget and the challenge bond came back
        floor = int(market.dispute_rules.challenge_floor)
        assert so_record.refunded_microalgo >= 1_000_000 + floor
        assert (west_record.won, west_record.rejected, west_record.conceded) == (1, 1, 1)
        box = from_reputation_box(market.reputation(west))
        assert box.conceded >= west_record.conceded and box.score < 0.5
        assert from_orderer_box(market.orderer_record(orderer)).rejections_upheld >= 1
        robot._executor.shutdown(wait=True)


def test_an_honest_map_rejected_anyway_is_defended_and_passes_its_audit(
    chain, market, tmp_path
) -> None:
    """An orderer rejects a good map to get it free. The honest robot checks what it delivered
    and defends; a robot of a third company, drawn from the audit pool, drives to the sample
    spots, scores the delivered map and reports: the map passes (the rest of the path, appeal
    window and payment, is the contract's, tested in tests/contracts/test_market_disputes.py)."""
    with live_market(chain, market, tmp_path) as live:
        west, east = in_process_robot(live, "west"), in_process_robot(live, "east", audit=True)
        wait_until(
            lambda: west.tick() and east.tick() and market.auditor(east.address),
            60,
            "both robots to register and east to join the audit pool",
        )
        so = live.orderer()
        start = chain.last_round() + 1
        record, _ = so.place_order(
            Order((live.cells[1],), resolution_m=0.05, min_coverage_permille=900,
                  max_price_microalgo=1_000_000),
            "sequential",
            mk.Windows(commit=12, reveal=12, delivery=300, accept=100),
        )  # fmt: skip
        cell = str(live.cells[1])

        def delivered() -> bool:  # the orderer runs the auction only: it will not accept
            job_id = record.jobs.get(cell)
            job = market.job(job_id) if job_id else None
            if job is None or job.status == mk.Status.OPEN:
                so.step()
            west.tick()
            return job is not None and job.status == mk.Status.DELIVERED

        wait_until(delivered, 120, "west to deliver its map")
        job_id = record.jobs[cell]
        seed = mk.new_salt()
        market.reject(so.address, job_id, evidence=b"\x0e" * 32, seed=seed)

        wait_until(
            lambda: west.tick() and west.state.entry(job_id).phase is JobPhase.DEFENDED,
            30,
            "west to defend",
        )
        market.reveal_seed(so.address, job_id, seed)

        def reported() -> bool:
            west.tick()  # draws the auditor
            east.tick()  # drawn: surveys the spots, scores, reports
            dispute = market.dispute(job_id)
            return dispute is not None and dispute.stage == mk.DisputeStage.REPORTED

        wait_until(reported, 120, "east to audit and report")
        dispute = market.dispute(job_id)
        audit = east.state.audits[str(job_id)]
        assert dispute.auditor == east.address and audit.phase is AuditPhase.REPORTED
        assert dispute.passed, audit.scores
        assert int(dispute.passes) == sum(s >= 700 for s in audit.scores) >= 7
        evidence = east.store.get(audit.evidence_cid)
        assert bytes(dispute.report) == bytes(parse_cid(audit.evidence_cid).raw_digest)
        assert b'"scores"' in evidence
        assert market.auditor(east.address).busy == 0
        history = standings(market.events(min_round=start))
        assert history.providers[west.address].audits_passed == 1
        assert history.providers[east.address].audits_done == 1
        assert history.orderers[so.address].rejections == 1  # not settled yet: not overturned
        assert history.orderers[so.address].rejections_overturned == 0
        market.leave_audit_pool(east.address)  # its stake back: the session's pool is empty again
        for robot in (west, east):
            robot._executor.shutdown(wait=True)

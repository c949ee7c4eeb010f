"""The orderer's side of a dispute, offline, against a stand-in for the market: its seed is on
disk before the rejection is sent, a restart sends the same rejection again, the seed it reveals
is the one it committed to, and each outcome is booked."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from types import SimpleNamespace

import pytest

from agents.orderer.agent import OrdererAgent
from agents.orderer.state import JobState, OrderedJob, OrdererState
from market.client import DisputeStage, Status
from market.content import LocalContentStore


@dataclass
class StandIn:
    """The market calls the orderer makes, recorded; `down` makes the next reject fail."""

    dispute_box: object | None = None
    calls: list[tuple] = field(default_factory=list)
    down: bool = False

    def reject(self, sender, job_id, *, evidence, seed):
        self.calls.append(("reject", job_id, evidence, hashlib.sha256(seed).digest()))
        if self.down:
            raise ConnectionError("chain unreachable")
        self.dispute_box = SimpleNamespace(
            stage=DisputeStage.REJECTED, deadline=100, bond=500_000, passed=False
        )

    def dispute(self, job_id):
        return self.dispute_box

    def reveal_seed(self, sender, job_id, seed):
        self.calls.append(("reveal_seed", job_id, hashlib.sha256(seed).digest()))

    def advance(self, sender, job_id):
        self.calls.append(("advance", job_id))

    def accept(self, sender, job_id):
        self.calls.append(("accept", job_id))

    def appeal(self, sender, job_id):
        self.calls.append(("appeal", job_id))

    dispute_rules = SimpleNamespace(appeal_fee=200_000)


def orderer(tmp_path, market) -> OrdererAgent:
    agent = object.__new__(OrdererAgent)  # no chain: only the dispute steps run
    agent.address, agent.market = "SO", market
    agent.store = LocalContentStore(tmp_path / "content")
    agent.path = tmp_path / "state.json"
    agent.state = OrdererState("SO", 1)
    agent.events = SimpleNamespace(next_round=0)
    return agent


def onchain(accept_end: int = 50, status: Status = Status.DELIVERED):
    return SimpleNamespace(status=status, accept_end=accept_end)


def test_the_seed_is_kept_before_the_rejection_and_a_restart_sends_the_same(tmp_path) -> None:
    market = StandIn(down=True)
    agent = orderer(tmp_path, market)
    job = OrderedJob(job_id=7, cell_id=3, order_id=1, asset=9)
    agent.state.jobs["7"] = job
    said = agent.reject(job, ["metadata not available"])
    assert "reject failed, will retry" in said
    assert job.state is JobState.REJECTING and job.seed and job.evidence_cid
    saved = OrdererState.from_json(json.loads(agent.path.read_text()))
    assert saved.jobs["7"].seed == job.seed  # on disk before the call went out
    assert b"metadata not available" in agent.store.get(job.evidence_cid)
    market.down = False
    agent._step_dispute(job, onchain(), current=10)  # the restart's step
    first, again = market.calls
    assert first == again  # the same evidence and the same seed commitment
    assert job.state is JobState.DISPUTED


def test_it_reveals_the_committed_seed_and_advances_only_what_favours_it(tmp_path) -> None:
    market = StandIn()
    agent = orderer(tmp_path, market)
    job = OrderedJob(job_id=7, cell_id=3, order_id=1, asset=9)
    agent.reject(job, ["coverage 500 per mille is too low"])
    committed = market.calls[0][3]
    market.dispute_box.stage = DisputeStage.DEFENDED
    agent._step_dispute(job, onchain(), current=20)
    assert market.calls[-1] == ("reveal_seed", 7, committed)
    market.dispute_box.stage, market.dispute_box.passed = DisputeStage.REPORTED, True
    assert agent._step_dispute(job, onchain(), current=200) is None  # the map passed: not ours
    market.dispute_box.passed = False
    agent._step_dispute(job, onchain(), current=200)
    assert market.calls[-1] == ("advance", 7)


def test_a_pass_of_a_map_its_checks_refused_is_appealed_inside_the_window(tmp_path) -> None:
    market = StandIn()
    agent = orderer(tmp_path, market)
    job = OrderedJob(job_id=7, cell_id=3, order_id=1, asset=9)
    agent.reject(job, ["the map file covers 600 per mille of the cell, not the 1000 it declares"])
    market.dispute_box.stage, market.dispute_box.passed = DisputeStage.REPORTED, True
    said = agent._step_dispute(job, onchain(), current=50)  # the appeal window is open
    assert market.calls[-1] == ("appeal", 7)
    assert said == (
        "job 7: the auditor passed a map our checks refuse: appealed (200000 microalgo)"
    )
    market.dispute_box.passed = False  # a failed report is ours: nothing to appeal
    calls = len(market.calls)
    assert agent._step_dispute(job, onchain(), current=50) is None and len(market.calls) == calls


@pytest.mark.parametrize("found_good", [True, False])
def test_the_outcome_is_booked(tmp_path, found_good: bool) -> None:
    market = StandIn()
    agent = orderer(tmp_path, market)
    job = OrderedJob(job_id=7, cell_id=3, order_id=1, asset=9)
    agent.reject(job, ["the PGM does not match the metadata's content hash"])
    market.dispute_box = None  # resolved
    agent._step_dispute(job, onchain(status=Status.PAID) if found_good else None, current=300)
    if found_good:
        assert job.state is JobState.COLLECTED and market.calls[-1] == ("accept", 7)
    else:
        assert job.state is JobState.REFUNDED and job.state.final

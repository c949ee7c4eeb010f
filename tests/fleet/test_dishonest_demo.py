"""The pieces of `python -m fleet.demo --dishonest` that need no chain: the robot config's
[cheat] (off unless named), the demo's switch that turns it on for one robot, and what a
cheating robot sends on delivery. The rest of the scene, the orderer's validation refusing such a
delivery and the robot conceding, is the agents' dispute path on a live chain, with the same junk
(random metadata bytes, full coverage claimed): tests/agents/test_agents_disputes.py."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest

from agents.errors import ConfigError
from agents.robot.agent import RobotAgent
from agents.robot.config import load_robot_config
from agents.robot.state import JobEntry, JobPhase, MappedJob, RobotState
from fleet.demo import CHEAT_ROBOT, make_dishonest

CID_DIGEST, CONTENT_HASH = "ab" * 32, "cd" * 32


def robot_config(tmp_path: Path, extra: str = "") -> Path:
    path = tmp_path / f"{CHEAT_ROBOT}.toml"
    path.write_text(
        f'name = "{CHEAT_ROBOT}"\ncompany = "Alpha Robotics"\nsite = "site.toml"\n'
        f'[account]\nmnemonic_env = "X"\n{extra}'
    )
    return path


def test_the_cheat_is_off_unless_the_demo_turns_it_on(tmp_path) -> None:
    path = robot_config(tmp_path)
    assert load_robot_config(path).cheat_junk_deliveries == 0
    make_dishonest(SimpleNamespace(robot=lambda name: SimpleNamespace(config_path=path)))
    assert load_robot_config(path).cheat_junk_deliveries == 1


def test_a_negative_cheat_count_is_one_config_error(tmp_path) -> None:
    path = robot_config(tmp_path, "[cheat]\njunk_deliveries = -1\n")
    with pytest.raises(ConfigError, match=r"\[cheat\].*junk_deliveries") as error:
        load_robot_config(path)
    assert "\n" not in str(error.value)


class RecordingMarket:
    """Takes the robot's deliver calls and answers as the chain would (the asset id)."""

    def __init__(self) -> None:
        self.delivered: list[dict] = []

    def deliver(self, job_id: int, **fields) -> SimpleNamespace:
        self.delivered.append({"job_id": job_id, **fields})
        return SimpleNamespace(value=1000 + job_id)


def cheating_robot(tmp_path: Path) -> tuple[RobotAgent, RecordingMarket]:
    """A robot agent with [cheat] junk_deliveries = 1 whose chain is a recorder: only the
    delivery step runs."""
    config = load_robot_config(robot_config(tmp_path, "[cheat]\njunk_deliveries = 1\n"))
    market = RecordingMarket()
    robot = object.__new__(RobotAgent)
    robot.config, robot.market = config, market
    robot.state = RobotState(robot=CHEAT_ROBOT, address="ROBOT", app_id=1)
    robot._junk_delivered = 0
    robot._timed = lambda call, *args, **kw: call(*args, **kw)
    robot._unqueue = lambda job_id: None
    robot.save = lambda: None
    return robot, market


def mapped(job_id: int) -> JobEntry:
    entry = JobEntry(cell_id=7 + job_id, phase=JobPhase.WON)
    entry.result = MappedJob(
        distance_m=12.0,
        time_s=60.0,
        energy_j=480.0,
        coverage_permille=930,
        odometry_error_m=0.05,
        wall_s=0.4,
        real_cost_microalgo=50_000,
        cid_digest=CID_DIGEST,
        content_hash=CONTENT_HASH,
    )
    return entry


def test_only_the_first_delivery_of_a_cheating_robot_is_junk(tmp_path) -> None:
    robot, market = cheating_robot(tmp_path)
    job = SimpleNamespace(detail=SimpleNamespace(resolution_mm=50))
    first, second = mapped(1), mapped(2)
    said = [robot._deliver(1, first, job), robot._deliver(2, second, job)]
    junk, honest = market.delivered
    assert junk["cid_digest"] != bytes.fromhex(CID_DIGEST) and len(junk["cid_digest"]) == 32
    assert junk["coverage"] == 1000  # a perfect map claimed
    assert junk["content_hash"] == bytes.fromhex(CONTENT_HASH)
    assert "CHEAT" in said[0] and "CHEAT" not in said[1]
    assert (honest["cid_digest"], honest["coverage"]) == (bytes.fromhex(CID_DIGEST), 930)
    assert first.phase is second.phase is JobPhase.DELIVERED
    assert (first.asset, second.asset) == (1001, 1002)

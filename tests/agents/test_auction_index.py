"""The agents' index of open auctions: a job seen open is not read again until its reveal window
has ended (nothing the robot or the orderer decides on can change before: close_auction needs a
later round), and read every round after that. Offline, on a stub market that counts box reads."""

from __future__ import annotations

from dataclasses import dataclass, replace

from agents.orderer.agent import OrdererAgent
from agents.robot.agent import RobotAgent
from market.client import Status


@dataclass(frozen=True)
class StubJob:
    status: int
    reveal_end: int
    cell_id: int = 7


class CountingMarket:
    def __init__(self, jobs: dict[int, StubJob | None]) -> None:
        self.jobs, self.reads = jobs, 0

    def job(self, job_id: int) -> StubJob | None:
        self.reads += 1
        return self.jobs.get(job_id)


def robot_on(market: CountingMarket) -> RobotAgent:
    robot = RobotAgent.__new__(RobotAgent)  # only the index and the market are used here
    robot.market, robot._auctions = market, {}
    return robot


def test_an_open_job_is_read_once_until_its_reveal_window_ends() -> None:
    market = CountingMarket({1: StubJob(Status.OPEN, reveal_end=20)})
    robot = robot_on(market)
    seen = [robot._job_in_auction(1, rnd) for rnd in range(10, 21)]  # rounds 10..20
    assert market.reads == 1
    assert all(job.status == Status.OPEN for job in seen)
    market.jobs[1] = replace(market.jobs[1], status=Status.AWARDED)  # closed in round 21
    assert robot._job_in_auction(1, 21).status == Status.AWARDED
    assert robot._job_in_auction(1, 22).status == Status.AWARDED
    assert market.reads == 3  # past the window: read every round


def test_a_job_not_open_or_gone_is_read_every_time() -> None:
    market = CountingMarket({1: StubJob(Status.DELIVERED, reveal_end=20), 2: None})
    robot = robot_on(market)
    for rnd in (10, 11, 12):
        assert robot._job_in_auction(1, rnd).status == Status.DELIVERED
        assert robot._job_in_auction(2, rnd) is None
    assert market.reads == 6


def test_an_open_job_first_seen_after_its_reveal_window_is_not_kept() -> None:
    market = CountingMarket({1: StubJob(Status.OPEN, reveal_end=20)})
    robot = robot_on(market)
    robot._job_in_auction(1, 25)
    robot._job_in_auction(1, 26)
    assert market.reads == 2  # the orderer may close it any round now


def test_the_orderer_reads_an_open_job_once_and_again_when_it_may_close_it() -> None:
    market = CountingMarket({1: StubJob(Status.OPEN, reveal_end=20)})
    orderer = OrdererAgent.__new__(OrdererAgent)
    orderer.market, orderer._auctions = market, {}
    for rnd in range(10, 20):
        assert orderer._job_in_auction(1, rnd).status == Status.OPEN
    assert market.reads == 1
    assert orderer._job_in_auction(1, 20).status == Status.OPEN  # its round to close: read
    assert orderer._job_in_auction(1, 21).status == Status.OPEN
    assert market.reads == 3

"""What every allocation method is given, and the planner's view of it at the start.

A `Problem` is one draw of an experiment: the scenario (world, robots, hexagons), each robot's
cost model, the hexagons the SO requests (in the order it lists them) and the seed every random
choice derives from. `Planning` is the robots' planner at time zero (they know nothing of the
terrain yet, so unknown ground counts as free), memoised: the exact DP, the greedy baseline and
the route evaluation ask for the same planned jobs many times.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from agents.cost import CostModel
from market.award import PricingRule
from sim.estimate import PlannedJob, plan_job
from sim.geometry import Pose
from sim.scenario import Scenario
from sim.world import World, build_world

# The SO's budget per job. Large enough that no job expires in these experiments (a 4 m hexagon
# bids about 0.3 ALGO); a job with no bid under it would be reported as unallocated.
DEFAULT_MAX_PRICE_MICROALGO = 100_000_000

# Independent random streams of a draw (numpy SeedSequence keys), so that adding a method never
# changes what another method draws.
STREAM_RANDOM_ALLOCATION = 1
STREAM_COMMIT_ORDER = 2


@dataclass(frozen=True)
class Problem:
    """One draw: who can map, what they charge, what is requested, and the seed."""

    scenario: Scenario
    costs: Mapping[str, CostModel]  # per robot name
    hexagons: tuple[str, ...]  # requested, in the SO's order (= the auction order)
    seed: int
    max_price_microalgo: int = DEFAULT_MAX_PRICE_MICROALGO
    rule: PricingRule = PricingRule.FIRST_PRICE

    def __post_init__(self) -> None:
        known = {h.id for h in self.scenario.hexagons}
        missing = [h for h in self.hexagons if h not in known]
        if missing:
            raise ValueError(f"requested hexagons not in the scenario: {missing}")
        if len(set(self.hexagons)) != len(self.hexagons):
            raise ValueError(f"requested hexagons repeat: {list(self.hexagons)}")
        absent = [r for r in self.robots if r not in self.costs]
        if absent:
            raise ValueError(f"no cost model for robot(s) {absent}")

    @property
    def robots(self) -> tuple[str, ...]:
        return tuple(r.name for r in self.scenario.robots)

    @property
    def mode(self) -> str:
        return self.scenario.mode

    def rng(self, stream: int) -> np.random.Generator:
        """The random generator of one stream of this draw."""
        return np.random.default_rng(np.random.SeedSequence([self.seed, stream]))


def default_costs(robots: Sequence[str]) -> dict[str, CostModel]:
    """Every robot with the default (TurtleBot3-like) cost parameters."""
    return {r: CostModel() for r in robots}


def _key(robot: str, pose: Pose, hexagon: str) -> tuple[str, str, float, float, float]:
    return (robot, hexagon, round(pose.x, 9), round(pose.y, 9), round(pose.theta, 9))


@dataclass
class Planning:
    """The robots' planner at time zero, memoised by (robot, pose, hexagon)."""

    problem: Problem
    world: World = field(init=False)
    _cache: dict[tuple[str, str, float, float, float], PlannedJob] = field(
        init=False, default_factory=dict
    )

    def __post_init__(self) -> None:
        self.world = build_world(self.problem.scenario)

    def start(self, robot: str) -> Pose:
        return self.world.robot(robot).estimate()

    def job(self, robot: str, pose: Pose, hexagon: str) -> PlannedJob:
        """The planned job of `robot` mapping `hexagon` from `pose` (as `plan_job` gives it)."""
        key = _key(robot, pose, hexagon)
        found = self._cache.get(key)
        if found is None:
            found = plan_job(self.world, pose, hexagon, self.problem.mode, robot=robot)
            self._cache[key] = found
        return found

    def chain(self, robot: str, route: Sequence[str]) -> list[PlannedJob]:
        """The planned jobs of a route, each from where the previous one ends."""
        pose = self.start(robot)
        out = []
        for h in route:
            job = self.job(robot, pose, h)
            out.append(job)
            pose = job.end_pose
        return out

    def route_distance(self, robot: str, route: Sequence[str]) -> float:
        return sum(j.distance_m for j in self.chain(robot, route))

    def route_time(self, robot: str, route: Sequence[str]) -> float:
        return sum(j.time_s for j in self.chain(robot, route))

    def nearest_first(self, robot: str, hexagons: Sequence[str]) -> tuple[str, ...]:
        """Visit `hexagons` always going to the one with the shortest planned job from where the
        robot will be (ties: the earlier in the given order)."""
        left = list(hexagons)
        pose = self.start(robot)
        out: list[str] = []
        while left:
            jobs = [self.job(robot, pose, h) for h in left]
            best = min(range(len(left)), key=lambda i: jobs[i].distance_m)
            out.append(left.pop(best))
            pose = jobs[best].end_pose
        return tuple(out)

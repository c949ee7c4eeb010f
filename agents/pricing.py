"""How a robot prices a job: the marginal cost of adding one hexagon to what it has already won.

Sequential single-item auctions (the paper's setting) work well when each robot bids what the
new task adds to its own plan: the planned distance dD from where the robot *will be* once its
queue of won jobs is done (the end pose of the last one) to the new hexagon plus its exploration
tour. The robot agent and the experiments' fast off-chain mode both price through this module,
so the two modes share one allocation rule.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from agents.cost import CostBreakdown, CostModel
from sim.geometry import Pose
from sim.pricing import PlannedJob, plan_job
from sim.world import World


@dataclass(frozen=True)
class Quote:
    """A robot's price for one hexagon, with what it was computed from."""

    hexagon_id: str
    price_microalgo: int
    breakdown: CostBreakdown
    planned: PlannedJob
    reachable: bool

    def as_dict(self) -> dict[str, Any]:
        b = self.breakdown
        return {
            "hexagon": self.hexagon_id,
            "price_microalgo": self.price_microalgo,
            "distance_m": round(b.distance_m, 3),
            "energy_j": round(b.energy_j, 2),
            "time_s": round(b.time_s, 2),
            "lifespan_use": b.lifespan_use,
            "uncertainty": b.uncertainty,
            "margin": b.margin,
            "reachable": self.reachable,
        }


@dataclass
class RobotPlanner:
    """A robot's view of its own schedule: where it will be, and what a new job would add.

    `queue` holds the hexagons won but not yet mapped, in the order the robot will map them;
    `future_pose` is where the robot stands after all of them.
    """

    world: World
    robot_name: str
    cost: CostModel
    mode: str = "centroids"
    queue: list[str] = field(default_factory=list)
    future_pose: Pose | None = None

    def __post_init__(self) -> None:
        if self.future_pose is None:
            self.future_pose = self.world.robot(self.robot_name).estimate()

    def plan(self, hexagon_id: str) -> PlannedJob:
        return plan_job(self.world, self.future_pose, hexagon_id, self.mode, robot=self.robot_name)

    def quote(self, hexagon_id: str) -> Quote:
        """The marginal price of mapping `hexagon_id` after everything already won."""
        planned = self.plan(hexagon_id)
        breakdown = self.cost.price(planned.distance_m)
        return Quote(
            hexagon_id=hexagon_id,
            price_microalgo=breakdown.price_microalgo,
            breakdown=breakdown,
            planned=planned,
            reachable=planned.unreachable == 0,
        )

    def won(self, quote_or_hexagon: Quote | str) -> None:
        """Append a won job to the queue; the next quote starts where this job ends."""
        planned = (
            quote_or_hexagon.planned
            if isinstance(quote_or_hexagon, Quote)
            else self.plan(quote_or_hexagon)
        )
        self.queue.append(planned.hexagon_id)
        self.future_pose = planned.end_pose

    def mapped(self, hexagon_id: str) -> None:
        """A queued job is done: the robot's true pose now replaces the plan's estimate."""
        if hexagon_id in self.queue:
            self.queue.remove(hexagon_id)
        if not self.queue:
            self.future_pose = self.world.robot(self.robot_name).estimate()

"""How a robot prices a job: the marginal cost of adding one hexagon to what it has already won.

Sequential single-item auctions (the paper's setting) allocate well when each robot bids what the
new task adds to its own plan. The robot keeps a queue of won, unmapped hexagons; the price of a
new one is the cost function applied to the *marginal* planned distance: the distance of the best
route through the queue with the hexagon inserted at its cheapest place, minus the distance of
the queue as it is (paper eq. 2's dD, made marginal). Winning re-sequences the queue to that
route. Appending at the end only (`insertion=False`) is the simpler rule; the experiments measure
both (on the paper's setup insertion comes within about 2 % of the optimum, appending about 8 %).

Trying every place re-plans the queue behind the new hexagon, but a hexagon's plan depends only
on the pose it starts from, and the poses a queued hexagon can start from are few (its
predecessor's end, which depends only on which way that one's tour went round): within one quote
each (pose, hexagon) is planned once, and each leg between two points once (sim.estimate's
`PathMemo`: a hexagon's tour legs do not depend on where the robot came from), so a quote costs
O(queue) plans, not O(queue^2), and comes out exactly as planning every route afresh would.

A job the robot has started mapping is pinned at the head of the queue. The robot agent and the
experiments' off-chain mode both price through this module, so the two share one allocation rule.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from agents.cost import CostBreakdown, CostModel
from sim.estimate import PathMemo, PlannedJob, plan_job
from sim.geometry import Pose
from sim.world import World


@dataclass(frozen=True)
class Quote:
    """A robot's price for one hexagon, with what it was computed from."""

    hexagon_id: str
    price_microalgo: int
    breakdown: CostBreakdown  # of the marginal distance
    planned: PlannedJob  # the hexagon's own job, where the route puts it
    reachable: bool
    route: tuple[str, ...] = ()  # the queue if this job is won, in mapping order
    end_pose: Pose | None = None  # where the robot ends after that route

    def as_dict(self) -> dict[str, Any]:
        b = self.breakdown
        return {
            "hexagon": self.hexagon_id,
            "price_microalgo": self.price_microalgo,
            "distance_m": round(b.distance_m, 3),
            "job_distance_m": round(self.planned.distance_m, 3),
            "energy_j": round(b.energy_j, 2),
            "time_s": round(b.time_s, 2),
            "lifespan_use": b.lifespan_use,
            "uncertainty": b.uncertainty,
            "margin": b.margin,
            "reachable": self.reachable,
            "route": list(self.route),
        }


@dataclass
class JobPricer:
    """A robot's view of its own schedule: where it will be, and what a new job would add.

    `queue` holds the hexagons won but not yet mapped, in the order the robot will map them; the
    first `pinned` of them are under way and keep their place; `future_pose` is where the robot
    stands after all of them.
    """

    world: World
    robot_name: str
    cost: CostModel
    mode: str = "centroids"
    queue: list[str] = field(default_factory=list)
    future_pose: Pose | None = None
    insertion: bool = True
    pinned: int = 0
    reuse_plans: bool = True  # False: plan every route afresh (the O(queue^2) way; benchmarks)
    _pinned_end: Pose | None = None  # where the job under way was planned to end
    _plans: dict[tuple[Pose, str], PlannedJob] | None = field(default=None, repr=False)
    _paths: PathMemo | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.future_pose is None:
            self.future_pose = self.here()

    def here(self) -> Pose:
        """Where the robot believes it is now."""
        return self.world.robot(self.robot_name).estimate()

    def plan_from(self, pose: Pose, hexagon_id: str) -> PlannedJob:
        """One planned job (a subclass may cache these)."""
        return plan_job(
            self.world, pose, hexagon_id, self.mode, robot=self.robot_name, paths=self._paths
        )

    def plan(self, hexagon_id: str) -> PlannedJob:
        """The job planned from where the robot will be after its whole queue."""
        return self.plan_from(self.future_pose, hexagon_id)

    def _planned(self, pose: Pose, hexagon_id: str) -> PlannedJob:
        """`plan_from`, once per (pose, hexagon) while a quote is being made (the map the
        plans read cannot change in between)."""
        if self._plans is None:
            return self.plan_from(pose, hexagon_id)
        key = (pose, hexagon_id)
        job = self._plans.get(key)
        if job is None:
            job = self._plans[key] = self.plan_from(pose, hexagon_id)
        return job

    def chain(self, start: Pose, route: Sequence[str]) -> list[PlannedJob]:
        """The planned jobs of a route, each from where the previous one ends."""
        jobs, pose = [], start
        for hexagon in route:
            job = self._planned(pose, hexagon)
            jobs.append(job)
            pose = job.end_pose
        return jobs

    def _origin(self) -> tuple[Pose, list[PlannedJob]]:
        """Where the movable part of the queue starts: after the pinned jobs (the job under way
        ends where it was planned to; any further pinned ones are chained after it)."""
        if not self.pinned:
            return self.here(), []
        start = self._pinned_end or self.here()
        rest = self.chain(start, self.queue[1 : self.pinned])
        return (rest[-1].end_pose if rest else start), rest

    def quote(self, hexagon_id: str) -> Quote:
        """The marginal price of adding `hexagon_id` to everything already won."""
        if self.reuse_plans:
            self._plans, self._paths = {}, {}
        try:
            return self._best_quote(hexagon_id)
        finally:
            self._plans = self._paths = None

    def _best_quote(self, hexagon_id: str) -> Quote:
        if not self.insertion or len(self.queue) == self.pinned:
            planned = self.plan(hexagon_id)
            return self._quote(hexagon_id, planned.distance_m, planned, [*self.queue, hexagon_id],
                               [planned])  # fmt: skip
        origin, pinned_jobs = self._origin()
        movable = self.queue[self.pinned :]
        base = sum(j.distance_m for j in self.chain(origin, movable))
        best: tuple[float, list[str], list[PlannedJob]] | None = None
        for i in range(len(movable) + 1):
            route = [*movable[:i], hexagon_id, *movable[i:]]
            jobs = self.chain(origin, route)
            total = sum(j.distance_m for j in jobs)
            if best is None or total < best[0] - 1e-9:
                best = (total, route, jobs)
        assert best is not None
        total, route, jobs = best
        planned = jobs[route.index(hexagon_id)]
        return self._quote(
            hexagon_id, max(0.0, total - base), planned, self.queue[: self.pinned] + route, jobs
        )

    def _quote(
        self,
        hexagon_id: str,
        marginal_m: float,
        planned: PlannedJob,
        route: list[str],
        jobs: list[PlannedJob],
    ) -> Quote:
        breakdown = self.cost.price(marginal_m)
        return Quote(
            hexagon_id=hexagon_id,
            price_microalgo=breakdown.price_microalgo,
            breakdown=breakdown,
            planned=planned,
            reachable=all(j.unreachable == 0 for j in jobs),
            route=tuple(route),
            end_pose=jobs[-1].end_pose if jobs else self.future_pose,
        )

    def won(self, quote_or_hexagon: Quote | str) -> None:
        """A job is won: the queue becomes the quote's route (the cheapest place for it)."""
        quote = (
            quote_or_hexagon
            if isinstance(quote_or_hexagon, Quote)
            else self.quote(quote_or_hexagon)
        )
        if quote.route[: self.pinned] != tuple(self.queue[: self.pinned]):
            quote = self.quote(quote.hexagon_id)  # the queue changed since it was quoted
        self.queue = list(quote.route)
        self.future_pose = quote.end_pose

    def restore(self, route: Sequence[str], pinned: int = 0) -> None:
        """Rebuild the queue as it was (an agent restarting from its ledger)."""
        self.queue, self.pinned = list(route), pinned
        jobs = self.chain(self.here(), self.queue)
        self.future_pose = jobs[-1].end_pose if jobs else self.here()

    def start(self, hexagon_id: str) -> None:
        """The robot starts mapping the head of the queue: it can no longer move."""
        if self.queue and self.queue[0] == hexagon_id and not self.pinned:
            self.pinned = 1
            self._pinned_end = self.plan_from(self.here(), hexagon_id).end_pose

    def mapped(self, hexagon_id: str) -> None:
        """A queued job is done (or dropped): the robot's true pose replaces the estimate."""
        if hexagon_id in self.queue:
            index = self.queue.index(hexagon_id)
            self.queue.pop(index)
            if index < self.pinned:
                self.pinned -= 1
        self.pinned = min(self.pinned, len(self.queue))
        if not self.pinned:
            self._pinned_end = None
        origin, _ = self._origin()
        jobs = self.chain(origin, self.queue[self.pinned :])
        self.future_pose = jobs[-1].end_pose if jobs else origin

"""Mapping jobs: drive a robot through a hexagon and map it (`map_hexagon`, `run_jobs`).

Jobs are priced beforehand with `sim.estimate.plan_job` (re-exported here); each job keeps the plan
it started from, so what was priced and what was driven can be compared.

`map_hexagon` drives one robot through one hexagon in the physics world: lidar scans at the
lidar's rate, log-odds mapping, planning and replanning, path following. `run_jobs` does the same
for several robots at once (one lidar cast for all of them per tick), each robot taking its next
hexagon when it has finished one. The robot's pose, odometry, knowledge map and energy counter
carry over from one job to the next.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sim.controller import Follower, FollowParams
from sim.estimate import PlannedJob, plan_job
from sim.explore import centroid_tour, choose_frontier, frontier_mask, frontiers
from sim.geometry import Hexagon, Pose, wrap_angle
from sim.lidar import LidarSpec
from sim.metrics import MapQuality, ground_truth, map_quality
from sim.occupancy import OccupancyGrid
from sim.planner import Corridor, corridor, plan
from sim.robot import Robot
from sim.scenario import MODES
from sim.world import World


@dataclass(frozen=True)
class Progress:
    """A progress report from a running job (sent every few simulated seconds and at the end)."""

    robot: str
    hexagon: str
    phase: str  # "travel", "explore" or "done"
    sim_time_s: float  # world clock
    job_time_s: float
    distance_m: float
    coverage_permille: float


ProgressFn = Callable[[Progress], None]


def log_progress(p: Progress) -> None:
    """A ready-made progress callback: one line on stderr."""
    print(
        f"[{p.sim_time_s:8.1f} s] {p.robot} {p.hexagon}: {p.phase:7s} t={p.job_time_s:6.1f} s "
        f"d={p.distance_m:6.2f} m coverage={p.coverage_permille:5.0f}/1000",
        file=sys.stderr,
        flush=True,
    )


@dataclass(frozen=True)
class JobParams:
    """Knobs of the explorer and controller; the defaults are what the benchmarks measure."""

    follow: FollowParams = field(default_factory=FollowParams)
    frontier_min_m: float = 0.6  # shorter frontiers are speckle, not worth a trip
    frontier_gain: float = 1.0  # metres of detour a metre of frontier is worth
    frontier_every_s: float = 0.5
    map_min_travel_m: float = 0.1  # integrate a scan after this much driving ...
    map_min_turn_rad: float = 0.2  # ... or turning ...
    map_max_interval_s: float = 2.0  # ... or time since the last integrated scan
    stuck_window_s: float = 3.0
    stuck_motion_m: float = 0.03
    max_stuck: int = 3  # stuck this often on one goal: give the goal up
    max_time_s: float | None = None  # default: 4 x planned time + 120 s
    progress_every_s: float = 10.0


@dataclass(eq=False)
class MappingResult:
    """What one job measured. Distances are the true path driven (physics), energy from the
    power model over the commands actually applied, time in simulated seconds."""

    robot: str
    hexagon: Hexagon
    mode: str
    resolution_m: float
    planned: PlannedJob
    distance_m: float
    time_s: float
    energy_j: float
    quality: MapQuality
    grid: OccupancyGrid  # the map of the hexagon's bounding box
    inside: np.ndarray  # (ny, nx) cells whose centre is in the hexagon
    truth: np.ndarray  # (ny, nx) ground truth occupancy at cell centres
    trajectory: np.ndarray  # (n, 4): t, x, y, theta (true)
    odometry: np.ndarray  # (n, 3): x, y, theta as the odometry believed
    start_pose: Pose
    end_pose: Pose
    odometry_error_m: float
    replans: int
    unreachable_goals: int
    contact_ticks: int  # ticks the body touched a rock, rim or wall
    complete: bool
    stop_reason: str
    wall_time_s: float
    seed: int
    # What a recording needs (sim.rosbag): the scans the map was built from, the paths the robot
    # set out to follow (the first plan and every replan), and the lidar that took the scans.
    scan_times: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (k,) world clock, s
    scan_ranges: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.float32))
    plans: list[tuple[float, np.ndarray]] = field(default_factory=list)  # (time, (m, 2) points)
    lidar: LidarSpec = field(default_factory=LidarSpec)

    @property
    def coverage_permille(self) -> float:
        return self.quality.coverage_permille

    @property
    def accuracy(self) -> float:
        return self.quality.accuracy

    def map_trinary(self) -> np.ndarray:
        """-1 unknown, 0 free, 100 occupied; cells outside the hexagon are unknown."""
        t = self.grid.ros_trinary()
        t[~self.inside] = -1
        return t

    def metrics(self) -> dict[str, Any]:
        return {
            "robot": self.robot,
            "hexagon": self.hexagon.id,
            "hexagon_polygon_m": self.hexagon.polygon.round(6).tolist(),
            "mode": self.mode,
            "seed": self.seed,
            "resolution_m": self.resolution_m,
            "distance_m": round(self.distance_m, 4),
            "time_s": round(self.time_s, 3),
            "energy_j": round(self.energy_j, 2),
            **self.quality.as_dict(),
            "planned": self.planned.as_dict(),
            "distance_vs_planned": round(self.distance_m / max(self.planned.distance_m, 1e-9), 4),
            "start_pose": self.start_pose.as_list(),
            "end_pose": self.end_pose.as_list(),
            "odometry_error_m": round(self.odometry_error_m, 4),
            "replans": self.replans,
            "unreachable_goals": self.unreachable_goals,
            "contact_ticks": self.contact_ticks,
            "complete": self.complete,
            "stop_reason": self.stop_reason,
            "wall_time_s": round(self.wall_time_s, 3),
        }


class JobRunner:
    """One robot mapping one hexagon, advanced tick by tick by `run_jobs`."""

    def __init__(
        self,
        world: World,
        robot: Robot,
        hexagon: Hexagon,
        resolution_m: float,
        mode: str,
        params: JobParams,
        progress: ProgressFn | None,
    ) -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        self.world, self.robot, self.hexagon = world, robot, hexagon
        self.mode, self.params, self.progress = mode, params, progress
        self.resolution_m = resolution_m
        self.wall0 = time.perf_counter()
        self.planned = plan_job(world, robot, hexagon, mode, follow=params.follow)
        known = robot.known
        self.own_grid = not math.isclose(resolution_m, known.resolution)
        if self.own_grid:
            self.grid = OccupancyGrid.covering(hexagon.bbox, resolution_m)
        else:  # the map is the robot's own knowledge map, cut to the hexagon
            self.grid = known.crop(hexagon.bbox)
        self.inside = hexagon.contains(self.grid.cell_centres())
        self.min_frontier_cells = max(1, math.ceil(params.frontier_min_m / resolution_m))
        self.t0, self.d0, self.e0 = world.time_s, robot.odometer_m, robot.energy_j
        self.start_pose = robot.pose
        robot.reset_odometry()  # a fix at the start of each job; drift is measured per job
        self.max_time = params.max_time_s or (4.0 * self.planned.time_s + 120.0)
        tour = centroid_tour(hexagon, np.array(robot.estimate().xy))
        self.goals: list[np.ndarray] = list(tour) if mode == "centroids" else [tour[0]]
        self.phase = "travel"
        self.follower: Follower | None = None
        self.corridor: Corridor | None = None
        self.checked_version = -1
        self.goal: np.ndarray | None = None
        self.goal_stuck = 0
        self.replans = 0
        self.unreachable = 0
        self.contacts = 0
        self.blacklist: list[np.ndarray] = []
        self.next_frontier_check = 0.0
        self.looking: float | None = None  # turning in place to look around: heading last seen
        self.look_turned = 0.0  # radians turned so far looking around (at most one full turn)
        self.next_progress = 0.0
        self.check = (world.time_s, np.array(robot.estimate().xy))  # for the stuck test
        self.traj: list[tuple[float, float, float, float]] = []
        self.odom: list[tuple[float, float, float]] = []
        self.scan: np.ndarray | None = None
        self.last_mapped: tuple[Pose, float] | None = None
        self.scans_mapped = 0
        self.scan_log: list[tuple[float, np.ndarray]] = []  # the scans integrated, for recording
        self.plans: list[tuple[float, np.ndarray]] = []
        angles = robot.spec.lidar.angles
        self.front_rays = np.flatnonzero(
            np.abs((angles + np.pi) % (2 * np.pi) - np.pi) < math.radians(40)
        )
        self.done = False
        self.stop_reason = ""
        self.wall_s = 0.0
        self._record()

    # -- the three steps of a tick ----------------------------------------------------------
    def sense(self, ranges: np.ndarray) -> None:
        """Keep the scan for the safety check; fold it into the map if the robot has moved.

        Like SLAM Toolbox (minimum_travel_distance / minimum_travel_heading), a scan is only
        integrated once the robot has driven or turned enough since the last one it mapped (or
        some time has passed), so standing still does not count the same view again and again.
        """
        self.scan = ranges
        pose = self.robot.estimate()
        now = self.world.time_s
        last = self.last_mapped
        p = self.params
        if last is not None:
            moved = math.hypot(pose.x - last[0].x, pose.y - last[0].y)
            turned = abs(wrap_angle(pose.theta - last[0].theta))
            if (
                moved < p.map_min_travel_m
                and turned < p.map_min_turn_rad
                and now - last[1] < p.map_max_interval_s
            ):
                return
        self.last_mapped = (pose, now)
        self.scans_mapped += 1
        self.scan_log.append((now, ranges))
        rmax = self.robot.spec.lidar.range_max_m
        self.robot.known.integrate(pose.xy, pose.theta, ranges, rmax)
        if self.own_grid:
            self.grid.integrate(pose.xy, pose.theta, ranges, rmax)

    def act(self, dt: float) -> None:
        """Choose the velocity command for this tick."""
        if self.done:
            return
        now = self.world.time_s - self.t0
        if now > self.max_time:
            self._finish("timeout")
            return
        pose = self.robot.estimate()
        if (
            self.phase == "travel"
            and self.mode == "frontier"
            and self.hexagon.contains_point(pose.x, pose.y)
        ):
            self._enter_explore()
        if self.phase == "explore" and self.mode == "frontier" and now >= self.next_frontier_check:
            self.next_frontier_check = now + self.params.frontier_every_s
            if not self._frontier_update(pose):
                return
        if self.looking is not None:
            self._look_around(pose, dt)
            return
        if self.follower is None and not self._next_goal(pose):
            return
        assert self.follower is not None
        if self._path_blocked():
            self._replan(pose)
            if self.follower is None:
                return
        v, omega, arrived = self.follower.command(pose, self.robot.spec)
        if arrived:
            self._goal_reached(pose)
            v, omega = 0.0, 0.0
        elif v > 0 and self._obstacle_ahead():
            v = 0.0  # the lidar sees something right in front: stop and route around it
            self._replan(pose)
        self._stuck_check(now, pose)
        self.robot.command(v, omega, dt)

    def after_step(self) -> None:
        """Bookkeeping once physics has moved."""
        near = self.scan is not None and self.scan.min() < self.robot.spec.radius_m + 0.02
        if near and self.world.touching_terrain(self.robot):  # (the scan says when to look)
            self.contacts += 1
        self._record()
        now = self.world.time_s - self.t0
        if self.progress and now >= self.next_progress and not self.done:
            self.next_progress = now + self.params.progress_every_s
            self.progress(self._progress_event())

    # -- goals ------------------------------------------------------------------------------
    def _next_goal(self, pose: Pose) -> bool:
        while self.goals:
            goal = self.goals[0]
            path = plan(self.robot.known, self.robot.spec.inflation_m, np.array(pose.xy), goal)
            if path is not None:
                self._follow(goal, path.points)
                self.goal_stuck = 0
                return True
            self.goals.pop(0)
            self.unreachable += 1
        if self.mode == "frontier":  # travelled in (or could not): explore from here
            if self.phase == "travel":
                self._enter_explore()
            return self._frontier_update(pose) and self.follower is not None
        self._finish("tour complete")
        return False

    def _goal_reached(self, pose: Pose) -> None:
        self.follower = None
        if self.goals:
            self.goals.pop(0)
        if self.mode == "centroids":
            self.phase = "explore"
        elif self.phase == "travel":
            self._enter_explore()
        elif self.goal is not None:
            self.blacklist.append(self.goal)  # arrived: if a frontier stays here, it cannot clear
            self.next_frontier_check = 0.0

    def _enter_explore(self) -> None:
        self.phase = "explore"
        self.goals = []
        self.follower = None
        self.next_frontier_check = 0.0

    def _frontier_update(self, pose: Pose) -> bool:
        """Keep the current frontier goal while it is still a frontier, else pick the next one.
        Returns False when the job has finished."""
        mask = frontier_mask(self.grid, self.inside)
        if (
            self.follower is not None
            and self.goal is not None
            and self._mask_near(mask, self.goal, 0.3)
        ):
            return True
        self.follower = None
        res = self.grid.resolution
        cands = [
            f
            for f in frontiers(self.grid, self.inside, self.min_frontier_cells, mask=mask)
            if not any(np.linalg.norm(f.target - b) < 0.3 for b in self.blacklist)
        ]
        self.looking = None
        if not cands and self._should_look_around(pose):
            self.looking = pose.theta
            return True
        for f in choose_frontier(cands, np.array(pose.xy), res, self.params.frontier_gain)[:4]:
            path = plan(self.robot.known, self.robot.spec.inflation_m, np.array(pose.xy), f.target)
            if path is not None:
                self._follow(f.target, path.points)
                self.goal_stuck = 0
                return True
            self.blacklist.append(f.target)
            self.unreachable += 1
        self._finish("no frontier left" if not cands else "frontiers unreachable")
        return False

    def _should_look_around(self, pose: Pose) -> bool:
        """No frontier yet where the robot stands has not been seen free: one scan only makes a
        cell "seen free" once, and a cell needs three to pass the free threshold, so a robot that
        starts its job inside the hexagon has no frontier at its first check. It turns in place
        (up to one full turn) until its surroundings are known, instead of giving up."""
        if self.look_turned >= 2 * math.pi:
            return False
        row, col = self.grid.index_of(np.array(pose.xy))
        ny, nx = self.grid.shape
        return not (0 <= row < ny and 0 <= col < nx and bool(self.grid.free()[row, col]))

    def _look_around(self, pose: Pose, dt: float) -> None:
        assert self.looking is not None
        self.look_turned += abs(wrap_angle(pose.theta - self.looking))
        self.looking = pose.theta
        self.robot.command(0.0, 0.5 * self.robot.spec.max_turn_rate_rps, dt)
        if self.look_turned >= 2 * math.pi:
            self.looking, self.next_frontier_check = None, 0.0

    def _mask_near(self, mask: np.ndarray, xy: np.ndarray, radius: float) -> bool:
        row, col = self.grid.index_of(xy)
        k = math.ceil(radius / self.grid.resolution)
        ny, nx = mask.shape
        win = mask[max(0, row - k) : min(ny, row + k + 1), max(0, col - k) : min(nx, col + k + 1)]
        return bool(win.any())

    # -- staying safe -----------------------------------------------------------------------
    def _follow(self, goal: np.ndarray, points: np.ndarray) -> None:
        self.goal = goal
        self.follower = Follower(points, self.params.follow)
        self.plans.append((self.world.time_s, points))
        # Cells close enough that an obstacle there makes the path unsafe. The planner keeps path
        # points at least the inflation radius from obstacle cell centres (up to a cell less,
        # within a cell), so an obstacle that was already known never triggers a replan.
        spec = self.robot.spec
        self.corridor = corridor(
            self.robot.known, points, spec.inflation_m - self.robot.known.resolution
        )
        self.checked_version = -1

    def _path_blocked(self) -> bool:
        """Has an obstacle been seen within the corridor of the next 2 m of path? (Only looked
        at when the map has changed since the last look.)"""
        assert self.follower is not None and self.corridor is not None
        version = self.robot.known.version
        if version == self.checked_version:
            return False
        self.checked_version = version
        s = self.follower.progress
        return self.corridor.blocked(self.robot.known, s, s + 2.0)

    def _obstacle_ahead(self) -> bool:
        """Does the latest scan show something within 4 cm of the body in the front 80 degrees?"""
        if self.scan is None:
            return False
        return bool(self.scan[self.front_rays].min() < self.robot.spec.radius_m + 0.04)

    def _replan(self, pose: Pose) -> None:
        self.replans += 1
        self.follower = None
        if self.goal is None:
            return
        path = plan(self.robot.known, self.robot.spec.inflation_m, np.array(pose.xy), self.goal)
        if path is not None:
            self._follow(self.goal, path.points)
            return
        self._drop_goal()

    def _drop_goal(self) -> None:
        self.unreachable += 1
        if self.mode == "centroids" or self.phase == "travel":
            if self.goals:
                self.goals.pop(0)
        elif self.goal is not None:
            self.blacklist.append(self.goal)
            self.next_frontier_check = 0.0
        self.goal = None
        self.follower = None

    def _stuck_check(self, now: float, pose: Pose) -> None:
        t_check, xy = self.check
        if self.world.time_s - t_check < self.params.stuck_window_s:
            return
        here = np.array(pose.xy)
        moved = float(np.linalg.norm(here - xy))
        self.check = (self.world.time_s, here)
        if moved >= self.params.stuck_motion_m or self.follower is None:
            return
        self.goal_stuck += 1
        if self.goal_stuck >= self.params.max_stuck:
            self._drop_goal()
        else:
            self._replan(pose)

    # -- results ----------------------------------------------------------------------------
    def _finish(self, reason: str) -> None:
        self.done = True
        self.stop_reason = reason
        self.follower = None
        self.robot.command(0.0, 0.0, 1e9)
        self.wall_s = time.perf_counter() - self.wall0
        if self.progress:
            self.progress(self._progress_event())

    def _record(self) -> None:
        p, o = self.robot.pose, self.robot.odom
        self.traj.append((self.world.time_s, p.x, p.y, p.theta))
        self.odom.append((o.x, o.y, o.theta))

    def _progress_event(self) -> Progress:
        q = map_quality(self.grid, self.inside, np.zeros_like(self.inside))
        return Progress(
            robot=self.robot.name,
            hexagon=self.hexagon.id,
            phase="done" if self.done else self.phase,
            sim_time_s=self.world.time_s,
            job_time_s=self.world.time_s - self.t0,
            distance_m=self.robot.odometer_m - self.d0,
            coverage_permille=q.coverage_permille,
        )

    def result(self) -> MappingResult:
        grid = OccupancyGrid(
            self.grid.origin, self.grid.resolution, self.grid.logodds.copy(), self.grid.params
        )
        truth = ground_truth(self.world.terrain, grid)
        end, odo = self.robot.pose, self.robot.odom
        return MappingResult(
            robot=self.robot.name,
            hexagon=self.hexagon,
            mode=self.mode,
            resolution_m=self.resolution_m,
            planned=self.planned,
            distance_m=self.robot.odometer_m - self.d0,
            time_s=self.world.time_s - self.t0,
            energy_j=self.robot.energy_j - self.e0,
            quality=map_quality(grid, self.inside, truth),
            grid=grid,
            inside=self.inside,
            truth=truth,
            trajectory=np.array(self.traj),
            odometry=np.array(self.odom),
            start_pose=self.start_pose,
            end_pose=end,
            odometry_error_m=math.hypot(odo.x - end.x, odo.y - end.y),
            replans=self.replans,
            unreachable_goals=self.unreachable,
            contact_ticks=self.contacts,
            complete=self.stop_reason in ("tour complete", "no frontier left"),
            stop_reason=self.stop_reason,
            wall_time_s=self.wall_s,
            seed=self.world.seed,
            scan_times=np.array([t for t, _ in self.scan_log]),
            scan_ranges=(
                np.array([r for _, r in self.scan_log], dtype=np.float32)
                if self.scan_log
                else np.zeros((0, self.robot.spec.lidar.n_rays), np.float32)
            ),
            plans=list(self.plans),
            lidar=self.robot.spec.lidar,
        )


JobSource = Mapping[str, Sequence[Hexagon | str]] | Callable[[Robot], Hexagon | str | None]
TickFn = Callable[[World, Sequence["JobRunner"]], None]


def run_jobs(
    world: World,
    jobs: JobSource,
    resolution_m: float | None = None,
    mode: str | None = None,
    *,
    params: JobParams | None = None,
    progress: ProgressFn | None = None,
    on_result: Callable[[MappingResult], None] | None = None,
    on_tick: TickFn | None = None,
) -> list[MappingResult]:
    """Run mapping jobs for several robots at once until every robot has none left.

    jobs is either {robot name: [hexagons in order]} or a function called whenever a robot is
    free, returning its next hexagon (or None when it has nothing more to do). Results come in
    the order the jobs finished. on_tick(world, runners) is called once per tick after physics
    has moved, with the jobs under way (a live view watches through it; it must not change them).
    """
    res = resolution_m or world.scenario.resolution_m
    mode = mode or world.scenario.mode
    params = params or JobParams()
    if callable(jobs):
        next_job = jobs
    else:
        queues = {world.robot(name).name: list(q) for name, q in jobs.items()}

        def next_job(robot: Robot) -> Hexagon | str | None:
            q = queues.get(robot.name)
            return q.pop(0) if q else None

    robots = list(world.robots.values())
    tick = min(1.0 / r.spec.lidar.rate_hz for r in robots)
    runners: dict[str, JobRunner | None] = {}
    idle: set[str] = set()
    results: list[MappingResult] = []

    def assign(robot: Robot) -> None:
        hexagon = next_job(robot)
        if hexagon is None:
            runners[robot.name] = None
            idle.add(robot.name)
            return
        runners[robot.name] = JobRunner(
            world, robot, world.hexagon(hexagon), res, mode, params, progress
        )

    for r in robots:
        assign(r)
    while True:
        active = [x for x in runners.values() if x is not None]
        if not active:
            break
        scans = world.scan([x.robot for x in active])
        for runner, scan in zip(active, scans, strict=True):
            runner.sense(scan)
            runner.act(tick)
        world.step_physics(tick)
        for runner in active:
            runner.after_step()
        if on_tick:
            on_tick(world, active)
        for runner in active:
            if runner.done:
                result = runner.result()
                results.append(result)
                if on_result:
                    on_result(result)
                assign(runner.robot)
    return results


def map_hexagon(
    world: World,
    robot: Robot | str,
    hexagon: Hexagon | str,
    resolution_m: float | None = None,
    mode: str | None = None,
    *,
    params: JobParams | None = None,
    progress: ProgressFn | None = None,
    on_tick: TickFn | None = None,
) -> MappingResult:
    """Drive the robot through the hexagon and map it; the other robots stand still."""
    robot = world.robot(robot)
    out = run_jobs(
        world,
        {robot.name: [hexagon]},
        resolution_m,
        mode,
        params=params,
        progress=progress,
        on_tick=on_tick,
    )
    return out[0]


def nearest_first(
    world: World, hexagons: Iterable[Hexagon | str], mode: str
) -> Callable[[Robot], Hexagon | None]:
    """A simple allocator for runs without a market: a free robot takes the open hexagon with
    the smallest planned distance from where it stands."""
    open_cells = [world.hexagon(h) for h in hexagons]

    def next_job(robot: Robot) -> Hexagon | None:
        if not open_cells:
            return None
        best = min(open_cells, key=lambda h: plan_job(world, robot, h, mode).distance_m)
        open_cells.remove(best)
        return best

    return next_job


__all__ = [
    "JobParams",
    "JobRunner",
    "MappingResult",
    "PlannedJob",
    "Progress",
    "log_progress",
    "map_hexagon",
    "nearest_first",
    "plan_job",
    "run_jobs",
]

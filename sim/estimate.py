"""Estimating a job before pricing it: the planned distance, time and energy of mapping a hexagon.

`plan_job` is pure: it reads what the robot knows (its own map; unknown ground counts as free)
and returns the planned distance dD (travel to the hexagon plus the exploration tour, from the
global planner), the planned time at the robot's speed, the energy its power model predicts and
the pose it will end in; a robot prices every open job with it (paper eq. 2 and 3), and prices a
job queued after another from that job's end pose.

A pricer that plans many jobs on one map (every place a new hexagon could take in its queue)
passes ``paths``, a `PathMemo`: the legs between a hexagon's tour points are the same whichever
way the robot arrives, so each (from, to) leg is planned once while the map stays as it is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from sim.controller import FollowParams
from sim.explore import centroid_tour
from sim.geometry import Hexagon, Pose, wrap_angle
from sim.occupancy import OccupancyGrid
from sim.planner import Path, plan
from sim.robot import Robot, RobotSpec
from sim.scenario import MODES
from sim.world import World

# Planned time assumes turns at this share of the top turn rate (the controller ramps the rate
# with the heading error and is limited by its angular acceleration).
PLANNED_TURN_SHARE = 0.6

# (from xy, to xy) as bytes -> the planned leg (None: no way there). Valid for one map version.
type PathMemo = dict[tuple[bytes, bytes], Path | None]


@dataclass(frozen=True, eq=False)
class PlannedJob:
    """What a robot expects a job to cost, before it drives (paper eq. 2 and 3 inputs).

    distance_m is dD = travel_m (pose to the first tour point) + tour_m; time_s is
    dD / top speed + turning on the spot + slowing down to stop at each tour point;
    energy_j follows the robot's power model over that time and distance.
    For "frontier" mode the tour is not known in advance: it is priced as the centroid tour;
    the frontier explorer drives less on average (about 0.8 of it over rocky hexagons, between
    0.4 and 1.15; `benchmarks/sim_bench.py` measures it).
    """

    hexagon_id: str
    mode: str
    start: Pose
    waypoints: np.ndarray  # (k, 2) the tour points that could be reached
    path: np.ndarray  # (n, 2) the planned polyline, start to end
    travel_m: float
    tour_m: float
    turn_rad: float
    time_s: float
    energy_j: float
    energy_per_m_j: float  # E_d: energy per metre at top speed (power model)
    speed_mps: float
    end_pose: Pose
    position_sigma_m: float  # predicted 1-sigma odometry error at the end
    unreachable: int  # tour points the planner found no way to

    @property
    def distance_m(self) -> float:
        return self.travel_m + self.tour_m

    def as_dict(self) -> dict[str, Any]:
        return {
            "hexagon": self.hexagon_id,
            "mode": self.mode,
            "start_pose": self.start.as_list(),
            "distance_m": round(self.distance_m, 4),
            "travel_m": round(self.travel_m, 4),
            "tour_m": round(self.tour_m, 4),
            "turn_rad": round(self.turn_rad, 4),
            "time_s": round(self.time_s, 3),
            "energy_j": round(self.energy_j, 2),
            "energy_per_m_j": round(self.energy_per_m_j, 4),
            "speed_mps": self.speed_mps,
            "end_pose": self.end_pose.as_list(),
            "position_sigma_m": round(self.position_sigma_m, 4),
            "unreachable_waypoints": self.unreachable,
        }


def _knowledge(world: World, robot: Robot | None) -> tuple[RobotSpec, OccupancyGrid]:
    if robot is not None:
        return robot.spec, robot.known
    return RobotSpec(), world.unknown_map()


def plan_job(
    world: World,
    robot_pose: Pose | Robot | str,
    hexagon: Hexagon | str,
    mode: str = "centroids",
    *,
    robot: Robot | str | None = None,
    follow: FollowParams | None = None,
    paths: PathMemo | None = None,
) -> PlannedJob:
    """Plan a job without driving: the planned distance dD, time, energy and end pose.

    robot_pose is a Pose (e.g. the end pose of the job the robot has queued before this one) or
    a robot (its current pose). The robot, given either way, supplies the map it plans on and
    its speed and power model; with a bare Pose and no robot, a TurtleBot3 that knows nothing
    (straight lines) is assumed. Reads only; typically a few milliseconds per hexagon.
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    follow = follow or FollowParams()
    if isinstance(robot_pose, (Robot, str)):
        robot = world.robot(robot_pose)
        pose = robot.estimate()
    else:
        pose = robot_pose
        robot = world.robot(robot) if robot is not None else None
    spec, known = _knowledge(world, robot)
    hexagon = world.hexagon(hexagon)
    tour = centroid_tour(hexagon, np.array(pose.xy))
    pieces = [np.array([pose.xy])]
    here = np.array(pose.xy)
    reached = []
    travel = 0.0
    for goal in tour:
        path = _leg(known, spec.inflation_m, here, goal, paths)
        if path is None:
            continue
        pieces.append(path.points[1:])
        if not reached:
            travel = path.length
        reached.append(path.end)
        here = path.end
    poly = np.vstack(pieces)
    total = _polyline_length(poly)
    turns = _turning(poly, pose.theta)
    end_heading = pose.theta
    if len(poly) >= 2:
        d = poly[-1] - poly[-2]
        end_heading = math.atan2(d[1], d[0])
    speed = spec.max_speed_mps
    turn_rate = PLANNED_TURN_SHARE * spec.max_turn_rate_rps
    stops = len(reached) * follow.stop_overhead_s(speed)  # the robot halts at each tour point
    t = total / speed + turns / turn_rate + stops
    pw = spec.power
    drive = pw.drive_w_per_mps * (
        total + 0.5 * spec.wheel_base_m * turns
    )  # mean wheel path * W/(m/s)
    energy = (pw.idle_w + pw.lidar_w) * t + drive
    return PlannedJob(
        hexagon_id=hexagon.id,
        mode=mode,
        start=pose,
        waypoints=np.array(reached).reshape(-1, 2),
        path=poly,
        travel_m=travel,
        tour_m=total - travel,
        turn_rad=turns,
        time_s=t,
        energy_j=energy,
        energy_per_m_j=pw.energy_per_m_j(speed),
        speed_mps=speed,
        end_pose=Pose(float(poly[-1, 0]), float(poly[-1, 1]), wrap_angle(end_heading)),
        position_sigma_m=spec.odometry.predicted_position_sigma_m(total, turns),
        unreachable=len(tour) - len(reached),
    )


def _leg(
    known: OccupancyGrid,
    inflation_m: float,
    here: np.ndarray,
    goal: np.ndarray,
    paths: PathMemo | None,
) -> Path | None:
    if paths is None:
        return plan(known, inflation_m, here, goal)
    key = (np.asarray(here, float).tobytes(), np.asarray(goal, float).tobytes())
    if key not in paths:
        paths[key] = plan(known, inflation_m, here, goal)
    return paths[key]


def _polyline_length(p: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0


def _turning(p: np.ndarray, start_heading: float) -> float:
    """Sum of heading changes along the polyline, starting from start_heading."""
    d = np.diff(p, axis=0)
    d = d[np.linalg.norm(d, axis=1) > 1e-9]
    if not len(d):
        return 0.0
    h = np.concatenate([[start_heading], np.arctan2(d[:, 1], d[:, 0])])
    return float(np.abs((np.diff(h) + np.pi) % (2 * np.pi) - np.pi).sum())

"""Path following for a differential drive: pure pursuit with turning on the spot.

The robot steers towards a point `lookahead` metres further along the path than its closest
point. If that point is far off to the side it first turns on the spot (a differential drive
can), which keeps the driven path close to the planned polyline and away from the rocks the
planner routed around. It slows down for the last few centimetres before the goal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.geometry import Pose, wrap_angle
from sim.robot import RobotSpec


@dataclass(frozen=True)
class FollowParams:
    lookahead_m: float = 0.22
    goal_tolerance_m: float = 0.06
    turn_on_spot_rad: float = 0.6  # heading error above which the robot stops to turn
    heading_gain: float = 3.0  # omega per rad of heading error when turning on the spot
    slow_down_m: float = 0.25  # distance to goal where it starts slowing down


@dataclass
class Follower:
    """Follows one path; `progress` is the arc length reached so far along it."""

    points: np.ndarray
    params: FollowParams
    progress: float = 0.0

    def __post_init__(self) -> None:
        seg = np.diff(self.points, axis=0)
        self._seg = seg
        self._seglen = np.linalg.norm(seg, axis=1)
        self._cum = np.concatenate([[0.0], np.cumsum(self._seglen)])

    @property
    def length(self) -> float:
        return float(self._cum[-1])

    def point_at(self, s: float) -> np.ndarray:
        s = min(max(s, 0.0), self.length)
        i = int(np.searchsorted(self._cum, s, side="right") - 1)
        i = min(i, len(self._seglen) - 1)
        if i < 0 or self._seglen[i] == 0:
            return self.points[max(i + 1, 0)]
        return self.points[i] + self._seg[i] * ((s - self._cum[i]) / self._seglen[i])

    def _closest_arc(self, xy: np.ndarray) -> float:
        """Arc length of the path point closest to xy, not going backwards."""
        if len(self._seglen) == 0:
            return 0.0
        rel = xy - self.points[:-1]
        t = np.clip((rel * self._seg).sum(1) / np.maximum(self._seglen**2, 1e-12), 0.0, 1.0)
        d = np.linalg.norm(rel - self._seg * t[:, None], axis=1)
        s = self._cum[:-1] + t * self._seglen
        ahead = s >= self.progress - 1e-9
        d = np.where(ahead, d, np.inf)
        k = int(np.argmin(d))
        return float(max(s[k], self.progress))

    def remaining(self) -> np.ndarray:
        """The rest of the path from the current progress."""
        i = int(np.searchsorted(self._cum, self.progress, side="right"))
        return np.vstack([self.point_at(self.progress)[None, :], self.points[i:]])

    def command(self, pose: Pose, spec: RobotSpec) -> tuple[float, float, bool]:
        """(v, omega, arrived) for the robot at pose."""
        xy = np.array([pose.x, pose.y])
        goal = self.points[-1]
        to_goal = float(np.linalg.norm(goal - xy))
        self.progress = self._closest_arc(xy)
        if to_goal < self.params.goal_tolerance_m:
            return 0.0, 0.0, True
        target = self.point_at(self.progress + self.params.lookahead_m)
        if np.linalg.norm(target - xy) < 1e-6:
            target = goal
        bearing = math.atan2(target[1] - xy[1], target[0] - xy[0])
        err = wrap_angle(bearing - pose.theta)
        p = self.params
        if abs(err) > p.turn_on_spot_rad:
            return (
                0.0,
                math.copysign(min(spec.max_turn_rate_rps, p.heading_gain * abs(err)), err),
                False,
            )
        v = spec.max_speed_mps * min(1.0, max(0.15, to_goal / p.slow_down_m))
        dist = max(float(np.linalg.norm(target - xy)), 1e-6)
        omega = 2.0 * v * math.sin(err) / dist  # pure-pursuit curvature times speed
        omega += 0.5 * p.heading_gain * err * (1.0 - math.cos(err))  # firmer on big errors
        return v, omega, False

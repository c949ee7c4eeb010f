"""Path following for a differential drive: pure pursuit with turning on the spot.

The robot steers towards a point `lookahead` metres further along the path than its closest
point. If that point is far off to the side it first turns on the spot (a differential drive
can), which keeps the driven path close to the planned polyline and away from the rocks the
planner routed around. It slows down for the last few centimetres before the goal.

Paths are short polylines (a few vertices after smoothing), so this runs in plain Python floats:
it is called every tick for every robot and numpy's per-call overhead would dominate.
"""

from __future__ import annotations

import math
from bisect import bisect_right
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

    def stop_overhead_s(self, speed_mps: float) -> float:
        """Extra time each path end costs over driving it at full speed: v falls as d / slow_down
        from slow_down_m to goal_tolerance_m, i.e. (L / v) (ln(L / tol) - 1)."""
        big, tol = self.slow_down_m, self.goal_tolerance_m
        return max(0.0, big / speed_mps * (math.log(big / tol) - 1.0))


class Follower:
    """Follows one path; `progress` is the arc length reached so far along it."""

    def __init__(self, points: np.ndarray, params: FollowParams) -> None:
        self.points = np.asarray(points, dtype=float)
        self.params = params
        self.progress = 0.0
        self._xy = [(float(x), float(y)) for x, y in self.points]
        self._cum = [0.0]
        for (x0, y0), (x1, y1) in zip(self._xy[:-1], self._xy[1:], strict=True):
            self._cum.append(self._cum[-1] + math.hypot(x1 - x0, y1 - y0))

    @property
    def length(self) -> float:
        return self._cum[-1]

    def point_at(self, s: float) -> tuple[float, float]:
        """The path point at arc length s (clamped to the path)."""
        s = min(max(s, 0.0), self.length)
        i = min(bisect_right(self._cum, s) - 1, len(self._xy) - 2)
        if i < 0:
            return self._xy[0]
        seg = self._cum[i + 1] - self._cum[i]
        (x0, y0), (x1, y1) = self._xy[i], self._xy[i + 1]
        f = (s - self._cum[i]) / seg if seg > 0 else 1.0
        return (x0 + f * (x1 - x0), y0 + f * (y1 - y0))

    def _closest_arc(self, x: float, y: float) -> float:
        """Arc length of the path point nearest to (x, y), never behind the progress so far."""
        best_d, best_s = math.inf, self.progress
        first = max(0, bisect_right(self._cum, self.progress) - 1)
        for i in range(first, len(self._xy) - 1):
            (x0, y0), (x1, y1) = self._xy[i], self._xy[i + 1]
            dx, dy = x1 - x0, y1 - y0
            seg2 = dx * dx + dy * dy
            t = 0.0 if seg2 == 0 else min(1.0, max(0.0, ((x - x0) * dx + (y - y0) * dy) / seg2))
            d = math.hypot(x - x0 - t * dx, y - y0 - t * dy)
            s = self._cum[i] + t * math.sqrt(seg2)
            if d < best_d and s >= self.progress - 1e-9:
                best_d, best_s = d, s
        return max(best_s, self.progress)

    def remaining(self) -> np.ndarray:
        """The rest of the path from the current progress."""
        i = bisect_right(self._cum, self.progress)
        return np.vstack([np.array(self.point_at(self.progress))[None, :], self.points[i:]])

    def command(self, pose: Pose, spec: RobotSpec) -> tuple[float, float, bool]:
        """(v, omega, arrived) for the robot at pose."""
        p = self.params
        gx, gy = self._xy[-1]
        to_goal = math.hypot(gx - pose.x, gy - pose.y)
        self.progress = self._closest_arc(pose.x, pose.y)
        if to_goal < p.goal_tolerance_m:
            return 0.0, 0.0, True
        tx, ty = self.point_at(self.progress + p.lookahead_m)
        dist = math.hypot(tx - pose.x, ty - pose.y)
        if dist < 1e-6:
            tx, ty, dist = gx, gy, to_goal
        err = wrap_angle(math.atan2(ty - pose.y, tx - pose.x) - pose.theta)
        if abs(err) > p.turn_on_spot_rad:
            return (
                0.0,
                math.copysign(min(spec.max_turn_rate_rps, p.heading_gain * abs(err)), err),
                False,
            )
        v = spec.max_speed_mps * min(1.0, max(0.15, to_goal / p.slow_down_m))
        omega = 2.0 * v * math.sin(err) / dist  # pure-pursuit curvature times speed
        omega += 0.5 * p.heading_gain * err * (1.0 - math.cos(err))  # firmer on big errors
        return v, omega, False

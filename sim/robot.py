"""A TurtleBot3-like differential-drive robot: its specification, power use and odometry.

The robot is a pymunk disc driven by velocity commands (v, omega). Commands are limited the way a
differential drive limits them: each wheel's speed is capped, so turning while driving slows the
robot down. Power is measured per wheel speed, and wheel odometry drifts with Gaussian noise that
grows with the distance driven and the angle turned.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pymunk

from sim.geometry import Pose, wrap_angle
from sim.lidar import LidarSpec
from sim.occupancy import OccupancyGrid


@dataclass(frozen=True)
class PowerModel:
    """Electrical power drawn: P = idle + lidar + drive * (|v_left| + |v_right|) / 2.

    Defaults are TurtleBot3 Burger-like: about 3 W for the Raspberry Pi and the OpenCR board,
    1.5 W for the spinning LDS-01, and motors drawing 14 W per m/s of mean wheel speed (about 3 W
    at full speed). Turning in place costs drive power through the wheel speeds it takes.
    """

    idle_w: float = 3.0
    lidar_w: float = 1.5
    drive_w_per_mps: float = 14.0

    def __post_init__(self) -> None:
        if min(self.idle_w, self.lidar_w, self.drive_w_per_mps) < 0:
            raise ValueError("power model parameters must be >= 0")

    def power_w(self, v_left: float, v_right: float) -> float:
        return (
            self.idle_w + self.lidar_w + self.drive_w_per_mps * 0.5 * (abs(v_left) + abs(v_right))
        )

    def energy_per_m_j(self, speed_mps: float) -> float:
        """Energy per metre when driving straight at the speed (the cost function's E_d)."""
        return (self.idle_w + self.lidar_w) / speed_mps + self.drive_w_per_mps


@dataclass(frozen=True)
class OdometryNoise:
    """Wheel odometry error: variances grow linearly with distance driven and angle turned."""

    distance_sigma_per_sqrt_m: float = 0.01  # m of error after 1 m
    heading_sigma_per_sqrt_m: float = 0.005  # rad of heading error after 1 m straight
    turn_sigma_per_sqrt_rad: float = 0.01  # rad of heading error after turning 1 rad

    def predicted_position_sigma_m(self, distance_m: float, turned_rad: float = 0.0) -> float:
        """1-sigma position error after a drive: along-track random walk plus the lateral error
        that heading drift integrates into (sigma_lat^2 = k_h^2 D^3 / 3)."""
        d = max(distance_m, 0.0)
        along = self.distance_sigma_per_sqrt_m**2 * d
        heading_var_from_turns = self.turn_sigma_per_sqrt_rad**2 * max(turned_rad, 0.0)
        lateral = self.heading_sigma_per_sqrt_m**2 * d**3 / 3.0 + heading_var_from_turns * d**2 / 2
        return math.sqrt(along + lateral)


@dataclass(frozen=True)
class RobotSpec:
    """TurtleBot3 Burger defaults: 138 x 178 mm base as a 0.105 m disc, 160 mm wheel base,
    1 kg, 0.22 m/s and 2.84 rad/s top speeds.

    localization "slam" maps and steers with the true pose (the stand-in for SLAM Toolbox that
    corrects drift, as in the paper); "odometry" uses the drifting odometry pose instead.
    """

    radius_m: float = 0.105
    wheel_base_m: float = 0.160
    max_speed_mps: float = 0.22
    max_turn_rate_rps: float = 2.84
    max_accel_mps2: float = 1.0
    max_turn_accel_rps2: float = 4.0
    mass_kg: float = 1.0
    safety_margin_m: float = 0.07  # extra clearance the planner keeps beyond the radius
    localization: str = "slam"
    lidar: LidarSpec = field(default_factory=LidarSpec)
    power: PowerModel = field(default_factory=PowerModel)
    odometry: OdometryNoise = field(default_factory=OdometryNoise)

    def __post_init__(self) -> None:
        if min(self.radius_m, self.wheel_base_m, self.max_speed_mps, self.max_turn_rate_rps) <= 0:
            raise ValueError("robot radius, wheel base and top speeds must be positive")
        if self.localization not in ("slam", "odometry"):
            raise ValueError(
                f"robot localization must be 'slam' or 'odometry', got {self.localization!r}"
            )

    @property
    def inflation_m(self) -> float:
        return self.radius_m + self.safety_margin_m

    def wheel_speeds(self, v: float, omega: float) -> tuple[float, float]:
        half = 0.5 * self.wheel_base_m * omega
        return v - half, v + half

    def limit(self, v: float, omega: float) -> tuple[float, float]:
        """Scale (v, omega) down so that neither wheel exceeds the top speed."""
        omega = max(-self.max_turn_rate_rps, min(self.max_turn_rate_rps, omega))
        vl, vr = self.wheel_speeds(v, omega)
        peak = max(abs(vl), abs(vr))
        if peak > self.max_speed_mps:
            s = self.max_speed_mps / peak
            v, omega = v * s, omega * s
        return v, omega


ROBOT_CATEGORY = 0b10
TERRAIN_CATEGORY = 0b01
_TERRAIN_ONLY = pymunk.ShapeFilter(mask=TERRAIN_CATEGORY)


class Robot:
    """A robot in a world: its pymunk body, odometry, knowledge map and running totals."""

    def __init__(
        self, name: str, index: int, spec: RobotSpec, start: Pose, known: OccupancyGrid, seed: int
    ) -> None:
        self.name = name
        self.index = index
        self.spec = spec
        moment = pymunk.moment_for_circle(spec.mass_kg, 0.0, spec.radius_m)
        self.body = pymunk.Body(spec.mass_kg, moment)
        self.body.position = (start.x, start.y)
        self.body.angle = start.theta
        self.shape = pymunk.Circle(self.body, spec.radius_m)
        self.shape.friction = 0.6
        self.shape.filter = pymunk.ShapeFilter(group=index + 1, categories=ROBOT_CATEGORY)
        self.known = known  # what the robot has seen so far, at planning resolution
        self.rng = np.random.default_rng(seed)
        self.odom = start  # the odometry estimate, integrated with noise
        self._last_true = start
        self.cmd = (0.0, 0.0)  # the (v, omega) being applied
        self.odometer_m = 0.0
        self.turned_rad = 0.0
        self.energy_j = 0.0
        self.bumps = 0  # physics steps whose motion was cut short by a rock

    def reset_pose(self, pose: Pose) -> None:
        """Put the robot at `pose`, at rest, its odometry agreeing (e.g. an agent restarted
        where its last job left it)."""
        self.body.position = (pose.x, pose.y)
        self.body.angle = pose.theta
        self.body.velocity = (0.0, 0.0)
        self.body.angular_velocity = 0.0
        self.cmd = (0.0, 0.0)
        self.odom = pose
        self._last_true = pose

    @property
    def pose(self) -> Pose:
        """The true pose (physics)."""
        p = self.body.position
        return Pose(float(p.x), float(p.y), wrap_angle(float(self.body.angle)))

    def estimate(self) -> Pose:
        """The pose the robot itself believes (what it maps and steers with)."""
        return self.pose if self.spec.localization == "slam" else self.odom

    def command(self, v: float, omega: float, dt: float) -> None:
        """Ask for (v, omega); acceleration and wheel-speed limits apply."""
        v0, w0 = self.cmd
        dv = self.spec.max_accel_mps2 * dt
        dw = self.spec.max_turn_accel_rps2 * dt
        v = max(v0 - dv, min(v0 + dv, v))
        omega = max(w0 - dw, min(w0 + dw, omega))
        self.cmd = self.spec.limit(v, omega)

    def apply(self, space: pymunk.Space, dt: float) -> None:
        """Set the body's velocity from the command for one physics step of dt seconds.

        The step's motion is swept against the terrain first (a segment query as wide as the
        body) and cut short where the body would touch rock: pymunk only pushes shapes apart
        after they overlap, which at 1 cm a step would let the robot sink into a rock.
        """
        v, omega = self.cmd
        a = self.body.angle
        c, s = math.cos(a), math.sin(a)
        if v != 0.0:
            x, y = self.body.position
            reach = v * dt
            end = (x + c * reach, y + s * reach)
            hit = space.segment_query_first((x, y), end, self.spec.radius_m, _TERRAIN_ONLY)
            if hit is not None:
                v = math.copysign(max(0.0, hit.alpha * abs(reach) - 1e-4) / dt, v)
                self.bumps += 1
        self.body.velocity = (v * c, v * s)
        self.body.angular_velocity = omega

    def account(self, dt: float) -> None:
        """Integrate energy for dt seconds at the current command."""
        vl, vr = self.spec.wheel_speeds(*self.cmd)
        self.energy_j += self.spec.power.power_w(vl, vr) * dt

    def update_odometry(self) -> None:
        """Add the true motion since the last call to the odometry, with Gaussian drift."""
        now = self.pose
        prev = self._last_true
        dx, dy = now.x - prev.x, now.y - prev.y
        dtheta = wrap_angle(now.theta - prev.theta)
        mid = prev.theta + 0.5 * dtheta
        ds = dx * math.cos(mid) + dy * math.sin(mid)
        self.odometer_m += math.hypot(dx, dy)
        self.turned_rad += abs(dtheta)
        if ds == 0.0 and dtheta == 0.0:
            return  # standing still: the wheels did not turn, nothing drifts
        n = self.spec.odometry
        e_d, e_th = self.rng.standard_normal(2)
        ds_n = ds + e_d * n.distance_sigma_per_sqrt_m * math.sqrt(abs(ds))
        sd_theta = math.sqrt(
            n.heading_sigma_per_sqrt_m**2 * abs(ds) + n.turn_sigma_per_sqrt_rad**2 * abs(dtheta)
        )
        dth_n = dtheta + e_th * sd_theta
        o = self.odom
        m = o.theta + 0.5 * dth_n
        self.odom = Pose(
            o.x + ds_n * math.cos(m), o.y + ds_n * math.sin(m), wrap_angle(o.theta + dth_n)
        )
        self._last_true = now

    def reset_odometry(self, pose: Pose | None = None) -> None:
        """Re-anchor odometry (e.g. on a fix at the start of a job)."""
        self.odom = pose or self.pose
        self._last_true = self.pose

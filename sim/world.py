"""The simulated world: terrain as static pymunk shapes, the robots, and the clock.

A `World` is built from a `Scenario` and is deterministic: the terrain comes from the scenario's
seed, every robot draws its noise from its own generator seeded from (seed, robot index), and the
robots are stepped in a fixed order.
"""

from __future__ import annotations

import math

import numpy as np
import pymunk

from sim.geometry import Hexagon
from sim.lidar import LidarSpec, Obstacles, add_noise, cast
from sim.occupancy import OccupancyGrid
from sim.robot import ROBOT_CATEGORY, TERRAIN_CATEGORY, Robot
from sim.scenario import Scenario
from sim.terrain import Terrain, generate_terrain


class World:
    """pymunk space + terrain + hexagons + robots. Build it with `build_world(scenario)`."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.seed = scenario.seed
        self.physics_dt = scenario.physics_dt
        self.hexagons: dict[str, Hexagon] = {h.id: h for h in scenario.hexagons}
        self.bounds = _world_bounds(scenario)
        starts = [r.pose.xy for r in scenario.robots]
        self.terrain: Terrain = generate_terrain(
            self.bounds, scenario.terrain, scenario.seed, starts
        )
        self.obstacles = Obstacles.of(self.terrain.segments)
        self.space = pymunk.Space()
        self.space.collision_slop = 0.0005  # metres: pymunk's default (0.1) is 10 cm here
        self._add_terrain()
        self.robots: dict[str, Robot] = {}
        for i, r in enumerate(scenario.robots):
            known = OccupancyGrid.covering(self.bounds, scenario.nav_resolution_m)
            robot = Robot(r.name, i, r.spec, r.pose, known, seed=_robot_seed(scenario.seed, i))
            self.space.add(robot.body, robot.shape)
            self.robots[r.name] = robot
        self.time_s = 0.0
        self._unknown: OccupancyGrid | None = None

    def _add_terrain(self) -> None:
        filt = pymunk.ShapeFilter(categories=TERRAIN_CATEGORY)
        shapes: list[pymunk.Shape] = []
        for poly in self.terrain.polygons:
            shapes.append(pymunk.Poly(self.space.static_body, [tuple(v) for v in poly]))
        for s in shapes:
            s.friction = 0.6
            s.filter = filt
        self.space.add(*shapes)

    def unknown_map(self) -> OccupancyGrid:
        """An all-unknown map at the robots' planning resolution (pricing with no robot given)."""
        if self._unknown is None:
            self._unknown = OccupancyGrid.covering(self.bounds, self.scenario.nav_resolution_m)
        return self._unknown

    def hexagon(self, hexagon: Hexagon | str) -> Hexagon:
        if isinstance(hexagon, Hexagon):
            return hexagon
        try:
            return self.hexagons[str(hexagon)]
        except KeyError:
            raise KeyError(
                f"no hexagon {hexagon!r} in this world (have {sorted(self.hexagons)})"
            ) from None

    def robot(self, robot: Robot | str) -> Robot:
        if isinstance(robot, Robot):
            return robot
        try:
            return self.robots[robot]
        except KeyError:
            raise KeyError(
                f"no robot {robot!r} in this world (have {sorted(self.robots)})"
            ) from None

    def step_physics(self, duration_s: float) -> None:
        """Advance physics by duration_s in fixed substeps, applying every robot's command."""
        n = max(1, round(duration_s / self.physics_dt))
        dt = duration_s / n
        robots = list(self.robots.values())
        for _ in range(n):
            for r in robots:
                r.apply(self.space, dt)
            self.space.step(dt)
        for r in robots:
            r.account(duration_s)
            r.update_odometry()
        self.time_s += duration_s

    def scan(self, robots: list[Robot]) -> list[np.ndarray]:
        """Noisy lidar ranges, one (n_rays,) row per robot: one vectorised cast per lidar model.

        Every robot's rays see the terrain and the other robots' bodies, not its own.
        """
        everyone = list(self.robots.values())
        groups: dict[LidarSpec, list[int]] = {}
        for i, r in enumerate(robots):
            groups.setdefault(r.spec.lidar, []).append(i)
        rows: list[np.ndarray] = [np.empty(0)] * len(robots)
        for spec, idx in groups.items():
            members = [robots[i] for i in idx]
            origins = np.array([tuple(r.body.position) for r in members]).reshape(-1, 2)
            headings = np.array([r.body.angle for r in members])
            bodies, own = None, None
            if _any_other_in_range(members, everyone, spec.range_max_m):
                bodies = np.array([[*r.body.position, r.spec.radius_m] for r in everyone])
                own = np.array([r.index for r in members])
            exact = cast(origins, headings, spec, self.obstacles, bodies, own)
            for row, i in zip(exact, idx, strict=True):
                rows[i] = add_noise(row, spec, robots[i].rng)
        return rows

    def touching_terrain(self, robot: Robot, tolerance_m: float = 0.002) -> bool:
        """Whether the robot's body is within tolerance_m of a rock, rim or wall right now."""
        x, y = robot.body.position
        filt = pymunk.ShapeFilter(mask=TERRAIN_CATEGORY)
        hit = self.space.point_query_nearest((x, y), robot.spec.radius_m + tolerance_m, filt)
        return hit is not None


def _any_other_in_range(members: list[Robot], everyone: list[Robot], reach: float) -> bool:
    """Could any of these lidars see another robot's body? (Skips the circle test if not.)"""
    for m in members:
        mx, my = m.body.position
        for o in everyone:
            if o is not m:
                ox, oy = o.body.position
                if math.hypot(ox - mx, oy - my) <= reach + o.spec.radius_m:
                    return True
    return False


def build_world(scenario: Scenario) -> World:
    """A fresh world for the scenario (same scenario and seed, same world)."""
    return World(scenario)


def _robot_seed(seed: int, index: int) -> int:
    return int(np.random.SeedSequence([seed, index + 1]).generate_state(1)[0])


def _world_bounds(s: Scenario) -> tuple[float, float, float, float]:
    pts = [h.polygon for h in s.hexagons] + [np.array([r.pose.xy]) for r in s.robots]
    allp = np.vstack(pts)
    (xmin, ymin), (xmax, ymax) = allp.min(0), allp.max(0)
    m = s.margin_m
    return (float(xmin - m), float(ymin - m), float(xmax + m), float(ymax + m))


__all__ = ["World", "build_world", "ROBOT_CATEGORY"]

"""Scenarios beyond the paper's: more robots, more hexagons, compact or sparse, mixed fleets.

Hexagons are cells of the Moon's Goldberg grid at the paper's 4 m (`sim.grid`), near one place
(10 N 20 E by default, as `sim/scenarios/moon_grid.toml`), drawn in one flat frame:

- compact: the n cells nearest to a centre cell, ring by ring (a filled disk);
- sparse: n cells drawn at random from a disk holding `SPARSE_FACTOR` times as many cells, so
  that on average one cell in four around the centre is requested (the paper's remark that a
  sparser set hurts random allocation more).

Robots stand evenly spaced on a circle around the cells, facing the middle, the first one west
(like the paper's two robots either side of the seven hexagons). A heterogeneous fleet alternates
two robot models from two companies: the default TurtleBot3-like rover, and a slower, thriftier
"crawler" whose company also asks a smaller margin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from agents.cost import CostModel, CostParams
from sim.geometry import Hexagon, Pose, wrap_angle
from sim.grid import GoldbergGrid, body_radius_m, cells_in_frame, frame_for_cells, seven_hexagons
from sim.robot import PowerModel, RobotSpec
from sim.scenario import RobotStart, Scenario

LAYOUTS = ("compact", "sparse")
FLEETS = ("homogeneous", "heterogeneous")
SPARSE_FACTOR = 4
NEAR_LATLON = (10.0, 20.0)
EDGE_M = 4.0
ROBOT_CLEARANCE_M = 5.0  # robots start this far outside the outermost cell corner


@dataclass(frozen=True)
class RobotModel:
    """A robot model: how it drives in the simulation and what its company charges."""

    name: str
    spec: RobotSpec
    cost: CostParams


TURTLEBOT = RobotModel("turtlebot", RobotSpec(), CostParams())
# 0.15 m/s, 1.5 W idle + 1.5 W lidar + 8 W per m/s: E_d = 28 J/m measured straight (the
# TurtleBot's is 34.5); its company publishes 32 J/m and a 50 % margin.
CRAWLER = RobotModel(
    "crawler",
    RobotSpec(max_speed_mps=0.15, power=PowerModel(idle_w=1.5, lidar_w=1.5, drive_w_per_mps=8.0)),
    CostParams(energy_j_per_m=32.0, speed_m_per_s=0.15, margin=0.5),
)


def fleet_models(fleet: str, n_robots: int) -> list[RobotModel]:
    if fleet not in FLEETS:
        raise ValueError(f"fleet must be one of {FLEETS}, got {fleet!r}")
    if fleet == "homogeneous":
        return [TURTLEBOT] * n_robots
    return [TURTLEBOT if i % 2 == 0 else CRAWLER for i in range(n_robots)]


@lru_cache(maxsize=1)
def moon_grid() -> GoldbergGrid:
    return GoldbergGrid.for_cell_size(body_radius_m("moon"), EDGE_M)


@lru_cache(maxsize=8)
def _centre_cell(lat: float, lon: float) -> int:
    return seven_hexagons(moon_grid(), lat, lon).centre


def rings_needed(n_cells: int) -> int:
    """The smallest k with a disk of k rings holding n cells (1 + 3k(k+1) hexagons)."""
    k = 0
    while 1 + 3 * k * (k + 1) < n_cells:
        k += 1
    return k


def pick_cells(
    n_cells: int, layout: str, rng: np.random.Generator, near: tuple[float, float] = NEAR_LATLON
) -> list[int]:
    """Cell ids of the grid for a layout: compact rings, or a random sparse draw."""
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")
    if n_cells < 1:
        raise ValueError(f"need at least one cell, got {n_cells}")
    grid = moon_grid()
    centre = _centre_cell(*near)
    if layout == "compact":
        k = rings_needed(n_cells)
        cells = [int(c) for r in range(k + 1) for c in grid.ring(centre, r)]
        return cells[:n_cells]
    k = rings_needed(SPARSE_FACTOR * n_cells)
    pool = [int(c) for r in range(k + 1) for c in grid.ring(centre, r)]
    picked = rng.choice(len(pool), size=n_cells, replace=False)
    return [pool[i] for i in sorted(picked)]


def grid_scenario(
    n_cells: int,
    n_robots: int,
    layout: str = "compact",
    fleet: str = "homogeneous",
    *,
    seed: int = 7,
    layout_seed: int = 0,
    mode: str = "centroids",
    near: tuple[float, float] = NEAR_LATLON,
) -> tuple[Scenario, dict[str, CostModel]]:
    """A scenario of grid cells and robots around them, with each robot's cost model.

    `seed` sets the terrain (and the robots' noise); `layout_seed` the sparse draw of cells.
    """
    if n_robots < 1:
        raise ValueError(f"need at least one robot, got {n_robots}")
    cells = pick_cells(n_cells, layout, np.random.default_rng(layout_seed), near)
    grid = moon_grid()
    frame = frame_for_cells(grid, np.array(cells, dtype=np.uint64))
    polygons = cells_in_frame(frame, np.array(cells, dtype=np.uint64))
    hexagons = tuple(
        Hexagon(str(c), np.asarray(p, float)) for c, p in zip(cells, polygons, strict=True)
    )
    corners = np.vstack(polygons)
    middle = corners.mean(axis=0)
    radius = float(np.linalg.norm(corners - middle, axis=1).max()) + ROBOT_CLEARANCE_M
    robots = []
    for i, model in enumerate(fleet_models(fleet, n_robots)):
        a = math.pi + 2.0 * math.pi * i / n_robots
        x = float(middle[0] + radius * math.cos(a))
        y = float(middle[1] + radius * math.sin(a))
        robots.append(RobotStart(f"r{i + 1}", Pose(x, y, wrap_angle(a + math.pi)), model.spec))
    costs = {
        r.name: CostModel(m.cost)
        for r, m in zip(robots, fleet_models(fleet, n_robots), strict=True)
    }
    name = f"{n_cells} {layout} cells, {n_robots} {fleet} robots"
    return Scenario(name, seed, hexagons, tuple(robots), mode=mode), costs

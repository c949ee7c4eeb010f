"""The global planner: shortest collision-free paths on what the robot knows."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.geometry import point_segment_distance
from sim.occupancy import OccupancyGrid
from sim.planner import cost_map, plan

INFLATION = 0.175


def _known_with_wall() -> OccupancyGrid:
    """A known map with a thin wall x in [-0.05, 0.05], y in [-2, 2] seen as occupied."""
    g = OccupancyGrid.covering((-5, -5, 5, 5), 0.05)
    c = g.cell_centres()
    wall = (np.abs(c[..., 0]) < 0.05) & (np.abs(c[..., 1]) < 2.0)
    g.logodds[wall] = 3.0
    return g


def test_clear_line_is_taken_straight() -> None:
    g = OccupancyGrid.covering((-5, -5, 5, 5), 0.05)
    p = plan(g, INFLATION, np.array([-3.0, 0.5]), np.array([3.0, -1.0]))
    assert p is not None and len(p.points) == 2
    assert p.length == pytest.approx(math.hypot(6.0, 1.5))


def test_path_goes_round_the_wall_nearly_optimally_and_keeps_clear() -> None:
    g = _known_with_wall()
    start, goal = np.array([-2.0, 0.0]), np.array([2.0, 0.0])
    p = plan(g, INFLATION, start, goal)
    assert p is not None
    # Shortest way round the (inflated) end of the wall: via (0, 2 + clearance).
    corner = 2.0 + INFLATION
    best = 2 * math.hypot(2.0, corner)
    assert best <= p.length <= best * 1.03
    # Every point of the path (sampled every 1 cm) keeps clear of the wall cells.
    occ = g.cell_centres()[g.occupied()]
    segs = np.hstack([p.points[:-1], p.points[1:]])
    assert point_segment_distance(occ, segs).min() >= INFLATION - g.resolution


def test_unreachable_goal_gives_none() -> None:
    g = OccupancyGrid.covering((-5, -5, 5, 5), 0.05)
    c = g.cell_centres()
    ring = np.abs(np.hypot(c[..., 0], c[..., 1]) - 1.5) < 0.06
    g.logodds[ring] = 3.0  # a closed ring around the goal
    assert plan(g, INFLATION, np.array([-4.0, 0.0]), np.array([0.0, 0.0])) is None


def test_goal_inside_an_obstacle_moves_to_the_nearest_free_point() -> None:
    g = _known_with_wall()
    p = plan(g, INFLATION, np.array([-2.0, 0.0]), np.array([0.0, 0.0]))
    assert p is not None
    cm = cost_map(g, INFLATION)
    assert not cm.blocked_at(p.end[None, :])[0]
    assert np.linalg.norm(p.end - [0.0, 0.0]) < 0.6


def test_on_a_large_map_a_detour_is_found_in_a_wide_window_not_the_whole_map(
    monkeypatch,
) -> None:
    """A large site's map (here 150 m square at 5 cm: 9 M cells) is not searched whole: a path
    the first window cannot hold (round a 6 m wall) is found in a window as wide as the
    straight line on either side, as short as on the small map."""
    import sim.planner as planner

    g = OccupancyGrid.covering((-75, -75, 75, 75), 0.05)
    assert g.logodds.size > planner.WHOLE_MAP_MAX_CELLS
    c = g.cell_centres()
    wall = (np.abs(c[..., 0]) < 0.05) & (np.abs(c[..., 1]) < 3.0)
    g.logodds[wall] = 3.0
    searched: list[int] = []
    real_cost_map = planner.cost_map

    def counting_cost_map(known, inflation_m, window=None):
        cm = real_cost_map(known, inflation_m, window)
        searched.append(cm.blocked.size)
        return cm

    monkeypatch.setattr(planner, "cost_map", counting_cost_map)
    p = plan(g, INFLATION, np.array([-2.0, 0.0]), np.array([2.0, 0.0]))
    assert p is not None
    best = 2 * math.hypot(2.0, 3.0 + INFLATION)
    assert best <= p.length <= best * 1.03
    assert len(searched) == 2 and max(searched) < g.logodds.size / 10, searched

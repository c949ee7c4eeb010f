"""Log-odds mapping from scans, checked in a world whose answer is known."""

from __future__ import annotations

import numpy as np
import pytest

from sim.lidar import LidarSpec, Obstacles, cast
from sim.occupancy import OccupancyGrid


def test_a_scan_clears_the_room_and_marks_the_wall() -> None:
    # A wall 2 m east of the lidar, spanning y in [-3, 3]; nothing else within range.
    wall = np.array([[2.0, -3.0], [2.3, -3.0], [2.3, 3.0], [2.0, 3.0]])
    obstacles = Obstacles.of(np.hstack([wall, np.roll(wall, -1, axis=0)]))
    spec = LidarSpec(noise_sigma_m=0.0)
    grid = OccupancyGrid.covering((-4, -4, 4, 4), 0.05)
    ranges = cast(np.array([[0.0, 0.0]]), np.array([0.0]), spec, obstacles)[0]
    for _ in range(3):  # three scans: enough for free cells to pass the ROS free threshold
        grid.integrate((0.0, 0.0), 0.0, ranges, spec.range_max_m)
    centres = grid.cell_centres()
    x, y = centres[..., 0], centres[..., 1]
    d = np.hypot(x, y)
    occ, free = grid.occupied(), grid.free()
    # The face is at x = 2.0, a cell border: every row near the axis (where the rays are closer
    # together than a cell) has its face cell on one side of that border or the other.
    face = occ & (np.abs(x - 2.0) < 0.05)
    rows = np.abs(y[:, 0]) < 1.0
    assert face[rows].any(axis=1).all()
    assert not (occ & (np.abs(x - 2.0) > 0.05)).any()  # and nothing else is occupied
    assert free[(d < 1.9) & (d > 0.2)].all()  # the disc in front of the wall
    assert not (free | occ)[x > 2.1].any()  # behind the wall: never seen
    assert not (free | occ)[(d > 3.6) & (x < 1.9)].any()  # beyond the lidar's range
    t = grid.ros_trinary()
    assert set(np.unique(t)) == {-1, 0, 100}


def test_log_odds_are_clamped_and_occupied_beats_free() -> None:
    grid = OccupancyGrid.covering((-2, -2, 2, 2), 0.1)
    ranges = np.full(360, np.inf)
    ranges[0] = 1.0  # a single return 1 m ahead
    for _ in range(50):
        grid.integrate((0.0, 0.0), 0.0, ranges, 3.5)
    assert grid.logodds.max() == pytest.approx(grid.params.high)
    assert grid.logodds.min() == pytest.approx(grid.params.low)
    row, col = grid.index_of(np.array([1.0 + 1e-9, 0.0]))
    assert grid.occupied()[row, col]


def test_crop_is_a_view_aligned_with_covering() -> None:
    big = OccupancyGrid.covering((-10, -10, 10, 10), 0.05)
    bounds = (-1.3, 0.2, 2.7, 3.1)
    crop = big.crop(bounds)
    fresh = OccupancyGrid.covering(bounds, 0.05)
    assert crop.shape == fresh.shape
    np.testing.assert_allclose(crop.origin, fresh.origin)
    big.integrate((0.5, 1.5), 0.0, np.full(360, 1.0), 3.5)
    assert crop.known().any()  # shares memory with the big grid
    with pytest.raises(ValueError, match="outside"):
        big.crop((-20, 0, 0, 1))

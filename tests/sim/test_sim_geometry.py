"""Hexagon geometry: the shapes the jobs are priced and mapped on."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.geometry import Hexagon, hexagon_flower, points_in_polygon, regular_hexagon


def test_regular_hexagon_area_and_triangle_centroids() -> None:
    h = regular_hexagon("a", (2.0, -1.0), 4.0)
    assert h.area == pytest.approx(1.5 * math.sqrt(3) * 16)
    np.testing.assert_allclose(h.centre, [2.0, -1.0], atol=1e-12)
    c = h.triangle_centroids()
    assert c.shape == (6, 2)
    # A triangle's centroid sits at 2/3 of the apothem from the centre.
    np.testing.assert_allclose(np.linalg.norm(c - h.centre, axis=1), 2 / 3 * 4 * math.sqrt(3) / 2)
    assert h.contains(c).all()


def test_flower_is_seven_edge_sharing_hexagons() -> None:
    cells = hexagon_flower(4.0)
    assert [c.id for c in cells] == [f"h{i}" for i in range(7)]
    middle = cells[0]
    for c in cells[1:]:
        assert np.linalg.norm(c.centre - middle.centre) == pytest.approx(4 * math.sqrt(3))
        shared = [v for v in c.polygon if np.min(np.linalg.norm(middle.polygon - v, axis=1)) < 1e-9]
        assert len(shared) == 2  # exactly one common edge
    # No two cells overlap: a dense sample of points falls in at most one cell.
    pts = np.random.default_rng(0).uniform(-12, 12, (20000, 2))
    counts = sum(c.contains(pts).astype(int) for c in cells)
    assert counts.max() == 1


def test_polygon_orientation_and_point_test() -> None:
    square_cw = np.array([[0, 0], [0, 1], [1, 1], [1, 0]], float)
    cell = Hexagon("sq", square_cw)
    assert cell.area == pytest.approx(1.0)  # stored counter-clockwise
    pts = np.array([[0.5, 0.5], [1.5, 0.5], [-0.1, 0.2], [0.99, 0.01]])
    assert points_in_polygon(pts, cell.polygon).tolist() == [True, False, False, True]
    with pytest.raises(ValueError, match="at least 3"):
        Hexagon("bad", np.array([[0, 0], [1, 1]]))

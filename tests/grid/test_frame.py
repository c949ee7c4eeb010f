"""Flat east-north-up frames and the paper's seven adjacent hexagons, at lunar scale."""

from __future__ import annotations

import numpy as np
import pytest

from sim.grid import (
    GoldbergGrid,
    GridError,
    cells_in_frame,
    frame_for_cells,
    local_frame,
    seven_hexagons,
    xyz_to_latlon,
)
from sim.grid.icosahedron import ICOSAHEDRON

MOON_R = 1_737_400.0


@pytest.fixture(scope="module")
def moon() -> GoldbergGrid:
    return GoldbergGrid.for_cell_size(MOON_R, 4.0)


def _shoelace(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _shared_corners(p: np.ndarray, q: np.ndarray, tol: float = 1e-6) -> int:
    d = np.linalg.norm(p[:, None, :] - q[None, :, :], axis=2)
    return int((d.min(axis=1) < tol).sum())


def _edge_midpoint() -> tuple[float, float]:
    v = ICOSAHEDRON.vertices
    mid = (v[0] + v[1]) / np.linalg.norm(v[0] + v[1])
    lat, lon = xyz_to_latlon(mid)
    return float(lat), float(lon)


@pytest.mark.parametrize(
    "lat, lon", [(-90.0, 0.0), (-89.5, 12.0), (0.0, 0.0), (41.0, -117.3), _edge_midpoint()]
)
def test_seven_hexagons_tile_the_plane(moon: GoldbergGrid, lat: float, lon: float) -> None:
    patch = seven_hexagons(moon, lat, lon)
    assert patch.cells.shape == (7,) and patch.cells[0] == patch.centre
    assert set(patch.cells[1:].tolist()) == set(moon.ring(patch.centre, 1).tolist())
    assert not np.isin(moon.disk(patch.centre, 2), moon.pentagons()).any()
    # the patch is where it was asked for (within a cell)
    x, y = patch.frame.to_local(lat, lon)
    assert np.hypot(x, y) < 5.0
    centre, *ring = patch.polygons
    assert all(p.shape == (6, 2) for p in patch.polygons)
    # each neighbour shares exactly one side (two corners) with the centre and its ring mates
    for k, p in enumerate(ring):
        assert _shared_corners(centre, p) == 2
        assert _shared_corners(p, ring[(k + 1) % 6]) == 2
    # areas in the flat frame are the cells' spherical areas (local flatness: ~1e-11)
    flat = np.array([_shoelace(p) for p in patch.polygons])
    assert flat == pytest.approx(moon.area_m2(patch.cells), rel=1e-9)
    assert (flat > 0).all()  # counter-clockwise
    # a point of a polygon's interior is in that cell
    inner = np.array([p.mean(axis=0) for p in patch.polygons])
    assert np.array_equal(patch.frame.cell_at(inner[:, 0], inner[:, 1]), patch.cells)


def test_frame_axes_and_round_trip(moon: GoldbergGrid) -> None:
    cell = moon.latlon_to_cell(-45.0, 30.0)
    f = local_frame(moon, cell)
    axes = np.stack([f.east, f.north, f.up])
    assert np.allclose(axes @ axes.T, np.eye(3), atol=1e-15)
    assert f.cell == int(cell) and f.polygon.shape == (6, 2)
    lat0, lon0 = f.origin_latlon
    x, y = f.to_local(lat0, lon0 + 1e-4)
    assert x > 0 and abs(y) < 1e-3 * x  # east is east
    x, y = f.to_local(lat0 + 1e-4, lon0)
    assert y > 0 and abs(x) < 1e-9  # north is north
    rng = np.random.default_rng(0)
    px, py = rng.uniform(-50, 50, 1000), rng.uniform(-50, 50, 1000)
    lat, lon = f.to_latlon(px, py)
    bx, by = f.to_local(lat, lon)
    assert max(np.abs(bx - px).max(), np.abs(by - py).max()) < 1e-8


def test_one_frame_for_several_cells(moon: GoldbergGrid) -> None:
    """In one frame for 19 cells (~20 m across) every distance between cell corners is the
    distance on the sphere to 1e-6 m, and the cells fit together without gaps."""
    centre = moon.latlon_to_cell(20.0, 50.0)
    cells = moon.disk(centre, 2)
    common = frame_for_cells(moon, cells)
    polys = cells_in_frame(common, cells)
    flat = np.concatenate(polys)
    xyz = moon.boundary_xyz(cells).reshape(-1, 3)
    d_flat = np.linalg.norm(flat[:, None] - flat[None], axis=2)
    chord = np.linalg.norm(xyz[:, None] - xyz[None], axis=2)
    d_sphere = 2 * np.arcsin(np.clip(chord / 2, 0, 1)) * MOON_R
    assert np.abs(d_flat - d_sphere).max() < 1e-6
    total = sum(_shoelace(p) for p in polys)
    assert total == pytest.approx(moon.area_m2(cells).sum(), rel=1e-9)
    assert frame_for_cells(moon, centre).polygon is not None


def test_pentagon_frame_and_small_grids(moon: GoldbergGrid) -> None:
    f = local_frame(moon, moon.pentagons()[4])
    assert f.polygon.shape == (5, 2)
    assert _shoelace(f.polygon) == pytest.approx(moon.area_m2(moon.pentagons()[4]), rel=1e-9)
    # asked for at a pentagon, the patch moves just far enough away
    lat, lon = moon.cell_to_latlon(moon.pentagons()[4])
    patch = seven_hexagons(moon, float(lat), float(lon))
    x, y = patch.frame.to_local(float(lat), float(lon))
    assert 3 * 3.4 < np.hypot(x, y) < 6 * 4.5
    g8 = GoldbergGrid(8, 0, 1000.0)
    assert len(seven_hexagons(g8, 10.0, 10.0).cells) == 7
    with pytest.raises(GridError, match="no hexagon"):
        seven_hexagons(GoldbergGrid(2, 0, 1000.0), 0.0, 0.0)
    with pytest.raises(GridError, match="90 degrees"):
        f.to_local(-float(lat), float(lon) + 180.0)

"""Small grids, checked by enumerating every cell: counts, ids, neighbours, Voronoi geometry."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import ConvexHull, cKDTree

from sim.grid import NO_CELL, GoldbergGrid, GridError

from .edges import near_edges_and_corners

SMALL = [(1, 0), (2, 0), (1, 1), (2, 1), (3, 2), (8, 0), (5, 5)]


@pytest.fixture(scope="module", params=SMALL, ids=[f"GP{m}_{n}" for m, n in SMALL])
def grid(request) -> GoldbergGrid:
    m, n = request.param
    return GoldbergGrid(m, n, 1000.0)


def _unit(xyz: np.ndarray) -> np.ndarray:
    return xyz / np.linalg.norm(xyz, axis=1, keepdims=True)


def test_counts(grid: GoldbergGrid) -> None:
    m, n = grid.m, grid.n
    ids = grid.all_cells()
    assert m * m + m * n + n * n == grid.T
    assert len(ids) == grid.cell_count == 10 * grid.T + 2
    assert len(np.unique(ids)) == len(ids)
    pent = grid.is_pentagon(ids)
    assert pent.sum() == 12
    assert (~pent).sum() == grid.hexagon_count == 10 * (grid.T - 1)
    assert set(grid.pentagons().tolist()) == set(ids[pent].tolist())
    assert grid.is_valid(ids).all()


def test_every_centre_maps_to_its_own_id(grid: GoldbergGrid) -> None:
    ids = grid.all_cells()
    xyz = grid.cell_to_xyz(ids)
    assert np.array_equal(grid.xyz_to_cell(xyz), ids)
    lat, lon = grid.cell_to_latlon(ids)
    assert np.array_equal(grid.latlon_to_cell(lat, lon), ids)
    # centres are distinct points: no two cells share a centre
    dist, _ = cKDTree(xyz).query(xyz, k=2)
    assert dist[:, 1].min() > 0.1 / np.sqrt(grid.T)


def test_neighbours_symmetric_six_or_five(grid: GoldbergGrid) -> None:
    ids = grid.all_cells()
    nb = grid.neighbors(ids)
    pent = grid.is_pentagon(ids)
    index = {int(c): k for k, c in enumerate(ids)}
    for k, row in enumerate(nb):
        real = [int(c) for c in row if c != NO_CELL]
        assert len(set(real)) == len(real) == (5 if pent[k] else 6)
        assert int(ids[k]) not in real
        for c in real:
            assert int(ids[k]) in nb[index[c]].tolist()
    # the single-id form gives the same, without padding
    assert np.array_equal(grid.neighbors(ids[0]), nb[0][nb[0] != NO_CELL])


def test_neighbours_are_the_delaunay_triangulation(grid: GoldbergGrid) -> None:
    """The convex hull of the centres is their spherical Delaunay triangulation; its edges must be
    exactly the lattice neighbour pairs (so every Voronoi cell is a 5- or 6-gon of neighbours)."""
    ids = grid.all_cells()
    hull = ConvexHull(grid.cell_to_xyz(ids))
    hull_edges = {
        tuple(sorted((int(s[a]), int(s[(a + 1) % 3])))) for s in hull.simplices for a in range(3)
    }
    index = {int(c): k for k, c in enumerate(ids)}
    lattice_edges = {
        tuple(sorted((k, index[int(c)])))
        for k, row in enumerate(grid.neighbors(ids))
        for c in row
        if c != NO_CELL
    }
    assert hull_edges == lattice_edges


def test_euler_characteristic(grid: GoldbergGrid) -> None:
    ids = grid.all_cells()
    corners = grid.boundary_xyz(ids).reshape(-1, 3)
    corners = corners[~np.isnan(corners[:, 0])]
    vertices = np.unique(np.round(corners * 1e8).astype(np.int64), axis=0)
    nb = grid.neighbors(ids)
    edges = int((nb != NO_CELL).sum()) // 2
    faces = len(ids)
    assert len(vertices) - edges + faces == 2
    assert len(vertices) == 20 * grid.T  # every corner is shared by exactly three cells


def test_random_points_map_to_the_nearest_centre(grid: GoldbergGrid) -> None:
    rng = np.random.default_rng(7)
    q = _unit(rng.normal(size=(100_000, 3)))
    ids = grid.all_cells()
    _, nearest = cKDTree(grid.cell_to_xyz(ids)).query(q)
    assert np.array_equal(grid.xyz_to_cell(q * 1234.5), ids[nearest])


def test_points_near_face_edges_and_vertices_map_to_the_nearest_centre(grid) -> None:
    """Points within a hair of the icosahedron's edges and corners, where ids change hands."""
    rng = np.random.default_rng(8)
    q = near_edges_and_corners(rng, per_edge=300, edge_noise=1e-9, per_corner=50, corner_noise=1e-6)
    ids = grid.all_cells()
    _, nearest = cKDTree(grid.cell_to_xyz(ids)).query(q)
    assert np.array_equal(grid.xyz_to_cell(q), ids[nearest])


def test_boundary_corners_are_voronoi_vertices(grid: GoldbergGrid) -> None:
    """Each corner is equidistant from the cell and the two neighbours beside it, and no centre
    is nearer to it."""
    ids = grid.all_cells()
    centres = grid.cell_to_xyz(ids)
    corners = grid.boundary_xyz(ids)
    nb = grid.neighbors(ids)
    index = {int(c): k for k, c in enumerate(ids)}
    tree = cKDTree(centres)
    for k in range(len(ids)):
        row = [index[int(c)] for c in nb[k] if c != NO_CELL]
        for j in range(len(row)):
            p = corners[k, j]
            d = [np.linalg.norm(p - centres[i]) for i in (k, row[j], row[(j + 1) % len(row)])]
            assert max(d) - min(d) < 1e-12
            nearest, _ = tree.query(p, k=1)
            assert nearest > min(d) - 1e-12


def test_areas_cover_the_sphere_and_hexagons_are_equal(grid: GoldbergGrid) -> None:
    ids = grid.all_cells()
    area = grid.area_m2(ids)
    assert area.sum() == pytest.approx(4 * np.pi * grid.radius_m**2, rel=1e-12)
    hexa = area[~grid.is_pentagon(ids)]
    if hexa.size:
        assert hexa.max() / hexa.min() <= 1.2
    assert grid.area_m2(ids[0]) == pytest.approx(area[0], rel=1e-15)


def test_boundary_in_degrees_matches_xyz(grid: GoldbergGrid) -> None:
    ids = grid.all_cells()[:50]
    for c in ids:
        b = grid.boundary(c)
        assert b.shape == ((5, 2) if grid.is_pentagon(c) else (6, 2))
        lat, lon = np.radians(b[:, 0]), np.radians(b[:, 1])
        xyz = np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], 1)
        assert np.abs(xyz - grid.boundary_xyz(c)).max() < 1e-12


def test_bad_ids_are_rejected(grid: GoldbergGrid) -> None:
    ids = grid.all_cells()
    top = np.uint64(12) << np.uint64(2 * grid.id_bits)
    bogus = np.array([top, ids.max() + np.uint64(1), np.uint64(1)], dtype=np.uint64)
    bogus = bogus[~np.isin(bogus, ids)]
    assert not grid.is_valid(bogus).any()
    with pytest.raises(GridError, match="not a cell id"):
        grid.cell_to_latlon(bogus)
    with pytest.raises(GridError, match="never negative"):
        grid.neighbors(np.array([-1]))


@pytest.mark.parametrize("m, n", [(40, 0), (33, 17), (1, 4)])
def test_larger_and_chiral_grids_match_brute_force(m: int, n: int) -> None:
    grid = GoldbergGrid(m, n, 1.0)
    ids = grid.all_cells()
    assert len(ids) == grid.cell_count
    xyz = grid.cell_to_xyz(ids)
    assert np.array_equal(grid.xyz_to_cell(xyz), ids)
    q = _unit(np.random.default_rng(m).normal(size=(100_000, 3)))
    _, nearest = cKDTree(xyz).query(q)
    assert np.array_equal(grid.xyz_to_cell(q), ids[nearest])


def test_grid_parameters_are_checked() -> None:
    for m, n, r in [(0, 0, 1.0), (1, -1, 1.0), (1, 0, 0.0), (1, 0, float("nan")), (2**28, 0, 1.0)]:
        with pytest.raises(GridError):
            GoldbergGrid(m, n, r)
    assert GoldbergGrid(3, 3, 1.0).grid_class == "II"
    assert GoldbergGrid(3, 1, 1.0).grid_class == "III"
    assert GoldbergGrid(3, 0, 1.0).grid_class == "I"

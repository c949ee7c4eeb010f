"""The Moon with the paper's 4 m hexagons: ~9e11 cells, never enumerated."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import sim.grid.grid as grid_module
from sim.grid import NO_CELL, GoldbergGrid, local_frame, sphere
from sim.grid.icosahedron import ICOSAHEDRON

from .edges import near_edges_and_corners

MOON_R = 1_737_400.0


@pytest.fixture(scope="module")
def moon() -> GoldbergGrid:
    return GoldbergGrid.for_cell_size(MOON_R, 4.0)


def _random_latlon(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return np.degrees(np.arcsin(rng.uniform(-1, 1, n))), rng.uniform(-180, 180, n)


def _assert_nearest_among_neighbours(grid: GoldbergGrid, q: np.ndarray, ids: np.ndarray) -> None:
    """On a Delaunay graph, a centre nearer than all its neighbours is the nearest centre.
    Ties are allowed to float precision: 1e-9 of the squared distance is ~1e-15 rad (2 nm)."""
    own = grid.cell_to_xyz(ids)
    d_own = ((q - own) ** 2).sum(axis=1)
    nb = grid.neighbors(ids)
    nb = np.where(nb == NO_CELL, nb[:, :1], nb)  # a pentagon's padding: repeat a neighbour
    nb_xyz = grid.cell_to_xyz(nb.ravel()).reshape(len(ids), 6, 3)
    d_nb = ((q[:, None, :] - nb_xyz) ** 2).sum(axis=2)
    assert (d_own[:, None] <= d_nb * (1.0 + 1e-9)).all()


def test_parameters(moon: GoldbergGrid) -> None:
    assert (moon.m, moon.n) == (302_078, 0)
    assert moon.nominal_edge_m == pytest.approx(4.0, abs=3e-6)
    assert moon.cell_count == 10 * 302_078**2 + 2 == 912_511_180_842
    # one step more or fewer would be further from 4 m
    for m in (302_077, 302_079):
        assert abs(GoldbergGrid(m, 0, MOON_R).nominal_edge_m - 4.0) > abs(moon.nominal_edge_m - 4.0)
    assert moon.id_bits == 19  # every id below 2^42: exact as a JavaScript number too
    # 3 does not divide m, so each pole is a corner shared by three hexagons, 4.17 m away
    pole = moon.latlon_to_cell(-90.0, 0.0)
    cells = np.concatenate([[pole], moon.neighbors(pole)])
    dist = np.sort(np.arccos(np.clip(-moon.cell_to_xyz(cells)[:, 2], -1, 1))) * MOON_R
    assert dist[:3] == pytest.approx(4.1738, abs=1e-4) and dist[3] > 7.0


def test_pole_centred_grid() -> None:
    """The option for a hexagon centred on each pole: m the nearest multiple of 3."""
    grid = GoldbergGrid.for_cell_size(MOON_R, 4.0, pole_centred=True)
    assert grid.m == 302_079 and abs(grid.nominal_edge_m - 4.0) < 2e-5
    for lat in (-90.0, 90.0):
        clat, _ = grid.cell_to_latlon(grid.latlon_to_cell(lat, 0.0))
        assert float(clat) == lat


@pytest.mark.slow
def test_million_random_points_round_trip(moon: GoldbergGrid) -> None:
    lat, lon = _random_latlon(1_000_000, seed=1)
    ids = moon.latlon_to_cell(lat, lon)
    assert ids.dtype == np.uint64 and ids.shape == (1_000_000,)
    clat, clon = moon.cell_to_latlon(ids)
    assert np.array_equal(moon.latlon_to_cell(clat, clon), ids)
    # every point lies within a cell's reach of its centre (hexagon circumradius ~4.5 m at most)
    p = sphere.latlon_to_xyz(lat, lon)
    c = sphere.latlon_to_xyz(clat, clon)
    dist = np.linalg.norm(p - c, axis=1) * MOON_R
    assert dist.max() < 6.0
    # distinct centres for distinct ids
    uniq, first = np.unique(ids, return_index=True)
    centres = np.round(c[first] * MOON_R * 1e3).astype(np.int64)  # millimetres
    assert len(np.unique(centres, axis=0)) == len(uniq)


def test_shapes_scalars_and_longitude_wrap(moon: GoldbergGrid) -> None:
    lat, lon = _random_latlon(10_000, seed=6)
    ids = moon.latlon_to_cell(lat, lon)
    assert np.array_equal(moon.latlon_to_cell(lat, lon + 360.0), ids)
    assert np.array_equal(moon.latlon_to_cell(lat, lon - 720.0), ids)
    one = moon.latlon_to_cell(float(lat[0]), float(lon[0]))
    assert isinstance(one, np.uint64) and one == ids[0]
    assert moon.latlon_to_cell(lat[:6].reshape(2, 3), lon[:6].reshape(2, 3)).shape == (2, 3)
    assert moon.latlon_to_cell(10.0, np.array([1.0, 2.0])).shape == (2,)
    xyz = sphere.latlon_to_xyz(lat[:5], lon[:5]) * MOON_R  # metres work too
    assert np.array_equal(moon.xyz_to_cell(xyz), ids[:5])
    assert moon.xyz_to_cell(xyz[0]) == ids[0]
    assert np.array_equal(moon.latlon_to_cell(lat, lon, workers=2), ids)
    for bad in [(np.nan, 0.0), (0.0, np.inf), (90.5, 0.0)]:
        with pytest.raises(ValueError):
            moon.latlon_to_cell(*bad)
    with pytest.raises(ValueError, match="zero"):
        moon.xyz_to_cell(np.zeros(3))


def test_fast_lookup_equals_exact_lookup(moon: GoldbergGrid, monkeypatch) -> None:
    """The metric shortcut must never change an answer: compare with the exact tier alone."""
    lat, lon = _random_latlon(200_000, seed=2)
    fast = moon.latlon_to_cell(lat, lon)
    monkeypatch.setattr(grid_module, "_METRIC_SAFETY", np.inf)
    exact = moon.latlon_to_cell(lat, lon)
    assert np.array_equal(fast, exact)


def test_points_map_to_the_nearest_centre(moon: GoldbergGrid) -> None:
    lat, lon = _random_latlon(50_000, seed=3)
    q = sphere.latlon_to_xyz(lat, lon)
    _assert_nearest_among_neighbours(moon, q, moon.xyz_to_cell(q))


def test_points_at_face_edges_and_pentagons(moon: GoldbergGrid) -> None:
    """Float64 care at lattice coordinates ~3e5: points within micrometres of the icosahedron's
    edges and corners still find the nearest centre, and centres there round-trip."""
    rng = np.random.default_rng(4)
    q = near_edges_and_corners(
        rng, per_edge=500, edge_noise=1e-12, per_corner=200, corner_noise=3e-6
    )
    ids = moon.xyz_to_cell(q)
    _assert_nearest_among_neighbours(moon, q, ids)
    assert np.array_equal(moon.xyz_to_cell(moon.cell_to_xyz(ids)), ids)
    assert np.array_equal(moon.xyz_to_cell(ICOSAHEDRON.vertices), moon.pentagons())


def _assert_symmetric(grid: GoldbergGrid, cells: np.ndarray) -> None:
    """Every cell has 6 distinct neighbours (5 for pentagons), each of which lists it back."""
    nb = grid.neighbors(cells)
    pent = grid.is_pentagon(cells)
    real = nb != NO_CELL
    assert (real.sum(axis=1) == np.where(pent, 5, 6)).all()
    srt = np.sort(nb, axis=1)
    assert (np.diff(srt, axis=1)[:, : 5 - 1] > 0).all()  # distinct among the real ones
    assert not (nb == cells[:, None]).any()
    back = grid.neighbors(nb[real])
    owner = np.repeat(cells, real.sum(axis=1))
    assert (back == owner[:, None]).any(axis=1).all()


def test_neighbours_symmetric(moon: GoldbergGrid) -> None:
    lat, lon = _random_latlon(5_000, seed=5)
    t = np.linspace(0, 1, 200)[:, None]
    v = ICOSAHEDRON.vertices
    edge = np.concatenate([v[a] * (1 - t) + v[b] * t for a, b in [(0, 1), (1, 6), (6, 11)]])
    cells = np.unique(
        np.concatenate(
            [
                moon.latlon_to_cell(lat, lon),
                moon.disk(moon.pentagons()[3], 3),
                moon.disk(moon.pentagons()[11], 3),
                moon.xyz_to_cell(edge),
            ]
        )
    )
    _assert_symmetric(moon, cells)


def test_cells_are_equal_in_area(moon: GoldbergGrid) -> None:
    from sim.grid.stats import measure, sample_cells

    s = measure(moon, sample_cells(moon, random=5_000))
    assert s.hex_area_ratio <= 1.2
    assert s.hex_area_mean_m2 == pytest.approx(moon.mean_area_m2, rel=0.01)
    assert 3.9 < s.mean_side_min_m <= s.mean_side_max_m < 4.1


def test_rings(moon: GoldbergGrid) -> None:
    cell = moon.latlon_to_cell(10.0, 20.0)
    for k in range(5):
        assert len(moon.ring(cell, k)) == (1 if k == 0 else 6 * k)
        assert len(moon.disk(cell, k)) == 1 + 3 * k * (k + 1)
    ring1 = moon.ring(cell, 1)
    assert set(ring1.tolist()) == set(moon.neighbors(cell).tolist())
    # counter-clockwise from east
    frame = local_frame(moon, cell)
    x, y = frame.xyz_to_local(moon.cell_to_xyz(ring1))
    az = np.mod(np.arctan2(y, x), 2 * np.pi)
    assert (np.diff(az) > 0).all()
    # around a pentagon: 5 neighbours, then 10 at distance 2
    assert len(moon.ring(moon.pentagons()[0], 1)) == 5
    assert len(moon.ring(moon.pentagons()[0], 2)) == 10


def test_ids_are_stable(moon: GoldbergGrid) -> None:
    """Pinned ids: they name map NFTs on chain, so these values must never change."""
    assert int(moon.latlon_to_cell(0.0, 0.0)) == 1099511680677
    assert int(moon.latlon_to_cell(-89.9999, 0.0)) == 2304607095125
    assert int(moon.latlon_to_cell(89.9999, 0.0)) == 327670239914
    assert int(moon.latlon_to_cell(26.0, -3.6)) == 887335706572
    assert moon.pentagons().tolist()[:3] == [0, 274877906944, 549755813888]
    lat, lon = moon.cell_to_latlon(np.uint64(887335706572))
    assert (float(lat), float(lon)) == pytest.approx((26.000023186503, -3.599958121662), abs=1e-11)


def test_ids_identical_in_a_fresh_process(moon: GoldbergGrid) -> None:
    code = (
        "import numpy as np; from sim.grid import GoldbergGrid;"
        "g = GoldbergGrid.for_cell_size(1737400.0, 4.0);"
        "r = np.random.default_rng(9); lat = r.uniform(-90, 90, 1000); lon = r.uniform(-180, 180, 1000);"
        "print(','.join(str(int(v)) for v in g.latlon_to_cell(lat, lon)))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    rng = np.random.default_rng(9)
    lat, lon = rng.uniform(-90, 90, 1000), rng.uniform(-180, 180, 1000)
    here = ",".join(str(int(v)) for v in moon.latlon_to_cell(lat, lon))
    assert out.stdout.strip() == here


@pytest.mark.parametrize("m, n", [(400_000, 123_457), (250_000, 250_000)])
def test_huge_chiral_and_class_ii_grids(m: int, n: int) -> None:
    grid = GoldbergGrid(m, n, MOON_R)
    lat, lon = _random_latlon(20_000, seed=m)
    ids = grid.latlon_to_cell(lat, lon)
    q = sphere.latlon_to_xyz(lat, lon)
    _assert_nearest_among_neighbours(grid, q, ids)
    assert np.array_equal(grid.xyz_to_cell(grid.cell_to_xyz(ids)), ids)
    edge_pts = []
    for f in ICOSAHEDRON.faces[:6]:
        a, b = ICOSAHEDRON.vertices[f[0]], ICOSAHEDRON.vertices[f[1]]
        t = np.linspace(0, 1, 300)[:, None]
        edge_pts.append(a * (1 - t) + b * t)
    e = np.concatenate(edge_pts)
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    eid = grid.xyz_to_cell(e)
    _assert_nearest_among_neighbours(grid, e, eid)
    nb = grid.neighbors(eid)
    assert all(
        (grid.neighbors(row[row != NO_CELL]) == c).any(axis=1).all()
        for c, row in zip(eid, nb, strict=True)
    )

"""Snyder's equal-area icosahedral projection and the icosahedron it rests on."""

from __future__ import annotations

import numpy as np
import pytest

from sim.grid import projection as pj
from sim.grid.icosahedron import ICOSAHEDRON

SQRT3 = np.sqrt(3.0)


def _face_points(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    a, b = rng.random(n), rng.random(n)
    flip = a + b > 1
    a[flip], b[flip] = 1 - a[flip], 1 - b[flip]
    return a + b / 2, b * SQRT3 / 2


def test_icosahedron_orientation_and_faces() -> None:
    v = ICOSAHEDRON.vertices
    assert np.allclose(np.linalg.norm(v, axis=1), 1.0)
    # face centres at both poles, vertex N on the prime meridian
    assert np.isclose(ICOSAHEDRON.centres[:, 2].max(), 1.0)
    assert np.isclose(ICOSAHEDRON.centres[:, 2].min(), -1.0)
    assert abs(v[0, 1]) < 1e-15 and v[0, 0] > 0
    # 30 edges of equal length, each shared by two faces listed in opposite directions
    edges = {}
    for f, face in enumerate(ICOSAHEDRON.faces):
        for k in range(3):
            edges.setdefault(frozenset((face[k], face[(k + 1) % 3])), []).append(f)
    assert len(edges) == 30 and all(len(fs) == 2 for fs in edges.values())
    lengths = [np.linalg.norm(v[a] - v[b]) for a, b in map(tuple, edges)]
    assert np.ptp(lengths) < 1e-12


def test_round_trip_sphere_plane_sphere() -> None:
    rng = np.random.default_rng(0)
    q = rng.normal(size=(200_000, 3))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    face, ux, uy = pj.sphere_to_face(q)
    assert np.array_equal(face, np.argmax(q @ ICOSAHEDRON.centres.T, axis=1))
    b = uy / (SQRT3 / 2)
    a = ux - b / 2
    assert min(a.min(), b.min(), (1 - a - b).min()) > -1e-12  # on the face
    assert np.abs(pj.face_to_sphere(face, ux, uy) - q).max() < 5e-15


def test_face_corners_go_to_icosahedron_vertices() -> None:
    faces = np.arange(20)
    for k, (x, y) in enumerate([(0.0, 0.0), (1.0, 0.0), (0.5, SQRT3 / 2)]):
        p = pj.face_to_sphere(faces, np.full(20, x), np.full(20, y))
        assert np.abs(p - ICOSAHEDRON.vertices[ICOSAHEDRON.faces[:, k]]).max() < 1e-15


def test_equal_area() -> None:
    """Uniform points on the sphere land uniformly on the planar face (chi-square), and the
    pulled-back metric has the same determinant everywhere."""
    rng = np.random.default_rng(1)
    q = rng.normal(size=(400_000, 3))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    face, ux, uy = pj.sphere_to_face(q)
    on = face == 7
    counts, _, _ = np.histogram2d(ux[on], uy[on], bins=12, range=[[0, 1], [0, SQRT3 / 2]])
    # keep bins fully inside the triangle
    cx = (np.arange(12) + 0.5) / 12
    cy = (np.arange(12) + 0.5) / 12 * SQRT3 / 2
    gx, gy = np.meshgrid(cx, cy, indexing="ij")
    inside = (gy < SQRT3 * gx - 0.08) & (gy < SQRT3 * (1 - gx) - 0.08) & (gy > 0.04)
    c = counts[inside]
    chi2 = ((c - c.mean()) ** 2 / c.mean()).sum()
    assert chi2 < 2 * len(c)  # ~len(c) expected for uniform counts
    ux, uy = _face_points(50_000, 2)
    p = pj.face_to_sphere(np.zeros(50_000, dtype=np.int64), ux, uy)
    m = pj.local_to_plane_metric(*pj.to_local(np.zeros(50_000, dtype=np.int64), *p.T))
    det = m[5] * m[7] - m[6] ** 2
    assert np.abs(det - 1.0).max() < 1e-9  # planar units were chosen with the sphere's area


@pytest.mark.parametrize("h", [1e-2, 1e-4, 1e-6])
def test_metric_error_bound(h: float) -> None:
    """The bound the fast lookup relies on: relative error of the metric for a step h at planar
    distance rho from the face centre stays below 0.4 h / rho (used with a 2.5x margin)."""
    n = 100_000
    ux, uy = _face_points(n, 3)
    rng = np.random.default_rng(4)
    ang = rng.random(n) * 2 * np.pi
    vx, vy = h * np.cos(ang), h * np.sin(ang)
    zero = np.zeros(n, dtype=np.int64)
    p = pj.face_to_sphere(zero, ux, uy)
    _, _, sector, xp, yp, m11, m12, m22 = pj.local_to_plane_metric(*pj.to_local(zero, *p.T))
    cs, sn = pj.SECTOR_COS[sector], pj.SECTOR_SIN[sector]
    dx = (vx * cs + vy * sn) * pj.EDGE_PLANAR
    dy = (vy * cs - vx * sn) * pj.EDGE_PLANAR
    approx = m11 * dx * dx + 2 * m12 * dx * dy + m22 * dy * dy
    true = ((pj.face_to_sphere(zero, ux + vx, uy + vy) - p) ** 2).sum(axis=1)
    rho = np.hypot(xp, yp)
    step = h * pj.EDGE_PLANAR
    # the bound holds where the step stays in the point's sector (as the lookup requires)
    same = (np.sqrt(3) / 2 * xp - np.abs(yp) / 2) > step
    rel = np.abs(approx / true - 1.0)
    assert same.mean() > 0.5
    assert (rel[same] * rho[same] / step).max() < 0.4 * 1.05


def test_find_face_agrees_with_nearest_centre() -> None:
    rng = np.random.default_rng(5)
    q = rng.normal(size=(300_000, 3))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    truth = np.argmax(q @ ICOSAHEDRON.centres.T, axis=1)
    got = pj.find_face(*q.T)
    # they may differ only for points on a face boundary (to rounding)
    diff = got != truth
    dots = q @ ICOSAHEDRON.centres.T
    gap = dots[np.arange(len(q)), truth] - dots[np.arange(len(q)), got]
    assert (gap[diff] < 1e-15).all()
    assert diff.mean() < 1e-4

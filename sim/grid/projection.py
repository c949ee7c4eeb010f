"""Snyder's equal-area projection between an icosahedron face and its spherical triangle.

Why: cell centres are the images of a regular triangular lattice laid on the flat faces. With the
plain gnomonic (central) projection, cells near the face corners come out about twice as large as
cells at the face centres; with an equal-area projection every lattice triangle keeps its area, so
hexagons are equal in area up to the small effect of the projection's shear on the Voronoi cells.

Construction (J. P. Snyder, "An equal-area map projection for polyhedral globes", Cartographica
29(1), 1992), derived here for the icosahedron: each face splits into six right triangles
(face centre P, edge midpoint M, vertex V; angles 60, 90 and 36 degrees on the sphere, 60, 90 and
30 in the plane). A point at azimuth Az from PM and distance z from P goes to the plane at the
azimuth Az' that cuts the planar triangle in the same area fraction as the great circle from P at
Az cuts the spherical one, and at the radius that keeps the area of every sector from P:

    area of spherical triangle P, M, D(Az) = Az - asin(cos(PM) sin Az)          (right angle at M)
    tan Az' = 2 area / g^2,  g = planar |PM| (chosen so the planar face has the sphere's area)
    rho^2 / rho_D^2 = (1 - cos z) / (1 - cos z_D),  tan z_D = tan(PM) / cos Az.

The inverse has a closed form, tan Az = sin A / (cos A - cos PM), and with rho_D = g / cos Az' the
radius becomes 1 - cos z = (x' / g)^2 (1 - cos z_D), x' the planar distance along PM. Neither
direction computes 1 - cos(small) by subtraction, so both stay exact to float64 precision on grids
of 10^12 cells.

Conventions. Planar face coordinates `u` are Cartesian with the face corners at (0, 0), (1, 0) and
(1/2, sqrt(3)/2): corner k of `ICOSAHEDRON.faces[f]` is at the k-th of those points. Each face has
a tangent frame at its centre (P, X, Y) with X and Y along the planar u axes; "local" sphere
coordinates of a unit vector q are (k, tx, ty) with k = 1 - q.P, tx = q.X, ty = q.Y. The hot paths
work on separate x, y, z arrays (no (N, 3) gathers), which is what makes them fast in numpy.
"""

from __future__ import annotations

import numpy as np

from sim.grid.icosahedron import ICOSAHEDRON

SQRT3 = np.sqrt(3.0)
#: planar distance from a face centre to an edge midpoint (unit sphere, planar face area = 4 pi / 20)
G = np.sqrt(np.pi / (15.0 * SQRT3))
G2 = G * G
#: planar edge length in those units; planar = (u - centroid) * EDGE_PLANAR
EDGE_PLANAR = 2.0 * SQRT3 * G
CX, CY = 0.5, SQRT3 / 6.0  # face centroid in u
#: directions (angles in the face frame) from the centroid to the midpoints of edges
#: 0 (corners 0-1), 1 (corners 1-2) and 2 (corners 2-0)
SECTOR_ANGLE = np.radians([-90.0, 30.0, 150.0])
SECTOR_COS = np.cos(SECTOR_ANGLE)
SECTOR_SIN = np.sin(SECTOR_ANGLE)


def _frames() -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    ico = ICOSAHEDRON
    p = ico.centres
    verts = ico.vertices[ico.faces]
    mid0 = verts[:, 0] + verts[:, 1]  # midpoint of edge 0, unnormalised
    mid0 /= np.linalg.norm(mid0, axis=1, keepdims=True)
    cos_pm = float(np.einsum("fj,fj->f", p, mid0).mean())
    t = mid0 - np.einsum("fj,fj->f", mid0, p)[:, None] * p
    y = -t / np.linalg.norm(t, axis=1, keepdims=True)  # edge 0 midpoint is at -Y (angle -90)
    x = np.cross(y, p)
    return p, x, y, cos_pm


FRAME_P, FRAME_X, FRAME_Y, COS_PM = _frames()
TAN_PM2 = (1.0 - COS_PM**2) / COS_PM**2
# the frames as 1-D tables, gathered per point
_PX, _PY, _PZ = FRAME_P.T.copy()
_XX, _XY, _XZ = FRAME_X.T.copy()
_YX, _YY, _YZ = FRAME_Y.T.copy()


def _sector(dx: np.ndarray, dy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest of the three edge-midpoint directions: (sector, along, across) components."""
    p0 = -dy
    p1 = SECTOR_COS[1] * dx + SECTOR_SIN[1] * dy
    p2 = SECTOR_COS[2] * dx + SECTOR_SIN[2] * dy
    s12 = p2 > p1
    best12 = np.where(s12, p2, p1)
    s0 = p0 >= best12
    sector = np.where(s0, 0, np.where(s12, 2, 1))
    along = np.where(s0, p0, best12)
    across = dy * SECTOR_COS[sector] - dx * SECTOR_SIN[sector]
    return sector, along, across


def plane_to_local(ux: np.ndarray, uy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Planar face coordinates -> local sphere coordinates (k = 1 - cos z, tx, ty).

    Points may lie a little outside the face (the formulas of the nearest sector extend)."""
    dx = (ux - CX) * EDGE_PLANAR
    dy = (uy - CY) * EDGE_PLANAR
    sector, xp, yp = _sector(dx, dy)
    ay = np.abs(yp)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(xp > 0.0, ay / xp, 0.0)  # tan Az'
    # A = (g^2 / 2) tan Az'; (cos A - c, sin A) is along (cos Az, sin Az). With t = tan(A / 2)
    # that direction is ((1 - c) - (1 + c) t^2, 2 t): one tan instead of a sin and a cos.
    t = np.tan((0.25 * G2) * ratio)
    ca = (1.0 - COS_PM) - (1.0 + COS_PM) * (t * t)
    sa = 2.0 * t
    inv = 1.0 / np.sqrt(ca * ca + sa * sa)
    cos_az = ca * inv
    sin_az = np.copysign(sa * inv, yp)
    cos_zd = cos_az / np.sqrt(cos_az * cos_az + TAN_PM2)
    xg = xp / G
    k = xg * xg * (1.0 - cos_zd)
    sin_z = np.sqrt(k * (2.0 - k))
    cs, sn = SECTOR_COS[sector], SECTOR_SIN[sector]
    tx = sin_z * (cs * cos_az - sn * sin_az)
    ty = sin_z * (sn * cos_az + cs * sin_az)
    return k, tx, ty


def local_to_plane(cz: np.ndarray, tx: np.ndarray, ty: np.ndarray) -> tuple[np.ndarray, ...]:
    """Local sphere coordinates (cos z, tx, ty) -> planar face coordinates (ux, uy)."""
    return _inverse(cz, tx, ty)[:2]


def local_to_plane_metric(cz: np.ndarray, tx: np.ndarray, ty: np.ndarray) -> tuple[np.ndarray, ...]:
    """Like local_to_plane, and also the sphere's metric pulled back to the plane at the point.

    Returns (ux, uy, sector, xp, yp, m11, m12, m22): the point's sector, its planar coordinates
    along and across the sector's midpoint direction (planar units), and the quadratic form
    ds^2 = m11 dxp^2 + 2 m12 dxp dyp + m22 dyp^2 of squared distance on the unit sphere for a small
    planar step (dxp, dyp). It is exact to first order; for a step of length h from a point at
    planar distance rho from the face centre, within one sector, the relative error is below
    0.4 h / rho (measured on random points, tests/grid). Differentiating the formulas above:

        dAz = alpha d(tan Az'),  alpha = (g^2 / 2) (1 - c cos A) / (1 - 2 c cos A + c^2)
        d(1 - cos z) = 2 K / x' dx' + K h'(Az) / h(Az) dAz,  h = 1 - cos z_D
        ds^2 = dz^2 + sin^2 z dAz^2,  dz = d(1 - cos z) / sin z.
    """
    ux, uy, sector, xp, yp, cos_az, sin_az, cos_a, k, s_zd = _inverse(cz, tx, ty)
    r2 = 1.0 + COS_PM * COS_PM - 2.0 * COS_PM * cos_a
    alpha = (0.5 * G2) * (1.0 - COS_PM * cos_a) / r2
    yu = np.abs(yp)
    inv_x = 1.0 / xp
    a2 = alpha * inv_x
    a1 = -a2 * yu * inv_x
    h = 1.0 - cos_az / s_zd
    h_prime = sin_az * TAN_PM2 / (s_zd * s_zd * s_zd)
    gamma = k * h_prime / h
    sin_z2 = k * (2.0 - k)
    inv_sz = 1.0 / np.sqrt(sin_z2)
    b1 = (2.0 * k * inv_x + gamma * a1) * inv_sz
    b2 = gamma * a2 * inv_sz
    m11 = b1 * b1 + sin_z2 * a1 * a1
    m12 = b1 * b2 + sin_z2 * a1 * a2
    m12 = np.where(yp < 0.0, -m12, m12)
    m22 = b2 * b2 + sin_z2 * a2 * a2
    return ux, uy, sector, xp, yp, m11, m12, m22


def _inverse(cz: np.ndarray, tx: np.ndarray, ty: np.ndarray) -> tuple[np.ndarray, ...]:
    sector, x, y = _sector(tx, ty)
    ay = np.abs(y)
    sz2 = x * x + ay * ay
    sz = np.sqrt(sz2)
    with np.errstate(invalid="ignore", divide="ignore"):
        inv = np.where(sz > 0.0, 1.0 / sz, 0.0)
    cos_az = np.where(sz > 0.0, x * inv, 1.0)
    sin_az = ay * inv
    sin_d = COS_PM * sin_az
    cos_d = np.sqrt(1.0 - sin_d * sin_d)
    # A = Az - asin(c sin Az), as one atan2 of sin A and cos A
    cos_a = cos_az * cos_d + sin_d * sin_az
    area = np.arctan2(sin_az * (cos_d - COS_PM * cos_az), cos_a)
    ratio = area * (2.0 / G2)  # tan Az'
    s_zd = np.sqrt(cos_az * cos_az + TAN_PM2)
    cos_zd = cos_az / s_zd
    k = sz2 / (1.0 + cz)
    xp = G * np.sqrt(k / (1.0 - cos_zd))
    yp = np.copysign(xp * ratio, y)
    cs, sn = SECTOR_COS[sector], SECTOR_SIN[sector]
    ux = CX + (xp * cs - yp * sn) * (1.0 / EDGE_PLANAR)
    uy = CY + (xp * sn + yp * cs) * (1.0 / EDGE_PLANAR)
    return ux, uy, sector, xp, yp, cos_az, sin_az, cos_a, k, s_zd


def to_local(face: np.ndarray, x, y, z) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit vectors (separate component arrays) -> (cos z, tx, ty) in the frame of `face`."""
    cz = x * _PX[face] + y * _PY[face] + z * _PZ[face]
    tx = x * _XX[face] + y * _XY[face] + z * _XZ[face]
    ty = x * _YX[face] + y * _YY[face] + z * _YZ[face]
    return cz, tx, ty


def from_local(face: np.ndarray, k, tx, ty) -> np.ndarray:
    """Local sphere coordinates (1 - cos z, tx, ty) of `face` -> unit vectors (N, 3)."""
    cz = 1.0 - k
    return cz[:, None] * FRAME_P[face] + tx[:, None] * FRAME_X[face] + ty[:, None] * FRAME_Y[face]


# -- finding the face ------------------------------------------------------------------------------
def _face_finder() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """In a frame with vertex N on +z, the sphere splits into ten 36-degree longitude wedges, each
    crossed from north to south by four faces and three edges. Tables: the rotation into that
    frame, the (10, 3, 3) edge-plane normals (positive on the northern side), and (10, 4) faces."""
    ico = ICOSAHEDRON
    up = ico.vertices[0]
    u0 = ico.vertices[1]
    east = np.cross(up, u0)
    east /= np.linalg.norm(east)
    north0 = np.cross(east, up)  # direction of U0 seen from N, as the +x axis
    rot = np.stack([north0, east, up])  # rows: new x, y, z
    normals = np.zeros((10, 3, 3))
    faces = np.zeros((10, 4), dtype=np.int64)
    for j in range(10):
        lon = np.radians(36.0 * j + 18.0)
        lats = np.radians(np.linspace(89.9, -89.9, 20001))
        pts = np.stack([np.cos(lats) * np.cos(lon), np.cos(lats) * np.sin(lon), np.sin(lats)], 1)
        pts = pts @ rot  # back to the public frame
        seq = np.argmax(pts @ ico.centres.T, axis=1)
        order = [int(seq[0])]
        for f in seq[1:]:
            if f != order[-1]:
                order.append(int(f))
        if len(order) != 4:
            raise AssertionError("a wedge should meet four faces")
        faces[j] = order
        for b in range(3):
            f1, f2 = order[b], order[b + 1]
            shared = [v for v in ico.faces[f1] if v in ico.faces[f2]]
            nrm = np.cross(ico.vertices[shared[0]], ico.vertices[shared[1]])
            if np.dot(nrm, ico.centres[f1]) < 0:
                nrm = -nrm
            normals[j, b] = nrm / np.linalg.norm(nrm)
    return rot, normals, faces


_ROT, _NORMALS, _WEDGE_FACES = _face_finder()
_NX = [_NORMALS[:, b, 0].copy() for b in range(3)]
_NY = [_NORMALS[:, b, 1].copy() for b in range(3)]
_NZ = [_NORMALS[:, b, 2].copy() for b in range(3)]
_WEDGE_FACES_FLAT = _WEDGE_FACES.ravel()


def find_face(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    """The face (spherical triangle) holding each unit vector, from a longitude wedge and three
    plane tests instead of twenty dot products."""
    r = _ROT
    xr = r[0, 0] * x + r[0, 1] * y + r[0, 2] * z
    yr = r[1, 0] * x + r[1, 1] * y + r[1, 2] * z
    wedge = (np.arctan2(yr, xr) * (5.0 / np.pi)).astype(np.int64)  # truncates toward zero
    wedge = np.where(yr < 0.0, wedge + 9, wedge) % 10
    below = np.zeros(x.shape, dtype=np.int64)
    for b in range(3):
        side = x * _NX[b][wedge] + y * _NY[b][wedge] + z * _NZ[b][wedge]
        below += side < 0.0
    return _WEDGE_FACES_FLAT[wedge * 4 + below]


# -- (N, 3) conveniences ---------------------------------------------------------------------------
def face_to_sphere(face: np.ndarray, ux: np.ndarray, uy: np.ndarray) -> np.ndarray:
    """Planar face coordinates -> unit vectors (N, 3)."""
    k, tx, ty = plane_to_local(np.asarray(ux, dtype=np.float64), np.asarray(uy, dtype=np.float64))
    return from_local(np.asarray(face), k, tx, ty)


def sphere_to_face(xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit vectors (N, 3) -> (face, ux, uy)."""
    x, y, z = np.asarray(xyz, dtype=np.float64).T
    face = find_face(x, y, z)
    ux, uy = local_to_plane(*to_local(face, x, y, z))
    return face, ux, uy

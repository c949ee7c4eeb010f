"""GoldbergGrid: cells of the Goldberg polyhedron GP(m, n) on a sphere, addressed by stable ids.

A cell is the set of surface points nearer to its centre than to any other centre (the spherical
Voronoi region of a vertex of the geodesic polyhedron that GP(m, n) is dual to). Centres are the
points of the triangular lattice of GP(m, n) on the icosahedron's faces, carried to the sphere by
Snyder's equal-area projection (projection.py), which keeps hexagon areas within a few per cent of
each other at every size.

Nothing is enumerated: a point's cell is found in O(1) from geometry. The face holding the point
is the one with the nearest centre; the inverse projection gives its planar position; the lattice
triangle around it gives three candidate centres, and the nearest of those is the cell (see
_locate for the three ways of deciding which is nearest, cheapest first). This is the true
nearest centre because the projected lattice triangles stay acute (angles within about
60 +- 17 degrees), so every Voronoi cell lies in the star of lattice triangles around its centre;
the tests check it against brute force and against the convex hull of the centres.

Cell ids: see ids.py (bit layout) and icosahedron.py (which diamond owns which edge and corner).
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from sim.grid.icosahedron import FACE_CORNERS, ICOSAHEDRON, OMEGA_POWERS, VERTEX_N, VERTEX_S
from sim.grid.ids import MAX_COORD_BITS, TILE_N, TILE_S, IdLayout
from sim.grid.lattice import FaceLattice, mul, rotate
from sim.grid.projection import (
    EDGE_PLANAR,
    SECTOR_ANGLE,
    G,
    face_to_sphere,
    find_face,
    local_to_plane_metric,
    plane_to_local,
    sphere_to_face,
    to_local,
)
from sim.grid.sphere import (
    GridError,
    cross,
    enu_axes,
    latlon_to_xyz_parts,
    xyz_to_latlon,
)

__all__ = ["NO_CELL", "GoldbergGrid", "GridError", "enu_axes", "nominal_edge", "xyz_to_latlon"]

#: padding in (N, 6) neighbour arrays for the missing sixth neighbour of a pentagon
NO_CELL = np.uint64(2**64 - 1)
_CHUNK = 1 << 15  # points per vectorised batch: large enough for numpy, small enough for cache
_OA = np.array([p[0] for p in OMEGA_POWERS], dtype=np.int64)
_OB = np.array([p[1] for p in OMEGA_POWERS], dtype=np.int64)
SQRT3_2 = math.sqrt(3.0) / 2.0
_FACE_TURN_F = ICOSAHEDRON.face_turn.astype(np.float64)
_FACE_TILE_F = (1 + ICOSAHEDRON.face_diamond).astype(np.float64)
#: the metric's measured relative error is below 0.4 h / rho; trust it with 2.5 times that
_METRIC_SAFETY = 1.0


def _chunked(size: int, run, workers: int) -> None:
    """Call run(start) for each chunk of a batch, on `workers` threads."""
    starts = range(0, size, _CHUNK)
    if workers <= 1 or len(starts) < 2:
        for s in starts:
            run(s)
        return
    with ThreadPoolExecutor(max_workers=workers) as pool:
        list(pool.map(run, starts))


@dataclass(frozen=True)
class GoldbergGrid:
    """GP(m, n) on a sphere of `radius_m` metres. Class I: n = 0; II: m = n; III: otherwise.

    Immutable (equal and hashable by m, n and radius); the tables built at construction are
    small (the 12 pentagons and their neighbours), so grids are cheap to create."""

    m: int
    n: int
    radius_m: float
    _lat: FaceLattice = field(init=False, repr=False, compare=False)
    _ids: IdLayout = field(init=False, repr=False, compare=False)

    def _set(self, **values) -> None:
        for name, value in values.items():
            object.__setattr__(self, name, value)

    def __post_init__(self) -> None:
        if not (isinstance(self.m, int | np.integer) and isinstance(self.n, int | np.integer)):
            raise GridError(f"m and n must be integers, got {self.m!r}, {self.n!r}")
        self._set(m=int(self.m), n=int(self.n))
        if self.m < 1 or self.n < 0:
            raise GridError(f"GP(m, n) needs m >= 1 and n >= 0, got ({self.m}, {self.n})")
        if (self.m + 2 * self.n).bit_length() > MAX_COORD_BITS:
            raise GridError(f"GP({self.m}, {self.n}) is too fine: m + 2n must be < 2^28")
        if not (math.isfinite(self.radius_m) and self.radius_m > 0):
            raise GridError(f"radius must be a positive number of metres, got {self.radius_m!r}")
        self._set(
            radius_m=float(self.radius_m),
            _lat=FaceLattice(self.m, self.n),
            _ids=IdLayout(self.m, self.n),
        )
        # one lattice step in planar face units, widened so rounding never lets a candidate
        # that touches an edge take the fast path
        one_step = (1.0 + 1e-9) / math.hypot(self.m + 0.5 * self.n, SQRT3_2 * self.n)
        self._set(_one_step=one_step, _step_planar=one_step * EDGE_PLANAR)
        # the lattice steps 1 and omega in the planar frame of each sector (along, across)
        w = complex(self.m + 0.5 * self.n, SQRT3_2 * self.n)
        turn = np.exp(-1j * SECTOR_ANGLE)  # into each sector's frame
        step1 = EDGE_PLANAR / w * turn
        step2 = EDGE_PLANAR * complex(0.5, SQRT3_2) / w * turn
        self._set(
            _step1=(step1.real.copy(), step1.imag.copy()),
            _step2=(step2.real.copy(), step2.imag.copy()),
        )
        self._build_vertex_tables()

    # -- sizes -----------------------------------------------------------------------------------
    @property
    def T(self) -> int:
        """Triangulation number m^2 + mn + n^2."""
        return self.m * self.m + self.m * self.n + self.n * self.n

    @property
    def cell_count(self) -> int:
        """10 T + 2: 12 pentagons and 10 (T - 1) hexagons."""
        return 10 * self.T + 2

    @property
    def hexagon_count(self) -> int:
        return 10 * (self.T - 1)

    @property
    def grid_class(self) -> str:
        return "I" if self.n == 0 else ("II" if self.m == self.n else "III")

    @property
    def id_bits(self) -> int:
        """Width k of each lattice field of an id (see ids.py)."""
        return self._ids.bits

    @property
    def mean_area_m2(self) -> float:
        return 4.0 * math.pi * self.radius_m**2 / self.cell_count

    @property
    def nominal_edge_m(self) -> float:
        """Edge of the regular hexagon whose area is the mean cell area."""
        return nominal_edge(self.radius_m, self.T)

    @classmethod
    def for_cell_size(
        cls, radius_m: float, edge_m: float, pole_centred: bool = False
    ) -> GoldbergGrid:
        """The class I grid GP(m, 0) whose nominal hexagon edge is nearest to `edge_m`.

        Class I is chosen because its lattice runs along the icosahedron's edges (mirror
        symmetric, no chirality); the edge is within 1/(2m) relative of the wanted size.
        With `pole_centred`, m is the nearest multiple of 3 instead (once the grid has at least
        3 steps per face edge): the face centres, and so both poles, are then cell centres, so
        each pole is the middle of one hexagon rather than a corner where three meet, at the
        cost of a slightly wider spread of areas (max/min 1.035 instead of 1.014 or 1.023)."""
        if not (math.isfinite(radius_m) and radius_m > 0):
            raise GridError(f"radius must be a positive number of metres, got {radius_m!r}")
        if not (math.isfinite(edge_m) and edge_m > 0):
            raise GridError(f"edge must be a positive number of metres, got {edge_m!r}")
        # mean area = 4 pi R^2 / (10 m^2 + 2) = (3 sqrt 3 / 2) edge^2
        target = 4.0 * math.pi * radius_m**2 / (1.5 * math.sqrt(3.0) * edge_m**2)
        m_real = math.sqrt(max(target - 2.0, 1.0) / 10.0)
        step = 3 if pole_centred and m_real >= 3 else 1
        lo = max(step, math.floor(m_real / step) * step)
        best = min((lo, lo + step), key=lambda m: abs(nominal_edge(radius_m, m * m) - edge_m))
        if best.bit_length() > MAX_COORD_BITS:
            raise GridError(f"a {edge_m} m edge on a {radius_m} m sphere needs too fine a grid")
        return cls(best, 0, radius_m)

    # -- ids <-> lattice points ------------------------------------------------------------------
    def _build_vertex_tables(self) -> None:
        """Ids of the 12 pentagons and, for each, its 5 neighbours counter-clockwise."""
        ico = ICOSAHEDRON
        lat = self._lat
        m, n = self.m, self.n
        tiles = np.zeros(12, dtype=np.int64)
        ii = np.zeros(12, dtype=np.int64)
        tiles[VERTEX_S] = TILE_S
        for d in range(10):
            tiles[ico.diamonds[d, 0]] = 1 + d
            ii[ico.diamonds[d, 0]] = n
        self._set(_vertex_ids=self._ids.encode(tiles, ii, np.zeros(12, dtype=np.int64)))
        # a face and corner for every vertex, and its point in that face's frame
        rep_face = np.zeros(12, dtype=np.int64)
        rep_corner = np.zeros(12, dtype=np.int64)
        for f in range(19, -1, -1):
            for c in range(3):
                rep_face[ico.faces[f, c]] = f
                rep_corner[ico.faces[f, c]] = c
        self._set(_vertex_face=rep_face)
        ca = np.array([FACE_CORNERS[c][0] for c in rep_corner])
        cb = np.array([FACE_CORNERS[c][1] for c in rep_corner])
        va, vb = mul(ca, cb, m, n)
        self._set(_vertex_a=va, _vertex_b=vb)

        nb_face = np.zeros((12, 5), dtype=np.int64)
        nb_a = np.zeros((12, 5), dtype=np.int64)
        nb_b = np.zeros((12, 5), dtype=np.int64)
        for v in range(12):
            g, c = int(rep_face[v]), int(rep_corner[v])
            for slot in range(5):
                pc = mul(*FACE_CORNERS[c], m, n)
                nxt = mul(*FACE_CORNERS[(c + 1) % 3], m, n)
                d = (nxt[0] - pc[0], nxt[1] - pc[1])
                dbar = (d[0] + d[1], -d[1])
                # the lattice direction in the half-open sector [d, d + 60 degrees)
                k = next(
                    k for k in range(6) if (x := mul(*OMEGA_POWERS[k], *dbar))[0] > 0 and x[1] >= 0
                )
                ta, tb = pc[0] + OMEGA_POWERS[k][0], pc[1] + OMEGA_POWERS[k][1]
                if not lat.inside(np.int64(ta), np.int64(tb)):
                    raise AssertionError("pentagon neighbour off its face")
                nb_face[v, slot], nb_a[v, slot], nb_b[v, slot] = g, ta, tb
                # next face counter-clockwise around v: across the edge from corner c-1 to c
                g2 = int(ico.adj_face[g, (c + 2) % 3])
                c = int(np.nonzero(ico.faces[g2] == ico.faces[g, c])[0][0])
                g = g2
        flat = (nb_face.ravel(), nb_a.ravel(), nb_b.ravel())
        self._set(
            _pent_nb_ids=self._canonical(*flat).reshape(12, 5),
            _pent_nb_xyz=self._point_xyz(*flat).reshape(12, 5, 3),
        )

    def _canonical(self, face: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Ids of lattice points given on a closed face (any of the faces that hold them)."""
        lat = self._lat
        ico = ICOSAHEDRON
        e0, e1, e2 = lat.bary(a, b)
        # points on edge 1 (corners 1-2) belong to the diamond on the other side
        move = (e1 == 0) & (e0 != 0) & (e2 != 0)
        if move.any():
            face = face.copy()
            a = a.copy()
            b = b.copy()
            face[move], a[move], b[move] = lat.cross(face[move], 1, a[move], b[move])
        da, db = rotate(a, b, ico.face_turn[face])
        tile = 1 + ico.face_diamond[face]
        ids = self._ids.encode(tile, da + db + self.n, db)
        corner = np.full(face.shape, -1, dtype=np.int64)
        corner[(e0 == 0) & (e2 == 0)] = 0
        corner[(e0 == 0) & (e1 == 0)] = 1
        corner[(e1 == 0) & (e2 == 0)] = 2
        at_vertex = corner >= 0
        if at_vertex.any():
            verts = ico.faces[face[at_vertex], corner[at_vertex]]
            ids[at_vertex] = self._vertex_ids[verts]
        return ids

    def _fields(self, ids: np.ndarray):
        """Split ids into their fields and say which ids name a cell of this grid."""
        tile, i, j = self._ids.decode(ids)
        pole = (tile == TILE_N) | (tile == TILE_S)
        da = i - self.n - j
        db = j
        x, y = mul(da, db, self._lat.wbar[0], self._lat.wbar[1])
        s = x + y
        T = self.T
        ok = np.where(
            pole,
            (i == 0) & (j == 0),
            (tile >= 1) & (tile <= 10) & (s >= 0) & (s < T) & (y >= 0) & (y < T),
        )
        return tile, pole, da, db, x, ok

    def _decode(self, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """uint64 ids -> (face, a, b, vertex) with vertex = -1 for hexagons. Raises on bad ids."""
        tile, pole, da, db, x, ok = self._fields(ids)
        if not ok.all():
            bad = int(np.asarray(ids)[~ok][0])
            raise GridError(f"{bad} is not a cell id of GP({self.m}, {self.n})")
        d = np.clip(tile - 1, 0, 9)
        second = x < 0
        face = 2 * d + second
        fa, fb = rotate(da, db, np.where(second, 5, 0))
        vertex = np.full(face.shape, -1, dtype=np.int64)
        vertex[pole & (tile == TILE_N)] = VERTEX_N
        vertex[pole & (tile == TILE_S)] = VERTEX_S
        origin = ~pole & (da == 0) & (db == 0)
        vertex[origin] = ICOSAHEDRON.diamonds[d[origin], 0]
        at_v = vertex >= 0
        if at_v.any():
            face[at_v] = self._vertex_face[vertex[at_v]]
            fa[at_v] = self._vertex_a[vertex[at_v]]
            fb[at_v] = self._vertex_b[vertex[at_v]]
        return face, fa, fb, vertex

    def _point_xyz(self, face: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        ux, uy = self._lat.to_u(a, b)
        return face_to_sphere(face, ux, uy)

    # -- points -> cells -------------------------------------------------------------------------
    def xyz_to_cell(self, xyz: np.ndarray, workers: int = 1) -> np.ndarray:
        """Cell ids (uint64) of points given as vectors (..., 3) from the body's centre (any
        length but zero). `workers` > 1 spreads large batches over threads."""
        xyz = np.asarray(xyz, dtype=np.float64)
        if xyz.shape[-1:] != (3,):
            raise GridError(f"xyz must have shape (..., 3), got {xyz.shape}")
        flat = xyz.reshape(-1, 3)
        norm = np.linalg.norm(flat, axis=1)
        if not (np.isfinite(norm).all() and (norm > 0).all()):
            raise GridError("xyz holds a zero, infinite or NaN vector")
        unit = flat / norm[:, None]
        out = np.empty(len(flat), dtype=np.uint64)

        def run(s: int) -> None:
            q = unit[s : s + _CHUNK]
            out[s : s + _CHUNK] = self._locate(q[:, 0].copy(), q[:, 1].copy(), q[:, 2].copy())

        _chunked(len(flat), run, workers)
        return out[0] if xyz.ndim == 1 else out.reshape(xyz.shape[:-1])

    def latlon_to_cell(self, lat_deg, lon_deg, workers: int = 1) -> np.ndarray:
        """Cell ids (uint64, the broadcast shape of the inputs) of points in degrees.
        `workers` > 1 spreads large batches over threads (numpy releases the GIL)."""
        lat, lon = np.broadcast_arrays(
            np.asarray(lat_deg, dtype=np.float64), np.asarray(lon_deg, dtype=np.float64)
        )
        if not (np.isfinite(lat).all() and np.isfinite(lon).all()):
            raise GridError("latitude/longitude holds NaN or infinity")
        if (np.abs(lat) > 90.0).any():
            raise GridError("latitude must lie in [-90, 90] degrees")
        flat_lat, flat_lon = lat.ravel(), lon.ravel()
        out = np.empty(flat_lat.size, dtype=np.uint64)

        def run(s: int) -> None:
            x, y, z = latlon_to_xyz_parts(flat_lat[s : s + _CHUNK], flat_lon[s : s + _CHUNK])
            out[s : s + _CHUNK] = self._locate(x, y, z)

        _chunked(flat_lat.size, run, workers)
        return out.reshape(lat.shape) if lat.shape else out[0]

    def _locate(self, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Unit vectors (component arrays) -> ids of the nearest centres.

        The candidates are the three corners of the lattice triangle around each point's
        planar position; three tiers pick the nearest, the cheap one first:

        1. metric: squared distances to the candidates from the sphere's metric at the point
           (projection.local_to_plane_metric), accepted only when the nearest wins by more than
           the metric's error bound (relative 0.4 h / rho, used with a safety factor of 2.5);
        2. exact, on the face: the three candidate centres projected to the sphere and compared
           by squared chord length (points near a sector line, near the face centre, or nearly
           equidistant from two centres);
        3. general: candidates walked across face edges (points within one lattice step of an
           edge; about 3/m of all points).
        """
        lat = self._lat
        face = find_face(x, y, z)
        cz, tx, ty = to_local(face, x, y, z)
        ux, uy, sector, xp, yp, m11, m12, m22 = local_to_plane_metric(cz, tx, ty)
        pa, pb = lat.from_u(ux, uy)
        a0 = np.floor(pa)
        b0 = np.floor(pb)
        fa = pa - a0
        fb = pb - b0
        up = fa + fb > 1.0
        # planar sector coordinates of the lattice steps 1 and omega, and of P -> (a0, b0)
        e1x, e1y = self._step1[0][sector], self._step1[1][sector]
        e2x, e2y = self._step2[0][sector], self._step2[1][sector]
        fx = -(fa * e1x + fb * e2x)
        fy = -(fa * e1y + fb * e2y)
        vx = np.where(up, fx + e1x + e2x, fx)
        vy = np.where(up, fy + e1y + e2y, fy)
        q0 = m11 * vx * vx + 2.0 * m12 * vx * vy + m22 * vy * vy
        vx = fx + e1x
        vy = fy + e1y
        q1 = m11 * vx * vx + 2.0 * m12 * vx * vy + m22 * vy * vy
        vx = fx + e2x
        vy = fy + e2y
        q2 = m11 * vx * vx + 2.0 * m12 * vx * vy + m22 * vy * vy
        pick1 = q1 < q0
        best = np.where(pick1, q1, q0)
        second = np.where(pick1, q0, q1)
        pick2 = q2 < best
        second = np.where(pick2, best, np.minimum(second, q2))
        best = np.where(pick2, q2, best)
        ca = np.where(pick2, a0, np.where(pick1, a0 + 1.0, a0 + up))
        cb = np.where(pick2, b0 + 1.0, np.where(pick1, b0, b0 + up))
        # which points may trust the metric
        rho = np.hypot(xp, yp)
        eps = _METRIC_SAFETY * self._step_planar / rho + 1e-9
        trusted = (second - best) > eps * (second + best)
        # the nearest face edge is the edge of the point's sector, at planar distance G - xp
        interior = (G - xp) > self._step_planar
        to_sector_line = SQRT3_2 * xp - 0.5 * np.abs(yp)
        trusted &= interior & (to_sector_line > self._step_planar)
        if not trusted.all():
            redo = np.nonzero(~trusted)[0]
            inner = interior[redo]
            exact = redo[inner]
            if exact.size:
                ca[exact], cb[exact] = self._nearest_on_face(
                    pa[exact], pb[exact], cz[exact], tx[exact], ty[exact]
                )
        ids = self._encode_interior(face, ca, cb)
        if not trusted.all():
            general = redo[~inner]
            if general.size:
                q = np.stack([x[general], y[general], z[general]], axis=1)
                ids[general] = self._locate_general(q)
        return ids

    def _nearest_on_face(self, pa, pb, cz, tx, ty) -> tuple[np.ndarray, np.ndarray]:
        """Nearest of the three candidates by exact squared chord length, all on one face."""
        lat = self._lat
        kq = (tx * tx + ty * ty) / (1.0 + cz)
        a0 = np.floor(pa)
        b0 = np.floor(pb)
        up = ((pa - a0) + (pb - b0) > 1.0).astype(np.float64)
        best_d = best_a = best_b = None
        for da, db in ((up, up), (1.0, 0.0), (0.0, 1.0)):
            ca = a0 + da
            cb = b0 + db
            k, cx, cy = plane_to_local(*lat.to_u(ca, cb))
            d2 = (k - kq) ** 2 + (cx - tx) ** 2 + (cy - ty) ** 2
            if best_d is None:
                best_d, best_a, best_b = d2, ca, cb
            else:
                closer = d2 < best_d
                best_d = np.where(closer, d2, best_d)
                best_a = np.where(closer, ca, best_a)
                best_b = np.where(closer, cb, best_b)
        return best_a, best_b

    def _encode_interior(self, face, ca, cb) -> np.ndarray:
        """Ids of lattice points strictly inside `face` (no edge or vertex rules needed)."""
        # diamond frame: z_d = omega^turn * z, omega (a + b w) = -b + (a + b) w; then
        # i = a_d + b_d + n and j = b_d (ids.py)
        turn = _FACE_TURN_F[face]
        i = ca + self.n + (1.0 - turn) * cb
        j = cb + turn * ca
        tile = _FACE_TILE_F[face]
        if self._ids.bits <= 24:  # the whole id is an integer below 2^53: exact in float64
            scale = float(1 << self._ids.bits)
            return ((tile * scale + i) * scale + j).astype(np.uint64)
        return self._ids.encode(tile.astype(np.int64), i.astype(np.int64), j.astype(np.int64))

    def _locate_general(self, q: np.ndarray) -> np.ndarray:
        """Unit vectors (N, 3) -> ids, for any point: candidates off the face are walked onto
        the face that holds them, and edge and vertex ownership rules apply."""
        lat = self._lat
        face, ux, uy = sphere_to_face(q)
        pa, pb = lat.from_u(ux, uy)
        a0 = np.floor(pa)
        b0 = np.floor(pb)
        upper = ((pa - a0) + (pb - b0) > 1.0).astype(np.int64)
        a0 = a0.astype(np.int64)
        b0 = b0.astype(np.int64)
        ca = np.concatenate([a0 + upper, a0 + 1, a0])
        cb = np.concatenate([b0 + upper, b0, b0 + 1])
        cf = np.tile(face, 3)
        cf, ca, cb = lat.walk(cf, np.tile(pa, 3), np.tile(pb, 3), ca, cb)
        pos = self._point_xyz(cf, ca, cb).reshape(3, len(q), 3)
        d2 = ((pos - q[None]) ** 2).sum(axis=2)
        best = np.argmin(d2, axis=0)
        pick = best * len(q) + np.arange(len(q))
        return self._canonical(cf[pick], ca[pick], cb[pick])

    # -- cells -> geometry -----------------------------------------------------------------------
    def _as_ids(self, ids) -> tuple[np.ndarray, bool]:
        arr = np.asarray(ids)
        if arr.dtype.kind not in "ui":
            if arr.dtype == object:
                try:
                    arr = arr.astype(np.uint64)
                except (OverflowError, TypeError, ValueError) as exc:
                    raise GridError(f"cell ids must be unsigned 64-bit integers: {exc}") from None
            else:
                raise GridError(f"cell ids must be integers, got dtype {arr.dtype}")
        if arr.dtype.kind == "i" and (arr < 0).any():
            raise GridError("cell ids are never negative")
        return np.atleast_1d(arr.astype(np.uint64)).ravel(), arr.ndim == 0

    def is_valid(self, ids) -> np.ndarray:
        """True where an id names a cell of this grid."""
        arr, scalar = self._as_ids(ids)
        out = self._fields(arr)[-1]
        return bool(out[0]) if scalar else out

    def cell_to_xyz(self, ids) -> np.ndarray:
        """Unit vectors (N, 3) of cell centres (shape (3,) for one id)."""
        arr, scalar = self._as_ids(ids)
        face, a, b, _ = self._decode(arr)
        xyz = self._point_xyz(face, a, b)
        return xyz[0] if scalar else xyz

    def cell_to_latlon(self, ids) -> tuple[np.ndarray, np.ndarray]:
        """(lat, lon) in degrees of cell centres."""
        return xyz_to_latlon(self.cell_to_xyz(ids))

    def is_pentagon(self, ids) -> np.ndarray:
        arr, scalar = self._as_ids(ids)
        _, _, _, vertex = self._decode(arr)
        out = vertex >= 0
        return bool(out[0]) if scalar else out

    def pentagons(self) -> np.ndarray:
        """The 12 pentagon ids, in icosahedron vertex order (N, U0..U4, L0..L4, S)."""
        return self._vertex_ids.copy()

    def _neighbours(
        self, arr: np.ndarray, want_ids: bool = True, want_centre: bool = False
    ) -> tuple[np.ndarray | None, np.ndarray, np.ndarray, np.ndarray | None]:
        """(ids (N, 6), neighbour centres (N, 6, 3), pentagon mask, own centres (N, 3)),
        counter-clockwise around each cell; a pentagon's sixth slot is NO_CELL with its first
        neighbour's centre. Ids and own centres only when asked for (one projection call)."""
        face, a, b, vertex = self._decode(arr)
        n = len(arr)
        ids = np.empty((n, 6), dtype=np.uint64) if want_ids else None
        xyz = np.empty((n, 6, 3))
        pent = vertex >= 0
        hexa = np.nonzero(~pent)[0]
        centre = None
        if hexa.size:
            f = np.repeat(face[hexa], 6)
            sa = np.repeat(a[hexa], 6)
            sb = np.repeat(b[hexa], 6)
            ta = sa + np.tile(_OA, hexa.size)
            tb = sb + np.tile(_OB, hexa.size)
            f, ta, tb = self._lat.walk(f, sa, sb, ta, tb)
            if want_ids:
                ids[hexa] = self._canonical(f, ta, tb).reshape(-1, 6)
            if want_centre:
                pts = self._point_xyz(
                    np.concatenate([f, face]), np.concatenate([ta, a]), np.concatenate([tb, b])
                )
                xyz[hexa] = pts[: 6 * hexa.size].reshape(-1, 6, 3)
                centre = pts[6 * hexa.size :]
            else:
                xyz[hexa] = self._point_xyz(f, ta, tb).reshape(-1, 6, 3)
        elif want_centre:
            centre = self._point_xyz(face, a, b)
        if pent.any():
            v = vertex[pent]
            if want_ids:
                ids[pent, :5] = self._pent_nb_ids[v]
                ids[pent, 5] = NO_CELL
            xyz[pent, :5] = self._pent_nb_xyz[v]
            xyz[pent, 5] = self._pent_nb_xyz[v, 0]
        return ids, xyz, pent, centre

    def neighbors(self, ids) -> np.ndarray:
        """Neighbours counter-clockwise (seen from outside). One id -> array of 5 or 6 ids;
        an array of ids -> (N, 6) with NO_CELL in a pentagon's sixth column."""
        arr, scalar = self._as_ids(ids)
        out, _, pent, _ = self._neighbours(arr)
        if scalar:
            return out[0, :5] if pent[0] else out[0]
        return out

    def _boundary_xyz(self, arr: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(centres (N, 3), corners (N, 6, 3), pentagon mask); a pentagon's corner 5 repeats 0."""
        _, nxyz, pent, centre = self._neighbours(arr, want_ids=False, want_centre=True)
        nxt = np.roll(nxyz, -1, axis=1)
        # pentagons: corner 4 lies between neighbours 4 and 0
        nxt[pent, 4] = nxyz[pent, 0]
        corners = _circumcentres(centre[:, None, :], nxyz, nxt)
        corners[pent, 5] = corners[pent, 0]
        return centre, corners, pent

    def boundary_xyz(self, ids) -> np.ndarray:
        """Cell corners as unit vectors: (5 or 6, 3) for one id, (N, 6, 3) (NaN-padded) else."""
        arr, scalar = self._as_ids(ids)
        _, corners, pent = self._boundary_xyz(arr)
        if scalar:
            return corners[0, :5] if pent[0] else corners[0]
        corners[pent, 5] = np.nan
        return corners

    def boundary(self, ids) -> np.ndarray:
        """Cell corners (lat, lon) in degrees, counter-clockwise: (5 or 6, 2) for one id;
        (N, 6, 2) for an array of ids, with a pentagon's sixth row NaN."""
        corners = self.boundary_xyz(ids)
        lat, lon = xyz_to_latlon(corners)
        return np.stack([lat, lon], axis=-1)

    def area_m2(self, ids) -> np.ndarray:
        """Area of each cell in square metres (its spherical Voronoi polygon)."""
        arr, scalar = self._as_ids(ids)
        centre, corners, pent = self._boundary_xyz(arr)
        nxt = np.roll(corners, -1, axis=1)
        nxt[pent, 4] = corners[pent, 0]
        c = centre[:, None, :]
        num = np.einsum("nkj,nkj->nk", c, cross(corners - c, nxt - c))
        den = (
            1.0
            + np.einsum("nkj,nkj->nk", c, corners)
            + np.einsum("nkj,nkj->nk", corners, nxt)
            + np.einsum("nkj,nkj->nk", nxt, c)
        )
        tri = 2.0 * np.arctan2(num, den)
        tri[pent, 5] = 0.0
        area = tri.sum(axis=1) * self.radius_m**2
        return float(area[0]) if scalar else area

    def side_lengths_m(self, ids) -> np.ndarray:
        """Lengths of the cell sides in metres: (5 or 6,) for one id, (N, 6) NaN-padded else."""
        arr, scalar = self._as_ids(ids)
        _, corners, pent = self._boundary_xyz(arr)
        nxt = np.roll(corners, -1, axis=1)
        nxt[pent, 4] = corners[pent, 0]
        chord = np.linalg.norm(nxt - corners, axis=2)
        sides = 2.0 * np.arcsin(np.clip(chord / 2.0, 0.0, 1.0)) * self.radius_m
        sides[pent, 5] = np.nan
        if scalar:
            return sides[0, :5] if pent[0] else sides[0]
        return sides

    def edge_m(self, ids) -> np.ndarray:
        """Mean side length of each cell in metres."""
        sides = self.side_lengths_m(ids)
        return float(np.nanmean(sides)) if sides.ndim == 1 else np.nanmean(sides, axis=1)

    # -- rings -----------------------------------------------------------------------------------
    def disk(self, cell, k: int) -> np.ndarray:
        """All cells within k steps of `cell` (itself included), sorted by id."""
        return np.sort(np.concatenate(self._rings(cell, k)))

    def ring(self, cell, k: int) -> np.ndarray:
        """The cells exactly k steps from `cell`, counter-clockwise by azimuth from east around
        the cell's centre (k = 0: the cell itself)."""
        ring = self._rings(cell, k)[-1]
        if k == 0 or ring.size == 0:
            return ring
        centre = self.cell_to_xyz(self._as_ids(cell)[0])[0]
        east, north, _ = enu_axes(centre)
        d = self.cell_to_xyz(ring)
        azimuth = np.arctan2(d @ north, d @ east)
        return ring[np.argsort(np.mod(azimuth, 2 * np.pi), kind="stable")]

    def _rings(self, cell, k: int) -> list[np.ndarray]:
        arr, scalar = self._as_ids(cell)
        if not scalar and arr.size != 1:
            raise GridError("ring/disk take one cell id")
        if not isinstance(k, int | np.integer) or k < 0:
            raise GridError(f"ring size must be a non-negative integer, got {k!r}")
        self._decode(arr)
        rings = [arr]
        seen = arr
        for _ in range(int(k)):
            nb = self._neighbours(rings[-1])[0].ravel()
            nb = np.unique(nb[nb != NO_CELL])
            new = np.setdiff1d(nb, seen, assume_unique=True)
            if new.size == 0:
                rings.append(new)
                continue
            rings.append(new)
            seen = np.union1d(seen, new)
        return rings

    # -- small grids -----------------------------------------------------------------------------
    def all_cells(self, limit: int = 20_000_000) -> np.ndarray:
        """Every cell id, sorted; only for grids of at most `limit` cells."""
        if self.cell_count > limit:
            raise GridError(
                f"GP({self.m}, {self.n}) has {self.cell_count:,} cells: too many to enumerate"
            )
        span_i = self.m + 2 * self.n + 1
        span_j = self.m + self.n + 1
        ii, jj = np.meshgrid(np.arange(span_i), np.arange(span_j), indexing="ij")
        ii, jj = ii.ravel(), jj.ravel()
        da, db = ii - self.n - jj, jj
        x, y = mul(da, db, self._lat.wbar[0], self._lat.wbar[1])
        keep = (x + y >= 0) & (x + y < self.T) & (y >= 0) & (y < self.T)
        ii, jj = ii[keep], jj[keep]
        tiles = np.repeat(np.arange(1, 11), ii.size)
        body = self._ids.encode(tiles, np.tile(ii, 10), np.tile(jj, 10))
        return np.sort(np.concatenate([body, self._vertex_ids[[VERTEX_N, VERTEX_S]]]))

    def describe(self) -> str:
        return (
            f"GP({self.m}, {self.n}) class {self.grid_class}, T = {self.T:,}, "
            f"{self.cell_count:,} cells, radius {self.radius_m:,.1f} m"
        )


def nominal_edge(radius_m: float, T: int) -> float:
    """Edge of a regular hexagon with the mean cell area of GP with this T."""
    mean_area = 4.0 * math.pi * radius_m**2 / (10 * T + 2)
    return math.sqrt(mean_area / (1.5 * math.sqrt(3.0)))


def _circumcentres(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Spherical circumcentres of triangles of unit vectors (counter-clockwise), computed from
    the differences b - a and c - a so that tiny triangles keep full precision."""
    u = b - a
    v = c - a
    n = cross(u, v)
    nn = np.einsum("...j,...j->...", n, n)
    uu = np.einsum("...j,...j->...", u, u)
    vv = np.einsum("...j,...j->...", v, v)
    with np.errstate(invalid="ignore", divide="ignore"):  # padding rows of pentagons are 0 / 0
        off = (uu[..., None] * cross(v, n) + vv[..., None] * cross(n, u)) / (2.0 * nn[..., None])
    p = a + off
    return p / np.linalg.norm(p, axis=-1, keepdims=True)

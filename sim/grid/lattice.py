"""The triangular lattice on a face, in exact integer arithmetic, and how to leave a face.

A lattice point of GP(m, n) on face f is an Eisenstein integer z = a + b*omega (omega =
exp(i pi / 3)) in the face's frame, where the face corners are 0, w and w*omega with
w = m + n*omega. Everything here works on int64 numpy arrays, one point per element.

Two facts keep it exact: z * conj(w) = (X, Y) is an integer pair, with X >= 0, Y >= 0 and
X + Y <= T on the face (T = m^2 + mn + n^2), so "which side of an edge" is an integer test; and
moving to the neighbouring face across an edge is z -> omega^r z + s*w, a lattice symmetry.
"""

from __future__ import annotations

import numpy as np

from sim.grid.icosahedron import ICOSAHEDRON, OMEGA_POWERS

SQRT3_2 = np.sqrt(3.0) / 2.0
_OMEGA_A = np.array([p[0] for p in OMEGA_POWERS], dtype=np.int64)
_OMEGA_B = np.array([p[1] for p in OMEGA_POWERS], dtype=np.int64)


def mul(a, b, c, d):
    """(a + b w)(c + d w) with w^2 = w - 1, elementwise (ints or floats)."""
    return a * c - b * d, a * d + b * c + b * d


def rotate(a, b, r):
    """omega^r * (a + b w) for an array of r in 0..5."""
    return mul(_OMEGA_A[r], _OMEGA_B[r], a, b)


class FaceLattice:
    """The lattice of one GP(m, n): face membership tests, edge crossings, planar coordinates."""

    def __init__(self, m: int, n: int) -> None:
        self.m, self.n = m, n
        self.T = m * m + m * n + n * n
        self.w = (m, n)
        self.wbar = (m + n, -n)  # conj(m + n w) = m + n conj(w) = m + n (1 - w)
        # w as a complex number, for float conversions
        self.wx = m + 0.5 * n
        self.wy = SQRT3_2 * n
        self.T_f = float(self.T)

    # -- exact tests -----------------------------------------------------------------------------
    def bary(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Integer edge values (Y, T - X - Y, X) of z * conj(w) for edges 0, 1, 2; the point is on
        the closed face iff all three are >= 0, and on edge k iff value k is 0."""
        x, y = mul(a, b, self.wbar[0], self.wbar[1])
        return y, self.T - x - y, x

    def inside(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        e0, e1, e2 = self.bary(a, b)
        return (e0 >= 0) & (e1 >= 0) & (e2 >= 0)

    def cross(self, face, edge, a, b):
        """Express points of `face` in the frame of the face across `edge` (all arrays)."""
        ico = ICOSAHEDRON
        r = ico.adj_turn[face, edge]
        sa, sb = ico.adj_shift[face, edge, 0], ico.adj_shift[face, edge, 1]
        ra, rb = rotate(a, b, r)
        wa, wb = mul(sa, sb, self.w[0], self.w[1])
        return ico.adj_face[face, edge], ra + wa, rb + wb

    # -- float conversions -----------------------------------------------------------------------
    def to_u(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Lattice point (integers) -> planar face coordinates, exactly rounded."""
        x, y = mul(a, b, self.wbar[0], self.wbar[1])
        return (x + 0.5 * y) / self.T_f, (SQRT3_2 * y) / self.T_f

    def from_u(self, ux: np.ndarray, uy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Planar face coordinates -> real lattice coordinates (a, b) of z = u * w."""
        re = ux * self.wx - uy * self.wy
        im = ux * self.wy + uy * self.wx
        b = im / SQRT3_2
        return re - 0.5 * b, b

    # -- walking off a face ------------------------------------------------------------------------
    def walk(self, face, pa, pb, ta, tb, max_steps: int = 8):
        """Find the face that holds lattice point (ta, tb), given in the frame of `face` (unfolded
        across its edges), by following the straight segment from (pa, pb) (real lattice
        coordinates of a point on the face) and crossing each edge it meets. The segment must not
        pass through an icosahedron vertex (true when it is shorter than the distance from the
        start to any vertex other than its ends). Returns (face, a, b) with the point on the
        closed face."""
        face = np.array(face, dtype=np.int64)
        pa = np.array(pa, dtype=np.float64)
        pb = np.array(pb, dtype=np.float64)
        ta = np.array(ta, dtype=np.int64)
        tb = np.array(tb, dtype=np.int64)
        todo = np.nonzero(~self.inside(ta, tb))[0]
        for _ in range(max_steps):
            if todo.size == 0:
                return face, ta, tb
            f, sa, sb, qa, qb = face[todo], pa[todo], pb[todo], ta[todo], tb[todo]
            tq = np.stack(self.bary(qa, qb), axis=1).astype(np.float64)
            xs, ys = mul(sa, sb, float(self.wbar[0]), float(self.wbar[1]))
            ts = np.stack([ys, self.T_f - xs - ys, xs], axis=1)
            with np.errstate(divide="ignore", invalid="ignore"):
                t = np.where(tq < 0.0, ts / (ts - tq), np.inf)
            edge = np.argmin(t, axis=1)
            tt = np.clip(np.take_along_axis(t, edge[:, None], axis=1)[:, 0], 0.0, 1.0)
            ea = sa + tt * (qa - sa)
            eb = sb + tt * (qb - sb)
            g, na, nb = self.cross(f, edge, qa, qb)
            ico = ICOSAHEDRON
            r = ico.adj_turn[f, edge]
            s_a, s_b = ico.adj_shift[f, edge, 0], ico.adj_shift[f, edge, 1]
            ra, rb = mul(_OMEGA_A[r].astype(np.float64), _OMEGA_B[r].astype(np.float64), ea, eb)
            wa, wb = mul(s_a, s_b, self.w[0], self.w[1])
            face[todo], ta[todo], tb[todo] = g, na, nb
            pa[todo], pb[todo] = ra + wa, rb + wb
            todo = todo[~self.inside(na, nb)]
        raise AssertionError("lattice walk did not settle on a face")

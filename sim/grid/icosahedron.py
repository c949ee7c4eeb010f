"""The icosahedron every Goldberg grid is built on: its fixed orientation and its 10 diamonds.

The combinatorial layout is the usual "10 diamonds" one. With a top vertex N, an upper ring
U0..U4, a lower ring L0..L4 and a bottom vertex S:

* northern diamond d: origin U_d, corners L_d (along e1), U_{d+1} (far corner), N (along e2);
  its faces are (U_d, L_d, U_{d+1}) and (U_d, U_{d+1}, N);
* southern diamond d: origin L_d, corners S (e1), L_{d+1} (far), U_{d+1} (e2);
  its faces are (L_d, S, L_{d+1}) and (L_d, L_{d+1}, U_{d+1}).

Every face is listed counter-clockwise seen from outside, and its corners sit at 0, 1 and
omega = exp(i pi / 3) of the face's own planar frame. A diamond's planar frame is the frame of its
first face; its second face's frame is the diamond frame turned by -60 degrees (u_diamond =
omega * u_face). The diamond (origin 0, e1 = 1, e2 = omega^2, 120 degrees apart) owns its origin
vertex, its two edges from the origin (half-open: far ends excluded) and its inner diagonal, so
every vertex but N and S and every point on an edge belongs to exactly one diamond.

Orientation (fixed forever; cell ids depend on it): the centres of two opposite faces lie at the
poles, and vertex N lies on the prime meridian (latitude 52.62 N). Both poles are therefore far
from any pentagon, where the equal-area projection is least distorted; on the Moon that is where
the ice-bearing south polar craters are.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Eisenstein integers a + b*omega are stored as integer pairs (a, b); omega = exp(i pi / 3).
OMEGA_POWERS: tuple[tuple[int, int], ...] = ((1, 0), (0, 1), (-1, 1), (-1, 0), (0, -1), (1, -1))

#: Corner positions (as Eisenstein integers) of a face in its own frame: 0, 1, omega.
FACE_CORNERS: tuple[tuple[int, int], ...] = ((0, 0), (1, 0), (0, 1))


def eis_mul(p: tuple[int, int], q: tuple[int, int]) -> tuple[int, int]:
    """(a + b w)(c + d w) with w^2 = w - 1."""
    a, b = p
    c, d = q
    return (a * c - b * d, a * d + b * c + b * d)


def _rotation(angle: np.ndarray | float, axis: int) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    i, j = [k for k in range(3) if k != axis]
    r = np.eye(3)
    r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
    return r


def _vertices() -> np.ndarray:
    """The 12 unit vertices in the order N, U0..U4, L0..L4, S, then turned to the fixed orientation."""
    lat = np.arctan(0.5)
    verts = [np.array([0.0, 0.0, 1.0])]
    for k in range(5):
        lon = np.radians(72.0 * k)
        verts.append(np.array([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)]))
    for k in range(5):
        lon = np.radians(72.0 * k + 36.0)
        verts.append(np.array([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), -np.sin(lat)]))
    verts.append(np.array([0.0, 0.0, -1.0]))
    v = np.array(verts)
    # Centre of face (N, U0, U1) -> north pole, then N -> prime meridian.
    centre = v[0] + v[1] + v[2]
    centre /= np.linalg.norm(centre)
    lon_c = np.arctan2(centre[1], centre[0])
    colat_c = np.arccos(centre[2])
    rot = _rotation(np.pi, 2) @ _rotation(colat_c, 1) @ _rotation(-lon_c, 2)
    return v @ rot.T


VERTEX_N, VERTEX_S = 0, 11


def _u(k: int) -> int:
    return 1 + k % 5


def _l(k: int) -> int:
    return 6 + k % 5


def _diamond_corners() -> list[tuple[int, int, int, int]]:
    """(origin, e1 corner, far corner, e2 corner) for diamonds 0..9 (northern 0..4, southern 5..9)."""
    north = [(_u(d), _l(d), _u(d + 1), VERTEX_N) for d in range(5)]
    south = [(_l(d), VERTEX_S, _l(d + 1), _u(d + 1)) for d in range(5)]
    return north + south


@dataclass(frozen=True)
class Icosahedron:
    """Geometry and combinatorics of the oriented icosahedron (unit sphere)."""

    vertices: np.ndarray  # (12, 3) unit vectors
    faces: np.ndarray  # (20, 3) vertex indices, counter-clockwise from outside
    face_diamond: np.ndarray  # (20,) diamond 0..9 holding the face
    face_turn: np.ndarray  # (20,) r with z_diamond = omega^r * z_face (0 or 1)
    diamonds: np.ndarray  # (10, 4) origin, e1, far, e2 vertex indices
    centres: np.ndarray  # (20, 3) unit face centres
    # Across edge k of face f (edge k joins corners k and k+1 mod 3) lies face adj_face[f, k];
    # a point z in f's frame is adj_turn/adj_shift in that face's frame:
    # z_g = omega^adj_turn[f, k] * z_f + adj_shift[f, k] * w  (adj_shift as Eisenstein pairs).
    adj_face: np.ndarray  # (20, 3)
    adj_turn: np.ndarray  # (20, 3)
    adj_shift: np.ndarray  # (20, 3, 2)
    adj_edge: np.ndarray  # (20, 3) index of the same edge in the neighbouring face


def _build() -> Icosahedron:
    verts = _vertices()
    diamonds = np.array(_diamond_corners())
    faces, face_diamond, face_turn = [], [], []
    for d, (o, e1, far, e2) in enumerate(diamonds):
        faces.append((o, e1, far))
        face_diamond.append(d)
        face_turn.append(0)
        faces.append((o, far, e2))
        face_diamond.append(d)
        face_turn.append(1)
    faces_a = np.array(faces)
    for a, b, c in faces_a:
        if np.dot(np.cross(verts[b] - verts[a], verts[c] - verts[a]), verts[a]) <= 0:
            raise AssertionError("face not counter-clockwise")
    centres = verts[faces_a].sum(axis=1)
    centres /= np.linalg.norm(centres, axis=1, keepdims=True)

    adj_face = np.zeros((20, 3), dtype=np.int64)
    adj_turn = np.zeros((20, 3), dtype=np.int64)
    adj_shift = np.zeros((20, 3, 2), dtype=np.int64)
    adj_edge = np.zeros((20, 3), dtype=np.int64)
    for f in range(20):
        for k in range(3):
            va, vb = faces_a[f, k], faces_a[f, (k + 1) % 3]
            g = next(g for g in range(20) if g != f and va in faces_a[g] and vb in faces_a[g])
            ka = int(np.where(faces_a[g] == va)[0][0])
            kb = int(np.where(faces_a[g] == vb)[0][0])
            pa_f, pb_f = FACE_CORNERS[k], FACE_CORNERS[(k + 1) % 3]
            pa_g, pb_g = FACE_CORNERS[ka], FACE_CORNERS[kb]
            df = (pb_f[0] - pa_f[0], pb_f[1] - pa_f[1])
            dg = (pb_g[0] - pa_g[0], pb_g[1] - pa_g[1])
            r = next(r for r in range(6) if eis_mul(OMEGA_POWERS[r], df) == dg)
            ra = eis_mul(OMEGA_POWERS[r], pa_f)
            adj_face[f, k] = g
            adj_turn[f, k] = r
            adj_shift[f, k] = (pa_g[0] - ra[0], pa_g[1] - ra[1])
            # neighbouring faces run along their shared edge in opposite directions
            if (kb + 1) % 3 != ka:
                raise AssertionError("faces not consistently oriented")
            adj_edge[f, k] = kb
    return Icosahedron(
        vertices=verts,
        faces=faces_a,
        face_diamond=np.array(face_diamond),
        face_turn=np.array(face_turn),
        diamonds=diamonds,
        centres=centres,
        adj_face=adj_face,
        adj_turn=adj_turn,
        adj_shift=adj_shift,
        adj_edge=adj_edge,
    )


ICOSAHEDRON = _build()

"""Plane geometry of the flat local frame: poses, cell polygons, point-in-polygon tests.

Every position in the simulation is in metres in one common flat frame (the tangent plane of the
Goldberg grid around the mapped area). Hexagons are plain polygons in that frame, so a cell from
the Goldberg grid and a regular hexagon generated here are handled the same way; pentagons work
too, since nothing below assumes six sides.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Pose:
    """A planar pose: position in metres, heading in radians (0 = +x, counter-clockwise)."""

    x: float
    y: float
    theta: float = 0.0

    @property
    def xy(self) -> tuple[float, float]:
        return (self.x, self.y)

    def as_list(self) -> list[float]:
        return [round(self.x, 6), round(self.y, 6), round(self.theta, 6)]


def wrap_angle(a: float) -> float:
    """The angle folded into [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True, eq=False)
class Hexagon:
    """One map cell: an id and its polygon (counter-clockwise, metres, common frame)."""

    id: str
    polygon: np.ndarray

    def __post_init__(self) -> None:
        poly = np.asarray(self.polygon, dtype=float)
        if poly.ndim != 2 or poly.shape[1] != 2 or len(poly) < 3:
            raise ValueError(f"cell {self.id}: polygon needs at least 3 (x, y) vertices")
        if _signed_area(poly) < 0:
            poly = poly[::-1]
        poly.setflags(write=False)
        object.__setattr__(self, "polygon", poly)

    @property
    def centre(self) -> np.ndarray:
        """The area centroid (equal to the vertex mean for a regular hexagon)."""
        return polygon_centroid(self.polygon)

    @property
    def area(self) -> float:
        return _signed_area(self.polygon)

    @property
    def bbox(self) -> tuple[float, float, float, float]:
        (xmin, ymin), (xmax, ymax) = self.polygon.min(axis=0), self.polygon.max(axis=0)
        return (float(xmin), float(ymin), float(xmax), float(ymax))

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Which of the (..., 2) points lie inside the polygon."""
        return points_in_polygon(points, self.polygon)

    def contains_point(self, x: float, y: float) -> bool:
        """One point, in plain Python (called every tick, where numpy's overhead would show)."""
        inside = False
        pts = self._vertices
        for (ax, ay), (bx, by) in zip(pts, pts[1:] + pts[:1], strict=True):
            if (ay > y) != (by > y) and x < ax + (y - ay) * (bx - ax) / (by - ay):
                inside = not inside
        return inside

    @property
    def _vertices(self) -> list[tuple[float, float]]:
        return [(float(px), float(py)) for px, py in self.polygon]

    def triangle_centroids(self) -> np.ndarray:
        """The centres of gravity of the triangles (centre, v_i, v_i+1): the paper's tour."""
        c = self.centre
        nxt = np.roll(self.polygon, -1, axis=0)
        return (c + self.polygon + nxt) / 3.0


def regular_hexagon(
    cell_id: str, centre: tuple[float, float], edge_m: float, rotation: float = 0.0
):
    """A regular hexagon of the given edge; rotation 0 puts a vertex on the +x axis."""
    if edge_m <= 0:
        raise ValueError(f"cell {cell_id}: edge must be positive, got {edge_m}")
    angles = rotation + np.arange(6) * (math.pi / 3.0)
    poly = np.column_stack([np.cos(angles), np.sin(angles)]) * edge_m + np.asarray(centre, float)
    return Hexagon(str(cell_id), poly)


def hexagon_flower(edge_m: float = 4.0, centre: tuple[float, float] = (0.0, 0.0)) -> list[Hexagon]:
    """Seven adjacent hexagons: one in the middle and its six neighbours (the paper's set T).

    Ids are "h0" (middle) and "h1".."h6" counter-clockwise starting east-north-east.
    """
    cx, cy = centre
    cells = [regular_hexagon("h0", (cx, cy), edge_m)]
    step = math.sqrt(3.0) * edge_m  # centre-to-centre distance of edge-sharing hexagons
    for k in range(6):
        a = math.pi / 6.0 + k * math.pi / 3.0
        cells.append(
            regular_hexagon(f"h{k + 1}", (cx + step * math.cos(a), cy + step * math.sin(a)), edge_m)
        )
    return cells


def _signed_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def polygon_centroid(poly: np.ndarray) -> np.ndarray:
    x, y = poly[:, 0], poly[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    a = cross.sum() / 2.0
    return np.array([((x + xn) * cross).sum(), ((y + yn) * cross).sum()]) / (6.0 * a)


def points_in_polygon(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd rule for any simple polygon, vectorised over the points."""
    pts = np.asarray(points, dtype=float)
    px, py = pts[..., 0], pts[..., 1]
    inside = np.zeros(px.shape, dtype=bool)
    x0, y0 = poly[:, 0], poly[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    for ax, ay, bx, by in zip(x0, y0, x1, y1, strict=True):
        if ay == by:
            continue
        crosses = (ay > py) != (by > py)
        xint = ax + (py - ay) * (bx - ax) / (by - ay)
        inside ^= crosses & (px < xint)
    return inside


def polygon_edges(poly: np.ndarray) -> np.ndarray:
    """The polygon's edges as an (n, 4) array of x0, y0, x1, y1."""
    return np.hstack([poly, np.roll(poly, -1, axis=0)])


def point_segment_distance(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Distances from (P, 2) points to (S, 4) segments, shape (P, S)."""
    p = np.asarray(points, float)[:, None, :]
    a = segments[None, :, 0:2]
    ab = segments[None, :, 2:4] - a
    denom = np.maximum((ab * ab).sum(-1), 1e-18)
    t = np.clip(((p - a) * ab).sum(-1) / denom, 0.0, 1.0)
    closest = a + ab * t[..., None]
    return np.linalg.norm(p - closest, axis=-1)

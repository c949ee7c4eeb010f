"""A 2D 360-degree lidar: one numpy ray cast for all rays of all robots at once.

pymunk's segment query costs a few microseconds a ray from Python, too slow for scans of 360
rays at 10 Hz far faster than real time. The same answer comes from intersecting the rays with
the edges of the static polygons and with the circles (the other robots' bodies) in numpy:
only edges that face the robot and lie within range, and for each shape only the rays inside
the angle it subtends. `cast_pymunk` keeps the pymunk query as the reference the vectorised cast
is tested against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pymunk


@dataclass(frozen=True)
class LidarSpec:
    """Defaults follow the TurtleBot3 LDS-01: 360 rays, 0.12-3.5 m, about 1 cm noise."""

    n_rays: int = 360
    range_min_m: float = 0.12
    range_max_m: float = 3.5
    rate_hz: float = 10.0
    noise_sigma_m: float = 0.01

    def __post_init__(self) -> None:
        if self.n_rays < 1:
            raise ValueError("lidar.n_rays must be >= 1")
        if not 0 <= self.range_min_m < self.range_max_m:
            raise ValueError("lidar: need 0 <= range_min_m < range_max_m")
        if self.rate_hz <= 0 or self.noise_sigma_m < 0:
            raise ValueError("lidar: rate_hz must be > 0 and noise_sigma_m >= 0")

    @property
    def angles(self) -> np.ndarray:
        """Ray angles relative to the robot's heading."""
        return np.arange(self.n_rays) * (2.0 * np.pi / self.n_rays)


@dataclass(frozen=True, eq=False)
class Obstacles:
    """The static polygons' edges in the form the cast wants, prepared once per world."""

    ax: np.ndarray  # edge start x (S,)
    ay: np.ndarray
    ex: np.ndarray  # edge direction x (S,)
    ey: np.ndarray
    box: np.ndarray  # (4, S): xmin, xmax, ymin, ymax of each edge

    @classmethod
    def of(cls, segments: np.ndarray) -> Obstacles:
        ax, ay, bx, by = (np.ascontiguousarray(segments[:, j], dtype=float) for j in range(4))
        box = np.array(
            [np.minimum(ax, bx), np.maximum(ax, bx), np.minimum(ay, by), np.maximum(ay, by)]
        )
        return cls(ax, ay, bx - ax, by - ay, box.reshape(4, -1))


def cast(
    origins: np.ndarray,
    headings: np.ndarray,
    spec: LidarSpec,
    obstacles: Obstacles,
    circles: np.ndarray | None = None,
    own_circle: np.ndarray | None = None,
) -> np.ndarray:
    """Exact ranges (R, n_rays) to the first hit for R lidars at once, np.inf for no return.

    origins (R, 2), headings (R,). The obstacles' polygons are counter-clockwise with the
    origins outside them. circles (C, 3) are round bodies (the robots: x, y, radius);
    own_circle[i] is the row of lidar i's own body, which its rays ignore (-1 for none).

    Each (lidar, shape) pair is only tested on the rays inside the angle the shape subtends, so
    the work grows with the shapes in range and the rays that hit them, not rays x shapes.
    """
    origins = np.asarray(origins, dtype=float).reshape(-1, 2)
    headings = np.asarray(headings, dtype=float).reshape(-1)
    n_lidars, n = len(origins), spec.n_rays
    out = np.full(n_lidars * n, np.inf)
    rmax = spec.range_max_m
    px, py = origins[:, 0:1], origins[:, 1:2]  # (R, 1)
    o = obstacles
    # Edges facing the lidar (a ray from outside a convex polygon always meets a front edge
    # first) whose bounding box is within range: (lidar, edge) pairs.
    lidar, edge = np.nonzero(
        (o.ex * (py - o.ay) < o.ey * (px - o.ax))
        & (o.box[0] <= px + rmax)
        & (o.box[1] >= px - rmax)
        & (o.box[2] <= py + rmax)
        & (o.box[3] >= py - rmax)
    )
    if lidar.size:
        pax, pay = o.ax[edge] - px[lidar, 0], o.ay[edge] - py[lidar, 0]
        ex, ey = o.ex[edge], o.ey[edge]
        fa = np.arctan2(pay, pax)
        span = (np.arctan2(pay + ey, pax + ex) - fa) % (2 * np.pi)  # a to b, counter-clockwise
        back = span > np.pi  # seen the other way round: from b to a
        start = np.where(back, fa + span, fa)
        span = np.where(back, 2 * np.pi - span, span)
        ray, k = _rays_in(start, span, headings[lidar], n)
        t = _hit_segment(pax[k], pay[k], ex[k], ey[k], headings[lidar[k]] + ray * (2 * np.pi / n))
        np.minimum.at(out, lidar[k] * n + ray, t)
    if circles is not None and len(circles):
        mx, my = circles[:, 0] - px, circles[:, 1] - py  # (R, C)
        dist = np.hypot(mx, my)
        keep = (dist <= rmax + circles[:, 2]) & (dist > circles[:, 2])
        if own_circle is not None:
            own = np.asarray(own_circle)
            mine = np.flatnonzero(own >= 0)
            keep[mine, own[mine]] = False
        lidar, circ = np.nonzero(keep)
        if lidar.size:
            rad, d = circles[circ, 2], dist[lidar, circ]
            half = np.arcsin(rad / d)
            centre = np.arctan2(my[lidar, circ], mx[lidar, circ])
            ray, k = _rays_in(centre - half, 2 * half, headings[lidar], n)
            ang = headings[lidar[k]] + ray * (2 * np.pi / n)
            t = _hit_circle(-mx[lidar[k], circ[k]], -my[lidar[k], circ[k]], rad[k], ang)
            np.minimum.at(out, lidar[k] * n + ray, t)
    out[out > rmax] = np.inf
    return out.reshape(n_lidars, n)


def _rays_in(
    start: np.ndarray, span: np.ndarray, heading: np.ndarray, n: int
) -> tuple[np.ndarray, np.ndarray]:
    """(ray index, pair index) for every ray whose angle lies in [start, start + span] (with a
    nanoradian of slack, so a ray through a shape's corner is never dropped by rounding)."""
    step = 2 * np.pi / n
    first = np.ceil((start - heading) / step - 1e-9).astype(np.int64)
    last = np.floor((start + span - heading) / step + 1e-9).astype(np.int64)
    count = np.clip(last - first + 1, 0, n)
    pair = np.repeat(np.arange(len(start)), count)
    offset = np.arange(pair.size) - np.repeat(np.cumsum(count) - count, count)
    return (first[pair] + offset) % n, pair


def _hit_segment(
    pax: np.ndarray, pay: np.ndarray, ex: np.ndarray, ey: np.ndarray, ang: np.ndarray
) -> np.ndarray:
    """Distance along rays at angles ang to segments a + u e (a relative to the origin)."""
    dx, dy = np.cos(ang), np.sin(ang)
    denom = dx * ey - dy * ex  # cross(d, e)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (pax * ey - pay * ex) / denom  # cross(a, e) / cross(d, e)
        u = (pax * dy - pay * dx) / denom  # cross(a, d) / cross(d, e)
    return np.where((denom != 0) & (t >= 0) & (u >= 0) & (u <= 1), t, np.inf)


def _hit_circle(pmx: np.ndarray, pmy: np.ndarray, r: np.ndarray, ang: np.ndarray) -> np.ndarray:
    """Distance along rays at angles ang to circles of radius r; pm = origin minus centre."""
    dx, dy = np.cos(ang), np.sin(ang)
    b = dx * pmx + dy * pmy
    disc = b * b - (pmx * pmx + pmy * pmy - r * r)
    with np.errstate(invalid="ignore"):
        t = -b - np.sqrt(disc)
    return np.where((disc >= 0) & (t >= 0), t, np.inf)


def add_noise(ranges: np.ndarray, spec: LidarSpec, rng: np.random.Generator) -> np.ndarray:
    """Gaussian range noise on the returns; readings under range_min are dropped (inf)."""
    noisy = (
        ranges + rng.normal(0.0, spec.noise_sigma_m, ranges.shape)
        if spec.noise_sigma_m
        else ranges.copy()
    )
    np.minimum(noisy, spec.range_max_m, out=noisy, where=np.isfinite(noisy))
    noisy[noisy < spec.range_min_m] = np.inf
    return noisy


def cast_pymunk(
    space: pymunk.Space,
    origin: tuple[float, float],
    heading: float,
    spec: LidarSpec,
    shape_filter: pymunk.ShapeFilter | None = None,
) -> np.ndarray:
    """The reference: one pymunk segment query per ray (slow; for tests and benchmarks)."""
    filt = shape_filter or pymunk.ShapeFilter()
    out = np.full(spec.n_rays, np.inf)
    ox, oy = origin
    for k, a in enumerate(heading + spec.angles):
        end = (ox + spec.range_max_m * np.cos(a), oy + spec.range_max_m * np.sin(a))
        hit = space.segment_query_first((ox, oy), end, 0.0, filt)
        if hit is not None:
            out[k] = float(np.hypot(hit.point.x - ox, hit.point.y - oy))
    return out

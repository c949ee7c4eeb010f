"""A 2D 360-degree lidar: one numpy ray cast for all rays of all robots at once.

pymunk's segment query costs a few microseconds a ray from Python, too slow for scans of 360
rays at 10 Hz far faster than real time. The same answer comes from intersecting the rays with
the edges of the static polygons and with the circles (boulders and the other robots) in numpy:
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


def cast(
    origins: np.ndarray,
    headings: np.ndarray,
    spec: LidarSpec,
    segments: np.ndarray,
    circles: np.ndarray,
    own_circle: np.ndarray | None = None,
) -> np.ndarray:
    """Exact ranges (R, n_rays) to the first hit, np.inf where nothing is within range.

    origins (R, 2), headings (R,); segments (S, 4) are the edges of counter-clockwise polygons
    (the origins outside them); circles (C, 3) are x, y, radius. own_circle[i] is the index in
    `circles` of robot i's own body (or -1), which its rays ignore.

    Each shape is only tested against the rays inside the angle it subtends from the origin, so
    the work grows with the shapes in range and the rays that hit them, not rays x shapes.
    """
    origins = np.asarray(origins, dtype=float).reshape(-1, 2)
    headings = np.asarray(headings, dtype=float).reshape(-1)
    n = spec.n_rays
    out = np.full((len(origins), n), np.inf)
    rmax = spec.range_max_m
    ax, ay, bx, by = (np.ascontiguousarray(segments[:, j]) for j in range(4))
    ex, ey = bx - ax, by - ay
    xlo, xhi, ylo, yhi = (
        np.minimum(ax, bx),
        np.maximum(ax, bx),
        np.minimum(ay, by),
        np.maximum(ay, by),
    )
    for i, (p, h) in enumerate(zip(origins, headings, strict=True)):
        px, py = float(p[0]), float(p[1])
        # Edges facing the robot (a ray from outside a convex polygon always meets a front edge
        # first) whose bounding box is within range.
        near = np.flatnonzero(
            (ex * (py - ay) < ey * (px - ax))
            & (xlo <= px + rmax)
            & (xhi >= px - rmax)
            & (ylo <= py + rmax)
            & (yhi >= py - rmax)
        )
        if near.size:
            pax, pay = ax[near] - px, ay[near] - py
            fa = np.arctan2(pay, pax)
            span = (np.arctan2(by[near] - py, bx[near] - px) - fa) % (2 * np.pi)  # a to b, ccw
            back = span > np.pi  # seen the other way round: from b to a
            start = np.where(back, fa + span, fa)
            span = np.where(back, 2 * np.pi - span, span)
            ray, k = _rays_in(start, span, h, n)
            t = _hit_segment(pax[k], pay[k], ex[near][k], ey[near][k], h + ray * (2 * np.pi / n))
            np.minimum.at(out[i], ray, t)
        if len(circles):
            mx, my = circles[:, 0] - px, circles[:, 1] - py
            dist = np.hypot(mx, my)
            keep = (dist <= rmax + circles[:, 2]) & (dist > circles[:, 2])
            if own_circle is not None and own_circle[i] >= 0:
                keep[own_circle[i]] = False
            idx = np.flatnonzero(keep)
            if idx.size:
                rad = circles[idx, 2]
                half = np.arcsin(rad / dist[idx])
                centre = np.arctan2(my[idx], mx[idx])
                ray, k = _rays_in(centre - half, 2 * half, h, n)
                t = _hit_circle(-mx[idx][k], -my[idx][k], rad[k], h + ray * (2 * np.pi / n))
                np.minimum.at(out[i], ray, t)
    out[out > rmax] = np.inf
    return out


def _rays_in(
    start: np.ndarray, span: np.ndarray, heading: float, n: int
) -> tuple[np.ndarray, np.ndarray]:
    """(ray index, shape index) pairs for every ray within [start, start + span], padded by one
    ray either side so that rounding can never drop a ray that touches the shape."""
    step = 2 * np.pi / n
    first = np.floor((start - heading) / step).astype(np.int64) - 1
    last = np.ceil((start + span - heading) / step).astype(np.int64) + 1
    count = np.minimum(last - first + 1, n)
    shape = np.repeat(np.arange(len(start)), count)
    offset = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
    ray = (np.repeat(first, count) + offset) % n
    return ray, shape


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
    """Gaussian range noise on the hits; readings under range_min are dropped (inf)."""
    noisy = (
        ranges + rng.normal(0.0, spec.noise_sigma_m, ranges.shape) if spec.noise_sigma_m else ranges
    )
    noisy = np.where(np.isfinite(ranges), np.clip(noisy, 0.0, spec.range_max_m), np.inf)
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

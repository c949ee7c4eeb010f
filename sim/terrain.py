"""Procedural lunar terrain: rocks, boulders and broken crater rims, reproducible from a seed.

The terrain is pure geometry (convex polygons); `World` turns it into static pymunk shapes for
collisions, and the lidar casts rays against the same polygons' edges, so physics, sensing and
the ground-truth map all see one and the same set of obstacles. Round boulders are 12-sided
polygons: close enough to a circle at lidar resolution, and one kind of shape for the ray cast.

Rock diameters follow a truncated power law (many small rocks, few big ones), the usual shape of
lunar rock size-frequency counts. Crater rims are rings of trapezoids with gaps, so a robot can
enter or leave a crater through a breach.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sim.geometry import polygon_edges

Bounds = tuple[float, float, float, float]  # xmin, ymin, xmax, ymax


@dataclass(frozen=True)
class TerrainParams:
    """How much of what: densities are per square metre of the world patch."""

    rock_density_per_m2: float = 0.04
    rock_diameter_min_m: float = 0.15
    rock_diameter_max_m: float = 0.9
    rock_size_exponent: float = 2.0  # cumulative power law N(>D) ~ D^-exponent
    boulder_share: float = 0.3  # share of rocks that are round boulders (12-gons)
    crater_density_per_m2: float = 0.004
    crater_radius_min_m: float = 0.8
    crater_radius_max_m: float = 2.2
    rim_width_min_m: float = 0.12
    rim_width_max_m: float = 0.25
    rim_kept_min: float = 0.35  # share of the rim's circumference still standing
    rim_kept_max: float = 0.7
    clearance_m: float = 0.7  # obstacle-free radius around each robot start

    def __post_init__(self) -> None:
        for name in ("rock_density_per_m2", "crater_density_per_m2", "clearance_m"):
            if getattr(self, name) < 0:
                raise ValueError(f"terrain.{name} must be >= 0")
        if not 0 < self.rock_diameter_min_m <= self.rock_diameter_max_m:
            raise ValueError("terrain: need 0 < rock_diameter_min_m <= rock_diameter_max_m")
        if not 0 < self.crater_radius_min_m <= self.crater_radius_max_m:
            raise ValueError("terrain: need 0 < crater_radius_min_m <= crater_radius_max_m")
        if not 0 <= self.boulder_share <= 1:
            raise ValueError("terrain.boulder_share must be in [0, 1]")

    @classmethod
    def open(cls) -> TerrainParams:
        """A flat patch without a single obstacle (only the boundary walls)."""
        return cls(rock_density_per_m2=0.0, crater_density_per_m2=0.0)


@dataclass(frozen=True, eq=False)
class Terrain:
    """Static obstacles: convex counter-clockwise polygons (rocks, boulders, rims, walls)."""

    bounds: Bounds
    polygons: tuple[np.ndarray, ...]
    kinds: tuple[str, ...]  # "rock", "boulder", "rim" or "wall", one per polygon
    segments: np.ndarray = field(init=False)  # (S, 4) the outline's edges, for the ray cast

    def __post_init__(self) -> None:
        segs = [polygon_edges(p) for p in self.polygons]
        segments = _outline(np.vstack(segs)) if segs else np.zeros((0, 4))
        object.__setattr__(self, "segments", segments)
        boxes = [np.concatenate([p.min(0), p.max(0)]) for p in self.polygons]
        object.__setattr__(self, "_boxes", np.array(boxes).reshape(-1, 4))

    def occupied(self, points: np.ndarray) -> np.ndarray:
        """Ground truth: which of the (..., 2) points lie inside an obstacle."""
        pts = np.asarray(points, dtype=float)
        flat = pts.reshape(-1, 2)
        out = np.zeros(len(flat), dtype=bool)
        for poly, box in zip(self.polygons, self._boxes, strict=True):
            near = np.flatnonzero(
                (flat[:, 0] >= box[0])
                & (flat[:, 0] <= box[2])
                & (flat[:, 1] >= box[1])
                & (flat[:, 1] <= box[3])
            )
            if near.size:
                out[near[_in_convex(flat[near], poly)]] = True
        return out.reshape(pts.shape[:-1])

    @property
    def obstacle_count(self) -> int:
        return sum(k != "wall" for k in self.kinds)


def _outline(edges: np.ndarray) -> np.ndarray:
    """Drop edges shared by two touching polygons (the joints of a rim): they lie inside the
    union, so no ray from outside can meet them first."""
    key = np.round(edges, 9)
    forward = {tuple(e) for e in key}
    shared = np.array([(e[2], e[3], e[0], e[1]) in forward for e in map(tuple, key)], dtype=bool)
    return edges[~shared]


def _in_convex(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    a = poly
    b = np.roll(poly, -1, axis=0)
    e = b - a
    rel = points[:, None, :] - a[None, :, :]
    cross = e[None, :, 0] * rel[..., 1] - e[None, :, 1] * rel[..., 0]
    return (cross >= 0).all(axis=1)


def generate_terrain(
    bounds: Bounds,
    params: TerrainParams,
    seed: int,
    keep_clear: list[tuple[float, float]] | None = None,
) -> Terrain:
    """Scatter rocks, boulders and crater rims over the patch; same seed, same terrain."""
    rng = np.random.default_rng(seed)
    xmin, ymin, xmax, ymax = bounds
    area = (xmax - xmin) * (ymax - ymin)
    clear = np.array(keep_clear or [], dtype=float).reshape(-1, 2)

    def far_from_starts(x: float, y: float, reach: float) -> bool:
        if not len(clear):
            return True
        d = np.hypot(clear[:, 0] - x, clear[:, 1] - y)
        return bool((d > reach + params.clearance_m).all())

    polygons: list[np.ndarray] = []
    kinds: list[str] = []

    n_craters = rng.poisson(params.crater_density_per_m2 * area)
    for _ in range(n_craters):
        r = rng.uniform(params.crater_radius_min_m, params.crater_radius_max_m)
        w = rng.uniform(params.rim_width_min_m, params.rim_width_max_m)
        cx, cy = rng.uniform(xmin + r, xmax - r), rng.uniform(ymin + r, ymax - r)
        kept = rng.uniform(params.rim_kept_min, params.rim_kept_max)
        for piece in _rim_pieces(rng, cx, cy, r, w, kept):
            mid = piece.mean(axis=0)
            if far_from_starts(mid[0], mid[1], float(np.max(np.hypot(*(piece - mid).T)))):
                polygons.append(piece)
                kinds.append("rim")

    n_rocks = rng.poisson(params.rock_density_per_m2 * area)
    for _ in range(n_rocks):
        d = _power_law_diameter(rng, params)
        x, y = rng.uniform(xmin, xmax), rng.uniform(ymin, ymax)
        if not far_from_starts(x, y, d / 2):
            continue
        if rng.random() < params.boulder_share:
            polygons.append(_boulder(rng, x, y, d))
            kinds.append("boulder")
        else:
            polygons.append(_ccw(_rock_polygon(rng, x, y, d)))
            kinds.append("rock")

    for wall in _boundary_walls(bounds):
        polygons.append(_ccw(wall))
        kinds.append("wall")
    return Terrain(
        bounds=bounds,
        polygons=tuple(polygons),
        kinds=tuple(kinds),
    )


def _power_law_diameter(rng: np.random.Generator, p: TerrainParams) -> float:
    """Inverse-CDF sample of a power law truncated to [min, max]."""
    a, lo, hi = p.rock_size_exponent, p.rock_diameter_min_m, p.rock_diameter_max_m
    u = rng.random()
    return float((lo**-a - u * (lo**-a - hi**-a)) ** (-1.0 / a))


def _rock_polygon(rng: np.random.Generator, x: float, y: float, d: float) -> np.ndarray:
    """A convex rock: vertices on a random ellipse in angular order (always convex)."""
    k = int(rng.integers(6, 10))
    angles = (np.arange(k) + rng.uniform(-0.3, 0.3, k)) * (2 * math.pi / k)
    a, b = d / 2, d / 2 * rng.uniform(0.55, 1.0)
    rot = rng.uniform(0, 2 * math.pi)
    ex, ey = a * np.cos(angles), b * np.sin(angles)
    c, s = math.cos(rot), math.sin(rot)
    return np.column_stack([x + c * ex - s * ey, y + s * ex + c * ey])


def _boulder(rng: np.random.Generator, x: float, y: float, d: float) -> np.ndarray:
    """A round boulder: a regular 12-gon of diameter d, randomly turned."""
    a = rng.uniform(0, 2 * math.pi) + np.arange(12) * (2 * math.pi / 12)
    return np.column_stack([x + d / 2 * np.cos(a), y + d / 2 * np.sin(a)])


def _rim_pieces(
    rng: np.random.Generator, cx: float, cy: float, r: float, w: float, kept: float
) -> list[np.ndarray]:
    """The standing parts of a crater rim, as trapezoids of at most 12 degrees each."""
    n_arcs = int(rng.integers(1, 4))
    total = kept * 2 * math.pi
    spans = rng.dirichlet(np.ones(n_arcs)) * total
    gaps = rng.dirichlet(np.ones(n_arcs)) * (2 * math.pi - total)
    start = rng.uniform(0, 2 * math.pi)
    pieces = []
    for span, gap in zip(spans, gaps, strict=True):
        n = max(1, math.ceil(span / math.radians(12)))
        phis = start + np.linspace(0.0, span, n + 1)
        ri, ro = r - w / 2, r + w / 2
        for p0, p1 in zip(phis[:-1], phis[1:], strict=True):
            pieces.append(
                np.array(
                    [
                        [cx + ri * math.cos(p0), cy + ri * math.sin(p0)],
                        [cx + ro * math.cos(p0), cy + ro * math.sin(p0)],
                        [cx + ro * math.cos(p1), cy + ro * math.sin(p1)],
                        [cx + ri * math.cos(p1), cy + ri * math.sin(p1)],
                    ]
                )
            )
        start += span + gap
    return [_ccw(p) for p in pieces]


def _ccw(poly: np.ndarray) -> np.ndarray:
    """The polygon with counter-clockwise vertex order (the inside test relies on it)."""
    x, y = poly[:, 0], poly[:, 1]
    area2 = float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))
    return poly if area2 > 0 else poly[::-1].copy()


def _boundary_walls(bounds: Bounds, thickness: float = 0.3) -> list[np.ndarray]:
    xmin, ymin, xmax, ymax = bounds
    t = thickness

    def box(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)

    return [
        box(xmin - t, ymin - t, xmax + t, ymin),
        box(xmin - t, ymax, xmax + t, ymax + t),
        box(xmin - t, ymin, xmin, ymax),
        box(xmax, ymin, xmax + t, ymax),
    ]

"""Log-odds occupancy grids, updated from whole scans at once with numpy.

A scan updates every cell at most once: the cells inside the region the scan saw (nearer than the
rays either side of them) are "seen free", the cell where a ray ends on a hit is "seen occupied"
(occupied wins if a cell is both), and each such cell adds l_free or l_occ to its log-odds. The
free test runs over the window of cells in range at once (one arctan2 per cell), which is cheaper
than walking 360 rays cell by cell and leaves no gaps between diverging rays. Rays without a
return clear the cells up to the range limit (on a flat patch nothing there means free ground). Cells are classified with the
ROS map_server thresholds, so coverage, accuracy and the PGM file all use one definition.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

# ROS map_server defaults: p > occupied_thresh is occupied, p < free_thresh is free.
OCCUPIED_THRESH = 0.65
FREE_THRESH = 0.25


@dataclass(frozen=True)
class LogOdds:
    """Per-observation log-odds increments and clamps (gmapping-like values)."""

    hit: float = 0.85
    miss: float = -0.4
    low: float = -4.0
    high: float = 4.0


@dataclass(eq=False)
class OccupancyGrid:
    """A log-odds grid; cell (row i, col j) covers x0 + j*res .. x0 + (j+1)*res (same for y)."""

    origin: tuple[float, float]
    resolution: float
    logodds: np.ndarray  # (ny, nx) float32, 0 = unknown
    params: LogOdds = field(default_factory=LogOdds)
    version: int = 0  # bumped by every update that changes the grid

    @classmethod
    def covering(
        cls, bounds: tuple[float, float, float, float], resolution: float, margin_cells: int = 1
    ) -> OccupancyGrid:
        """An unknown grid over the bounds, aligned to multiples of the resolution."""
        if resolution <= 0:
            raise ValueError(f"resolution must be positive, got {resolution}")
        xmin, ymin, xmax, ymax = bounds
        x0 = (math.floor(xmin / resolution) - margin_cells) * resolution
        y0 = (math.floor(ymin / resolution) - margin_cells) * resolution
        nx = math.ceil(xmax / resolution) + margin_cells - round(x0 / resolution)
        ny = math.ceil(ymax / resolution) + margin_cells - round(y0 / resolution)
        return cls((x0, y0), resolution, np.zeros((ny, nx), dtype=np.float32))

    def crop(self, bounds: tuple[float, float, float, float]) -> OccupancyGrid:
        """A view (shared memory) of the cells that `covering(bounds, resolution)` would have."""
        want = OccupancyGrid.covering(bounds, self.resolution)
        c0 = round((want.origin[0] - self.origin[0]) / self.resolution)
        r0 = round((want.origin[1] - self.origin[1]) / self.resolution)
        ny, nx = want.shape
        if r0 < 0 or c0 < 0 or r0 + ny > self.shape[0] or c0 + nx > self.shape[1]:
            raise ValueError("crop bounds reach outside the grid")
        return OccupancyGrid(
            want.origin, self.resolution, self.logodds[r0 : r0 + ny, c0 : c0 + nx], self.params
        )

    @property
    def shape(self) -> tuple[int, int]:
        return self.logodds.shape

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        ny, nx = self.shape
        x0, y0 = self.origin
        return (x0, y0, x0 + nx * self.resolution, y0 + ny * self.resolution)

    def cell_centres(self) -> np.ndarray:
        """(ny, nx, 2) centres of all cells."""
        ny, nx = self.shape
        xs = self.origin[0] + (np.arange(nx) + 0.5) * self.resolution
        ys = self.origin[1] + (np.arange(ny) + 0.5) * self.resolution
        gx, gy = np.meshgrid(xs, ys)
        return np.stack([gx, gy], axis=-1)

    def index_of(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Row and column of the cells holding the (..., 2) points (may be out of range)."""
        pts = np.asarray(points, dtype=float)
        col = np.floor((pts[..., 0] - self.origin[0]) / self.resolution).astype(np.int64)
        row = np.floor((pts[..., 1] - self.origin[1]) / self.resolution).astype(np.int64)
        return row, col

    def probability(self) -> np.ndarray:
        return 1.0 - 1.0 / (1.0 + np.exp(self.logodds.astype(np.float64)))

    def occupied(self) -> np.ndarray:
        return self.logodds > _logit(OCCUPIED_THRESH)

    def occupied_in(self, r0: int, r1: int, c0: int, c1: int) -> np.ndarray:
        """`occupied()` of rows r0:r1, columns c0:c1 only (a planner's window of a large map)."""
        return self.logodds[r0:r1, c0:c1] > _logit(OCCUPIED_THRESH)

    def free(self) -> np.ndarray:
        return self.logodds < _logit(FREE_THRESH)

    def known(self) -> np.ndarray:
        return self.occupied() | self.free()

    def integrate(
        self, origin: np.ndarray, heading: float, ranges: np.ndarray, range_max: float
    ) -> bool:
        """Add one 360-degree scan taken at origin (x, y) with the given heading.

        ranges (n,) are the readings of rays at heading + k * 2 pi / n, inf where nothing came
        back. Only the square of cells within range_max of the origin is touched, so the cost does
        not grow with the grid. Returns whether any cell changed.
        """
        ny, nx = self.shape
        res = self.resolution
        px, py = float(origin[0]), float(origin[1])
        c0 = max(0, math.floor((px - range_max - self.origin[0]) / res))
        c1 = min(nx, math.floor((px + range_max - self.origin[0]) / res) + 1)
        r0 = max(0, math.floor((py - range_max - self.origin[1]) / res))
        r1 = min(ny, math.floor((py + range_max - self.origin[1]) / res) + 1)
        if c0 >= c1 or r0 >= r1:
            return False
        r = np.asarray(ranges, dtype=np.float64)
        n = len(r)
        hit = np.isfinite(r)
        reach = np.where(hit, r, range_max).astype(np.float32)
        # Free: cells closer than the shorter of the two rays either side of them (the scan's
        # visible region, without leaking past the edge of a rock), less half a cell.
        xs = (self.origin[0] + (np.arange(c0, c1) + 0.5) * res - px).astype(np.float32)
        ys = (self.origin[1] + (np.arange(r0, r1) + 0.5) * res - py).astype(np.float32)
        h = math.remainder(heading, 2 * math.pi)  # in [-pi, pi], so bearings are in (-2pi, 2pi)
        bearing = np.arctan2(ys[:, None], xs[None, :])
        # Ray index below each cell's bearing, shifted by n so it is never negative.
        k = ((bearing - np.float32(h)) * np.float32(n / (2 * math.pi)) + np.float32(n)).astype(
            np.intp
        )
        pair = np.minimum(reach, np.concatenate([reach[1:], reach[:1]]))  # rays j and j+1
        laps = np.concatenate([pair, pair, pair])  # so that index k needs no modulo
        limit = laps[k] - np.float32(0.5 * res)
        np.maximum(limit, 0, out=limit)
        free = (ys[:, None] ** 2 + xs[None, :] ** 2) < limit * limit
        update = free * np.float32(self.params.miss)
        # Occupied: the cell holding each return (occupied wins over free in the same scan).
        if hit.any():
            ang = heading + np.arange(n)[hit] * (2 * math.pi / n)
            col = np.floor((px + np.cos(ang) * r[hit] - self.origin[0]) / res).astype(np.intp) - c0
            row = np.floor((py + np.sin(ang) * r[hit] - self.origin[1]) / res).astype(np.intp) - r0
            ok = (col >= 0) & (col < c1 - c0) & (row >= 0) & (row < r1 - r0)
            row, col = row[ok], col[ok]
            update[row, col] = self.params.hit
        window = self.logodds[r0:r1, c0:c1]
        window += update
        np.maximum(window, self.params.low, out=window)  # misses only lower a cell ...
        if hit.any():  # ... and hits only raise the cells they landed in
            window[row, col] = np.minimum(window[row, col], self.params.high)
        self.version += 1
        return True

    def ros_trinary(self) -> np.ndarray:
        """nav_msgs/OccupancyGrid values: -1 unknown, 0 free, 100 occupied."""
        out = np.full(self.shape, -1, dtype=np.int8)
        out[self.free()] = 0
        out[self.occupied()] = 100
        return out


def _logit(p: float) -> float:
    return math.log(p / (1.0 - p))

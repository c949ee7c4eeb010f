"""Global planning on what a robot knows: inflated cost map, Dijkstra, any-angle smoothing.

Cells the robot has seen occupied are grown by its radius plus a safety margin; unknown cells
count as free (the robot plans optimistically and replans when the lidar shows otherwise). A leg
whose straight line is clear is taken as it is. Otherwise scipy's C Dijkstra runs on the
8-connected grid of a window around the leg (no diagonal squeezes between blocked cells), and the
grid path is pulled tight by line-of-sight shortcuts, so its length is close to the true shortest
path rather than the grid's zig-zag. That length is the planned distance dD the robot prices.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from sim.occupancy import OccupancyGrid


@dataclass(frozen=True, eq=False)
class Path:
    """A polyline in metres; its length is what the robot drives if it follows it exactly."""

    points: np.ndarray  # (n, 2), n >= 1

    @property
    def length(self) -> float:
        if len(self.points) < 2:
            return 0.0
        return float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum())

    @property
    def end(self) -> np.ndarray:
        return self.points[-1]


@dataclass(eq=False)
class CostMap:
    """Blocked cells (robot centre may not go there) of a window of a known map."""

    origin: tuple[float, float]
    resolution: float
    blocked: np.ndarray  # (ny, nx) bool

    def index(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = np.asarray(xy, dtype=float)
        col = np.floor((p[..., 0] - self.origin[0]) / self.resolution).astype(np.int64)
        row = np.floor((p[..., 1] - self.origin[1]) / self.resolution).astype(np.int64)
        return row, col

    def centre(self, row: np.ndarray, col: np.ndarray) -> np.ndarray:
        return np.stack(
            [
                self.origin[0] + (col + 0.5) * self.resolution,
                self.origin[1] + (row + 0.5) * self.resolution,
            ],
            axis=-1,
        )

    def blocked_at(self, points: np.ndarray) -> np.ndarray:
        """Blocked test for (..., 2) points; outside the window counts as blocked."""
        row, col = self.index(points)
        ny, nx = self.blocked.shape
        inside = (row >= 0) & (row < ny) & (col >= 0) & (col < nx)
        out = np.ones(row.shape, dtype=bool)
        out[inside] = self.blocked[row[inside], col[inside]]
        return out

    def segment_clear(self, a: np.ndarray, b: np.ndarray) -> bool:
        return bool(self.segments_clear(np.asarray(a, float), np.asarray(b, float)[None, :])[0])

    def segments_clear(self, a: np.ndarray, bs: np.ndarray) -> np.ndarray:
        """For one start a and many ends bs (k, 2): is the straight segment a-b free?"""
        step = 0.5 * self.resolution
        lengths = np.linalg.norm(bs - a, axis=1)
        n = np.maximum(np.ceil(lengths / step).astype(int), 1)
        kmax = int(n.max())
        frac = np.arange(kmax + 1)[None, :] / n[:, None]  # (k, kmax+1)
        frac = np.minimum(frac, 1.0)
        pts = a + (bs - a)[:, None, :] * frac[..., None]
        return ~self.blocked_at(pts).any(axis=1)


def cost_map(
    known: OccupancyGrid,
    inflation_m: float,
    window: tuple[float, float, float, float] | None = None,
) -> CostMap:
    """The known map's occupied cells grown by inflation_m, cut to the window (metres)."""
    res = known.resolution
    ny, nx = known.shape
    pad = math.ceil(inflation_m / res) + 1
    if window is None:
        r0, r1, c0, c1 = 0, ny, 0, nx
    else:
        xmin, ymin, xmax, ymax = window
        c0 = max(0, math.floor((xmin - known.origin[0]) / res))
        c1 = min(nx, math.ceil((xmax - known.origin[0]) / res))
        r0 = max(0, math.floor((ymin - known.origin[1]) / res))
        r1 = min(ny, math.ceil((ymax - known.origin[1]) / res))
    # Take a padded slice so obstacles just outside the window still inflate into it.
    pr0, pr1, pc0, pc1 = max(0, r0 - pad), min(ny, r1 + pad), max(0, c0 - pad), min(nx, c1 + pad)
    occ = known.occupied_in(pr0, pr1, pc0, pc1)
    if occ.any():
        clearance = ndimage.distance_transform_edt(~occ) * res
        blocked = clearance <= inflation_m
    else:
        blocked = np.zeros(occ.shape, dtype=bool)
    blocked = blocked[r0 - pr0 : r1 - pr0, c0 - pc0 : c1 - pc0]
    origin = (known.origin[0] + c0 * res, known.origin[1] + r0 * res)
    return CostMap(origin, res, blocked)


_STEPS = ((0, 1, 1.0), (1, 0, 1.0), (1, 1, math.sqrt(2.0)), (1, -1, math.sqrt(2.0)))


def _graph(cm: CostMap):
    """The 8-connected free-cell graph of the cost map as a symmetric CSR matrix."""
    ny, nx = cm.blocked.shape
    free = ~cm.blocked
    idx = np.arange(ny * nx).reshape(ny, nx)
    rows, cols, w = [], [], []
    for dr, dc, c in _STEPS:
        r_a, r_b = slice(0, ny - dr), slice(dr, ny)
        c_a, c_b = slice(max(0, -dc), nx - max(0, dc)), slice(max(0, dc), nx - max(0, -dc))
        ok = free[r_a, c_a] & free[r_b, c_b]
        if dr and dc:  # a diagonal step may not cut a blocked corner
            ok &= free[r_a, c_b] & free[r_b, c_a]
        a, b = idx[r_a, c_a][ok], idx[r_b, c_b][ok]
        rows += [a, b]
        cols += [b, a]
        w += [np.full(a.size, c * cm.resolution)] * 2
    n = ny * nx
    return coo_matrix(
        (np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))), (n, n)
    ).tocsr()


def nearest_free(cm: CostMap, xy: np.ndarray, max_dist_m: float) -> np.ndarray | None:
    """The centre of the free cell nearest to xy within max_dist_m (xy itself if it is free)."""
    xy = np.asarray(xy, dtype=float)
    if not cm.blocked_at(xy[None, :])[0]:
        return xy
    r, c = cm.index(xy)
    k = math.ceil(max_dist_m / cm.resolution)
    ny, nx = cm.blocked.shape
    rr = np.arange(max(0, r - k), min(ny, r + k + 1))
    cc = np.arange(max(0, c - k), min(nx, c + k + 1))
    if not rr.size or not cc.size:
        return None
    gr, gc = np.meshgrid(rr, cc, indexing="ij")
    centres = cm.centre(gr, gc)
    d = np.linalg.norm(centres - xy, axis=-1)
    d[cm.blocked[gr, gc] | (d > max_dist_m)] = np.inf
    best = np.unravel_index(np.argmin(d), d.shape)
    return None if not np.isfinite(d[best]) else centres[best]


def smooth(cm: CostMap, points: np.ndarray) -> np.ndarray:
    """Greedy string pulling: from each kept point jump to the farthest point in sight."""
    if len(points) <= 2:
        return points
    out = [points[0]]
    i = 0
    n = len(points)
    while i < n - 1:
        visible = cm.segments_clear(points[i], points[i + 1 :])
        far = np.flatnonzero(visible)
        j = i + 1 + (int(far[-1]) if far.size else 0)
        out.append(points[j])
        i = j
    return np.array(out)


def grid_path(cm: CostMap, start: np.ndarray, goal: np.ndarray) -> np.ndarray | None:
    """Dijkstra on the cost map between two free points; None if they are not connected."""
    ny, nx = cm.blocked.shape
    (sr, sc), (gr, gc) = cm.index(start), cm.index(goal)
    if not (0 <= sr < ny and 0 <= sc < nx and 0 <= gr < ny and 0 <= gc < nx):
        return None
    s, g = int(sr * nx + sc), int(gr * nx + gc)
    _, pred = dijkstra(_graph(cm), directed=True, indices=s, return_predecessors=True)
    if pred[g] < 0 and g != s:
        return None
    chain = [g]
    while chain[-1] != s:
        chain.append(int(pred[chain[-1]]))
    chain.reverse()
    cells = np.array(chain)
    centres = cm.centre(cells // nx, cells % nx)
    centres[0], centres[-1] = start, goal
    return centres


WIDE_MARGIN_M = 10.0  # the second window's margin at least
WHOLE_MAP_MAX_CELLS = 4_000_000  # the whole map is searched last only up to this size


def plan(
    known: OccupancyGrid,
    inflation_m: float,
    start: np.ndarray,
    goal: np.ndarray,
    *,
    margin_m: float = 2.0,
    goal_slack_m: float = 0.6,
) -> Path | None:
    """The shortest collision-free path the robot can plan from start to goal.

    A goal inside an inflated obstacle moves to the nearest free point within goal_slack_m; a
    start inside one (the robot brushed past a rock) leaves by the nearest free point. Searches a
    window around the two points first, then the whole map; on a map too large for that, a wide
    window instead (a detour as long as the straight line on either side): Dijkstra over a
    large site's whole map (23 M cells for 1,000 hexagons at 5 cm) took minutes and gigabytes,
    and held up every robot of its process (issue 19).
    """
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    windows: list[tuple[float, float, float, float] | None] = [_window(start, goal, margin_m)]
    if known.logodds.size <= WHOLE_MAP_MAX_CELLS:
        windows.append(None)
    else:
        wide = max(WIDE_MARGIN_M, float(np.linalg.norm(goal - start)))
        windows.append(_window(start, goal, wide))
    for window in windows:
        cm = cost_map(known, inflation_m, window)
        g = nearest_free(cm, goal, goal_slack_m)
        s = nearest_free(cm, start, 1.0)
        if g is None or s is None:
            continue
        head = [start] if not np.array_equal(s, start) else []
        if cm.segment_clear(s, g):
            return Path(np.array([*head, s, g]))
        cells = grid_path(cm, s, g)
        if cells is not None:
            return Path(np.array([*head, *smooth(cm, cells)]))
    return None


@dataclass(frozen=True, eq=False)
class Corridor:
    """The known-map cells near a path, with the arc length where each is nearest the path.

    Checking a path against new obstacles is then a lookup of a few hundred cells per tick.
    """

    cells: np.ndarray  # flat indices into the known map
    arc_m: np.ndarray  # arc length along the path of each cell's nearest point

    def blocked(self, known: OccupancyGrid, from_m: float, to_m: float) -> bool:
        sel = (self.arc_m >= from_m) & (self.arc_m <= to_m)
        return bool((known.logodds.reshape(-1)[self.cells[sel]] > _OCC_LOGIT).any())


_OCC_LOGIT = math.log(0.65 / 0.35)


def corridor(known: OccupancyGrid, points: np.ndarray, radius_m: float) -> Corridor:
    """Cells of the known map whose centre is within radius_m of the polyline."""
    res = known.resolution
    ny, nx = known.shape
    cells, arcs = [], []
    start = 0.0
    for a, b in zip(points[:-1], points[1:], strict=True):
        lo, hi = np.minimum(a, b) - radius_m, np.maximum(a, b) + radius_m
        c0 = max(0, math.floor((lo[0] - known.origin[0]) / res))
        c1 = min(nx, math.ceil((hi[0] - known.origin[0]) / res))
        r0 = max(0, math.floor((lo[1] - known.origin[1]) / res))
        r1 = min(ny, math.ceil((hi[1] - known.origin[1]) / res))
        seg_len = float(np.linalg.norm(b - a))
        if c1 > c0 and r1 > r0:
            rr, cc = np.mgrid[r0:r1, c0:c1]
            centres = np.stack(
                [known.origin[0] + (cc + 0.5) * res, known.origin[1] + (rr + 0.5) * res], axis=-1
            ).reshape(-1, 2)
            ab = b - a
            t = np.clip((centres - a) @ ab / max(seg_len**2, 1e-12), 0.0, 1.0)
            d = np.linalg.norm(centres - (a + t[:, None] * ab), axis=1)
            near = d <= radius_m
            cells.append((rr.reshape(-1) * nx + cc.reshape(-1))[near])
            arcs.append(start + t[near] * seg_len)
        start += seg_len
    if not cells:
        return Corridor(np.zeros(0, np.int64), np.zeros(0))
    return Corridor(np.concatenate(cells), np.concatenate(arcs))


def _window(a: np.ndarray, b: np.ndarray, margin: float) -> tuple[float, float, float, float]:
    lo, hi = np.minimum(a, b) - margin, np.maximum(a, b) + margin
    return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))

"""Where to go next inside a hexagon: the paper's fixed tour, or frontiers.

"centroids" (the paper, section IV-D): visit the centres of gravity of the triangles (centre,
v_i, v_i+1) that make up the cell, starting with the one nearest to the robot and going round.
The tour is known before the robot starts, so its length is what the robot prices.

"frontier" (Yamauchi 1997): a frontier is a known-free cell next to an unknown cell of the
hexagon. Frontier cells are grouped into 8-connected clusters; the robot drives to the cluster
that is nearest for its size, until no cluster worth the trip is left.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from sim.geometry import Hexagon
from sim.occupancy import OccupancyGrid


def centroid_tour(hexagon: Hexagon, start_xy: np.ndarray) -> np.ndarray:
    """The triangle centroids in tour order: nearest first, then round towards its nearer
    neighbour (shorter overall when the robot comes from outside)."""
    c = hexagon.triangle_centroids()
    n = len(c)
    d = np.linalg.norm(c - np.asarray(start_xy, float), axis=1)
    first = int(np.argmin(d))
    step = 1 if d[(first + 1) % n] <= d[(first - 1) % n] else -1
    order = [(first + step * k) % n for k in range(n)]
    return c[order]


@dataclass(frozen=True)
class Frontier:
    target: np.ndarray  # the frontier cell to drive to (nearest to the cluster's centroid)
    size: int  # number of frontier cells in the cluster


def frontier_mask(grid: OccupancyGrid, inside: np.ndarray) -> np.ndarray:
    """Known-free cells 4-adjacent to an unknown cell of the hexagon (inside mask)."""
    unknown = ~grid.known() & inside
    near_unknown = np.zeros_like(unknown)
    near_unknown[1:, :] |= unknown[:-1, :]
    near_unknown[:-1, :] |= unknown[1:, :]
    near_unknown[:, 1:] |= unknown[:, :-1]
    near_unknown[:, :-1] |= unknown[:, 1:]
    return grid.free() & near_unknown


def frontiers(
    grid: OccupancyGrid, inside: np.ndarray, min_size: int, mask: np.ndarray | None = None
) -> list[Frontier]:
    """Frontier clusters of at least min_size cells, largest first (mask: precomputed)."""
    mask = frontier_mask(grid, inside) if mask is None else mask
    labels, n = ndimage.label(mask, structure=np.ones((3, 3), dtype=bool))
    if n == 0:
        return []
    sizes = np.bincount(labels.ravel(), minlength=n + 1)
    centres = grid.cell_centres()
    out = []
    for lab in np.flatnonzero(sizes >= min_size):
        if lab == 0:
            continue
        pts = centres[labels == lab]
        mean = pts.mean(axis=0)
        target = pts[np.argmin(np.linalg.norm(pts - mean, axis=1))]
        out.append(Frontier(target, int(sizes[lab])))
    out.sort(key=lambda f: -f.size)
    return out


def choose_frontier(
    candidates: list[Frontier], robot_xy: np.ndarray, resolution: float, gain_m_per_m: float
) -> list[Frontier]:
    """Candidates ranked by straight-line distance minus gain * frontier length (both metres)."""
    xy = np.asarray(robot_xy, float)

    def score(f: Frontier) -> float:
        return float(np.linalg.norm(f.target - xy)) - gain_m_per_m * f.size * resolution

    return sorted(candidates, key=score)

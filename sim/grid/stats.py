"""Spread of cell areas and side lengths: over every cell of small grids, sampled on large ones.

On a grid that cannot be enumerated the sample is aimed where cells differ most: all cells within
three steps of the 12 pentagons and of the 20 face centres (the projection's cone points: when
3 divides m the largest hexagon sits there and the smallest ones around it), cells along the 30
icosahedron edges (where the projection changes from face to face) and along the lines from face
centres to corners (where it changes from one sector to the next), plus uniformly random cells.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sim.grid.grid import NO_CELL, GoldbergGrid
from sim.grid.icosahedron import ICOSAHEDRON


@dataclass(frozen=True)
class Spread:
    cells: int  # how many cells were measured
    enumerated: bool  # True: every cell of the grid; False: a sample
    hex_area_min_m2: float
    hex_area_max_m2: float
    hex_area_mean_m2: float
    pent_area_min_m2: float
    pent_area_max_m2: float
    side_min_m: float
    side_max_m: float
    mean_side_min_m: float  # smallest and largest per-cell mean side (hexagons)
    mean_side_max_m: float

    @property
    def hex_area_ratio(self) -> float:
        return self.hex_area_max_m2 / self.hex_area_min_m2


def _arc_points(a: np.ndarray, b: np.ndarray, count: int) -> np.ndarray:
    t = np.linspace(0.0, 1.0, count)[:, None]
    p = a[None] * (1 - t) + b[None] * t
    return p / np.linalg.norm(p, axis=1, keepdims=True)


def sample_cells(grid: GoldbergGrid, random: int = 20_000, seed: int = 0) -> np.ndarray:
    """Cell ids where areas and shapes are most and least regular, plus random cells."""
    ico = ICOSAHEDRON
    rng = np.random.default_rng(seed)
    parts = [grid.disk(p, 3) for p in grid.pentagons()]
    parts += [grid.disk(c, 3) for c in grid.xyz_to_cell(ico.centres)]
    pts = []
    per_line = 400
    for f in range(20):
        c = ico.centres[f]
        for k in range(3):
            a, b = ico.vertices[ico.faces[f, k]], ico.vertices[ico.faces[f, (k + 1) % 3]]
            pts.append(_arc_points(a, b, per_line))  # face edge
            pts.append(_arc_points(c, a, per_line))  # centre to corner
    q = rng.normal(size=(random, 3))
    pts.append(q / np.linalg.norm(q, axis=1, keepdims=True))
    parts.append(grid.xyz_to_cell(np.concatenate(pts)))
    cells = np.unique(np.concatenate(parts))
    return cells[cells != NO_CELL]


def measure(
    grid: GoldbergGrid,
    cells: np.ndarray | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Spread:
    """Areas and side lengths over `cells` (default: every cell if there are at most 2 million,
    else sample_cells)."""
    enumerated = cells is None and grid.cell_count <= 2_000_000
    if cells is None:
        cells = grid.all_cells() if enumerated else sample_cells(grid)
    areas = np.empty(len(cells))
    sides = np.empty((len(cells), 6))
    pent = np.empty(len(cells), dtype=bool)
    step = 100_000
    for s in range(0, len(cells), step):
        chunk = cells[s : s + step]
        areas[s : s + step] = grid.area_m2(chunk)
        sides[s : s + step] = grid.side_lengths_m(chunk)
        pent[s : s + step] = grid.is_pentagon(chunk)
        if progress:
            progress(min(s + step, len(cells)), len(cells))
    hexa = ~pent
    mean_side = np.nanmean(sides[hexa], axis=1) if hexa.any() else np.array([np.nan])

    def stat(fn, values: np.ndarray) -> float:
        return float(fn(values)) if values.size else float("nan")  # GP(1, 0) has no hexagons

    return Spread(
        cells=len(cells),
        enumerated=enumerated,
        hex_area_min_m2=stat(np.min, areas[hexa]),
        hex_area_max_m2=stat(np.max, areas[hexa]),
        hex_area_mean_m2=stat(np.mean, areas[hexa]),
        pent_area_min_m2=stat(np.min, areas[pent]),
        pent_area_max_m2=stat(np.max, areas[pent]),
        side_min_m=stat(np.nanmin, sides[hexa]),
        side_max_m=stat(np.nanmax, sides[hexa]),
        mean_side_min_m=stat(np.min, mean_side),
        mean_side_max_m=stat(np.max, mean_side),
    )

"""How good a hexagon map is: coverage of the cell and agreement with the ground truth.

Ground truth comes from the terrain geometry: a cell is occupied if its centre lies inside a rock,
boulder, rim or wall. Only cells whose centre is inside the hexagon count.

- coverage: share of the hexagon's cells the map classifies (free or occupied), in per mille.
  Rock interiors can never be seen, so a rocky cell stays below 1000; `coverage_free` counts the
  truly free cells only, which a complete exploration brings close to 1000.
- accuracy: share of classified cells classified right. A cell mapped free is right if it is
  truly free. A cell mapped occupied is right if a truly occupied cell lies within one cell of it:
  a lidar return lands on a rock's outline, and the cell holding that point may have its centre
  just outside the rock. `accuracy_strict` asks for the exact cell instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from sim.occupancy import OccupancyGrid
from sim.terrain import Terrain


@dataclass(frozen=True)
class MapQuality:
    cells: int  # cells of the hexagon
    known: int
    coverage_permille: float
    coverage_free_permille: float
    accuracy: float  # 0..1 over known cells, occupied within one cell counts as right
    accuracy_strict: float  # 0..1 over known cells, every cell must match exactly
    free_right: int
    free_wrong: int  # mapped free, truly occupied
    occupied_right: int
    occupied_wrong: int  # mapped occupied, no true obstacle within one cell

    def as_dict(self) -> dict[str, float | int]:
        return {
            "cells": self.cells,
            "known_cells": self.known,
            "coverage_permille": round(self.coverage_permille, 1),
            "coverage_free_permille": round(self.coverage_free_permille, 1),
            "accuracy": round(self.accuracy, 5),
            "accuracy_strict": round(self.accuracy_strict, 5),
            "free_right": self.free_right,
            "free_wrong": self.free_wrong,
            "occupied_right": self.occupied_right,
            "occupied_wrong": self.occupied_wrong,
        }


def ground_truth(terrain: Terrain, grid: OccupancyGrid) -> np.ndarray:
    """(ny, nx) bool: is the centre of each grid cell inside an obstacle."""
    return terrain.occupied(grid.cell_centres())


def map_quality(grid: OccupancyGrid, inside: np.ndarray, truth: np.ndarray) -> MapQuality:
    free, occ = grid.free() & inside, grid.occupied() & inside
    cells = int(inside.sum())
    known = int((free | occ).sum())
    truly_free = inside & ~truth
    near_truth = ndimage.binary_dilation(truth, structure=np.ones((3, 3), dtype=bool))
    free_right = int((free & ~truth).sum())
    occupied_right = int((occ & near_truth).sum())
    return MapQuality(
        cells=cells,
        known=known,
        coverage_permille=1000.0 * known / max(cells, 1),
        coverage_free_permille=1000.0
        * int((free | occ)[truly_free].sum())
        / max(int(truly_free.sum()), 1),
        accuracy=(free_right + occupied_right) / known if known else 0.0,
        accuracy_strict=(free_right + int((occ & truth).sum())) / known if known else 0.0,
        free_right=free_right,
        free_wrong=int((free & truth).sum()),
        occupied_right=occupied_right,
        occupied_wrong=int((occ & ~near_truth).sum()),
    )

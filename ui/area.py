"""The area of interest drawn on the dashboard: cells of the market's Goldberg grid in one frame.

By default the area is the robots' site (the cells they operate in) and one ring of cells
around it, drawn in the site's own flat frame (`sim.grid.frame_for_cells` of the site cells, the
frame the robots' poses are in). Any other area is a disk of cells around a chosen cell, in the
frame of that cell; pentagons come out with their five corners. Robot positions are carried from
the site frame to the area's frame through the sphere, so they stay right in any area.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from sim.grid import NO_CELL, GoldbergGrid, GridError, LocalFrame, frame_for_cells

MAX_RINGS = 10  # 331 cells: enough for an overview, small enough for a snappy SVG


@dataclass(frozen=True)
class Area:
    grid: GoldbergGrid
    frame: LocalFrame
    cells: np.ndarray  # uint64 ids, sorted
    polygons: list[np.ndarray]  # (n, 2) metres per cell, counter-clockwise
    site_cells: frozenset[int]
    centre: int | None = None  # the chosen cell of an area around a cell

    def to_json(self) -> dict:
        pent = self.grid.is_pentagon(self.cells)
        lat, lon = self.grid.cell_to_latlon(self.cells)
        all_xy = np.concatenate(self.polygons)
        lo, hi = all_xy.min(axis=0), all_xy.max(axis=0)
        olat, olon = self.frame.origin_latlon
        return {
            "grid": {"m": self.grid.m, "n": self.grid.n, "radius_m": self.grid.radius_m},
            "frame": {"origin_lat": olat, "origin_lon": olon},
            "centre": self.centre,
            "bbox": [float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])],
            "cells": [
                {
                    "id": int(c),
                    "polygon": np.round(poly, 4).tolist(),
                    "pentagon": bool(p),
                    "in_site": int(c) in self.site_cells,
                    "lat": round(float(la), 8),
                    "lon": round(float(lo_), 8),
                }
                for c, poly, p, la, lo_ in zip(
                    self.cells, self.polygons, pent, lat, lon, strict=True
                )
            ],
        }

    def project_from(self, source: LocalFrame, xy: np.ndarray) -> np.ndarray | None:
        """Points (N, 2) of frame `source` in this area's frame; None if they face away."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if source is self.frame or (
            np.allclose(source.origin, self.frame.origin)
            and np.allclose(source.east, self.frame.east)
        ):
            return xy
        try:
            x, y = self.frame.xyz_to_local(source.local_to_xyz(xy[:, 0], xy[:, 1]))
        except GridError:
            return None
        return np.stack([x, y], axis=1)


def _with_neighbours(grid: GoldbergGrid, cells: np.ndarray) -> np.ndarray:
    nb = grid.neighbors(cells).ravel()
    return np.union1d(cells, nb[nb != NO_CELL])


def site_frame(grid: GoldbergGrid, site_cells: Sequence[int]) -> LocalFrame:
    """The flat frame of a site: the one `sim.scenario` draws the site's cells (and the robots'
    poses) in."""
    return frame_for_cells(grid, np.asarray(list(site_cells), dtype=np.uint64))


def site_area(grid: GoldbergGrid, site_cells: Sequence[int], rings: int = 1) -> Area:
    """The site's cells and `rings` rings of cells around them, in the site's frame."""
    check_rings(rings)
    site = np.unique(np.asarray(list(site_cells), dtype=np.uint64))
    cells = site
    for _ in range(rings):
        cells = _with_neighbours(grid, cells)
    frame = site_frame(grid, site_cells)
    return Area(grid, frame, cells, frame.polygons(cells), frozenset(int(c) for c in site))


def area_around(
    grid: GoldbergGrid, centre: int, rings: int, site_cells: Iterable[int] = ()
) -> Area:
    """Every cell within `rings` steps of `centre`, in the frame of `centre`."""
    check_rings(rings)
    if not grid.is_valid(int(centre)):
        raise GridError(f"{centre} is not a cell of GP({grid.m}, {grid.n})")
    cells = grid.disk(int(centre), rings)
    frame = frame_for_cells(grid, np.asarray([int(centre)], dtype=np.uint64))
    site = frozenset(int(c) for c in site_cells)
    return Area(grid, frame, cells, frame.polygons(cells), site, centre=int(centre))


def check_rings(rings: int) -> None:
    if isinstance(rings, bool) or not isinstance(rings, int) or not 0 <= rings <= MAX_RINGS:
        raise GridError(f"rings must be an integer from 0 to {MAX_RINGS}, got {rings!r}")

"""Flat local frames: several cells drawn in one tangent plane, in metres.

The simulation is flat (the paper's "local flatness": a 4 m hexagon on a 1,737 km Moon bends away
from its tangent plane by about 5 micrometres). A LocalFrame is the east-north-up frame at one
point; points go to the plane by the gnomonic (central) projection, which maps great circles to
straight lines, so cell sides (arcs of great circles) are exactly straight in the frame and the
hexagons of neighbouring cells share their sides exactly. Distances in the frame differ from
distances on the sphere by a factor 1 + (d / R)^2 at distance d: 5e-12 at 4 m on the Moon.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.grid.grid import GoldbergGrid
from sim.grid.sphere import GridError, enu_axes, latlon_to_xyz, xyz_to_latlon


@dataclass(frozen=True)
class LocalFrame:
    """East-north-up tangent frame at `origin` on a sphere of `radius_m`.

    x points east, y north (metres in the tangent plane), z up. `cell` and `polygon` are set when
    the frame was made for one cell: its id and its corners in frame metres (counter-clockwise).
    """

    grid: GoldbergGrid
    origin: np.ndarray  # unit vector of the frame's origin
    east: np.ndarray
    north: np.ndarray
    up: np.ndarray
    cell: int | None = None
    polygon: np.ndarray | None = None

    @property
    def radius_m(self) -> float:
        return self.grid.radius_m

    @property
    def origin_latlon(self) -> tuple[float, float]:
        lat, lon = xyz_to_latlon(self.origin)
        return float(lat), float(lon)

    def xyz_to_local(self, xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Unit vectors (..., 3) -> (x, y) metres. Points must lie on the frame's hemisphere."""
        xyz = np.asarray(xyz, dtype=np.float64)
        h = xyz @ self.up
        if (h <= 0).any():
            raise GridError("point is 90 degrees or more from the frame origin")
        # (p - o) / (p . up) keeps full precision for points near the origin
        d = xyz - self.origin
        scale = self.radius_m / h
        return (d @ self.east) * scale, (d @ self.north) * scale

    def local_to_xyz(self, x, y) -> np.ndarray:
        """(x, y) metres in the tangent plane -> unit vectors (..., 3) on the sphere."""
        x = np.asarray(x, dtype=np.float64)[..., None] / self.radius_m
        y = np.asarray(y, dtype=np.float64)[..., None] / self.radius_m
        p = self.up + x * self.east + y * self.north
        return p / np.linalg.norm(p, axis=-1, keepdims=True)

    def to_local(self, lat_deg, lon_deg) -> tuple[np.ndarray, np.ndarray]:
        """Latitude/longitude in degrees -> (x, y) metres east and north of the origin."""
        return self.xyz_to_local(latlon_to_xyz(np.asarray(lat_deg), np.asarray(lon_deg)))

    def to_latlon(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """(x, y) metres -> latitude/longitude in degrees."""
        return xyz_to_latlon(self.local_to_xyz(x, y))

    def polygons(self, ids) -> list[np.ndarray]:
        """Each cell's corners as an (n, 2) array of frame metres, n = 6 (5 for pentagons)."""
        return cells_in_frame(self, ids)

    def cell_at(self, x, y) -> np.ndarray:
        """Cell ids of frame points (x, y) in metres."""
        return self.grid.xyz_to_cell(self.local_to_xyz(x, y))


def local_frame_at(grid: GoldbergGrid, xyz: np.ndarray) -> LocalFrame:
    """The frame at a point given as a unit vector."""
    xyz = np.asarray(xyz, dtype=np.float64)
    xyz = xyz / np.linalg.norm(xyz)
    east, north, up = enu_axes(xyz)
    return LocalFrame(grid=grid, origin=xyz, east=east, north=north, up=up)


def local_frame(grid: GoldbergGrid, cell) -> LocalFrame:
    """The frame at a cell's centre, with the cell's polygon in frame metres."""
    ids, scalar = grid._as_ids(cell)
    if not scalar and ids.size != 1:
        raise GridError("local_frame takes one cell id; use frame_for_cells for several")
    base = local_frame_at(grid, grid.cell_to_xyz(ids)[0])
    poly = cells_in_frame(base, ids)[0]
    return LocalFrame(
        grid=grid,
        origin=base.origin,
        east=base.east,
        north=base.north,
        up=base.up,
        cell=int(ids[0]),
        polygon=poly,
    )


def frame_for_cells(grid: GoldbergGrid, ids) -> LocalFrame:
    """One frame for a set of cells: origin at the (normalised) mean of their centres, or at
    the cell's centre when there is one cell."""
    arr, _ = grid._as_ids(ids)
    if arr.size == 0:
        raise GridError("frame_for_cells needs at least one cell id")
    if arr.size == 1:
        return local_frame(grid, arr[0])
    mean = grid.cell_to_xyz(arr).sum(axis=0)
    if np.linalg.norm(mean) < 1e-12:
        raise GridError("the cells are spread over the whole sphere: no common tangent plane")
    return local_frame_at(grid, mean)


def cells_in_frame(frame: LocalFrame, ids) -> list[np.ndarray]:
    """The polygons of cells `ids` in `frame`, as a list of (n, 2) arrays of metres (x east,
    y north), corners counter-clockwise, n = 6 for hexagons and 5 for pentagons."""
    arr, _ = frame.grid._as_ids(ids)
    corners = frame.grid.boundary_xyz(arr)  # (N, 6, 3), NaN row for pentagons
    flat = corners.reshape(-1, 3)
    ok = ~np.isnan(flat[:, 0])
    x = np.full(len(flat), np.nan)
    y = np.full(len(flat), np.nan)
    x[ok], y[ok] = frame.xyz_to_local(flat[ok])
    xy = np.stack([x, y], axis=1).reshape(len(arr), 6, 2)
    return [poly[~np.isnan(poly[:, 0])] for poly in xy]


@dataclass(frozen=True)
class HexPatch:
    """The paper's experiment area: a hexagon and its six neighbouring hexagons, in one frame."""

    centre: int
    cells: np.ndarray  # (7,) uint64: the centre first, then its neighbours counter-clockwise
    frame: LocalFrame  # at the centre cell's centre
    polygons: list[np.ndarray]  # seven (6, 2) arrays of frame metres, in `cells` order


def seven_hexagons(grid: GoldbergGrid, lat_deg: float, lon_deg: float) -> HexPatch:
    """The hexagon nearest to (lat, lon) whose six neighbours, and their neighbours, are all
    hexagons (so no pentagon is within two cells), with those neighbours."""
    start = np.uint64(grid.latlon_to_cell(lat_deg, lon_deg))
    pentagons = grid.pentagons()
    # a pentagon two cells away or closer spoils a candidate; search outwards ring by ring
    for k in range(0, 64):
        ring = grid.ring(start, k)
        for cell in ring:
            if not np.isin(grid.disk(cell, 2), pentagons).any():
                frame = local_frame(grid, cell)
                cells = np.concatenate([[cell], grid.neighbors(cell)]).astype(np.uint64)
                return HexPatch(
                    centre=int(cell),
                    cells=cells,
                    frame=frame,
                    polygons=cells_in_frame(frame, cells),
                )
        if ring.size == 0:
            break
    raise GridError(
        f"GP({grid.m}, {grid.n}) has no hexagon whose neighbours are all hexagons; use a finer grid"
    )

"""Goldberg polyhedron hex grid GP(m, n) for any spherical body, with stable 64-bit cell ids.

    from sim.grid import GoldbergGrid
    grid = GoldbergGrid.for_cell_size(1_737_400.0, 4.0)     # the Moon, 4 m hexagon edges
    ids = grid.latlon_to_cell(lats, lons)                    # numpy arrays in, uint64 out
    frame = local_frame(grid, ids[0])                         # flat east-north-up frame, metres

See sim/grid/README.md for the cell id layout, the projection and the measured figures.
"""

from sim.grid.bodies import BODIES, body_radius_m
from sim.grid.frame import (
    HexPatch,
    LocalFrame,
    cells_in_frame,
    frame_for_cells,
    local_frame,
    local_frame_at,
    seven_hexagons,
)
from sim.grid.grid import NO_CELL, GoldbergGrid, GridError, nominal_edge, xyz_to_latlon

__all__ = [
    "BODIES",
    "NO_CELL",
    "GoldbergGrid",
    "GridError",
    "HexPatch",
    "LocalFrame",
    "body_radius_m",
    "cells_in_frame",
    "frame_for_cells",
    "local_frame",
    "local_frame_at",
    "nominal_edge",
    "seven_hexagons",
    "xyz_to_latlon",
]

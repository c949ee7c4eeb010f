"""Command line: `python -m sim.grid` prints a grid's parameters, locates points, draws pictures.

python -m sim.grid --body moon --edge 4              # parameters, counts, spread of areas
python -m sim.grid --body moon --edge 4 --at -89.5 0 # the cell at a point, its neighbours
python -m sim.grid --body moon --edge 4 --cell 2304480217671
python -m sim.grid --m 5 --n 3 --radius-km 1       # any GP(m, n) on any sphere
python -m sim.grid --uniformity                      # hexagon area ratio, many sizes
python -m sim.grid --plot out/grid.png               # picture: small grids, 7 lunar hexagons
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from sim.grid.bodies import BODIES, body_radius_m
from sim.grid.grid import GoldbergGrid, GridError
from sim.grid.stats import measure


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m sim.grid",
        description="Goldberg polyhedron hex grid GP(m, n) on a sphere: parameters, cells, plots.",
    )
    p.add_argument("--body", default="moon", help=f"one of {', '.join(sorted(BODIES))}")
    p.add_argument("--radius-km", type=float, help="sphere radius in km (overrides --body)")
    p.add_argument("--edge", type=float, help="wanted hexagon edge in metres (default 4)")
    p.add_argument("--m", type=int, help="Goldberg parameter m (with --n, instead of --edge)")
    p.add_argument("--n", type=int, default=0, help="Goldberg parameter n (default 0)")
    p.add_argument("--at", nargs=2, type=float, metavar=("LAT", "LON"), help="cell at a point")
    p.add_argument("--cell", type=int, help="describe one cell id")
    p.add_argument("--no-spread", action="store_true", help="skip measuring areas and sides")
    p.add_argument(
        "--uniformity", action="store_true", help="hexagon area ratio over many grid sizes"
    )
    p.add_argument("--plot", metavar="PNG", help="write a picture of grids and 7 lunar hexagons")
    return p


def _grid(args: argparse.Namespace) -> GoldbergGrid:
    radius = args.radius_km * 1000.0 if args.radius_km is not None else body_radius_m(args.body)
    if args.m is not None:
        if args.edge is not None:
            raise GridError("give either --edge or --m/--n, not both")
        return GoldbergGrid(args.m, args.n, radius)
    if args.n:
        raise GridError("--n needs --m")
    return GoldbergGrid.for_cell_size(radius, 4.0 if args.edge is None else args.edge)


def _progress(done: int, total: int) -> None:
    print(f"\r  measuring cells: {done:,}/{total:,}", end="", file=sys.stderr, flush=True)
    if done == total:
        print(file=sys.stderr)


def _print_grid(grid: GoldbergGrid, args: argparse.Namespace) -> None:
    name = args.body if args.radius_km is None else "sphere"
    print(f"body            {name}, radius {grid.radius_m / 1000.0:,.3f} km")
    print(f"grid            GP({grid.m}, {grid.n}), class {grid.grid_class}, T = {grid.T:,}")
    print(f"cells           {grid.cell_count:,} = {grid.hexagon_count:,} hexagons + 12 pentagons")
    print(f"nominal edge    {grid.nominal_edge_m:.6f} m (regular hexagon of the mean cell area)")
    print(f"mean cell area  {grid.mean_area_m2:,.6f} m^2")
    print(f"cell id bits    tile:4 | i:{grid.id_bits} | j:{grid.id_bits}")
    if args.no_spread:
        return
    t0 = time.perf_counter()
    s = measure(grid, progress=_progress if grid.cell_count > 200_000 else None)
    how = (
        "cells (all)"
        if s.enumerated
        else "cells (sampled: near pentagons, face centres and edges, random)"
    )
    print(f"spread over     {s.cells:,} {how} ({time.perf_counter() - t0:.1f} s)")
    if s.hex_area_min_m2 == s.hex_area_min_m2:  # not NaN: there are hexagons
        print(
            f"hexagon area    {s.hex_area_min_m2:,.4f} .. {s.hex_area_max_m2:,.4f} m^2, "
            f"max/min {s.hex_area_ratio:.4f}"
        )
        print(f"hexagon sides   {s.side_min_m:,.4f} .. {s.side_max_m:,.4f} m")
        print(f"mean side       {s.mean_side_min_m:,.4f} .. {s.mean_side_max_m:,.4f} m per hexagon")
    print(
        f"pentagon area   {s.pent_area_min_m2:,.4f} .. {s.pent_area_max_m2:,.4f} m^2 "
        f"({s.pent_area_min_m2 / grid.mean_area_m2:.3f} of the mean cell)"
    )


def _print_cell(grid: GoldbergGrid, cell: int) -> None:
    lat, lon = grid.cell_to_latlon(np.uint64(cell))
    kind = "pentagon" if grid.is_pentagon(np.uint64(cell)) else "hexagon"
    print(f"cell            {cell} ({kind})")
    print(f"centre          lat {float(lat):.9f}, lon {float(lon):.9f}")
    print(f"area            {grid.area_m2(np.uint64(cell)):,.4f} m^2")
    sides = grid.side_lengths_m(np.uint64(cell))
    print(f"sides           {', '.join(f'{v:.4f}' for v in sides)} m")
    nbs = grid.neighbors(np.uint64(cell))
    print(f"neighbours      {' '.join(str(int(v)) for v in nbs)}")
    corners = grid.boundary(np.uint64(cell))
    print("corners         " + "; ".join(f"{a:.9f} {b:.9f}" for a, b in corners))


def _uniformity(radius_m: float) -> None:
    print("hexagon area max/min by full enumeration (equal-area Snyder placement):")
    sizes = [(m, 0) for m in (2, 3, 4, 5, 8, 16, 32, 64, 128, 256)]
    sizes += [(1, 1), (2, 1), (3, 2), (5, 5), (7, 3), (20, 7), (40, 23)]
    for m, n in sizes:
        grid = GoldbergGrid(m, n, radius_m)
        s = measure(grid)
        print(f"  GP({m:>3}, {n:>2})  {grid.cell_count:>9,} cells  max/min {s.hex_area_ratio:.4f}")
    moon = GoldbergGrid.for_cell_size(radius_m, 4.0)
    s = measure(moon)
    print(
        f"  GP({moon.m}, 0) ({moon.cell_count:,} cells, sampled at {s.cells:,}) "
        f"max/min {s.hex_area_ratio:.4f}"
    )


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.plot:
            from sim.grid.plot import write_picture

            write_picture(args.plot)
            print(f"wrote {args.plot}")
            return 0
        if args.uniformity:
            radius = args.radius_km * 1000.0 if args.radius_km else body_radius_m(args.body)
            _uniformity(radius)
            return 0
        grid = _grid(args)
        if args.cell is not None:
            if args.cell < 0 or not grid.is_valid(np.uint64(args.cell)):
                raise GridError(f"{args.cell} is not a cell id of GP({grid.m}, {grid.n})")
            _print_cell(grid, args.cell)
            return 0
        if args.at is not None:
            cell = int(grid.latlon_to_cell(*args.at))
            _print_cell(grid, cell)
            return 0
        _print_grid(grid, args)
        return 0
    except BrokenPipeError:  # e.g. piped into `head`
        sys.stderr.close()
        return 0
    except (GridError, KeyError, OSError) as exc:
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"error: {msg}", file=sys.stderr)
        return 2

"""Benchmark: the lunar 4 m Goldberg grid next to Uber's H3, in one run.

    .venv/bin/python benchmarks/grid_bench.py [--points 1000000] [--repeat 3]

Prints points per second for latlon_to_cell on a batch of uniformly random points (ours: one
vectorised call; H3 4.x: its scalar latlng_to_cell at resolution 12 in a loop, both its default
string API and its faster integer API), and the time per cell of boundary and neighbours. Each
figure is the best of --repeat runs, so that other load on the machine disturbs it least.
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time

import numpy as np

from sim.grid import GoldbergGrid

H3_RES = 12


def _best(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--points", type=int, default=1_000_000)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--cells", type=int, default=100_000, help="cells for boundary/neighbours")
    args = p.parse_args(argv)
    if args.points < 1 or args.repeat < 1 or args.cells < 1:
        print("error: --points, --repeat and --cells must be positive", file=sys.stderr)
        return 2
    try:
        import h3
        import h3.api.basic_int as h3_int
    except ImportError:
        print(
            "error: h3 is not installed (it is a dev dependency: pip install h3)", file=sys.stderr
        )
        return 2

    grid = GoldbergGrid.for_cell_size(1_737_400.0, 4.0)
    rng = np.random.default_rng(0)
    n = args.points
    lat = np.degrees(np.arcsin(rng.uniform(-1.0, 1.0, n)))
    lon = rng.uniform(-180.0, 180.0, n)
    lat_list, lon_list = lat.tolist(), lon.tolist()
    print(f"grid: {grid.describe()}; {n:,} random points, best of {args.repeat}")
    print(f"h3 {h3.__version__}, resolution {H3_RES}")

    grid.latlon_to_cell(lat[:10_000], lon[:10_000])  # warm up
    rows = []

    def ours() -> None:
        grid.latlon_to_cell(lat, lon)

    def ours_threads() -> None:
        grid.latlon_to_cell(lat, lon, workers=2)

    def h3_str() -> None:
        list(map(h3.latlng_to_cell, lat_list, lon_list, itertools.repeat(H3_RES, n)))

    def h3_int_api() -> None:
        list(map(h3_int.latlng_to_cell, lat_list, lon_list, itertools.repeat(H3_RES, n)))

    for name, fn in [
        ("sim.grid latlon_to_cell (1 thread)", ours),
        ("h3.latlng_to_cell (str ids, loop)", h3_str),
        ("h3.api.basic_int.latlng_to_cell (loop)", h3_int_api),
        ("sim.grid latlon_to_cell (2 threads)", ours_threads),
    ]:
        rate = n / _best(fn, args.repeat)
        rows.append((name, rate))
        print(f"  {name:<42} {rate / 1e6:6.2f} M points/s", flush=True)
    ours_rate = rows[0][1]
    h3_best = max(rows[1][1], rows[2][1])
    print(f"  single-thread speed-up over the faster H3 call: {ours_rate / h3_best:.2f}x")

    cells = grid.latlon_to_cell(lat[: args.cells], lon[: args.cells])
    h3_cells = [
        h3_int.latlng_to_cell(a, b, H3_RES) for a, b in zip(lat_list, lon_list, strict=False)
    ]
    h3_cells = h3_cells[: args.cells]
    one = cells[: min(2_000, args.cells)]
    h3_one = h3_cells[: len(one)]
    timings = [
        ("boundary, vectorised", lambda: grid.boundary(cells), len(cells)),
        ("neighbors, vectorised", lambda: grid.neighbors(cells), len(cells)),
        ("boundary, one id per call", lambda: [grid.boundary(c) for c in one], len(one)),
        ("neighbors, one id per call", lambda: [grid.neighbors(c) for c in one], len(one)),
        (
            "h3 cell_to_boundary, per call",
            lambda: [h3_int.cell_to_boundary(c) for c in h3_one],
            len(one),
        ),
        (
            "h3 grid_disk(c, 1), per call",
            lambda: [h3_int.grid_disk(c, 1) for c in h3_one],
            len(one),
        ),
    ]
    print("per cell:")
    for name, fn, count in timings:
        us = _best(fn, args.repeat) / count * 1e6
        print(f"  {name:<42} {us:8.2f} us/cell")
    return 0


if __name__ == "__main__":
    sys.exit(main())

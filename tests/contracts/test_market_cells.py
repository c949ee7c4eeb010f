"""The contract's cell id check against sim.grid's: the same cells, on every class of grid.

`create_job` and `publish_map` refuse an id that names no cell of the market's GP(m, n). The
contract cannot enumerate cells (the Moon has 10^12), so it tests the id's lattice coordinates
with unsigned arithmetic; this holds that test to the grid's own, id by id."""

from __future__ import annotations

import numpy as np
import pytest
from algopy import UInt64, arc4
from algopy_testing import algopy_testing_context
from hypothesis import given, settings
from hypothesis import strategies as st

from contracts.mapping_market.contract import is_cell
from contracts.mapping_market.types import Grid
from sim.grid.grid import GoldbergGrid
from sim.grid.ids import IdLayout

RADIUS = 1_737_400.0


def contract_says(m: int, n: int, cell_id: int) -> bool:
    grid = Grid(m=arc4.UInt64(m), n=arc4.UInt64(n), radius_m=arc4.UInt64(int(RADIUS)))
    return bool(is_cell(grid, UInt64(cell_id)))


@pytest.mark.parametrize(("m", "n"), [(1, 0), (2, 0), (3, 1), (2, 2), (4, 1), (5, 3), (7, 0)])
def test_every_id_up_to_the_last_tile_is_judged_as_the_grid_does(m: int, n: int) -> None:
    grid = GoldbergGrid(m, n, RADIUS)
    k = IdLayout(m, n).bits
    ids = np.arange(0, 13 << (2 * k), dtype=np.uint64)  # every id of tiles 0..12
    truth = grid.is_valid(ids)
    assert int(truth.sum()) == grid.cell_count  # every cell once, nothing else
    with algopy_testing_context():
        judged = [contract_says(m, n, int(i)) for i in ids]
    assert judged == [bool(t) for t in truth]


@settings(max_examples=300, deadline=None)
@given(
    m=st.integers(1, 400_000),
    n=st.integers(0, 200_000),
    raw=st.integers(0, 2**64 - 1),
    pick_cell=st.booleans(),
    data=st.data(),
)
def test_random_ids_on_large_grids(m: int, n: int, raw: int, pick_cell: bool, data) -> None:
    grid = GoldbergGrid(m, n, RADIUS)
    if pick_cell:  # a real cell: near the pole, on a diamond's edge, or anywhere
        lat = data.draw(st.floats(-90, 90))
        lon = data.draw(st.floats(-180, 180))
        raw = int(grid.latlon_to_cell(lat, lon))
    with algopy_testing_context():
        assert contract_says(m, n, raw) == bool(grid.is_valid(np.uint64(raw)))


def test_the_moon_grid_of_the_market() -> None:
    moon = GoldbergGrid.for_cell_size(RADIUS, 4.0)
    cell = int(moon.latlon_to_cell(-43.5, 11.3))
    with algopy_testing_context():
        assert contract_says(moon.m, moon.n, cell)
        assert not contract_says(moon.m, moon.n, 2**64 - 1)
        assert not contract_says(moon.m, moon.n, cell | (12 << (2 * IdLayout(moon.m, moon.n).bits)))

"""Cell ids: the documented bit layout, exactly one id per cell, every other number refused.

Fast on purpose (small grids, whole id spaces enumerated): these are the tests mutation testing
runs for the id code (`scripts/mutation.py`). The layout is pinned because ids name map NFTs on
chain: `id = tile << 2k | i << k | j`, k = bit_length(m + 2n) (sim/grid/ids.py).
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from sim.grid import GoldbergGrid, GridError
from sim.grid.ids import IdLayout

SMALL = [(1, 0), (2, 0), (1, 1), (2, 1), (3, 2), (1, 3)]


def _unit(xyz: np.ndarray) -> np.ndarray:
    return xyz / np.linalg.norm(xyz, axis=1, keepdims=True)


@pytest.fixture(scope="module", params=SMALL, ids=[f"GP{m}_{n}" for m, n in SMALL])
def grid(request) -> GoldbergGrid:
    return GoldbergGrid(*request.param, 1.0)


@pytest.fixture(scope="module")
def located(grid) -> np.ndarray:
    """The ids the grid gives to points all over the sphere: every cell, found by geometry."""
    points = _unit(np.random.default_rng(grid.T).normal(size=(60_000, 3)))
    return np.unique(grid.xyz_to_cell(points))


def test_the_bit_layout_is_the_documented_one():
    layout = IdLayout(3, 2)
    assert layout.bits == 3  # bit_length(3 + 2 * 2 = 7)
    assert IdLayout(1, 0).bits == 1 and IdLayout(8, 0).bits == 4 and IdLayout(302_078, 0).bits == 19
    tile, i, j = np.array([10, 0, 11]), np.array([5, 0, 0]), np.array([6, 0, 0])
    ids = layout.encode(tile, i, j)
    assert ids.dtype == np.uint64
    assert ids.tolist() == [10 << 6 | 5 << 3 | 6, 0, 11 << 6]
    back = layout.decode(ids)
    assert [a.tolist() for a in back] == [[10, 0, 11], [5, 0, 0], [6, 0, 0]]
    assert all(a.dtype == np.int64 for a in back)


def test_one_id_per_cell_and_every_id_names_its_cell(grid, located):
    assert len(located) == grid.cell_count  # every cell found, each under one id
    assert np.array_equal(located, grid.all_cells())
    assert np.array_equal(grid.xyz_to_cell(grid.cell_to_xyz(located)), located)
    assert grid.is_valid(located).all()


def test_no_other_number_is_a_cell(grid, located):
    space = np.arange(1 << (2 * grid.id_bits + 4), dtype=np.uint64)  # all 16 tile values
    valid = grid.is_valid(space)
    assert np.array_equal(space[valid], located)
    with pytest.raises(GridError, match=r"is not a cell id of GP"):
        grid.cell_to_xyz(space[~valid][:3])


def test_pentagons_are_the_poles_and_the_diamond_origins(grid, located):
    k, n = grid.id_bits, grid.n
    pentagons = grid.pentagons()
    expected = {0, 11 << 2 * k} | {(1 + d) << 2 * k | n << k for d in range(10)}
    assert pentagons[0] == 0 and pentagons[-1] == 11 << 2 * k  # N first, S last
    assert set(pentagons.tolist()) == expected
    is_pent = grid.is_pentagon(located)
    assert set(located[is_pent].tolist()) == expected
    pentagons[0] = 1  # a copy: the grid's own table is untouched
    assert grid.pentagons()[0] == 0


def test_scalars_in_scalars_out(grid, located):
    one = int(located[5])
    assert grid.is_valid(one) is True and grid.is_valid(np.uint64(one)) is True
    assert grid.is_valid(int(located.max()) + 1) is False
    assert grid.is_pentagon(0) is True and grid.is_pentagon(one) is (one in grid.pentagons())
    assert grid.cell_to_xyz(one).shape == (3,) and grid.cell_to_xyz([one]).shape == (1, 3)
    assert grid.is_valid(located.reshape(2, -1)).shape == (len(located),)


@pytest.mark.parametrize(
    ("ids", "message"),
    [
        (np.array([1.0, 2.0]), "cell ids must be integers, got dtype float64"),
        ("12", "cell ids must be integers, got dtype <U2"),
        (np.array([-1, 0]), "cell ids are never negative"),
        (-3, "cell ids are never negative"),
        (np.array([2**64], dtype=object), "cell ids must be unsigned 64-bit integers"),
        (np.array(["x"], dtype=object), "cell ids must be unsigned 64-bit integers"),
    ],
)
def test_what_is_not_an_id_is_refused_clearly(ids, message):
    grid = GoldbergGrid(2, 1, 1.0)
    with pytest.raises(GridError, match="^" + re.escape(message)):  # the message, not a part
        grid.is_valid(ids)


def test_python_integers_of_any_size_up_to_uint64_are_ids():
    grid = GoldbergGrid(2, 1, 1.0)
    cells = grid.all_cells()
    as_objects = np.array([int(c) for c in cells[:4]], dtype=object)
    assert grid.is_valid(as_objects).all()
    assert not grid.is_valid(np.array([2**64 - 1], dtype=object)).any()


@pytest.mark.parametrize(("m", "n"), [(2**25, 0), (2**24 + 3, 5)])
def test_grids_with_more_than_24_bit_fields_encode_exactly(m, n):
    """Fields over 24 bits leave float64's exact range for whole ids: the integer encoding."""
    grid = GoldbergGrid(m, n, 1.0)
    assert grid.id_bits > 24
    q = _unit(np.random.default_rng(m).normal(size=(2000, 3)))
    ids = grid.xyz_to_cell(q)
    assert grid.is_valid(ids).all()
    centres = grid.cell_to_xyz(ids)
    assert np.array_equal(grid.xyz_to_cell(centres), ids)
    step = 4.0 / np.sqrt(grid.T)  # a few cell widths on the unit sphere
    assert np.linalg.norm(centres - q, axis=1).max() < step
    tile = ids >> np.uint64(2 * grid.id_bits)
    assert set(tile.tolist()) <= set(range(1, 11))  # no random point is exactly a pole


def test_ids_past_2_to_the_53_stay_exact_and_integer():
    # k = 25: ids of the southern tiles pass 2^53, where a float64 cannot hold an odd j; each
    # cell's centre must still come back to its own id, as an unsigned integer
    grid = GoldbergGrid(2**24, 0, 1.0)
    assert grid.id_bits == 25
    tile, i, j = (
        np.array([8, 9, 10, 3]),
        np.array([2**23 + 5, 2**22 + 7, 2**23 + 1, 2**22 + 3]),
        (np.array([2**22 + 1, 2**21 + 3, 2**20 + 5, 2**21 + 1])),
    )
    ids = IdLayout(2**24, 0).encode(tile, i, j)
    assert (ids >= 2**53).sum() == 3
    back = grid.xyz_to_cell(grid.cell_to_xyz(ids))
    assert back.dtype == np.uint64 and back.tolist() == ids.tolist()
    small = GoldbergGrid(3, 2, 1.0)  # k = 3: the float64 shortcut, integers all the same
    assert small.xyz_to_cell(_unit(np.array([[0.3, 0.2, 0.9]]))).dtype == np.uint64


def test_a_list_with_bad_ids_names_the_first_of_them():
    grid = GoldbergGrid(2, 0, 1.0)
    with pytest.raises(GridError) as err:
        grid.cell_to_xyz(np.array([0, 2**40 + 3, 2**41 + 5], dtype=np.uint64))
    assert str(err.value) == f"{2**40 + 3} is not a cell id of GP(2, 0)"

"""The orderer measures a delivered map's coverage from the map file itself (agents.audit's
`measured_coverage`), instead of trusting the coverage the robot declares: a 60 % survey
claimed as full is rejected by this cheap check before any audit, an honest map is not."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from agents.audit import (
    COVERAGE_SLACK,
    GridMap,
    coverage_problem,
    measured_coverage,
)
from deploy.market import MOON_GRID
from market.client import goldberg_grid
from market.content import LocalContentStore
from market.metadata import MapFrame
from sim.external_map import cell_polygon
from sim.outputs import pgm_bytes

CELL = 1149014532339  # a cell of the agents' test site (the Moon at 4 m cells)
RESOLUTION = 0.05
SITE_CENTRE = (10.0, 20.0)  # where the cell's centre lies in the site's frame


@pytest.fixture(scope="module")
def polygon() -> np.ndarray:
    return cell_polygon(goldberg_grid(MOON_GRID), CELL)


def site_map(polygon: np.ndarray, known_share: float) -> tuple[np.ndarray, tuple[float, float]]:
    """A trinary map of the cell in the site's frame, free where x (west to east) is within
    the first `known_share` of the cell's width, unknown beyond; and its origin."""
    low = polygon.min(axis=0) + SITE_CENTRE - 0.5
    high = polygon.max(axis=0) + SITE_CENTRE + 0.5
    nx, ny = np.ceil((high - low) / RESOLUTION).astype(int)
    xs = low[0] + (np.arange(nx) + 0.5) * RESOLUTION - SITE_CENTRE[0]
    cut = polygon[:, 0].min() + known_share * np.ptp(polygon[:, 0])
    cells = np.where(np.broadcast_to(xs <= cut, (ny, nx)), 0, -1).astype(np.int16)
    return cells, (float(low[0]), float(low[1]))


def test_coverage_is_the_share_of_the_cell_the_map_classifies(polygon) -> None:
    full, origin = site_map(polygon, 1.0)
    assert measured_coverage(GridMap(full, origin, RESOLUTION, SITE_CENTRE), polygon) == 1000
    half, origin = site_map(polygon, 0.5)  # a hexagon is symmetric about its centre
    assert 485 <= measured_coverage(GridMap(half, origin, RESOLUTION, SITE_CENTRE), polygon) <= 515
    nothing, origin = site_map(polygon, -1.0)
    assert measured_coverage(GridMap(nothing, origin, RESOLUTION, SITE_CENTRE), polygon) == 0
    # misplaced (its frame names another centre): the map does not cover this cell
    astray = GridMap(full, origin, RESOLUTION, (SITE_CENTRE[0] + 10.0, SITE_CENTRE[1]))
    assert measured_coverage(astray, polygon) == 0


def test_a_claim_is_believed_within_the_slack_and_not_beyond() -> None:
    assert coverage_problem(declared=998, measured=993) is None  # an honest map's edge cells
    assert coverage_problem(declared=1000, measured=1000 - COVERAGE_SLACK) is None
    assert coverage_problem(declared=1000, measured=612) == (
        "the map file covers 612 per mille of the cell, not the 1000 it declares"
    )


def orderer_reading(tmp_path, cells: np.ndarray, origin: tuple[float, float], declared: int):
    """The orderer's coverage check over map files in a content store (its chain a stand-in
    that knows only the market's grid)."""
    from agents.orderer.agent import OrdererAgent

    store = LocalContentStore(tmp_path)
    yaml_text = (
        f"image: map.pgm\nmode: trinary\nresolution: {RESOLUTION}\n"
        f"origin: [{origin[0]}, {origin[1]}, 0.0]\nnegate: 0\noccupied_thresh: 0.65\n"
        "free_thresh: 0.196\n"
    )
    files = SimpleNamespace(pgm=store.put(pgm_bytes(cells)), yaml=store.put(yaml_text.encode()))
    meta = SimpleNamespace(
        frame=MapFrame("site", SITE_CENTRE),
        files=files,
        quality=SimpleNamespace(coverage_permille=declared),
    )
    orderer = object.__new__(OrdererAgent)
    orderer.store = store
    orderer.market = SimpleNamespace(goldberg_grid=lambda: goldberg_grid(MOON_GRID))
    return orderer.coverage_problems(meta, CELL)


def test_the_orderer_rejects_a_60_percent_survey_claimed_full(tmp_path, polygon) -> None:
    partial, origin = site_map(polygon, 0.6)
    [problem] = orderer_reading(tmp_path, partial, origin, declared=1000)
    assert problem.startswith("the map file covers 6") and "not the 1000 it declares" in problem


def test_the_orderer_believes_an_honest_full_map(tmp_path, polygon) -> None:
    full, origin = site_map(polygon, 1.0)
    assert orderer_reading(tmp_path, full, origin, declared=1000) == []
    partial, origin = site_map(polygon, 0.6)  # a partial map that says so is believed too
    measured = measured_coverage(GridMap(partial, origin, RESOLUTION, SITE_CENTRE), polygon)
    assert orderer_reading(tmp_path, partial, origin, declared=measured) == []


def test_an_unreadable_map_file_is_a_problem(tmp_path, polygon) -> None:
    full, origin = site_map(polygon, 1.0)
    store = LocalContentStore(tmp_path)
    from agents.orderer.agent import OrdererAgent

    meta = SimpleNamespace(
        frame=MapFrame("site", SITE_CENTRE),
        files=SimpleNamespace(pgm=store.put(b"not a pgm"), yaml=store.put(b"image: x\n")),
        quality=SimpleNamespace(coverage_permille=1000),
    )
    orderer = object.__new__(OrdererAgent)
    orderer.store = store
    orderer.market = SimpleNamespace(goldberg_grid=lambda: goldberg_grid(MOON_GRID))
    [problem] = orderer.coverage_problems(meta, CELL)
    assert problem.startswith("the map file cannot be read:")

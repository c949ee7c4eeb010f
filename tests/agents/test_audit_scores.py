"""The audit's arithmetic (agents.audit), offline: the sample spots both parties recompute from
the dispute's mix, and the per-spot acceptance index an auditor reports.

One rocky cell of the paper's flower (seed 7, h5) is mapped by two robots from opposite
depots: r1's map is the delivered one, r2's survey plays the auditor. The cheats are made from
real maps: random bytes, a random grid, the cell painted free (a robot that never came), a
neighbour's map (as delivered, and shifted onto the cell), a 60 % survey claimed as full.
"""

from __future__ import annotations

import numpy as np
import pytest

from agents.audit import (
    TOLERANCE_M,
    GridMap,
    audit_scores,
    grown_occupied,
    passes,
    read_delivered,
    sample_spots,
)
from deploy.market import DEFAULT_DISPUTE_RULES as RULES
from sim.outputs import map_yaml, pgm_bytes

# Three simulated surveys (about 15 s on a quiet machine), made once: the module's tests share
# one xdist worker, so the module fixture is not built again on the other.
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("audit_surveys")]

MIXES = [bytes([k]) * 32 for k in range(40)]
CELL = "h5"


def alone(robot: str):
    """The paper's scenario with only `robot`'s body in it (each agent simulates only its own:
    a robot standing in the cell would be a rock in the other's map)."""
    from sim.scenario import default_scenario
    from sim.world import build_world

    world = build_world(default_scenario(seed=7))
    for name in [n for n in world.robots if n != robot]:
        other = world.robots.pop(name)
        world.space.remove(other.body, other.shape)
    return world


@pytest.fixture(scope="module")
def surveys():
    from sim.jobs import map_hexagon

    world = alone("r1")
    delivered = map_hexagon(world, "r1", CELL, 0.05)
    auditor = map_hexagon(alone("r2"), "r2", CELL, 0.05)
    neighbour = map_hexagon(world, "r1", "h4", 0.05)
    return world, delivered, auditor, neighbour


def placed(result, cells=None, centre=None) -> GridMap:
    """A mapping result as a GridMap over the cell's frame (centred on its hexagon)."""
    cells = result.map_trinary() if cells is None else cells
    centre = result.hexagon.polygon.mean(axis=0) if centre is None else centre
    return GridMap(
        cells.astype(np.int16), result.grid.origin, result.grid.resolution, tuple(centre)
    )


def cell_polygon(result) -> np.ndarray:
    return result.hexagon.polygon - result.hexagon.polygon.mean(axis=0)


def verdicts(auditor: GridMap, delivered: GridMap | None, polygon) -> list[bool]:
    """The market's verdict on the delivered map for each of the 40 mixes."""
    grown = None if delivered is None else grown_occupied(delivered, TOLERANCE_M)
    out = []
    for mix in MIXES:
        spots = sample_spots(mix, polygon, int(RULES.spots))
        scores = audit_scores(auditor, delivered, spots, near_occupied=grown)
        out.append(passes([s.score for s in scores], RULES))
    return out


def test_spots_are_the_same_for_everyone_and_change_with_the_mix() -> None:
    polygon = np.array(
        [[2.0, 0.0], [1.0, 1.7], [-1.0, 1.7], [-2.0, 0.0], [-1.0, -1.7], [1.0, -1.7]]
    )
    first = sample_spots(b"\x01" * 32, polygon, 8)
    assert np.array_equal(first, sample_spots(b"\x01" * 32, polygon.copy(), 8))
    assert not np.allclose(first, sample_spots(b"\x02" * 32, polygon, 8))
    from sim.geometry import points_in_polygon

    assert first.shape == (8, 2) and points_in_polygon(first, polygon).all()
    many = sample_spots(b"\x03" * 32, polygon, 32)  # they spread over the whole cell
    assert (many[:, 0] > 0).sum() > 8 and (many[:, 0] < 0).sum() > 8


def test_an_honest_map_passes_and_scores_high(surveys) -> None:
    _, delivered, auditor, _ = surveys
    spots = sample_spots(MIXES[0], cell_polygon(delivered), 8)
    scores = [s.score for s in audit_scores(placed(auditor), placed(delivered), spots)]
    assert min(scores) >= RULES.spot_pass, scores
    assert all(verdicts(placed(auditor), placed(delivered), cell_polygon(delivered)))


def test_the_honest_map_read_back_from_its_files_scores_the_same(surveys) -> None:
    _, delivered, auditor, _ = surveys
    centre = tuple(delivered.hexagon.polygon.mean(axis=0))
    read = read_delivered(
        pgm_bytes(delivered.map_trinary()), map_yaml("map.pgm", delivered.grid), centre
    )
    spots = sample_spots(MIXES[1], cell_polygon(delivered), 8)
    direct = audit_scores(placed(auditor), placed(delivered), spots)
    assert [s.score for s in audit_scores(placed(auditor), read, spots)] == [
        s.score for s in direct
    ]


def test_random_bytes_and_a_random_grid_fail(surveys) -> None:
    _, delivered, auditor, _ = surveys
    from agents.audit import AuditError

    with pytest.raises(AuditError):
        read_delivered(bytes(range(1, 33)), b"image: map.pgm\nresolution: 0.001\n", (0.0, 0.0))
    polygon = cell_polygon(delivered)
    assert not any(verdicts(placed(auditor), None, polygon))  # unreadable: agrees nowhere
    rng = np.random.default_rng(3)
    noise = rng.choice(np.array([-1, 0, 100]), delivered.grid.shape)
    noise[~delivered.inside] = -1
    assert not any(verdicts(placed(auditor), placed(delivered, noise), polygon))


def test_a_cell_painted_free_fails(surveys) -> None:
    """A robot that never came and declares the whole cell free: the rocks the auditor sees
    are missing from it."""
    _, delivered, auditor, _ = surveys
    painted = np.where(delivered.inside, 0, -1)
    assert not any(verdicts(placed(auditor), placed(delivered, painted), cell_polygon(delivered)))


def test_a_neighbours_map_fails_as_delivered_and_shifted(surveys) -> None:
    """As delivered it covers none of the spots; shifted onto the cell, its rocks are not the
    cell's, which most audits see (3 of 40 sample draws here land only on open ground)."""
    _, delivered, auditor, neighbour = surveys
    polygon = cell_polygon(delivered)
    as_is = placed(neighbour, centre=delivered.hexagon.polygon.mean(axis=0))
    assert not any(verdicts(placed(auditor), as_is, polygon))  # it covers none of the spots
    shifted = placed(neighbour)  # its own cell's centre declared as ours: the rocks differ
    assert 1 - np.mean(verdicts(placed(auditor), shifted, polygon)) >= 0.9


def test_a_60_percent_survey_claimed_as_full_fails_most_audits(surveys) -> None:
    """The part never surveyed is unknown: the spots there score 0. With 8 spots and 7 needed,
    a fraction f = 0.4 of the cell missing fails unless at most one spot falls there:
    1 - 0.6^8 - 8 x 0.4 x 0.6^7 = 0.89 of audits."""
    _, delivered, auditor, _ = surveys
    cells = delivered.map_trinary()
    x = delivered.grid.cell_centres()[..., 0]
    cells[x > np.quantile(x[delivered.inside], 0.6)] = -1
    failed = 1 - np.mean(
        verdicts(placed(auditor), placed(delivered, cells), cell_polygon(delivered))
    )
    assert failed >= 0.75, failed


def test_the_auditor_drives_to_the_spots_and_its_survey_scores_the_maps(surveys) -> None:
    """The auditor's own mission (agents.auditor): from its depot to the sample spots only;
    its map of them passes the honest map and fails the cell painted free."""
    from agents.auditor import score_delivery, survey_spots

    _, delivered, _, _ = surveys
    world = alone("r2")
    hexagon = world.hexagon(CELL)
    centre = hexagon.polygon.mean(axis=0)
    spots = sample_spots(MIXES[2], cell_polygon(delivered), int(RULES.spots))
    survey = survey_spots(world, "r2", hexagon, spots + centre, 0.05)
    assert survey.reached == len(spots)
    assert survey.distance_m < 2 * delivered.distance_m  # a short mission, not a cover tour
    honest, problem = score_delivery(survey, tuple(centre), spots, lambda: placed(delivered))
    assert not problem and passes([s.score for s in honest], RULES), honest
    painted = placed(delivered, np.where(delivered.inside, 0, -1))
    lazy, _ = score_delivery(survey, tuple(centre), spots, lambda: painted)
    assert not passes([s.score for s in lazy], RULES)
    unreadable, problem = score_delivery(
        survey, tuple(centre), spots, lambda: read_delivered(b"junk", b"x", (0, 0))
    )
    assert problem and [s.score for s in unreadable] == [0] * len(spots)

"""A robot prices an audit like a job before it joins the audit pool: the market's audit fee
must cover the cost function's cost of driving to the sample spots of the site's cells."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from agents.auditor import audit_estimate, audit_fee_problem, tour_length
from agents.cost import CostModel
from agents.robot.retry import Backoff
from agents.site import load_site, robot_world
from deploy.market import DEFAULT_DISPUTE_RULES as RULES
from fleet.folder import RobotSpecEntry, SiteSpec, write_site
from sim.external_map import cell_polygon
from sim.grid import GoldbergGrid, seven_hexagons

MOON = GoldbergGrid.for_cell_size(1_737_400.0, 4.0)
CELLS = [int(c) for c in seven_hexagons(MOON, -5.0, 33.0).cells]  # the agents' test site
FEE = int(RULES.audit_fee)


def test_the_tour_is_nearest_next_in_straight_lines() -> None:
    assert tour_length(np.zeros(2), np.array([[3.0, 4.0]])) == pytest.approx(5.0)
    # from the origin: (1, 0) first, then (4, 0), then (4, 3): 1 + 3 + 3
    spots = np.array([[4.0, 3.0], [1.0, 0.0], [4.0, 0.0]])
    assert tour_length(np.zeros(2), spots) == pytest.approx(7.0)


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("site") / "site.toml"
    write_site(path, SiteSpec(cells=CELLS, seed=5), [RobotSpecEntry("west", "W", (-11, 0, 0))])
    return path


def site_cells(site_path: Path):
    site = load_site(site_path)
    world = robot_world(site, "west")
    cells = []
    for cell in site.cell_ids:
        polygon = cell_polygon(MOON, cell)
        offset = world.hexagon(site.hexagon_of(cell)).polygon.mean(axis=0) - polygon.mean(axis=0)
        cells.append((polygon, offset))
    return np.array(world.robot("west").estimate().xy), cells


def test_the_default_robot_is_paid_for_its_audits_and_a_costly_one_is_not(site) -> None:
    start, cells = site_cells(site)
    cheap = audit_estimate(CostModel.from_config({}), start, cells, int(RULES.spots))
    # 8 spots of one of seven 4 m cells, from a depot 11 m west of the site
    assert 10 < cheap.mean_distance_m < 40
    assert cheap.mean_microalgo <= cheap.max_microalgo < FEE
    assert audit_fee_problem(fee=FEE, estimate=cheap) is None
    costly = CostModel.from_config({"fee_microalgo_per_j": 400.0})  # energy 4x dearer
    dear = audit_estimate(costly, start, cells, int(RULES.spots))
    assert dear.mean_microalgo == pytest.approx(4 * cheap.mean_microalgo, abs=4)  # rounding
    assert audit_fee_problem(fee=FEE, estimate=dear) == (
        f"the audit fee 0.300000 ALGO does not cover our average audit "
        f"({dear.mean_microalgo / 1e6:.6f} ALGO for {dear.mean_distance_m:.0f} m)"
    )


def robot_in(site_path: Path, tmp_path: Path, cost: str):
    """A robot agent with an [audit] table, its market a stand-in that records a join."""
    from agents.robot.agent import RobotAgent
    from agents.robot.config import load_robot_config
    from agents.robot.readiness import Smoothed

    config = tmp_path / "west.toml"
    config.write_text(
        f'name = "west"\ncompany = "W"\nsite = "{site_path}"\n[audit]\nenabled = true\n'
        f'[cost]\n{cost}\n[account]\nmnemonic_env = "X"\n'
    )
    joined: list[str] = []
    robot = object.__new__(RobotAgent)
    robot.config = load_robot_config(config)
    robot.address, robot.grid = "WEST", MOON
    robot.site = load_site(site_path)
    robot.world = robot_world(robot.site, "west")
    robot.audit_join, robot._audit_declined, robot.send_time = Backoff(), None, Smoothed(0.5)
    robot.market = SimpleNamespace(
        auditor=lambda address: None,
        dispute_rules=RULES,
        join_audit_pool=lambda sender: joined.append(sender),
    )
    return robot, joined


def test_a_robot_joins_the_pool_only_when_the_fee_pays(site, tmp_path) -> None:
    robot, joined = robot_in(site, tmp_path, "margin = 1.0")
    assert robot._audit_duty(current=1) == "joined the audit pool (stake 1000000 microalgo)"
    assert joined == ["WEST"]
    robot, joined = robot_in(site, tmp_path, "fee_microalgo_per_j = 400.0")
    said = robot._audit_duty(current=1)
    assert said.startswith("not joining the audit pool: the audit fee 0.300000 ALGO does not")
    assert robot._audit_duty(current=2) is None and joined == []  # said once, not retried

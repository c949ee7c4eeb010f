"""Small problems for the experiment tests: the paper's scenario, and an open-ground copy of it
(no rocks) where a simulated job takes a fraction of a second."""

from __future__ import annotations

import dataclasses

import pytest

from experiments.problem import Planning, Problem, default_costs
from sim.scenario import Scenario, default_scenario
from sim.terrain import TerrainParams


@pytest.fixture(scope="session")
def paper_scenario() -> Scenario:
    return default_scenario()


@pytest.fixture(scope="session")
def open_paper_scenario() -> Scenario:
    return dataclasses.replace(default_scenario(), terrain=TerrainParams.open(), name="open paper")


def make_problem(scenario: Scenario, hexagons: tuple[str, ...], seed: int = 5, **kw) -> Problem:
    return Problem(scenario, default_costs([r.name for r in scenario.robots]), hexagons, seed, **kw)


@pytest.fixture
def problem_of():
    """problem_of(scenario, hexagons, seed=5, **kw) -> (Problem, Planning)."""

    def make(scenario: Scenario, hexagons: tuple[str, ...], seed: int = 5, **kw):
        p = make_problem(scenario, hexagons, seed, **kw)
        return p, Planning(p)

    return make

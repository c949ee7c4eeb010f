"""Shared fixtures for the simulation tests: small worlds and mapping runs done once per session."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from sim.jobs import MappingResult, map_hexagon
from sim.scenario import Scenario, default_scenario, open_scenario
from sim.world import build_world


def mapped(scenario: Scenario, hexagon: str = "h0", robot: str = "r1") -> MappingResult:
    return map_hexagon(build_world(scenario), robot, hexagon)


@pytest.fixture(scope="session")
def map_in_fresh_world() -> Callable[..., MappingResult]:
    """mapped(scenario, hexagon="h0", robot="r1"): build the world and map one hexagon."""
    return mapped


@pytest.fixture(scope="session")
def open_centroids() -> MappingResult:
    return mapped(open_scenario(mode="centroids"))


@pytest.fixture(scope="session")
def open_frontier() -> MappingResult:
    return mapped(open_scenario(mode="frontier"))


@pytest.fixture(scope="session")
def rocky_h4() -> MappingResult:
    """r1 maps hexagon h4 of the paper's default scenario (rocks and crater rims)."""
    return mapped(default_scenario(seed=7), "h4")

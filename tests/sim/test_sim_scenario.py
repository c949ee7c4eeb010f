"""Scenario files: both formats, both ways to give a hexagon, and clear errors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from sim.scenario import (
    ScenarioError,
    default_scenario,
    load_scenario,
    scenario_from_dict,
    scenario_to_dict,
)

TOML = """
name = "two cells"
seed = 42
mode = "frontier"
resolution_m = 0.1

[terrain]
rock_density_per_m2 = 0.01

[[hexagons.cells]]
id = "a"
centre = [0.0, 0.0]
edge_m = 2.0

[[hexagons.cells]]
id = "b"
polygon = [[4, 0], [5, 0], [5, 1], [4, 1]]

[[robots]]
name = "scout"
start = [-3.0, 0.5, 90.0]
jobs = ["b", "a"]
[robots.spec]
max_speed_mps = 0.2
[robots.spec.power]
idle_w = 2.5
"""


def test_toml_scenario(tmp_path: Path) -> None:
    p = tmp_path / "s.toml"
    p.write_text(TOML)
    s = load_scenario(p)
    assert (s.name, s.seed, s.mode, s.resolution_m) == ("two cells", 42, "frontier", 0.1)
    a, b = s.hexagons
    assert a.area == pytest.approx(1.5 * math.sqrt(3) * 4)
    assert b.area == pytest.approx(1.0)
    r = s.robots[0]
    assert r.name == "scout" and r.jobs == ("b", "a")
    assert r.pose.theta == pytest.approx(math.pi / 2)
    assert r.spec.max_speed_mps == 0.2 and r.spec.power.idle_w == 2.5
    assert s.terrain.rock_density_per_m2 == 0.01


def test_json_round_trip(tmp_path: Path) -> None:
    s = default_scenario(seed=3)
    p = tmp_path / "s.json"
    p.write_text(json.dumps(scenario_to_dict(s)))
    back = load_scenario(p)
    assert back.seed == 3 and back.mode == s.mode and back.terrain == s.terrain
    assert [h.id for h in back.hexagons] == [h.id for h in s.hexagons]
    for h1, h2 in zip(back.hexagons, s.hexagons, strict=True):
        np.testing.assert_allclose(h1.polygon, h2.polygon, atol=1e-6)
    for a, b in zip(back.robots, s.robots, strict=True):
        assert (a.name, a.pose.x, a.pose.y) == (b.name, b.pose.x, b.pose.y)
        assert a.pose.theta == pytest.approx(b.pose.theta, abs=1e-12)
    assert back.robots[0].spec == s.robots[0].spec


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"hexagons": {"layout": "flower"}}, "robots"),
        ({"robots": [{"start": [0, 0, 0]}]}, "hexagons"),
        ({"hexagons": {"layout": "square"}, "robots": [{"start": [0, 0, 0]}]}, "layout"),
        ({"hexagons": {"layout": "flower"}, "robots": [{"start": [0, 0]}]}, "start"),
        (
            {"hexagons": {"layout": "flower"}, "robots": [{"start": [0, 0, 0], "jobs": ["zz"]}]},
            "zz",
        ),
        (
            {"hexagons": {"layout": "flower"}, "robots": [{"start": [0, 0, 0]}], "mode": "spiral"},
            "mode",
        ),
        (
            {"hexagons": {"layout": "flower"}, "robots": [{"start": [0, 0, 0]}], "colour": 1},
            "colour",
        ),
        (
            {
                "hexagons": {"layout": "flower"},
                "robots": [{"start": [0, 0, 0], "spec": {"max_speed_mps": "fast"}}],
            },
            "max_speed_mps",
        ),
        (
            {
                "hexagons": {"cells": [{"id": "x", "centre": [0, 0]}]},
                "robots": [{"start": [0, 0, 0]}],
            },
            "edge_m",
        ),
        (
            {
                "hexagons": {"layout": "flower"},
                "robots": [{"start": [0, 0, 0]}],
                "terrain": {"rocks": 3},
            },
            "rocks",
        ),
    ],
)
def test_bad_scenarios_name_the_problem(data: dict, message: str) -> None:
    with pytest.raises(ScenarioError, match=message):
        scenario_from_dict(data)


def test_bad_files(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="not found"):
        load_scenario(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("seed = = 1")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(bad)
    other = tmp_path / "s.yaml"
    other.write_text("a: 1")
    with pytest.raises(ScenarioError, match=".toml or .json"):
        load_scenario(other)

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


SHIPPED = Path(__file__).resolve().parents[2] / "sim" / "scenarios"


@pytest.mark.parametrize("name", ["paper", "moon_grid", "open_hexagon"])
def test_shipped_scenarios_build_and_price(name: str) -> None:
    from sim.estimate import plan_job
    from sim.world import build_world

    s = load_scenario(SHIPPED / f"{name}.toml")
    world = build_world(s)
    for h in s.hexagons:
        job = plan_job(world, s.robots[0].name, h.id, s.mode)
        assert job.distance_m > 0 and job.unreachable == 0


def test_paper_file_is_the_builtin_default() -> None:
    a, b = load_scenario(SHIPPED / "paper.toml"), default_scenario()
    assert (a.name, a.seed, a.mode, a.robots, a.terrain) == (
        b.name,
        b.seed,
        b.mode,
        b.robots,
        b.terrain,
    )
    for h1, h2 in zip(a.hexagons, b.hexagons, strict=True):
        assert h1.id == h2.id
        np.testing.assert_allclose(h1.polygon, h2.polygon)


def test_grid_layout_takes_seven_goldberg_cells() -> None:
    from sim.grid import GoldbergGrid, body_radius_m, seven_hexagons

    s = load_scenario(SHIPPED / "moon_grid.toml")
    patch = seven_hexagons(GoldbergGrid.for_cell_size(body_radius_m("moon"), 4.0), 10.0, 20.0)
    assert [h.id for h in s.hexagons] == [str(int(c)) for c in patch.cells]
    middle = s.hexagons[0]
    np.testing.assert_allclose(middle.centre, [0.0, 0.0], atol=1e-3)  # the frame of the middle cell
    for h, poly in zip(s.hexagons, patch.polygons, strict=True):
        assert len(h.polygon) == 6
        assert 30 < h.area < 52  # about 3 sqrt(3) / 2 * 4^2 = 41.6 m^2, Goldberg cells vary
        np.testing.assert_allclose(sorted(map(tuple, h.polygon)), sorted(map(tuple, poly)))
    for h in s.hexagons[1:]:
        shared = [v for v in h.polygon if np.min(np.linalg.norm(middle.polygon - v, axis=1)) < 1e-6]
        assert len(shared) == 2
    with pytest.raises(ScenarioError, match="unknown body"):
        scenario_from_dict(
            {
                "hexagons": {"layout": "grid", "body": "pluto", "near": [0, 0]},
                "robots": [{"start": [0, 0, 0]}],
            }
        )

"""Scenarios: which hexagons, what terrain, which robots where, in a TOML or JSON file.

A scenario file looks like this (every key optional except hexagons and robots; JSON has the same
structure):

    name = "two robots, seven hexagons"
    seed = 7
    resolution_m = 0.05          # map resolution the jobs ask for
    mode = "centroids"           # or "frontier"
    margin_m = 3.0               # flat ground kept around the hexagons and starts

    [terrain]                    # any TerrainParams field, or preset = "open"
    rock_density_per_m2 = 0.04

    [hexagons]                   # either a layout ...
    layout = "flower"            # the paper's seven adjacent hexagons, regular
    edge_m = 4.0
    centre = [0.0, 0.0]
    # ... or cells of the Goldberg grid (sim.grid), in the east-north frame of their centre:
    # layout = "grid"
    # body = "moon"              # or radius_m = 1737400.0
    # edge_m = 4.0               # the grid GP(m, n) with cells of about this edge
    # near = [10.0, 20.0]        # lat, lon: seven adjacent hexagons there, or
    # cells = [1149015056629]    # explicit cell ids
    # ... or a list of cells, each by polygon or by centre + edge:
    # [[hexagons.cells]]
    # id = "a"
    # centre = [0.0, 0.0]
    # edge_m = 4.0
    # rotation_deg = 0.0
    # [[hexagons.cells]]
    # id = "b"
    # polygon = [[x, y], ...]    # metres, in the common flat frame

    [[robots]]
    name = "r1"
    start = [-12.0, 0.0, 0.0]    # x_m, y_m, heading_deg
    jobs = ["h1", "h0"]          # optional: the hexagons this robot maps, in order
    [robots.spec]                # optional: any RobotSpec field; tables lidar, power, odometry
    max_speed_mps = 0.22

Every mistake raises `ScenarioError` with one line naming the key.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sim.geometry import Hexagon, Pose, hexagon_flower, regular_hexagon
from sim.lidar import LidarSpec
from sim.robot import OdometryNoise, PowerModel, RobotSpec
from sim.terrain import TerrainParams

MODES = ("centroids", "frontier")


class ScenarioError(ValueError):
    """A scenario that cannot be used; the message names the offending key."""


@dataclass(frozen=True)
class RobotStart:
    name: str
    pose: Pose
    spec: RobotSpec = field(default_factory=RobotSpec)
    jobs: tuple[str, ...] = ()


@dataclass(frozen=True)
class Scenario:
    name: str
    seed: int
    hexagons: tuple[Hexagon, ...]
    robots: tuple[RobotStart, ...]
    terrain: TerrainParams = field(default_factory=TerrainParams)
    resolution_m: float = 0.05
    mode: str = "centroids"
    margin_m: float = 3.0
    nav_resolution_m: float = 0.05  # the robots' own map, used for planning
    physics_dt: float = 0.05  # a robot moves at most 1.1 cm per step

    def __post_init__(self) -> None:
        if not self.hexagons:
            raise ScenarioError("scenario has no hexagons")
        if not self.robots:
            raise ScenarioError("scenario has no robots")
        ids = [h.id for h in self.hexagons]
        if len(set(ids)) != len(ids):
            raise ScenarioError(f"hexagon ids repeat: {ids}")
        names = [r.name for r in self.robots]
        if len(set(names)) != len(names):
            raise ScenarioError(f"robot names repeat: {names}")
        for r in self.robots:
            for j in r.jobs:
                if j not in ids:
                    raise ScenarioError(f"robot {r.name}: job {j!r} is not a hexagon id {ids}")
        if self.mode not in MODES:
            raise ScenarioError(f"mode must be one of {MODES}, got {self.mode!r}")
        if not 0.005 <= self.resolution_m <= 1.0:
            raise ScenarioError(f"resolution_m must be in [0.005, 1], got {self.resolution_m}")
        if not 0.02 <= self.nav_resolution_m <= 0.5:
            raise ScenarioError("nav_resolution_m must be in [0.02, 0.5]")
        if self.margin_m < 0.5:
            raise ScenarioError("margin_m must be >= 0.5")
        if not 0.001 <= self.physics_dt <= 0.05:
            raise ScenarioError("physics_dt must be in [0.001, 0.05] s")


def default_scenario(seed: int = 7, mode: str = "centroids") -> Scenario:
    """Two robots either side of the paper's seven adjacent 4 m hexagons on rocky ground."""
    return Scenario(
        name="paper: two robots, seven 4 m hexagons",
        seed=seed,
        hexagons=tuple(hexagon_flower(4.0)),
        robots=(
            RobotStart("r1", Pose(-11.5, -1.0, 0.0)),
            RobotStart("r2", Pose(11.5, 1.0, math.pi)),
        ),
        mode=mode,
    )


def open_scenario(
    edge_m: float = 4.0, seed: int = 1, mode: str = "centroids", start: Pose | None = None
) -> Scenario:
    """One hexagon on obstacle-free ground, one robot at its west corner (tests, benchmarks)."""
    return Scenario(
        name="one open hexagon",
        seed=seed,
        hexagons=(regular_hexagon("h0", (0.0, 0.0), edge_m),),
        robots=(RobotStart("r1", start or Pose(-edge_m - 0.5, 0.0, 0.0)),),
        terrain=TerrainParams.open(),
        mode=mode,
        margin_m=1.5,
    )


def load_scenario(path: str | Path) -> Scenario:
    """Read a .toml or .json scenario file."""
    p = Path(path)
    if not p.is_file():
        raise ScenarioError(f"scenario file not found: {p}")
    try:
        if p.suffix == ".toml":
            data = tomllib.loads(p.read_text())
        elif p.suffix == ".json":
            data = json.loads(p.read_text())
        else:
            raise ScenarioError(f"scenario file must end in .toml or .json: {p}")
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as e:
        raise ScenarioError(f"{p}: not valid {p.suffix[1:].upper()}: {e}") from None
    return scenario_from_dict(data, source=str(p))


def scenario_from_dict(data: dict[str, Any], source: str = "scenario") -> Scenario:
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: top level must be a table/object")
    known = {"name", "seed", "resolution_m", "mode", "margin_m", "nav_resolution_m", "physics_dt"}
    _no_unknown(data, known | {"terrain", "hexagons", "robots"}, source)
    try:
        kwargs = {k: data[k] for k in known if k in data}
        if "seed" in kwargs and not isinstance(kwargs["seed"], int):
            raise ScenarioError(f"{source}: seed must be an integer")
        return Scenario(
            name=str(kwargs.pop("name", Path(source).stem)),
            seed=int(kwargs.pop("seed", 0)),
            hexagons=tuple(_hexagons(data.get("hexagons"), source)),
            robots=tuple(_robots(data.get("robots"), source)),
            terrain=_terrain(data.get("terrain", {}), source),
            **kwargs,
        )
    except ScenarioError:
        raise
    except (TypeError, ValueError) as e:
        raise ScenarioError(f"{source}: {e}") from None


def _no_unknown(d: dict[str, Any], allowed: set[str], where: str) -> None:
    extra = sorted(set(d) - allowed)
    if extra:
        raise ScenarioError(f"{where}: unknown key(s) {extra}; allowed: {sorted(allowed)}")


def _terrain(d: dict[str, Any], source: str) -> TerrainParams:
    if not isinstance(d, dict):
        raise ScenarioError(f"{source}: terrain must be a table")
    d = dict(d)
    preset = d.pop("preset", None)
    base = TerrainParams.open() if preset == "open" else TerrainParams()
    if preset not in (None, "open", "default"):
        raise ScenarioError(f"{source}: terrain.preset must be 'open' or 'default'")
    return _replace(base, d, f"{source}: terrain")


def _replace(obj: Any, d: dict[str, Any], where: str) -> Any:
    """dataclasses.replace with the keys checked and numbers checked."""
    names = {f.name: f for f in dataclasses.fields(obj)}
    _no_unknown(d, set(names), where)
    changes: dict[str, Any] = {}
    for k, v in d.items():
        current = getattr(obj, k)
        if dataclasses.is_dataclass(current):
            if not isinstance(v, dict):
                raise ScenarioError(f"{where}.{k} must be a table")
            changes[k] = _replace(current, v, f"{where}.{k}")
        elif isinstance(current, (bool, str)):
            if not isinstance(v, type(current)):
                raise ScenarioError(f"{where}.{k} must be a {type(current).__name__}")
            changes[k] = v
        elif isinstance(current, (int, float)):
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ScenarioError(f"{where}.{k} must be a number, got {v!r}")
            changes[k] = type(current)(v)
        else:
            changes[k] = v
    try:
        return dataclasses.replace(obj, **changes)
    except ValueError as e:
        raise ScenarioError(f"{where}: {e}") from None


def _xy(v: Any, where: str, n: int = 2) -> list[float]:
    if (
        not isinstance(v, (list, tuple))
        or len(v) != n
        or not all(
            isinstance(a, (int, float)) and not isinstance(a, bool) and math.isfinite(a) for a in v
        )
    ):
        raise ScenarioError(f"{where} must be a list of {n} numbers, got {v!r}")
    return [float(a) for a in v]


def _hexagons(d: Any, source: str) -> list[Hexagon]:
    where = f"{source}: hexagons"
    if not isinstance(d, dict):
        raise ScenarioError(f"{where} must be a table with 'layout' or 'cells'")
    if d.get("layout") == "grid":
        return _grid_hexagons(d, where)
    _no_unknown(d, {"layout", "edge_m", "centre", "cells"}, where)
    if "layout" in d:
        if d["layout"] != "flower":
            raise ScenarioError(f"{where}.layout must be 'flower' or 'grid', got {d['layout']!r}")
        edge = d.get("edge_m", 4.0)
        if not isinstance(edge, (int, float)) or edge <= 0:
            raise ScenarioError(f"{where}.edge_m must be a positive number")
        centre = _xy(d.get("centre", [0.0, 0.0]), f"{where}.centre")
        return hexagon_flower(float(edge), (centre[0], centre[1]))
    cells = d.get("cells")
    if not isinstance(cells, list) or not cells:
        raise ScenarioError(
            f"{where} needs layout = 'flower' or a non-empty [[hexagons.cells]] list"
        )
    out = []
    for i, c in enumerate(cells):
        w = f"{where}.cells[{i}]"
        if not isinstance(c, dict):
            raise ScenarioError(f"{w} must be a table")
        _no_unknown(c, {"id", "polygon", "centre", "edge_m", "rotation_deg"}, w)
        cid = str(c.get("id", f"h{i}"))
        if "polygon" in c:
            poly = c["polygon"]
            if not isinstance(poly, list) or len(poly) < 3:
                raise ScenarioError(f"{w}.polygon needs at least 3 [x, y] vertices")
            out.append(Hexagon(cid, np.array([_xy(v, f"{w}.polygon vertex") for v in poly])))
        elif "centre" in c and "edge_m" in c:
            centre = _xy(c["centre"], f"{w}.centre")
            edge = c["edge_m"]
            if not isinstance(edge, (int, float)) or edge <= 0:
                raise ScenarioError(f"{w}.edge_m must be a positive number")
            rot = math.radians(float(c.get("rotation_deg", 0.0)))
            out.append(regular_hexagon(cid, (centre[0], centre[1]), float(edge), rot))
        else:
            raise ScenarioError(f"{w} needs 'polygon' or both 'centre' and 'edge_m'")
    return out


def _grid_hexagons(d: dict[str, Any], where: str) -> list[Hexagon]:
    """Cells of the Goldberg grid, drawn in one flat frame (imported only when asked for)."""
    _no_unknown(d, {"layout", "body", "radius_m", "edge_m", "near", "cells"}, where)
    try:
        from sim.grid import GoldbergGrid, GridError, body_radius_m, frame_for_cells, seven_hexagons
    except ImportError as e:
        raise ScenarioError(
            f"{where}: layout 'grid' needs sim.grid, which failed to import: {e}"
        ) from None
    edge = d.get("edge_m", 4.0)
    if isinstance(edge, bool) or not isinstance(edge, (int, float)) or edge <= 0:
        raise ScenarioError(f"{where}.edge_m must be a positive number")
    try:
        if "radius_m" in d:
            radius = float(d["radius_m"])
        else:
            radius = body_radius_m(str(d.get("body", "moon")))
        grid = GoldbergGrid.for_cell_size(radius, float(edge))
        if "cells" in d:
            ids = d["cells"]
            if not isinstance(ids, list) or not ids or not all(isinstance(i, int) for i in ids):
                raise ScenarioError(f"{where}.cells must be a non-empty list of integer cell ids")
            polygons = frame_for_cells(grid, ids).polygons(ids)
        else:
            lat, lon = _xy(d.get("near"), f"{where}.near ([lat_deg, lon_deg])")
            patch = seven_hexagons(grid, lat, lon)
            ids, polygons = [int(c) for c in patch.cells], patch.polygons
    except ScenarioError:
        raise
    except (GridError, KeyError, ValueError) as e:
        raise ScenarioError(f"{where}: {e.args[0] if isinstance(e, KeyError) else e}") from None
    return [Hexagon(str(i), np.asarray(p, float)) for i, p in zip(ids, polygons, strict=True)]


def _robots(d: Any, source: str) -> list[RobotStart]:
    where = f"{source}: robots"
    if not isinstance(d, list) or not d:
        raise ScenarioError(f"{where} must be a non-empty list of [[robots]] tables")
    out = []
    for i, r in enumerate(d):
        w = f"{where}[{i}]"
        if not isinstance(r, dict):
            raise ScenarioError(f"{w} must be a table")
        _no_unknown(r, {"name", "start", "jobs", "spec"}, w)
        x, y, heading = _xy(r.get("start"), f"{w}.start ([x_m, y_m, heading_deg])", 3)
        spec = RobotSpec()
        if "spec" in r:
            if not isinstance(r["spec"], dict):
                raise ScenarioError(f"{w}.spec must be a table")
            spec = _replace(spec, r["spec"], f"{w}.spec")
        jobs = r.get("jobs", [])
        if not isinstance(jobs, list):
            raise ScenarioError(f"{w}.jobs must be a list of hexagon ids")
        out.append(
            RobotStart(
                str(r.get("name", f"r{i + 1}")),
                Pose(x, y, math.radians(heading)),
                spec,
                tuple(str(j) for j in jobs),
            )
        )
    return out


def scenario_to_dict(s: Scenario) -> dict[str, Any]:
    """The scenario as plain data (written next to the outputs, loadable as JSON)."""

    def plain(obj: Any) -> Any:
        return (
            {f.name: plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
            if (dataclasses.is_dataclass(obj))
            else obj
        )

    return {
        "name": s.name,
        "seed": s.seed,
        "resolution_m": s.resolution_m,
        "mode": s.mode,
        "margin_m": s.margin_m,
        "nav_resolution_m": s.nav_resolution_m,
        "physics_dt": s.physics_dt,
        "terrain": plain(s.terrain),
        "hexagons": {"cells": [{"id": h.id, "polygon": h.polygon.tolist()} for h in s.hexagons]},
        "robots": [
            {
                "name": r.name,
                "start": [r.pose.x, r.pose.y, math.degrees(r.pose.theta)],
                "jobs": list(r.jobs),
                "spec": plain(r.spec),
            }
            for r in s.robots
        ],
    }


__all__ = [
    "MODES",
    "RobotStart",
    "Scenario",
    "ScenarioError",
    "default_scenario",
    "load_scenario",
    "open_scenario",
    "scenario_from_dict",
    "scenario_to_dict",
    "LidarSpec",
    "OdometryNoise",
    "PowerModel",
]

"""The operating area that robots and orderers share: Goldberg cells, terrain and depots.

Every agent loads the same site file (a `sim.scenario` TOML: grid cells, terrain seed, and the
depot pose of every robot of every company), so that each robot process simulates the same Moon:
terrain comes from the seed and the depots, never from which process builds it. A robot process
keeps only its own body in its world; the others are simulated by their own agents.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from agents.config import load_toml
from agents.errors import ConfigError
from sim.geometry import Pose
from sim.scenario import Scenario, ScenarioError, scenario_from_dict
from sim.world import World, build_world


@dataclass(frozen=True)
class Site:
    path: Path
    data: dict[str, Any]
    scenario: Scenario
    cell_by_hexagon: dict[str, int] = field(default_factory=dict)

    @property
    def cell_ids(self) -> list[int]:
        return sorted(self.cell_by_hexagon.values())

    def hexagon_of(self, cell_id: int) -> str | None:
        """The simulation's hexagon id of a market cell, or None if it is outside the site."""
        key = str(cell_id)
        return key if key in self.cell_by_hexagon else None

    def robot_names(self) -> list[str]:
        return [r.name for r in self.scenario.robots]

    def depot(self, robot_name: str) -> Pose:
        for r in self.scenario.robots:
            if r.name == robot_name:
                return r.pose
        raise ConfigError(f"site {self.path}: no robot named {robot_name!r} ({self.robot_names()})")


def load_site(path: str | Path) -> Site:
    path = Path(path)
    data = load_toml(path)
    try:
        scenario = scenario_from_dict(data, source=str(path))
    except ScenarioError as exc:
        raise ConfigError(str(exc)) from None
    if data.get("hexagons", {}).get("layout") != "grid":
        raise ConfigError(
            f"{path}: a market site needs [hexagons] layout = 'grid' (cells of the Goldberg grid)"
        )
    cells = {h.id: int(h.id) for h in scenario.hexagons}
    return Site(path=path, data=data, scenario=scenario, cell_by_hexagon=cells)


def robot_world(site: Site, robot_name: str, pose: Pose | None = None) -> World:
    """The site's world with only `robot_name`'s body in it (at `pose` if given, e.g. where the
    robot's last job left it before a restart)."""
    site.depot(robot_name)  # a clear error for an unknown name
    world = build_world(site.scenario)
    for name in list(world.robots):
        if name != robot_name:
            other = world.robots.pop(name)
            world.space.remove(other.body, other.shape)
    if pose is not None:
        world.robots[robot_name].reset_pose(pose)
    return world

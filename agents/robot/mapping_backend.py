"""How a robot agent makes the map of a cell it won: a pluggable mapping backend.

    [mapping]
    backend = "simulation"           # default: drive through the cell in the pymunk simulation
    # backend = "external"           # deliver the map a real robot's SLAM made (sim.external_map)
    live = "127.0.0.1:8765"          # simulation only: serve each drive to Foxglove (sim.live)
    live_speed = 4.0                 #   simulated seconds per wall second while serving

    [mapping.external]               # backend = "external"
    maps_dir = "incoming"            # where the robot's maps arrive, one per cell, as
                                     #   <cell id>/ (a rosbag2 bag), <cell id>.mcap, <cell id>.db3,
                                     #   <cell id>.yaml (map_server) or <cell id>/map.yaml
    topic = "/map"                   # the bag's nav_msgs/OccupancyGrid topic
    wait_s = 30.0                    # how long one attempt waits for the map (the agent retries)
    frame_pose = [0.0, 0.0, 0.0]     # optional: x, y (m), yaw (deg) of the map's frame in the
                                     #   cell's frame, when the bag has no transform for it
    accuracy_m = 0.05                # optional: the map's position accuracy, for the NFT metadata
                                     #   (default: one map cell)

Every backend answers `make_map(cell_id, resolution_mm, min_coverage, map_dir)` with the map
files (map.pgm, map.yaml, preview.png, metrics.json, bag/), the figures the agent records and
prices with, and where the robot ended, so the agent delivers every map the same way.

An external map is placed in the cell's own frame (`cell_<id>`: east-north at the cell's
centre, `sim.grid.local_frame`), checked against the order (resolution, coverage) and cut to
the cell. Its map.yaml is then moved into the site's flat frame, like a simulated map's. A map
that fails the checks is renamed `<name>.rejected` with the reason beside it in
`<name>.rejected.txt`, so the operator sees why and the next attempt waits for a new one.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import numpy as np

from agents.robot.config import SIMULATION, BackendConfig, RobotConfig
from agents.robot.state import MappedJob
from sim.geometry import Pose
from sim.grid import GoldbergGrid
from sim.jobs import map_hexagon
from sim.outputs import write_outputs

if TYPE_CHECKING:
    from agents.site import Site
    from sim.world import World

MapMade = tuple[dict[str, Path], MappedJob, Pose]


class MappingBackend(Protocol):
    def make_map(
        self, cell_id: int, resolution_mm: int, min_coverage: int, map_dir: Path
    ) -> MapMade: ...


def backend_for(
    config: RobotConfig, world: World, site: Site, grid: GoldbergGrid
) -> MappingBackend:
    """The backend a robot's config names. `grid` is the market's Goldberg grid (m, n, radius)."""
    chosen = getattr(config, "backend", SIMULATION)
    if chosen.kind == "external":
        return ExternalBackend(config, chosen, world, site, grid)
    return SimulationBackend(config, chosen, world, site)


class SimulationBackend:
    """Drive through the cell in the simulation (a second, frontier pass if the first one misses
    the coverage) and write the map files."""

    def __init__(
        self, config: RobotConfig, backend: BackendConfig, world: World, site: Site
    ) -> None:
        self.config, self.world, self.site = config, world, site
        self.live = None
        if backend.live is not None:
            from sim.live import LiveView

            host, port = backend.live
            self.live = LiveView(world, host, port, backend.live_speed, name=config.name)

    def make_map(
        self, cell_id: int, resolution_mm: int, min_coverage: int, map_dir: Path
    ) -> MapMade:
        hexagon = self.site.hexagon_of(cell_id)
        resolution_m = resolution_mm / 1000.0
        name, mode = self.config.name, self.config.mode
        started = time.time()
        result = map_hexagon(self.world, name, hexagon, resolution_m, mode, on_tick=self.live)
        if result.quality.coverage_permille < min_coverage:
            again = map_hexagon(
                self.world, name, hexagon, resolution_m, "frontier", on_tick=self.live
            )
            if again.quality.coverage_permille > result.quality.coverage_permille:
                result = again
        wall = time.time() - started
        path = [[round(float(x), 3), round(float(y), 3)] for _, x, y, _ in result.trajectory[::10]]
        paths = write_outputs(result, map_dir)
        real = self.config.cost.real_cost(result.energy_j, result.time_s)
        mapped = MappedJob(
            distance_m=round(result.distance_m, 3),
            time_s=round(result.time_s, 2),
            energy_j=round(result.energy_j, 2),
            coverage_permille=int(result.quality.coverage_permille),
            accuracy=round(float(result.quality.accuracy), 4),
            odometry_error_m=round(float(result.odometry_error_m), 4),
            path=path,
            wall_s=round(wall, 3),
            real_cost_microalgo=real.cost_microalgo,
        )
        return paths, mapped, result.end_pose


class ExternalBackend:
    """Deliver the map a real robot made: wait for it in the drop folder, import it for the cell
    (sim.external_map), write the same files a simulated job leaves."""

    def __init__(
        self,
        config: RobotConfig,
        backend: BackendConfig,
        world: World,
        site: Site,
        grid: GoldbergGrid,
    ) -> None:
        self.config, self.backend, self.world, self.site = config, backend, world, site
        self.grid = grid
        assert backend.maps_dir is not None
        self.maps_dir = backend.maps_dir

    def find(self, cell_id: int) -> Path | None:
        d = self.maps_dir
        for p in (
            d / str(cell_id),
            d / f"{cell_id}.mcap",
            d / f"{cell_id}.db3",
            d / f"{cell_id}.yaml",
        ):
            if p.is_dir():
                if (p / "metadata.yaml").is_file():
                    return p
                if (p / "map.yaml").is_file():
                    return p / "map.yaml"
            elif p.is_file():
                return p
        return None

    def _wait_for(self, cell_id: int) -> Path:
        deadline = time.monotonic() + self.backend.wait_s
        while True:
            found = self.find(cell_id)
            if found is not None:
                return found
            # Stop waiting when the agent's main thread is gone (the process is exiting).
            if time.monotonic() >= deadline or not threading.main_thread().is_alive():
                raise FileNotFoundError(
                    f"no map of cell {cell_id} in {self.maps_dir} yet (waited {self.backend.wait_s:g} s)"
                )
            time.sleep(0.5)

    def make_map(
        self, cell_id: int, resolution_mm: int, min_coverage: int, map_dir: Path
    ) -> MapMade:
        from sim.estimate import plan_job
        from sim.external_map import (
            ExternalMapError,
            MapRequirement,
            cell_polygon,
            fit_to_cell,
            read_map,
            write_cell_map,
        )

        started = time.time()
        hexagon_id = self.site.hexagon_of(cell_id)
        if hexagon_id is None:
            raise ExternalMapError(f"cell {cell_id} is not a cell of the site {self.site.path}")
        hexagon = self.world.hexagon(hexagon_id)
        polygon = cell_polygon(self.grid, cell_id)
        offset = hexagon.polygon.mean(axis=0) - polygon.mean(axis=0)  # cell frame -> site frame
        moved = hexagon.polygon - offset
        if (
            len(moved) != len(polygon)
            or np.abs(moved[:, None] - polygon[None]).sum(-1).min(1).max() > 1e-3
        ):
            raise ExternalMapError(
                f"cell {cell_id}: the site's polygon is not the market grid's cell; "
                "site and market disagree about the grid"
            )
        source = self._wait_for(cell_id)
        try:
            src = read_map(source, self.backend.topic)
            cm = fit_to_cell(
                src,
                cell_id,
                polygon,
                MapRequirement(resolution_mm, min_coverage),
                self.backend.frame_pose,
            )
        except ExternalMapError as exc:
            rejected = source.with_name(source.name + ".rejected")
            source.rename(rejected)
            rejected.with_name(rejected.name + ".txt").write_text(f"{exc}\n")
            raise
        paths = write_cell_map(cm, map_dir, offset=(float(offset[0]), float(offset[1])))
        robot = self.world.robot(self.config.name)
        if cm.end_pose is not None:
            end = Pose(cm.end_pose.x + offset[0], cm.end_pose.y + offset[1], cm.end_pose.theta)
        else:  # no odometry: the robot is taken to stand at the cell's centre
            end = Pose(float(hexagon.centre[0]), float(hexagon.centre[1]), robot.pose.theta)
        if cm.distance_m is not None:
            distance, time_s, source_of = cm.distance_m, cm.time_s or 0.0, "odometry"
        else:
            planned = plan_job(self.world, robot, hexagon, self.config.mode)
            distance, time_s, source_of = planned.distance_m, planned.time_s, "plan"
        robot.reset_pose(end)  # the next bids are priced from where the real robot stands
        energy = distance * self.config.cost.params.energy_j_per_m
        real = self.config.cost.real_cost(energy, time_s)
        path = [
            [round(float(x + offset[0]), 3), round(float(y + offset[1]), 3)]
            for x, y in cm.trajectory[::10]
        ]
        mapped = MappedJob(
            distance_m=round(distance, 3),
            time_s=round(time_s, 2),
            energy_j=round(energy, 2),
            coverage_permille=int(cm.coverage_permille),
            accuracy=None,  # no ground truth outside the simulation
            odometry_error_m=self.backend.accuracy_m
            if self.backend.accuracy_m is not None
            else cm.resolution,
            path=path,
            wall_s=round(time.time() - started, 3),
            real_cost_microalgo=real.cost_microalgo,
            backend="external",
            source=str(source),
            distance_from=source_of,
        )
        return paths, mapped, end

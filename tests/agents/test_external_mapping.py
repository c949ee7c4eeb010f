"""A robot agent whose maps come from a real robot's SLAM (backend "external"): the backend's
config, its import into the site (files, figures, where the robot ends), its refusals, and on
the devnet a map from a bag delivered, validated by the orderer and paid."""

from __future__ import annotations

import hashlib
import threading
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
import yaml
from fixtures.slam_bag import write_slam_bag
from market_harness import TWO_ROBOTS, fees_since, live_market, step_until, wait_until

from agents.errors import ConfigError
from agents.make_or_buy import Order
from agents.orderer.state import JobState
from agents.robot.config import load_robot_config
from agents.robot.mapping_backend import ExternalBackend, SimulationBackend, backend_for
from agents.robot.state import JobPhase
from agents.site import load_site, robot_world
from fleet.folder import RobotSpecEntry, SiteSpec, toml_text, write_site
from market.client import Status, Windows
from sim.external_map import ExternalMapError, MapRequirement, import_map
from sim.geometry import Pose
from sim.grid import GoldbergGrid, seven_hexagons

MOON = GoldbergGrid.for_cell_size(1_737_400.0, 4.0)
CELLS = [int(c) for c in seven_hexagons(MOON, -5.0, 33.0).cells]  # the harness's site
REQ = MapRequirement(resolution_mm=50, min_coverage_permille=900)


def _robot(tmp_path: Path, mapping: dict) -> Path:
    robots = (RobotSpecEntry("west", "West Robotics", (-11.0, 0.0, 0.0)),)
    write_site(tmp_path / "site.toml", SiteSpec(cells=CELLS, seed=5), robots)
    config = {
        "name": "west",
        "company": "West Robotics",
        "site": "site.toml",
        "account": {"mnemonic_env": "UNUSED"},
        "mapping": mapping,
    }
    path = tmp_path / "west.toml"
    path.write_text(toml_text(config))
    return path


def _backend(tmp_path: Path, **external) -> ExternalBackend:
    path = _robot(
        tmp_path, {"backend": "external", "external": {"maps_dir": "incoming", **external}}
    )
    config = load_robot_config(path)
    site = load_site(config.site_path)
    backend = backend_for(config, robot_world(site, "west"), site, MOON)
    assert isinstance(backend, ExternalBackend)
    return backend


def test_config_names_the_backend_and_refuses_what_cannot_work(tmp_path: Path) -> None:
    plain = load_robot_config(_robot(tmp_path, {"mode": "centroids"}))
    assert plain.backend.kind == "simulation" and plain.backend.live is None
    live = load_robot_config(_robot(tmp_path, {"live": "0.0.0.0:9000", "live_speed": 10.0}))
    assert live.backend.live == ("0.0.0.0", 9000) and live.backend.live_speed == 10.0
    ext = load_robot_config(
        _robot(
            tmp_path,
            {
                "backend": "external",
                "external": {"maps_dir": "in", "frame_pose": [1.0, 2.0, 90.0], "wait_s": 3},
            },
        )
    )
    assert ext.backend.kind == "external" and ext.backend.maps_dir == tmp_path / "in"
    assert ext.backend.frame_pose.theta == pytest.approx(np.pi / 2) and ext.backend.wait_s == 3.0
    for mapping, why in (
        ({"backend": "external"}, "needs \\[mapping.external\\] maps_dir"),
        ({"backend": "slam"}, "'backend' must be one of simulation, external"),
        ({"live": "8765"}, "'live' must be host:port"),
        ({"backend": "external", "external": {"maps_dir": "in", "dir": "x"}}, "unknown key 'dir'"),
    ):
        with pytest.raises(ConfigError, match=why):
            load_robot_config(_robot(tmp_path, mapping))
    site = load_site(plain.site_path)
    assert isinstance(backend_for(plain, robot_world(site, "west"), site, MOON), SimulationBackend)


def test_an_external_map_lands_in_the_site_like_a_simulated_one(tmp_path: Path) -> None:
    backend = _backend(tmp_path)
    cell = CELLS[0]
    write_slam_bag(tmp_path / "incoming" / str(cell), cell, Pose(0.35, -0.6, 0.0))
    paths, mapped, end = backend.make_map(cell, 50, 900, tmp_path / "maps" / "job-1")
    assert {"pgm", "yaml", "png", "json", "bag"} <= set(paths)
    # The same map the pure import makes, its YAML moved into the site's flat frame.
    cm, alone = import_map(tmp_path / "incoming" / str(cell), MOON, cell, REQ, tmp_path / "alone")
    assert paths["pgm"].read_bytes() == alone["pgm"].read_bytes()
    hexagon = backend.world.hexagon(str(cell))
    offset = hexagon.polygon.mean(axis=0) - cm.polygon.mean(axis=0)
    meta = yaml.safe_load(paths["yaml"].read_text())
    np.testing.assert_allclose(meta["origin"][:2], np.array(cm.origin) + offset, atol=1e-6)
    assert meta["origin"][0] <= hexagon.bbox[0] and meta["origin"][1] <= hexagon.bbox[1]
    # Figures from the bag's odometry; the robot now stands where the real one stopped.
    assert mapped.coverage_permille == 1000 and mapped.backend == "external"
    assert mapped.distance_m == pytest.approx(6.0) and mapped.time_s == pytest.approx(60.0)
    assert mapped.distance_from == "odometry" and mapped.accuracy is None
    assert mapped.odometry_error_m == pytest.approx(0.05)  # one map cell, none declared
    assert mapped.energy_j == pytest.approx(6.0 * backend.config.cost.params.energy_j_per_m)
    expected_end = np.array([-3.0 + 6.0 + 0.35, 0.5 - 0.6]) + offset
    np.testing.assert_allclose([end.x, end.y], expected_end, atol=1e-6)
    robot = backend.world.robot("west")
    np.testing.assert_allclose([robot.pose.x, robot.pose.y], expected_end, atol=1e-6)


def test_a_map_that_fails_is_set_aside_with_the_reason_and_a_late_map_is_waited_for(
    tmp_path: Path,
) -> None:
    backend = _backend(tmp_path, wait_s=20.0)
    cell = CELLS[1]
    write_slam_bag(tmp_path / "incoming" / str(cell), cell, Pose(0.0, 0.0, 0.0), res=0.1)
    with pytest.raises(ExternalMapError, match="coarser"):
        backend.make_map(cell, 50, 900, tmp_path / "maps" / "job-2")
    rejected = tmp_path / "incoming" / f"{cell}.rejected"
    assert (
        rejected.is_dir()
        and "coarser" in (tmp_path / "incoming" / f"{cell}.rejected.txt").read_text()
    )
    assert not (tmp_path / "incoming" / str(cell)).exists()

    # The next attempt waits for the new map: it arrives a moment later, as a single .mcap file.
    def drop() -> None:
        time.sleep(1.5)
        write_slam_bag(tmp_path / "staging", cell, Pose(0.0, 0.0, 0.0))
        (tmp_path / "staging" / "staging.mcap").rename(tmp_path / "incoming" / f"{cell}.mcap")

    thread = threading.Thread(target=drop)
    started = time.monotonic()
    thread.start()
    paths, mapped, _ = backend.make_map(cell, 50, 900, tmp_path / "maps" / "job-2")
    thread.join()
    assert time.monotonic() - started >= 1.5 and mapped.wall_s >= 1.5
    assert mapped.source.endswith(f"{cell}.mcap") and paths["pgm"].is_file()
    quick = _backend(tmp_path / "other", wait_s=0.5)
    with pytest.raises(FileNotFoundError, match=f"no map of cell {cell}"):
        quick.make_map(cell, 50, 900, tmp_path / "maps" / "job-3")


@pytest.mark.devnet
@pytest.mark.slow
@pytest.mark.timeout(300)
def test_a_map_from_a_slam_bag_is_delivered_validated_and_paid(
    chain, market, tmp_path: Path
) -> None:
    with live_market(chain, market, tmp_path, robots=TWO_ROBOTS[:1]) as live:
        cell = live.cells[0]
        config_path = live.folder.robot("west").config_path
        config = tomllib.loads(config_path.read_text())
        config["mapping"] |= {
            "backend": "external",
            "external": {"maps_dir": "../incoming", "wait_s": 5.0},
        }
        config_path.write_text(toml_text(config))
        bag = tmp_path / "incoming" / str(cell)
        write_slam_bag(bag, cell, Pose(0.35, -0.6, 0.0))  # the real robot's SLAM run of the cell
        west = live.folder.robot("west").account.address
        live.start_robot("west")
        wait_until(lambda: market.provider(west), 60, "west to register")
        first_round = chain.last_round() + 1
        balance = live.balances()[west]
        so = live.orderer()
        record, decisions = so.place_order(
            Order(
                (cell,), resolution_m=0.05, min_coverage_permille=900, max_price_microalgo=1_000_000
            ),
            "sequential",
            Windows(commit=12, reveal=12, delivery=300, accept=100),
        )
        assert [d.decision.value for d in decisions] == ["make"]
        step_until(
            so, lambda: so.state.orders[0].done, 200, "the order to be delivered and accepted"
        )
        job_id = record.jobs[str(cell)]
        job = so.state.jobs[str(job_id)]
        assert job.state is JobState.ACCEPTED and job.winner == west, (
            job,
            live.log("west")[-3000:],
        )
        entry = wait_until(
            lambda: (e := live.robot_job("west", job_id)) and e.phase is JobPhase.DONE and e,
            30,
            "west to see its payment",
        )
        assert entry.result.backend == "external"
        assert Path(entry.result.source).resolve() == bag.resolve()
        # What the orderer checked and paid for (content hash on chain = the delivered PGM's) is
        # the bag's map cut to the cell.
        _, alone = import_map(bag, MOON, cell, REQ, tmp_path / "alone")
        pgm = alone["pgm"].read_bytes()
        assert entry.result.content_hash == hashlib.sha256(pgm).hexdigest()
        assert (Path(entry.map_dir) / "bag" / "bag.mcap").is_file()
        # Paid: the robot's balance grew by the price, less the fees it sent (bond and box
        # deposits came back).
        live.stop_all()
        fees = fees_since(chain, {west}, first_round)
        assert live.balances()[west] - balance + fees == job.price > 0
        job_box = market.job(job_id)
        assert job_box is None or job_box.status == Status.SETTLED

"""Mapping jobs end to end: coverage, what was priced vs what was driven, safety, determinism."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pymunk
import pytest

from sim.estimate import plan_job
from sim.geometry import Pose, point_segment_distance, regular_hexagon
from sim.jobs import MappingResult, map_hexagon, run_jobs
from sim.occupancy import OccupancyGrid
from sim.robot import Robot, RobotSpec
from sim.scenario import RobotStart, Scenario, default_scenario, open_scenario
from sim.terrain import TerrainParams
from sim.world import World, build_world


@pytest.mark.parametrize("fixture", ["open_centroids", "open_frontier"])
def test_open_hexagon_is_mapped_to_95_percent_in_both_modes(
    fixture: str, request: pytest.FixtureRequest
) -> None:
    r: MappingResult = request.getfixturevalue(fixture)
    assert r.complete, r.stop_reason
    assert r.coverage_permille >= 950
    assert r.quality.free_wrong == 0 and r.quality.occupied_wrong == 0  # nothing there to see
    assert r.contact_ticks == 0


def test_centroid_tour_drives_what_was_planned(open_centroids: MappingResult) -> None:
    """On open ground the plan is exact: driven distance within 5 %, time and energy within 10 %."""
    r, p = open_centroids, open_centroids.planned
    assert r.mode == "centroids" and p.unreachable == 0
    assert r.distance_m == pytest.approx(p.distance_m, rel=0.05)
    assert r.time_s == pytest.approx(p.time_s, rel=0.10)
    assert r.energy_j == pytest.approx(p.energy_j, rel=0.10)
    # It passed within 10 cm of every triangle centroid, in the planned order.
    traj = r.trajectory[:, 1:3]
    order = [int(np.argmin(np.linalg.norm(traj - c, axis=1))) for c in p.waypoints]
    assert all(np.min(np.linalg.norm(traj - c, axis=1)) < 0.1 for c in p.waypoints)
    assert order == sorted(order)


def test_frontier_drives_no_more_than_the_priced_tour(open_frontier: MappingResult) -> None:
    """Frontier mode is priced with the centroid tour, an upper bound it beats on open ground."""
    r, p = open_frontier, open_frontier.planned
    assert p.travel_m < r.distance_m <= p.distance_m


def test_frontier_mode_started_inside_the_hexagon_looks_around_and_maps_it() -> None:
    """A robot whose job starts where it stands (its depot in the cell, or the end of a first
    pass) has one scan at its first frontier check, and one scan makes no cell free: it must
    look around, not report "no frontier left" with 1 % of the cell seen."""
    r = map_hexagon(
        build_world(open_scenario(mode="frontier", start=Pose(0.3, -0.2, 1.0))), "r1", "h0"
    )
    assert r.complete and r.stop_reason == "no frontier left"
    assert r.coverage_permille >= 950
    assert r.distance_m > 1.0  # it drove to the frontiers its look around found


def test_rocky_hexagon(rocky_h4: MappingResult) -> None:
    r = rocky_h4
    assert r.complete
    assert r.quality.coverage_free_permille >= 950  # rock interiors cannot be seen, the rest is
    assert r.accuracy >= 0.99 and r.quality.accuracy_strict >= 0.98
    assert r.quality.occupied_right > 20  # it did map rocks
    assert r.distance_m == pytest.approx(r.planned.distance_m, rel=0.15)


def _static_clearance(world: World, xy: np.ndarray) -> float:
    q = world.space.point_query_nearest(tuple(xy), 10.0, pymunk.ShapeFilter(mask=0b01))
    return math.inf if q is None else q.distance


def test_robot_never_overlaps_an_obstacle_in_dense_rocks() -> None:
    dense = TerrainParams(rock_density_per_m2=0.25, crater_density_per_m2=0.01)
    scenario = dataclasses.replace(open_scenario(seed=3), terrain=dense, margin_m=2.0)
    world = build_world(scenario)
    r = map_hexagon(world, "r1", "h0")
    radius = world.robots["r1"].spec.radius_m
    clearance = min(_static_clearance(world, p) for p in r.trajectory[::2, 1:3])
    assert clearance >= radius - 0.002  # pymunk's slop is 0.5 mm: touching at most, never inside
    assert r.coverage_permille > 800


def test_ramming_a_rock_stops_at_its_surface() -> None:
    rock = np.array([[1.0, -1.0], [1.5, -1.0], [1.5, 1.0], [1.0, 1.0]])
    world = build_world(open_scenario(start=Pose(0.0, 0.0, 0.0)))
    world.space.add(pymunk.Poly(world.space.static_body, [tuple(v) for v in rock]))
    robot = world.robots["r1"]
    for _ in range(100):  # 10 s at full speed, straight into the rock
        robot.command(robot.spec.max_speed_mps, 0.0, 0.1)
        world.step_physics(0.1)
        assert robot.pose.x <= 1.0 - robot.spec.radius_m + 0.002
    assert robot.pose.x == pytest.approx(1.0 - robot.spec.radius_m, abs=0.002)
    assert world.touching_terrain(robot)


def test_same_seed_same_map_and_metrics(rocky_h4: MappingResult, map_in_fresh_world) -> None:
    again = map_in_fresh_world(default_scenario(seed=7), "h4")
    np.testing.assert_array_equal(again.grid.logodds, rocky_h4.grid.logodds)
    np.testing.assert_array_equal(again.trajectory, rocky_h4.trajectory)
    a, b = again.metrics(), rocky_h4.metrics()
    a.pop("wall_time_s"), b.pop("wall_time_s")
    assert a == b
    other = map_in_fresh_world(default_scenario(seed=8), "h4")
    assert not np.array_equal(other.grid.logodds, rocky_h4.grid.logodds)


def _two_open_cells() -> Scenario:
    cells = (
        regular_hexagon("a", (0.0, 0.0), 2.0),
        regular_hexagon("b", (0.0, 2 * math.sqrt(3)), 2.0),
    )
    return Scenario(
        name="two small cells",
        seed=2,
        hexagons=cells,
        robots=(RobotStart("r1", Pose(-2.5, 0.0, 0.0)),),
        terrain=TerrainParams.open(),
        margin_m=1.0,
    )


def test_pose_and_totals_carry_over_from_job_to_job() -> None:
    world = build_world(_two_open_cells())
    first, second = run_jobs(world, {"r1": ["a", "b"]})
    assert (first.hexagon.id, second.hexagon.id) == ("a", "b")
    assert second.start_pose == first.end_pose == second.planned.start
    robot = world.robots["r1"]
    assert robot.odometer_m == pytest.approx(first.distance_m + second.distance_m)
    assert robot.energy_j == pytest.approx(first.energy_j + second.energy_j)
    assert world.time_s == pytest.approx(first.time_s + second.time_s)
    # Pricing b from where a would end gives b's travel from that pose.
    priced = plan_job(world, first.planned.end_pose, "b", robot="r1")
    assert priced.start == first.planned.end_pose


def test_plan_job_is_pure_and_adds_up(rocky_h4: MappingResult) -> None:
    world = build_world(default_scenario(seed=7))
    robot = world.robots["r1"]
    before = (world.time_s, robot.pose, robot.known.version, robot.known.logodds.copy())
    jobs = [plan_job(world, robot, h, "centroids") for h in world.hexagons]
    assert (world.time_s, robot.pose, robot.known.version) == before[:3]
    np.testing.assert_array_equal(robot.known.logodds, before[3])
    spec = robot.spec
    for j in jobs:
        assert j.distance_m == pytest.approx(j.travel_m + j.tour_m)
        assert j.travel_m > 0 and j.tour_m > 0 and j.unreachable == 0
        np.testing.assert_allclose(j.path[-1], j.end_pose.xy)
        np.testing.assert_allclose(j.waypoints[-1], j.end_pose.xy)
        pw = spec.power
        drive = pw.drive_w_per_mps * (j.distance_m + spec.wheel_base_m / 2 * j.turn_rad)
        assert j.energy_j == pytest.approx((pw.idle_w + pw.lidar_w) * j.time_s + drive)
        assert j.energy_per_m_j == pytest.approx(
            (pw.idle_w + pw.lidar_w) / 0.22 + pw.drive_w_per_mps
        )
    # The same plan from an explicit pose and the robot's knowledge.
    same = plan_job(world, robot.pose, "h4", "centroids", robot=robot)
    assert same.distance_m == pytest.approx(jobs[4].distance_m)
    with pytest.raises(ValueError, match="mode"):
        plan_job(world, robot, "h4", "spiral")


def test_plans_avoid_rocks_the_robot_has_seen(rocky_h4: MappingResult) -> None:
    world = build_world(default_scenario(seed=7))
    robot = world.robots["r1"]
    robot.known.logodds[:] = 0.0
    crop = robot.known.crop(rocky_h4.hexagon.bbox)
    crop.logodds[:] = rocky_h4.grid.logodds  # the robot now knows h4's rocks
    job = plan_job(world, robot, "h4", "centroids")
    occ = robot.known.cell_centres()[robot.known.occupied()]
    clearance = point_segment_distance(occ, np.hstack([job.path[:-1], job.path[1:]])).min()
    assert clearance >= robot.spec.inflation_m - robot.known.resolution


def test_energy_model_idle_and_full_speed() -> None:
    world = build_world(open_scenario())
    robot = world.robots["r1"]
    pw = robot.spec.power
    for _ in range(100):
        world.step_physics(0.1)
    assert robot.energy_j == pytest.approx(10.0 * (pw.idle_w + pw.lidar_w))
    robot.energy_j = 0.0
    robot.cmd = (robot.spec.max_speed_mps, 0.0)
    for _ in range(100):
        world.step_physics(0.1)
    assert robot.energy_j == pytest.approx(10.0 * pw.power_w(0.22, 0.22))
    assert robot.odometer_m == pytest.approx(2.2, rel=1e-3)


def test_odometry_drift_matches_its_predicted_sigma() -> None:
    """Monte Carlo of the odometry noise model along a 10 m straight drive."""
    spec = RobotSpec()
    errors = []
    for seed in range(300):
        r = Robot(
            "t", 0, spec, Pose(0.0, 0.0, 0.0), OccupancyGrid.covering((0, 0, 1, 1), 0.5), seed
        )
        for k in range(1, 101):  # 100 steps of 10 cm
            r.body.position = (0.1 * k, 0.0)
            r.update_odometry()
        errors.append(math.hypot(r.odom.x - 10.0, r.odom.y))
    rms = math.sqrt(np.mean(np.square(errors)))
    assert rms == pytest.approx(spec.odometry.predicted_position_sigma_m(10.0), rel=0.2)

"""Every mapping run leaves a ROS 2 bag that rosbags reads back as a ROS user expects it:
standard types, REP 105 frames, simulated-time stamps, and a /map equal to the PGM."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image
from rosbags.interfaces import QosDurability
from rosbags.rosbag2 import Reader

from sim import rosmsgs as rm
from sim.jobs import MappingResult
from sim.outputs import write_outputs


@pytest.fixture(scope="module")
def written(rocky_h4: MappingResult, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    return write_outputs(rocky_h4, tmp_path_factory.mktemp("h4"))


@pytest.fixture(scope="module")
def bag(written: dict[str, Path]) -> dict[str, list]:
    """{topic: [(log time ns, message, connection), ...]} read with rosbags from the bag dir."""
    out: dict[str, list] = {}
    with Reader(written["bag"].parent) as reader:
        for conn, t_ns, data in reader.messages():
            out.setdefault(conn.topic, []).append((t_ns, rm.deserialize(data, conn.msgtype), conn))
    return out


def _read_pgm(path: Path) -> np.ndarray:
    with Image.open(path) as im:
        assert im.format == "PPM" and im.mode == "L"  # Pillow's name for the P5 family
        return np.array(im)


def _sec(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def test_the_bag_is_mcap_with_the_topics_in_standard_types(written: dict[str, Path]) -> None:
    bag_dir = written["bag"].parent
    assert written["bag"].name == "bag.mcap" and written["bag"].stat().st_size > 10_000
    meta = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["storage_identifier"] == "mcap" and meta["version"] == 9
    with Reader(bag_dir) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        latched = {
            c.topic
            for c in reader.connections
            if any(
                q.durability == QosDurability.TRANSIENT_LOCAL for q in c.ext.offered_qos_profiles
            )
        }
    assert types == {
        "/map": "nav_msgs/msg/OccupancyGrid",
        "/scan": "sensor_msgs/msg/LaserScan",
        "/odom": "nav_msgs/msg/Odometry",
        "/tf": "tf2_msgs/msg/TFMessage",
        "/tf_static": "tf2_msgs/msg/TFMessage",
        "/plan": "nav_msgs/msg/Path",
        "/priced_plan": "nav_msgs/msg/Path",
        "/hexagon": "geometry_msgs/msg/PolygonStamped",
    }
    assert latched == {"/map", "/tf_static"}
    with Reader(written["bag"]) as raw:  # the .mcap alone opens too (as Foxglove opens it)
        assert {c.topic for c in raw.connections} == set(types)


def test_map_is_the_pgm_cell_for_cell_in_the_cells_frame(
    written: dict[str, Path], bag: dict[str, list], rocky_h4: MappingResult
) -> None:
    ((t_ns, grid, _),) = bag["/map"]
    assert grid.header.frame_id == "cell_h4"
    info = grid.info
    pgm = _read_pgm(written["pgm"])
    assert (info.height, info.width) == pgm.shape
    cells = grid.data.reshape(info.height, info.width)  # row 0 = lowest y
    as_pgm = np.select([cells == 0, cells == 100], [254, 0], 205)[::-1]
    np.testing.assert_array_equal(as_pgm, pgm)
    assert set(np.unique(cells)) == {-1, 0, 100}
    meta = yaml.safe_load(written["yaml"].read_text())
    assert info.resolution == pytest.approx(meta["resolution"])
    # The map's origin in the cell frame + the cell frame's place in `map` = the YAML's origin.
    ((_, static, _),) = bag["/tf_static"]
    to_cell = {(t.header.frame_id, t.child_frame_id): t.transform for t in static.transforms}
    cell_tf = to_cell[("map", "cell_h4")]
    assert rm.yaw_of(cell_tf.rotation) == 0.0 and rm.yaw_of(info.origin.orientation) == 0.0
    x = info.origin.position.x + cell_tf.translation.x
    y = info.origin.position.y + cell_tf.translation.y
    np.testing.assert_allclose([x, y], meta["origin"][:2], atol=1e-6)
    np.testing.assert_allclose(
        [cell_tf.translation.x, cell_tf.translation.y], rocky_h4.hexagon.centre, atol=1e-12
    )
    # The map arrives when the job ends, stamped with the simulated clock.
    end = rocky_h4.trajectory[-1, 0]
    assert _sec(grid.header.stamp) == pytest.approx(end) and t_ns == rm.to_ns(end)


def test_stamps_are_simulated_time_and_match_the_log_time(
    bag: dict[str, list], rocky_h4: MappingResult
) -> None:
    t0, t_end = rocky_h4.trajectory[0, 0], rocky_h4.trajectory[-1, 0]
    assert t_end - t0 == pytest.approx(rocky_h4.time_s)
    for topic, msgs in bag.items():
        for t_ns, msg, _ in msgs:
            stamps = (
                [t.header.stamp for t in msg.transforms]
                if topic in ("/tf", "/tf_static")
                else [msg.header.stamp]
            )
            for s in stamps:
                assert s.sec * 10**9 + s.nanosec == t_ns, topic
            assert rm.to_ns(t0) <= t_ns <= rm.to_ns(t_end), topic
    ticks = rm.to_ns(rocky_h4.trajectory[:, 0])
    assert [t for t, _, _ in bag["/odom"]] == ticks.tolist()
    assert [t for t, _, _ in bag["/tf"]] == ticks.tolist()
    scans = [t for t, _, _ in bag["/scan"]]
    assert scans == rm.to_ns(rocky_h4.scan_times).tolist()
    assert set(scans) <= set(ticks.tolist())  # a transform at the very time of every scan
    assert 50 < len(scans) < len(ticks) / 2  # the mapper's subsample, not every lidar turn


def test_tf_chain_lands_on_the_true_pose_and_odom_is_the_odometry(
    bag: dict[str, list], rocky_h4: MappingResult
) -> None:
    truth, odometry = rocky_h4.trajectory, rocky_h4.odometry
    assert rocky_h4.odometry_error_m > 0.001  # there is drift to correct
    for i in range(0, len(truth), 37):
        (_, tf, _), (_, odom, _) = bag["/tf"][i], bag["/odom"][i]
        m_o, o_b = tf.transforms
        assert (m_o.header.frame_id, m_o.child_frame_id) == ("map", "odom")
        assert (o_b.header.frame_id, o_b.child_frame_id) == ("odom", "base_link")
        a, b = rm.yaw_of(m_o.transform.rotation), rm.yaw_of(o_b.transform.rotation)
        bx, by = o_b.transform.translation.x, o_b.transform.translation.y
        x = m_o.transform.translation.x + math.cos(a) * bx - math.sin(a) * by
        y = m_o.transform.translation.y + math.sin(a) * bx + math.cos(a) * by
        np.testing.assert_allclose([x, y], truth[i, 1:3], atol=1e-9)
        assert math.remainder(a + b - truth[i, 3], 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
        assert (odom.header.frame_id, odom.child_frame_id) == ("odom", "base_link")
        p = odom.pose.pose
        np.testing.assert_allclose([p.position.x, p.position.y], odometry[i, :2], atol=1e-12)
        assert math.remainder(
            rm.yaw_of(p.orientation) - odometry[i, 2], 2 * math.pi
        ) == pytest.approx(0.0, abs=1e-9)
    # The twist is the body's forward speed: over the job it adds up to the distance driven.
    speeds = np.array([m.twist.twist.linear.x for _, m, _ in bag["/odom"]])
    driven = float(np.sum(speeds[1:] * np.diff(truth[:, 0])))
    assert driven == pytest.approx(rocky_h4.distance_m, rel=0.03)


def test_scans_are_the_mapped_scans_and_hit_the_mapped_rocks(
    bag: dict[str, list], rocky_h4: MappingResult
) -> None:
    """Each return, put into `map` through the recorded transforms, lands on an occupied cell:
    the scan's angles, frame and stamps are what a ROS tool will assume they are."""
    spec = rocky_h4.lidar
    ((_, static, _),) = bag["/tf_static"]
    assert ("base_link", "laser") in {
        (t.header.frame_id, t.child_frame_id) for t in static.transforms
    }
    tf_at = {t: m.transforms for t, m, _ in bag["/tf"]}
    grid = rocky_h4.grid
    occupied = rocky_h4.grid.ros_trinary() == 100
    hits = total = 0
    for k, (t_ns, scan, _) in enumerate(bag["/scan"]):
        assert scan.header.frame_id == "laser"
        assert scan.angle_increment * len(scan.ranges) == pytest.approx(2 * math.pi)
        assert (scan.range_min, scan.range_max) == pytest.approx(
            (spec.range_min_m, spec.range_max_m)
        )
        np.testing.assert_array_equal(scan.ranges, rocky_h4.scan_ranges[k])
        m_o, o_b = tf_at[t_ns]
        a = rm.yaw_of(m_o.transform.rotation) + rm.yaw_of(o_b.transform.rotation)
        a0 = rm.yaw_of(m_o.transform.rotation)
        bx, by = o_b.transform.translation.x, o_b.transform.translation.y
        x = m_o.transform.translation.x + math.cos(a0) * bx - math.sin(a0) * by
        y = m_o.transform.translation.y + math.sin(a0) * bx + math.cos(a0) * by
        r = np.asarray(scan.ranges, float)
        ang = a + scan.angle_min + scan.angle_increment * np.arange(len(r))
        ok = np.isfinite(r)  # +inf: nothing within range
        r, ang = r[ok], ang[ok]
        pts = np.column_stack([x + r * np.cos(ang), y + r * np.sin(ang)])
        rows, cols = grid.index_of(pts)
        inside = (
            (rows >= 1)
            & (cols >= 1)
            & (rows < occupied.shape[0] - 1)
            & (cols < occupied.shape[1] - 1)
        )
        rows, cols = rows[inside], cols[inside]
        near = np.zeros(len(rows), bool)
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                near |= occupied[rows + dr, cols + dc]
        hits += int(near.sum())
        total += len(rows)
    assert total > 1000 and hits / total > 0.95, (hits, total)


def test_plans_are_the_paths_the_robot_followed(
    bag: dict[str, list], rocky_h4: MappingResult
) -> None:
    plans = bag["/plan"]
    assert len(plans) == len(rocky_h4.plans) >= 6  # one per tour point at least
    for (_, msg, _), (t, points) in zip(plans, rocky_h4.plans, strict=True):
        assert msg.header.frame_id == "map" and _sec(msg.header.stamp) == pytest.approx(t)
        got = np.array([[p.pose.position.x, p.pose.position.y] for p in msg.poses])
        np.testing.assert_allclose(got, points, atol=1e-12)
    ((_, priced, _),) = bag["/priced_plan"]
    assert len(priced.poses) == len(rocky_h4.planned.path)
    ((_, hexagon, _),) = bag["/hexagon"]
    assert hexagon.header.frame_id == "cell_h4"
    corners = np.array([[p.x, p.y] for p in hexagon.polygon.points])
    np.testing.assert_allclose(
        corners, rocky_h4.hexagon.polygon - rocky_h4.hexagon.centre, atol=1e-5
    )


def test_batch_serialization_is_byte_for_byte_rosbags_own() -> None:
    t = np.array([0.0, 0.1, 1.25, 1e5 + 0.3])
    poses = np.array([[0.0, 0.0, 0.0], [1.5, -2.0, 3.1], [-7.25, 4.0, -3.0], [1e3, 2e3, 0.5]])
    rows = rm.odometry_batch(t, poses, "odom", "base_link")
    for i in range(len(t)):
        msg = rm.deserialize(rows[i].tobytes(), rm.ODOMETRY)
        assert rm.serialize(msg, rm.ODOMETRY) == rows[i].tobytes()
        assert _sec(msg.header.stamp) == pytest.approx(t[i], abs=1e-9)
        assert (msg.pose.pose.position.x, msg.pose.pose.position.y) == (poses[i, 0], poses[i, 1])
    scans = np.random.default_rng(1).uniform(0.1, 3.5, (3, 360)).astype(np.float32)
    rows = rm.scan_batch(t[:3], scans, rm.LidarSpec(), "laser")
    for i in range(3):
        msg = rm.deserialize(rows[i].tobytes(), rm.LASER_SCAN)
        expected = rm.laser_scan(scans[i], rm.LidarSpec(), "laser", float(t[i]))
        assert rm.serialize(expected, rm.LASER_SCAN) == rows[i].tobytes()
        np.testing.assert_array_equal(msg.ranges, scans[i])
    with pytest.raises(ValueError, match="cannot locate field 'x'"):
        rm.serialize_batch(rm.PATH, lambda x: rm.path(np.zeros((0, 2)), "map", 0.0), {"x": t})


def test_a_second_write_replaces_the_bag_but_not_other_folders(
    rocky_h4: MappingResult, tmp_path: Path
) -> None:
    first = write_outputs(rocky_h4, tmp_path / "h4")
    again = write_outputs(rocky_h4, tmp_path / "h4")
    assert again["bag"] == first["bag"] and again["bag"].is_file()
    (tmp_path / "other" / "bag").mkdir(parents=True)
    (tmp_path / "other" / "bag" / "notes.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="not a bag"):
        write_outputs(rocky_h4, tmp_path / "other")
    assert (tmp_path / "other" / "bag" / "notes.txt").read_text() == "mine"
    assert not write_outputs(rocky_h4, tmp_path / "nobag", bag=False).get("bag")
    assert not (tmp_path / "nobag" / "bag").exists()


def test_a_picture_is_drawn_from_the_bag_alone(written: dict[str, Path], tmp_path: Path) -> None:
    from sim.bag_plot import main

    out = tmp_path / "job.png"
    assert main([str(written["bag"]), str(out)]) == 0  # the .mcap alone is enough
    with Image.open(out) as im:
        assert im.format == "PNG" and im.size[0] > 600
        px = np.asarray(im.convert("RGB"))
    assert (np.abs(px.astype(int) - (61, 220, 132)).sum(-1) < 40).sum() > 200  # the green track
    assert main([str(tmp_path), str(tmp_path / "x.png")]) == 2  # not a bag: one error line


def test_the_committed_foxglove_layout_is_current_and_names_real_topics() -> None:
    from sim.foxglove_layout import layout_json
    from sim.live import LiveView
    from sim.scenario import default_scenario
    from sim.world import build_world

    committed = Path(__file__).resolve().parents[2] / "docs" / "foxglove" / "lunar-mapping.json"
    assert committed.read_text() == layout_json()  # regenerate: python -m sim.foxglove_layout
    data = json.loads(committed.read_text())
    panels = [
        data["content"]["items"][0]["content"],
        *(i["content"] for i in data["content"]["items"][1]["content"]["items"]),
    ]
    named = set(panels[0]["config"]["topics"])
    named |= {s["value"].split(".")[0] for s in panels[1]["config"]["paths"]}
    named.add(panels[2]["config"]["topicPath"])
    view = LiveView(build_world(default_scenario()), port=0)
    try:
        live_topics = set(view.channels)
    finally:
        view.close()
    bag_topics = {
        "/map",
        "/scan",
        "/odom",
        "/tf",
        "/tf_static",
        "/plan",
        "/priced_plan",
        "/hexagon",
    }
    assert named <= live_topics | bag_topics, named - live_topics - bag_topics
    assert {"/r1/scan", "/r1/map", "/map", "/hexagons", "/robots", "/scan"} <= named

"""A mapping run as a ROS 2 bag (MCAP storage), readable by `ros2 bag`, Foxglove and rosbags.

`write_bag(result, out / "bag")` records one `MappingResult` after the job, the way the PGM and
the preview are drawn from it: the physics loop only keeps what it already measured (poses,
odometry, the scans it mapped, the paths it followed), and this module turns that into messages.
Time is simulated time (the world clock, from 0 at the start of the world).

| topic | type | frame | what |
|---|---|---|---|
| `/map` | nav_msgs/OccupancyGrid | `cell_<id>` | the delivered map, cell for cell the PGM (at the end of the job) |
| `/scan` | sensor_msgs/LaserScan | `laser` | the scans the map was built from |
| `/odom` | nav_msgs/Odometry | `odom` -> `base_link` | the robot's odometry, every tick (10 Hz) |
| `/tf` | tf2_msgs/TFMessage | `map` -> `odom` -> `base_link` | every tick |
| `/tf_static` | tf2_msgs/TFMessage | `map` -> `cell_<id>`, `base_link` -> `laser` | once |
| `/plan` | nav_msgs/Path | `map` | the path to each goal, at the first plan and every replan |
| `/priced_plan` | nav_msgs/Path | `map` | the route the job was priced on |
| `/hexagon` | geometry_msgs/PolygonStamped | `cell_<id>` | the cell's outline |

Scans are subsampled the way the mapper subsamples them: only the scans it integrated (after
0.1 m of driving, 0.2 rad of turning or 2 s; about a third of the lidar's 10 Hz), so the bag
replays exactly what the map was made of. `/map` and `/tf_static` are recorded transient-local
("latched"), so `ros2 bag play` hands them to late subscribers (only these two: every QoS
profile costs the writer a YAML dump, a third of the bag's writing time).
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

from sim import rosmsgs as rm

if TYPE_CHECKING:
    from sim.jobs import MappingResult

BAG_DIR = "bag"


@cache
def message_definition(msgtype: str) -> tuple[str, str]:
    """The message definition and its RIHS01 hash, as the bag's schema (once per type)."""
    ts = rm.typestore()
    return ts.generate_msgdef(msgtype, ros_version=2)[0], ts.hash_rihs01(msgtype)


def _qos(latched: bool) -> list[Qos]:
    never = QosTime(0x7FFFFFFF, 0xFFFFFFFF)  # rosbag2's "infinite"
    return [
        Qos(
            history=QosHistory.KEEP_LAST,
            depth=1 if latched else 10,
            reliability=QosReliability.RELIABLE,
            durability=QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE,
            deadline=never,
            lifespan=never,
            liveliness=QosLiveliness.AUTOMATIC,
            liveliness_lease_duration=never,
            avoid_ros_namespace_conventions=False,
        )
    ]


@dataclass
class BagMessages:
    """Messages per topic, already serialized: {topic: (msgtype, latched, [(t_ns, cdr), ...])}."""

    topics: dict[str, tuple[str, bool, list[tuple[int, bytes | memoryview]]]]

    def add(
        self, topic: str, msgtype: str, t_ns: int, data: bytes | memoryview, latched: bool = False
    ) -> None:
        entry = self.topics.setdefault(topic, (msgtype, latched, []))
        entry[2].append((int(t_ns), data))

    def add_rows(self, topic: str, msgtype: str, t_ns: np.ndarray, rows: np.ndarray) -> None:
        entry = self.topics.setdefault(topic, (msgtype, False, []))
        flat, size = memoryview(np.ascontiguousarray(rows).reshape(-1)), rows.shape[1]
        entry[2].extend((t, flat[i * size : (i + 1) * size]) for i, t in enumerate(t_ns.tolist()))


def job_messages(result: MappingResult) -> BagMessages:
    """Every message of one mapping job, by topic."""
    out = BagMessages({})
    traj = result.trajectory  # t, x, y, theta (true)
    t = traj[:, 0]
    t_ns = rm.to_ns(t)
    t0, t_end = float(t[0]), float(t[-1])
    cell = rm.cell_frame(result.hexagon.id)
    cx, cy = (float(v) for v in result.hexagon.centre)

    static = rm.tf_message(
        [
            rm.transform(t0, rm.MAP_FRAME, cell, cx, cy),
            rm.transform(t0, "base_link", "laser", 0.0, 0.0),
        ]
    )
    out.add("/tf_static", rm.TF_MESSAGE, rm.to_ns(t0), rm.serialize(static, rm.TF_MESSAGE), True)
    hexagon = rm.polygon_stamped(result.hexagon.polygon - (cx, cy), cell, t0)
    out.add("/hexagon", rm.POLYGON_STAMPED, rm.to_ns(t0), rm.serialize(hexagon, rm.POLYGON_STAMPED))

    odom = result.odometry  # x, y, theta as the odometry believed
    tf_rows = rm.tf_batch(
        t,
        [(rm.MAP_FRAME, "odom"), ("odom", "base_link")],
        [rm.map_to_odom(traj[:, 1:4], odom), odom],
    )
    out.add_rows("/tf", rm.TF_MESSAGE, t_ns, tf_rows)
    out.add_rows("/odom", rm.ODOMETRY, t_ns, rm.odometry_batch(t, odom, "odom", "base_link"))
    if len(result.scan_times):
        scans = rm.scan_batch(result.scan_times, result.scan_ranges, result.lidar, "laser")
        out.add_rows("/scan", rm.LASER_SCAN, rm.to_ns(result.scan_times), scans)
    priced = result.planned.path
    if len(priced) > 1:
        msg = rm.path(priced, rm.MAP_FRAME, t0)
        out.add("/priced_plan", rm.PATH, rm.to_ns(t0), rm.serialize(msg, rm.PATH))
    for tp, points in result.plans:
        out.add(
            "/plan", rm.PATH, rm.to_ns(tp), rm.serialize(rm.path(points, rm.MAP_FRAME, tp), rm.PATH)
        )
    grid = result.grid
    ox, oy = grid.origin
    occ = rm.occupancy_grid(result.map_trinary(), grid.resolution, (ox - cx, oy - cy), cell, t_end)
    out.add("/map", rm.OCCUPANCY_GRID, rm.to_ns(t_end), rm.serialize(occ, rm.OCCUPANCY_GRID), True)
    return out


def write_messages(messages: BagMessages, bag_dir: str | Path) -> Path:
    """Write the messages as a rosbag2 (version 9, MCAP storage, zstd-compressed chunks) in
    bag_dir (replacing an earlier bag there); returns the .mcap file."""
    bag_dir = Path(bag_dir)
    if bag_dir.exists():
        if not (bag_dir / "metadata.yaml").is_file():
            raise FileExistsError(f"{bag_dir} exists and is not a bag; not replacing it")
        shutil.rmtree(bag_dir)
    bag_dir.parent.mkdir(parents=True, exist_ok=True)
    writer = Writer(bag_dir, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    with writer:
        merged: list[tuple[int, int, object, bytes | memoryview]] = []
        for i, (topic, (msgtype, latched, msgs)) in enumerate(messages.topics.items()):
            msgdef, rihs01 = message_definition(msgtype)
            conn = writer.add_connection(
                topic,
                msgtype,
                msgdef=msgdef,
                rihs01=rihs01,
                offered_qos_profiles=_qos(latched) if latched else (),
            )
            merged.extend((t_ns, i, conn, data) for t_ns, data in msgs)
        merged.sort(key=lambda m: (m[0], m[1]))
        for t_ns, _, conn, data in merged:
            writer.write(conn, t_ns, data)
    return bag_dir / f"{bag_dir.name}.mcap"


def write_bag(result: MappingResult, bag_dir: str | Path) -> Path:
    """Record one mapping job as a bag in bag_dir; returns the .mcap file."""
    return write_messages(job_messages(result), bag_dir)

"""ROS 2 messages of a mapping run, in the standard types, serialized as CDR.

One place builds the messages that both the bag recorder (`sim.rosbag`) and the live view
(`sim.live`) send, so a bag replayed in Foxglove or RViz and the live view show the same thing.
The types come from rosbags' ROS 2 Jazzy type store (no ROS installation needed); the message
definitions are the ones `ros2 interface show` prints, so ROS tools read the bytes as their own.

Frames (REP 105 names; `ns` prefixes the robot's own frames, e.g. "r1/" in a live view of
several robots):
- `map`: the run's common flat frame (metres, x east, y north; the frame `map.yaml` uses);
- `cell_<id>`: the hexagon's local frame: x east, y north, origin at the cell's centre. For
  Goldberg-grid cells this is `sim.grid.local_frame(grid, cell)` (the simulation's flat frame
  and the cell's tangent frame differ by micrometres over a 4 m cell), so a map in this frame
  can be checked against the grid without knowing the simulation. `/map` is published in it.
- `odom` -> `base_link` -> `laser`: the odometry the robot believes, its body, its lidar.
  `map -> odom` is the drift correction (true pose composed with the inverse of the odometry).

Work that grows with the run (odometry and transforms every tick, scans) is serialized in one
numpy pass per topic (`serialize_batch`) instead of one rosbags call per message: about 1 us
per message instead of 70-90 us, which is what keeps recording cheap next to the simulation.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from functools import cache
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from sim.lidar import LidarSpec

OCCUPANCY_GRID = "nav_msgs/msg/OccupancyGrid"
LASER_SCAN = "sensor_msgs/msg/LaserScan"
ODOMETRY = "nav_msgs/msg/Odometry"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
PATH = "nav_msgs/msg/Path"
POLYGON_STAMPED = "geometry_msgs/msg/PolygonStamped"
POSE_ARRAY = "geometry_msgs/msg/PoseArray"
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"

MAP_FRAME = "map"


def cell_frame(hexagon_id: str | int) -> str:
    """The TF frame of a cell's local frame (east-north, origin at the cell's centre)."""
    return f"cell_{hexagon_id}"


@cache
def typestore() -> Typestore:
    return get_typestore(Stores.ROS2_JAZZY)


def _t(name: str) -> Any:
    return typestore().types[name]


def serialize(msg: Any, msgtype: str) -> bytes:
    return bytes(typestore().serialize_cdr(msg, msgtype))


def deserialize(data: bytes | memoryview, msgtype: str) -> Any:
    return typestore().deserialize_cdr(bytes(data), msgtype)


# ---------------------------------------------------------------- small pieces


def stamp(t_s: float) -> Any:
    """builtin_interfaces/Time of a (simulated) time in seconds."""
    ns = round(t_s * 1e9)
    return _t("builtin_interfaces/msg/Time")(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def to_ns(t_s: float | np.ndarray) -> Any:
    """Seconds to integer nanoseconds (what bags and the WebSocket protocol index by)."""
    if isinstance(t_s, np.ndarray):
        return np.round(t_s * 1e9).astype(np.int64)
    return round(t_s * 1e9)


def header(t_s: float, frame: str) -> Any:
    return _t("std_msgs/msg/Header")(stamp=stamp(t_s), frame_id=frame)


def quaternion(yaw: float) -> Any:
    return _t("geometry_msgs/msg/Quaternion")(
        x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0)
    )


def pose(x: float, y: float, yaw: float = 0.0) -> Any:
    point = _t("geometry_msgs/msg/Point")(x=float(x), y=float(y), z=0.0)
    return _t("geometry_msgs/msg/Pose")(position=point, orientation=quaternion(yaw))


def transform(t_s: float, parent: str, child: str, x: float, y: float, yaw: float = 0.0) -> Any:
    v = _t("geometry_msgs/msg/Vector3")(x=float(x), y=float(y), z=0.0)
    tf = _t("geometry_msgs/msg/Transform")(translation=v, rotation=quaternion(yaw))
    return _t("geometry_msgs/msg/TransformStamped")(
        header=header(t_s, parent), child_frame_id=child, transform=tf
    )


def yaw_of(q: Any) -> float:
    """The heading of a quaternion that turns about z only."""
    return 2.0 * math.atan2(float(q.z), float(q.w))


# ---------------------------------------------------------------- whole messages


def occupancy_grid(
    trinary: np.ndarray,
    resolution: float,
    origin_xy: tuple[float, float],
    frame: str,
    t_s: float,
) -> Any:
    """nav_msgs/OccupancyGrid of a trinary map (-1 / 0 / 100), row 0 = lowest y (as ROS wants:
    row-major from the cell at `origin`), so it holds the PGM's cells bottom row first."""
    ny, nx = trinary.shape
    info = _t("nav_msgs/msg/MapMetaData")(
        map_load_time=stamp(t_s),
        resolution=float(resolution),
        width=nx,
        height=ny,
        origin=pose(*origin_xy),
    )
    data = np.ascontiguousarray(trinary, dtype=np.int8).reshape(-1)
    return _t("nav_msgs/msg/OccupancyGrid")(header=header(t_s, frame), info=info, data=data)


def laser_scan(ranges: np.ndarray, spec: LidarSpec, frame: str, t_s: float) -> Any:
    """sensor_msgs/LaserScan: rays counter-clockwise from the heading, +inf where nothing was hit
    within range (REP 117). All rays of a simulated scan are cast at once: time_increment 0."""
    n = spec.n_rays
    inc = 2.0 * math.pi / n
    return _t("sensor_msgs/msg/LaserScan")(
        header=header(t_s, frame),
        angle_min=0.0,
        angle_max=(n - 1) * inc,
        angle_increment=inc,
        time_increment=0.0,
        scan_time=1.0 / spec.rate_hz,
        range_min=spec.range_min_m,
        range_max=spec.range_max_m,
        ranges=np.asarray(ranges, dtype=np.float32),
        intensities=np.zeros(0, dtype=np.float32),
    )


def path(points: np.ndarray, frame: str, t_s: float) -> Any:
    """nav_msgs/Path through the points, each pose facing along the next leg."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(pts) > 1:
        d = np.diff(pts, axis=0)
        yaw = np.arctan2(d[:, 1], d[:, 0])
        yaw = np.append(yaw, yaw[-1])
    else:
        yaw = np.zeros(len(pts))
    ps = _t("geometry_msgs/msg/PoseStamped")
    poses = [
        ps(header=header(t_s, frame), pose=pose(x, y, a))
        for (x, y), a in zip(pts.tolist(), yaw.tolist(), strict=True)
    ]
    return _t("nav_msgs/msg/Path")(header=header(t_s, frame), poses=poses)


def polygon_stamped(polygon: np.ndarray, frame: str, t_s: float) -> Any:
    p32 = _t("geometry_msgs/msg/Point32")
    pts = [p32(x=float(x), y=float(y), z=0.0) for x, y in np.asarray(polygon).tolist()]
    return _t("geometry_msgs/msg/PolygonStamped")(
        header=header(t_s, frame), polygon=_t("geometry_msgs/msg/Polygon")(points=pts)
    )


def pose_array(poses: Sequence[tuple[float, float, float]], frame: str, t_s: float) -> Any:
    return _t("geometry_msgs/msg/PoseArray")(
        header=header(t_s, frame), poses=[pose(x, y, a) for x, y, a in poses]
    )


def tf_message(transforms: Sequence[Any]) -> Any:
    return _t("tf2_msgs/msg/TFMessage")(transforms=list(transforms))


def hexagon_markers(
    hexagons: Sequence[tuple[str, np.ndarray]],
    mapped: set[str],
    frame: str,
    t_s: float,
) -> Any:
    """visualization_msgs/MarkerArray: each hexagon's outline (green once mapped) and its id."""
    T = typestore().types
    marker_t = T["visualization_msgs/msg/Marker"]
    color_t = T["std_msgs/msg/ColorRGBA"]
    point_t = T["geometry_msgs/msg/Point"]
    vec = T["geometry_msgs/msg/Vector3"]
    dur = T["builtin_interfaces/msg/Duration"](sec=0, nanosec=0)
    image = T["sensor_msgs/msg/CompressedImage"](
        header=header(t_s, ""), format="", data=np.zeros(0, np.uint8)
    )
    markers = []
    for i, (hid, poly) in enumerate(hexagons):
        ring = np.vstack([poly, poly[:1]])
        done = hid in mapped
        common = dict(
            header=header(t_s, frame),
            ns="hexagons",
            action=marker_t.ADD,
            lifetime=dur,
            frame_locked=False,
            colors=[],
            texture_resource="",
            texture=image,
            uv_coordinates=[],
            mesh_resource="",
            mesh_file=T["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, np.uint8)),
            mesh_use_embedded_materials=False,
        )
        colour = (
            color_t(r=0.1, g=0.7, b=0.2, a=1.0) if done else color_t(r=0.2, g=0.4, b=0.9, a=1.0)
        )
        markers.append(
            marker_t(
                **common,
                id=2 * i,
                type=marker_t.LINE_STRIP,
                pose=pose(0.0, 0.0),
                scale=vec(x=0.04, y=0.0, z=0.0),
                color=colour,
                points=[point_t(x=float(x), y=float(y), z=0.0) for x, y in ring.tolist()],
                text="",
            )
        )
        cx, cy = poly.mean(axis=0)
        markers.append(
            marker_t(
                **common,
                id=2 * i + 1,
                type=marker_t.TEXT_VIEW_FACING,
                pose=pose(cx, cy),
                scale=vec(x=0.0, y=0.0, z=0.35),
                color=colour,
                points=[],
                text=str(hid),
            )
        )
    return T["visualization_msgs/msg/MarkerArray"](markers=markers)


# ---------------------------------------------------------------- many messages at once


def serialize_batch(
    msgtype: str, make: Callable[..., Any], columns: Mapping[str, np.ndarray]
) -> np.ndarray:
    """CDR of n messages that differ only in fixed-size fields, as an (n, size) uint8 array.

    `make(**values)` builds one message from one row of every column (a scalar, or a vector for
    a 2-D column); everything else (frame names, array lengths) must be the same in every
    message, so the layout is fixed. The layout is found by serializing one message with
    distinctive sentinel values and locating each sentinel's bytes (a value used in several
    fields, like one stamp for several transforms, is found at each); then every column is
    written into its places for all rows at once. The tests read every message back.
    """
    names = list(columns)
    cols = {k: np.asarray(v) for k, v in columns.items()}
    n = len(next(iter(cols.values()))) if cols else 0
    sentinels: dict[str, Any] = {}
    for i, k in enumerate(names):
        col = cols[k]
        if len(col) != n:
            raise ValueError(f"column {k!r} has {len(col)} rows, not {n}")
        width = col.shape[1] if col.ndim == 2 else 1
        if col.dtype.kind == "f":
            vals = (1000.0 + 97.0 * i + 0.1234567 * (np.arange(width) + 1)).astype(col.dtype)
        else:
            vals = (0x3A5C0000 + 0x100 * i + np.arange(width)).astype(col.dtype)
        sentinels[k] = vals if col.ndim == 2 else vals[0].item()
    probe = serialize(make(**sentinels), msgtype)
    rows = np.tile(np.frombuffer(probe, dtype=np.uint8), (n, 1))
    for k in names:
        col = cols[k]
        key = np.atleast_1d(np.asarray(sentinels[k], dtype=col.dtype)).astype(
            col.dtype.newbyteorder("<")
        )
        needle = key.tobytes()
        places = [i for i in range(len(probe)) if probe.startswith(needle, i)]
        if not places:
            raise ValueError(f"{msgtype}: cannot locate field {k!r} in the serialized layout")
        block = np.ascontiguousarray(col, dtype=col.dtype.newbyteorder("<")).reshape(n, -1)
        for at in places:  # a value used in several places (one stamp for every transform)
            rows[:, at : at + len(needle)] = block.view(np.uint8).reshape(n, len(needle))
    return rows


def _split_ns(t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ns = to_ns(np.asarray(t_s, dtype=float))
    return (ns // 1_000_000_000).astype(np.int32), (ns % 1_000_000_000).astype(np.uint32)


def odometry_batch(
    t_s: np.ndarray, xy_theta: np.ndarray, odom_frame: str, base_frame: str
) -> np.ndarray:
    """nav_msgs/Odometry for every tick: the odometry's pose in `odom_frame` and the body's
    velocity (forward speed and turn rate, from the poses) in `base_frame`. No covariance
    (zeros) is given: the simulation measures its drift, it does not estimate it."""
    t = np.asarray(t_s, dtype=float)
    x, y, th = (np.asarray(xy_theta, dtype=float)[:, i] for i in range(3))
    v = np.zeros_like(t)
    w = np.zeros_like(t)
    if len(t) > 1:
        dt = np.maximum(np.diff(t), 1e-9)
        heading = th[:-1]
        v[1:] = (np.diff(x) * np.cos(heading) + np.diff(y) * np.sin(heading)) / dt
        w[1:] = ((np.diff(th) + np.pi) % (2 * np.pi) - np.pi) / dt
    sec, nsec = _split_ns(t)
    cov = np.zeros(36)

    def make(sec, nsec, x, y, qz, qw, v, w) -> Any:
        T = typestore().types
        vec = T["geometry_msgs/msg/Vector3"]
        hdr = T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=odom_frame
        )
        p = T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=qz, w=qw),
        )
        tw = T["geometry_msgs/msg/Twist"](
            linear=vec(x=v, y=0.0, z=0.0), angular=vec(x=0.0, y=0.0, z=w)
        )
        return T["nav_msgs/msg/Odometry"](
            header=hdr,
            child_frame_id=base_frame,
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=p, covariance=cov),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=tw, covariance=cov),
        )

    return serialize_batch(
        ODOMETRY,
        make,
        {
            "sec": sec,
            "nsec": nsec,
            "x": x,
            "y": y,
            "qz": np.sin(th / 2),
            "qw": np.cos(th / 2),
            "v": v,
            "w": w,
        },
    )


def tf_batch(
    t_s: np.ndarray, frames: Sequence[tuple[str, str]], poses: Sequence[np.ndarray]
) -> np.ndarray:
    """tf2_msgs/TFMessage for every tick, each holding one transform per (parent, child) in
    `frames`; poses[j] is the (n, 3) x, y, yaw of transform j over the ticks."""
    sec, nsec = _split_ns(np.asarray(t_s, dtype=float))
    columns: dict[str, np.ndarray] = {"sec": sec, "nsec": nsec}
    for j, p in enumerate(poses):
        p = np.asarray(p, dtype=float)
        columns |= {
            f"x{j}": p[:, 0],
            f"y{j}": p[:, 1],
            f"qz{j}": np.sin(p[:, 2] / 2),
            f"qw{j}": np.cos(p[:, 2] / 2),
        }

    def make(sec, nsec, **c) -> Any:
        T = typestore().types
        out = []
        for j, (parent, child) in enumerate(frames):
            hdr = T["std_msgs/msg/Header"](
                stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=parent
            )
            tf = T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=c[f"x{j}"], y=c[f"y{j}"], z=0.0),
                rotation=T["geometry_msgs/msg/Quaternion"](
                    x=0.0, y=0.0, z=c[f"qz{j}"], w=c[f"qw{j}"]
                ),
            )
            out.append(
                T["geometry_msgs/msg/TransformStamped"](
                    header=hdr, child_frame_id=child, transform=tf
                )
            )
        return T["tf2_msgs/msg/TFMessage"](transforms=out)

    return serialize_batch(TF_MESSAGE, make, columns)


def scan_batch(t_s: np.ndarray, ranges: np.ndarray, spec: LidarSpec, frame: str) -> np.ndarray:
    """sensor_msgs/LaserScan for every row of ranges (k, n_rays)."""
    sec, nsec = _split_ns(np.asarray(t_s, dtype=float))

    def make(sec, nsec, ranges) -> Any:
        msg = laser_scan(ranges, spec, frame, 0.0)
        msg.header.stamp = _t("builtin_interfaces/msg/Time")(sec=sec, nanosec=nsec)
        return msg

    return serialize_batch(
        LASER_SCAN, make, {"sec": sec, "nsec": nsec, "ranges": np.asarray(ranges, np.float32)}
    )


def map_to_odom(true_pose: np.ndarray, odom_pose: np.ndarray) -> np.ndarray:
    """The map -> odom transform (x, y, yaw) per row: true pose composed with the inverse of the
    odometry pose, so that map -> odom -> base_link lands on the true pose."""
    tp, op = np.asarray(true_pose, float), np.asarray(odom_pose, float)
    yaw = tp[:, 2] - op[:, 2]
    c, s = np.cos(yaw), np.sin(yaw)
    x = tp[:, 0] - (c * op[:, 0] - s * op[:, 1])
    y = tp[:, 1] - (s * op[:, 0] + c * op[:, 1])
    return np.column_stack([x, y, (yaw + np.pi) % (2 * np.pi) - np.pi])

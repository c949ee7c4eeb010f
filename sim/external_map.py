"""Maps from outside the simulation: a real robot's SLAM map, checked against an order, cut to
its cell and written as the same files a simulated job leaves.

A company whose robot runs ROS 2 (SLAM Toolbox, Cartographer, ...) records a bag with `/map`
(nav_msgs/OccupancyGrid), or saves the map with `map_saver` (PGM/PNG + YAML). `import_map` then

1. **reads** it: the last `/map` of the bag with the bag's transforms and odometry, or the
   map_server files with nav2's `map_io` rules (shade -> occupancy, `negate`, thresholds, the
   `trinary`, `scale` and `raw` modes);
2. **places** it in the cell's frame, `cell_<id>` (x east, y north, origin at the cell's centre:
   `sim.grid.local_frame(grid, cell)`): directly when the map's `frame_id` is `cell_<id>`,
   through the bag's `/tf_static` / `/tf` when they link the two frames (a SLAM map in `map`
   plus one static transform `cell_<id> -> map`), or by the pose the operator declares for the
   map's frame (`frame_pose`; map_server files record no frame, so without it their origin is
   read as being in the cell's frame). A bag whose map frame cannot be tied to the cell's
   frame is refused: a map that cannot be placed cannot be checked;
3. **checks** it against the order: resolution at least as fine as ordered (`resolution_mm`),
   coverage of the cell (classified cells inside it, per mille, as `sim.metrics` counts it) at
   least `min_coverage_permille`;
4. **crops** it to the cell: the bounding box of the cell at the map's own resolution, cells
   outside the cell unknown; an axis-aligned map is copied cell for cell, a rotated one sampled
   at the nearest cell;
5. **writes** map.pgm, map.yaml, preview.png, metrics.json and a bag of the result
   (`write_cell_map`), so an agent delivers it like any simulated map.

Everything that fails is an `ExternalMapError` with one line saying what to fix.
"""

from __future__ import annotations

import json
import math
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from PIL import Image

from sim import rosmsgs as rm
from sim.geometry import Pose, points_in_polygon
from sim.outputs import draw_map, map_yaml, pgm_bytes
from sim.rosbag import BAG_DIR, BagMessages, write_messages

OCCUPIED_MIN, FREE_MAX = 65, 25  # OccupancyGrid values: map_saver's default 0.65 / 0.25


class ExternalMapError(ValueError):
    """A map that cannot be delivered for the cell; the message says why."""


@dataclass(frozen=True)
class MapRequirement:
    """What the order asks of the map (the job's `resolution_mm` and `min_coverage`)."""

    resolution_mm: int
    min_coverage_permille: int


@dataclass
class SourceMap:
    """A map as it came: OccupancyGrid values (-1 unknown, 0..100), row 0 = lowest y."""

    cells: np.ndarray
    resolution: float
    origin: Pose  # lower-left corner of cell (0, 0) in `frame`, and the grid's rotation
    frame: str | None  # None for map_server files (they record no frame)
    source: Path
    stamp_s: float | None = None
    transforms: list[tuple[str, str, Pose]] = field(default_factory=list)  # parent, child, pose
    odometry: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))  # t, x, y, theta
    odom_frame: str | None = None


@dataclass
class CellMap:
    """The map checked and cut to its cell, in the cell's frame."""

    cell_id: int
    cells: np.ndarray  # trinary (-1 / 0 / 100), row 0 = lowest y, outside the cell -1
    inside: np.ndarray
    origin: tuple[float, float]  # lower-left corner, cell frame
    resolution: float
    polygon: np.ndarray  # the cell, cell frame
    coverage_permille: float
    source: Path
    source_frame: str | None
    distance_m: float | None = None  # from the bag's odometry, when it has one
    time_s: float | None = None
    trajectory: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # cell frame
    end_pose: Pose | None = None  # cell frame

    @property
    def frame(self) -> str:
        return rm.cell_frame(self.cell_id)

    def metrics(self) -> dict[str, Any]:
        return {
            "cell": self.cell_id,
            "frame": self.frame,
            "source": str(self.source),
            "source_frame": self.source_frame,
            "resolution_m": self.resolution,
            "cells": int(self.inside.sum()),
            "known_cells": int(((self.cells >= 0) & self.inside).sum()),
            "coverage_permille": round(self.coverage_permille, 1),
            "distance_m": None if self.distance_m is None else round(self.distance_m, 4),
            "time_s": None if self.time_s is None else round(self.time_s, 3),
            "hexagon_polygon_m": self.polygon.round(6).tolist(),
        }


# ---------------------------------------------------------------- reading


def read_map(path: str | Path, topic: str = "/map") -> SourceMap:
    """A bag (rosbag2 directory, .mcap or .db3) or map_server YAML."""
    p = Path(path)
    if not p.exists():
        raise ExternalMapError(f"no map at {p}")
    if p.suffix in (".yaml", ".yml"):
        return read_map_server(p)
    if p.is_dir() and not (p / "metadata.yaml").is_file():
        raise ExternalMapError(f"{p} is a directory but not a rosbag2 bag (no metadata.yaml)")
    return read_bag(p, topic)


def read_bag(path: str | Path, topic: str = "/map") -> SourceMap:
    """The last `topic` OccupancyGrid of a bag, with its transforms and odometry."""
    from rosbags.rosbag2 import Reader

    p = Path(path)
    grid = None
    transforms: dict[tuple[str, str], Pose] = {}
    odom: list[tuple[float, float, float, float]] = []
    odom_frame = None
    try:
        with Reader(p) as reader:
            wanted = [
                c for c in reader.connections if c.topic in (topic, "/tf", "/tf_static", "/odom")
            ]
            types = {c.topic: c.msgtype for c in wanted}
            if types.get(topic) != rm.OCCUPANCY_GRID:
                have = sorted(f"{c.topic} ({c.msgtype})" for c in reader.connections)
                raise ExternalMapError(
                    f"{p}: no {topic} of type nav_msgs/msg/OccupancyGrid; the bag has {have}"
                )
            for conn, _, data in reader.messages(connections=wanted):
                msg = rm.deserialize(data, conn.msgtype)
                if conn.topic == topic:
                    grid = msg
                elif conn.msgtype == rm.TF_MESSAGE:
                    for tf in msg.transforms:
                        key = (tf.header.frame_id.lstrip("/"), tf.child_frame_id.lstrip("/"))
                        transforms[key] = _pose_of(
                            tf.transform.translation, tf.transform.rotation, f"{p}: transform {key}"
                        )
                elif conn.msgtype == rm.ODOMETRY:
                    q = msg.pose.pose
                    odom.append(
                        (
                            _stamp(msg.header.stamp),
                            q.position.x,
                            q.position.y,
                            _yaw(q.orientation, f"{p}: /odom"),
                        )
                    )
                    odom_frame = msg.header.frame_id.lstrip("/")
    except ExternalMapError:
        raise
    except Exception as exc:  # rosbags' errors name the broken part
        raise ExternalMapError(f"{p}: not a readable bag: {exc}") from None
    if grid is None:
        raise ExternalMapError(f"{p}: the bag has no {topic} message")
    info = grid.info
    if info.width == 0 or info.height == 0 or grid.data.size != info.width * info.height:
        raise ExternalMapError(
            f"{p}: {topic} holds {grid.data.size} cells for {info.width} x {info.height}"
        )
    return SourceMap(
        cells=np.asarray(grid.data, dtype=np.int8).reshape(info.height, info.width),
        resolution=float(info.resolution),
        origin=_pose_of(info.origin.position, info.origin.orientation, f"{p}: {topic} origin"),
        frame=grid.header.frame_id.lstrip("/"),
        source=p,
        stamp_s=_stamp(grid.header.stamp),
        transforms=[(a, b, pose) for (a, b), pose in transforms.items()],
        odometry=np.array(odom, dtype=float).reshape(-1, 4),
        odom_frame=odom_frame,
    )


def read_map_server(path: str | Path) -> SourceMap:
    """map_server's YAML and image, read with nav2 map_io's rules."""
    p = Path(path)
    try:
        meta = yaml.safe_load(p.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ExternalMapError(f"{p}: not a readable map YAML: {exc}") from None
    if not isinstance(meta, dict):
        raise ExternalMapError(f"{p}: a map YAML is a mapping of image, resolution, origin, ...")
    try:
        image = p.parent / str(meta["image"])
        keys = MapYaml.parse(meta)
    except (KeyError, TypeError, ValueError) as exc:
        raise ExternalMapError(f"{p}: missing or bad map_server key: {exc}") from None
    try:
        with Image.open(image) as im:
            pixels = np.asarray(im.convert("RGBA" if im.mode in ("RGBA", "LA", "PA") else "RGB"))
    except (OSError, ValueError) as exc:
        raise ExternalMapError(f"{p}: cannot read the image {image}: {exc}") from None
    return SourceMap(
        cells=keys.occupancy(pixels)[::-1].copy(),
        resolution=keys.resolution,
        origin=Pose(*keys.origin),
        frame=None,
        source=p,
    )


@dataclass(frozen=True)
class MapYaml:
    """The keys of a map_server YAML that say how to read its image (nav2 map_io's defaults)."""

    resolution: float  # metres per pixel
    origin: tuple[float, float, float]  # x, y, yaw of the lower-left pixel
    negate: bool
    occupied_thresh: float
    free_thresh: float
    mode: str  # trinary, scale or raw

    @classmethod
    def parse(cls, meta: Any) -> MapYaml:
        """From the loaded YAML; KeyError, TypeError or ValueError (with the reason) otherwise."""
        if not isinstance(meta, dict):
            raise TypeError("a map YAML is a mapping of image, resolution, origin, ...")
        x0, y0, yaw = (float(v) for v in meta["origin"])
        keys = cls(
            resolution=float(meta["resolution"]),
            origin=(x0, y0, yaw),
            negate=bool(int(meta.get("negate", 0))),
            occupied_thresh=float(meta.get("occupied_thresh", 0.65)),
            free_thresh=float(meta.get("free_thresh", 0.25)),
            mode=str(meta.get("mode", "trinary")),
        )
        if keys.mode not in ("trinary", "scale", "raw"):
            raise ValueError(f"mode must be trinary, scale or raw, not {keys.mode!r}")
        if not (keys.resolution > 0 and math.isfinite(keys.resolution)):
            raise ValueError("resolution must be positive")
        return keys

    def occupancy(self, pixels: np.ndarray) -> np.ndarray:
        """The image's pixels as OccupancyGrid values, in image order."""
        return occupancy_from_pixels(
            pixels, self.mode, self.negate, self.occupied_thresh, self.free_thresh
        )


def occupancy_from_pixels(
    pixels: np.ndarray, mode: str, negate: bool, occupied_thresh: float, free_thresh: float
) -> np.ndarray:
    """nav2 map_io's loadMapFromFile, vectorised: (h, w, 3 or 4) uint8 -> OccupancyGrid values
    in image order (first row = highest y). The shade is the mean of the colour channels (in
    trinary mode the inverted alpha counts as one more channel)."""
    px = pixels.astype(np.float64)
    alpha = px[..., 3] if px.shape[-1] == 4 else None
    channels = [px[..., 0], px[..., 1], px[..., 2]]
    if mode == "trinary" and alpha is not None:
        channels.append(255.0 - alpha)
    shade = sum(channels) / len(channels) / 255.0
    occ = shade if negate else 1.0 - shade
    out = np.full(shade.shape, -1, dtype=np.int8)
    if mode == "raw":
        value = np.round(shade * 255.0)
        ok = value <= 100
        out[ok] = value[ok].astype(np.int8)
        return out
    occupied, free = occupied_thresh < occ, occ < free_thresh
    if mode == "scale":
        between = ~occupied & ~free
        out[between] = np.rint(
            (occ[between] - free_thresh) / (occupied_thresh - free_thresh) * 100.0
        )
        if alpha is not None:
            occupied &= alpha == 255
            free &= alpha == 255
            out[alpha != 255] = -1
    out[occupied] = 100
    out[free] = 0
    return out


def _stamp(t: Any) -> float:
    return t.sec + t.nanosec * 1e-9


def _yaw(q: Any, where: str) -> float:
    if abs(q.x) > 1e-6 or abs(q.y) > 1e-6:
        raise ExternalMapError(f"{where}: rotated out of the ground plane (a 2D map must be level)")
    return rm.yaw_of(q)


def _pose_of(position: Any, rotation: Any, where: str) -> Pose:
    return Pose(float(position.x), float(position.y), _yaw(rotation, where))


# ---------------------------------------------------------------- frames


def compose(a: Pose, b: Pose) -> Pose:
    """a then b: the pose b (given in a's frame) in the frame a is given in."""
    c, s = math.cos(a.theta), math.sin(a.theta)
    return Pose(a.x + c * b.x - s * b.y, a.y + s * b.x + c * b.y, a.theta + b.theta)


def inverse(a: Pose) -> Pose:
    c, s = math.cos(a.theta), math.sin(a.theta)
    return Pose(-(c * a.x + s * a.y), -(-s * a.x + c * a.y), -a.theta)


def frame_pose_in(transforms: list[tuple[str, str, Pose]], target: str, frame: str) -> Pose | None:
    """The pose of `frame` in `target` through a chain of transforms (either direction), or
    None when they are not linked."""
    edges: dict[str, list[tuple[str, Pose]]] = {}
    for parent, child, pose in transforms:
        edges.setdefault(parent, []).append((child, pose))
        edges.setdefault(child, []).append((parent, inverse(pose)))
    seen = {target: Pose(0.0, 0.0, 0.0)}
    queue = deque([target])
    while queue:
        here = queue.popleft()
        if here == frame:
            return seen[here]
        for nxt, pose in edges.get(here, []):
            if nxt not in seen:
                seen[nxt] = compose(seen[here], pose)
                queue.append(nxt)
    return None


# ---------------------------------------------------------------- fitting to the cell


def cell_polygon(grid: Any, cell_id: int) -> np.ndarray:
    """The cell's corners in its own frame (sim.grid.local_frame), metres."""
    from sim.grid import local_frame

    return np.asarray(local_frame(grid, cell_id).polygon, dtype=float)


def fit_to_cell(
    src: SourceMap,
    cell_id: int,
    polygon: np.ndarray,
    need: MapRequirement,
    frame_pose: Pose | None = None,
) -> CellMap:
    """Place, check and crop `src` for the cell whose polygon (in its own frame) is given."""
    cell = rm.cell_frame(cell_id)
    if src.frame == cell or (src.frame is None and frame_pose is None):
        to_cell = Pose(0.0, 0.0, 0.0)
    else:
        found = frame_pose_in(src.transforms, cell, src.frame) if src.frame else None
        if found is None and frame_pose is None:
            raise ExternalMapError(
                f"{src.source}: the map is in frame {src.frame!r}, not the cell's {cell!r}, and "
                f"no transform links them: record a static transform {cell} -> {src.frame} "
                "(or declare the map frame's pose in the cell frame)"
            )
        to_cell = found if found is not None else frame_pose
    need_m = need.resolution_mm / 1000.0
    if src.resolution > need_m * (1 + 1e-6):
        raise ExternalMapError(
            f"{src.source}: resolution {src.resolution:g} m per cell is coarser than the "
            f"ordered {need_m:g} m"
        )
    res = src.resolution
    grid_pose = compose(to_cell, src.origin)  # the source grid's corner and rotation, cell frame
    (xmin, ymin), (xmax, ymax) = polygon.min(axis=0), polygon.max(axis=0)
    if abs(math.remainder(grid_pose.theta, 2 * math.pi)) < 1e-9:
        # Axis-aligned: keep the source's lattice, so every cell is copied, none resampled.
        c0 = math.floor((xmin - grid_pose.x) / res) - 1
        r0 = math.floor((ymin - grid_pose.y) / res) - 1
        origin = (grid_pose.x + c0 * res, grid_pose.y + r0 * res)
    else:
        origin = (math.floor(xmin / res) * res - res, math.floor(ymin / res) * res - res)
    nx = math.ceil((xmax - origin[0]) / res) + 1
    ny = math.ceil((ymax - origin[1]) / res) + 1
    xs = origin[0] + (np.arange(nx) + 0.5) * res
    ys = origin[1] + (np.arange(ny) + 0.5) * res
    gx, gy = np.meshgrid(xs, ys)
    inside = points_in_polygon(np.stack([gx, gy], axis=-1), polygon)
    # Every output cell centre, in the source grid's own axes, picks the source cell it falls in.
    inv = inverse(grid_pose)
    c, s = math.cos(inv.theta), math.sin(inv.theta)
    u = inv.x + c * gx - s * gy
    v = inv.y + s * gx + c * gy
    col = np.floor(u / res + 1e-9).astype(np.int64)
    row = np.floor(v / res + 1e-9).astype(np.int64)
    sy, sx = src.cells.shape
    ok = (row >= 0) & (row < sy) & (col >= 0) & (col < sx)
    values = np.full((ny, nx), -1, dtype=np.int16)
    values[ok] = src.cells[row[ok], col[ok]]
    cells = np.full((ny, nx), -1, dtype=np.int8)
    cells[(values >= 0) & (values <= FREE_MAX)] = 0
    cells[(values >= OCCUPIED_MIN) & (values <= 100)] = 100
    cells[~inside] = -1
    known = int((cells[inside] >= 0).sum())
    coverage = 1000.0 * known / max(int(inside.sum()), 1)
    if coverage < need.min_coverage_permille:
        raise ExternalMapError(
            f"{src.source}: the map covers {coverage:.0f} per mille of cell {cell_id}, below "
            f"the ordered {need.min_coverage_permille}"
        )
    out = CellMap(
        cell_id=cell_id,
        cells=cells,
        inside=inside,
        origin=origin,
        resolution=res,
        polygon=np.asarray(polygon, dtype=float),
        coverage_permille=coverage,
        source=src.source,
        source_frame=src.frame,
    )
    _add_odometry(out, src, cell)
    return out


def _add_odometry(out: CellMap, src: SourceMap, cell: str) -> None:
    """Distance and time from the bag's odometry; the path in the cell frame when it links."""
    odo = src.odometry
    if len(odo) < 2:
        return
    out.distance_m = float(np.hypot(*np.diff(odo[:, 1:3], axis=0).T).sum())
    out.time_s = float(odo[-1, 0] - odo[0, 0])
    at = frame_pose_in(src.transforms, cell, src.odom_frame) if src.odom_frame else None
    if at is None:
        return
    c, s = math.cos(at.theta), math.sin(at.theta)
    x = at.x + c * odo[:, 1] - s * odo[:, 2]
    y = at.y + s * odo[:, 1] + c * odo[:, 2]
    out.trajectory = np.column_stack([x, y])
    out.end_pose = Pose(float(x[-1]), float(y[-1]), float(at.theta + odo[-1, 3]))


# ---------------------------------------------------------------- writing


class _Grid:
    """What `map_yaml` needs of a grid."""

    def __init__(self, origin: tuple[float, float], resolution: float) -> None:
        self.origin, self.resolution = origin, resolution


def write_cell_map(
    cm: CellMap,
    out_dir: str | Path,
    offset: tuple[float, float] = (0.0, 0.0),
    bag: bool = True,
) -> dict[str, Path]:
    """map.pgm, map.yaml, preview.png, metrics.json (and bag/) like `sim.outputs.write_outputs`.
    The YAML's origin is in the cell frame moved by `offset` (an agent passes where the cell's
    centre lies in its site's flat frame, so the YAML reads like a simulated job's)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        k: out / n
        for k, n in (
            ("pgm", "map.pgm"),
            ("yaml", "map.yaml"),
            ("png", "preview.png"),
            ("json", "metrics.json"),
        )
    }
    ox, oy = cm.origin[0] + offset[0], cm.origin[1] + offset[1]
    paths["pgm"].write_bytes(pgm_bytes(cm.cells))
    paths["yaml"].write_text(map_yaml(paths["pgm"].name, _Grid((ox, oy), cm.resolution)))
    lines = [
        f"cell {cm.cell_id}  external map {cm.source.name}  {cm.resolution * 100:g} cm/cell",
        f"coverage {cm.coverage_permille:.0f}/1000  source frame {cm.source_frame or '(map_server files)'}",
        "driven "
        + (
            f"{cm.distance_m:.2f} m in {cm.time_s:.1f} s (odometry)"
            if cm.distance_m is not None
            else "(no odometry)"
        ),
        "blue: cell   red: driven path (odometry)",
    ]
    draw_map(
        cm.cells,
        cm.inside,
        cm.origin,
        cm.resolution,
        cm.polygon,
        np.zeros((0, 2)),
        cm.trajectory,
        lines,
    ).save(paths["png"])
    if bag:
        paths["bag"] = write_messages(cell_map_messages(cm, offset), out / BAG_DIR)
    metrics = cm.metrics() | {"yaml_origin_offset_m": [offset[0], offset[1]]}
    metrics["files"] = {k: str(p.relative_to(out)) for k, p in paths.items()}
    paths["json"].write_text(json.dumps(metrics, indent=2) + "\n")
    return paths


def cell_map_messages(cm: CellMap, offset: tuple[float, float] = (0.0, 0.0)) -> BagMessages:
    """The delivered map as a bag: /map and /hexagon in the cell frame, `map -> cell_<id>`."""
    out = BagMessages({})
    t = 0.0
    cell = cm.frame
    static = rm.tf_message([rm.transform(t, rm.MAP_FRAME, cell, *offset)])
    out.add("/tf_static", rm.TF_MESSAGE, 0, rm.serialize(static, rm.TF_MESSAGE), True)
    hexagon = rm.polygon_stamped(cm.polygon, cell, t)
    out.add("/hexagon", rm.POLYGON_STAMPED, 0, rm.serialize(hexagon, rm.POLYGON_STAMPED), True)
    grid = rm.occupancy_grid(cm.cells, cm.resolution, cm.origin, cell, t)
    out.add("/map", rm.OCCUPANCY_GRID, 0, rm.serialize(grid, rm.OCCUPANCY_GRID), True)
    return out


def import_map(
    path: str | Path,
    grid: Any,
    cell_id: int,
    need: MapRequirement,
    out_dir: str | Path,
    *,
    frame_pose: Pose | None = None,
    offset: tuple[float, float] = (0.0, 0.0),
    topic: str = "/map",
) -> tuple[CellMap, dict[str, Path]]:
    """Read, place, check, crop and write an external map of `cell_id` of the Goldberg `grid`."""
    src = read_map(path, topic)
    cm = fit_to_cell(src, cell_id, cell_polygon(grid, cell_id), need, frame_pose)
    return cm, write_cell_map(cm, out_dir, offset)

"""Files for a mapped hexagon: ROS map_server map (PGM + YAML), PNG preview, metrics JSON, bag.

Every run is also recorded as a ROS 2 bag next to the map (`sim.rosbag`).

The PGM/YAML pair is what `map_saver` writes in trinary mode and `map_server` loads: 8-bit
binary PGM, first row = highest y; 254 free, 0 occupied, 205 unknown; YAML with image,
resolution, origin (the lower-left corner of the lower-left cell, in the common flat frame),
negate and the two thresholds. Cells outside the hexagon are unknown, so the map is exactly the
cell that was ordered.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from sim.jobs import MappingResult
from sim.occupancy import OccupancyGrid
from sim.rosbag import BAG_DIR, write_bag
from sim.world import World

PGM_FREE, PGM_OCCUPIED, PGM_UNKNOWN = 254, 0, 205
# The YAML's thresholds say how map_server reads the shades back (occupancy = 1 - shade / 255):
# 254 -> 0.004, 205 -> 0.196, 0 -> 1.0. Free must be below 0.196, or nav2's map_server (free when
# occupancy < free_thresh) loads every unknown cell as free; ROS map_saver's trinary 0.196 keeps
# 205 unknown. (The mapper's own log-odds thresholds, 0.65 / 0.25, are in sim.occupancy.)
YAML_OCCUPIED_THRESH, YAML_FREE_THRESH = 0.65, 0.196


def pgm_bytes(trinary: np.ndarray) -> bytes:
    """A binary PGM (P5) of a trinary map (-1 / 0 / 100), first row = highest y."""
    img = np.full(trinary.shape, PGM_UNKNOWN, dtype=np.uint8)
    img[trinary == 0] = PGM_FREE
    img[trinary == 100] = PGM_OCCUPIED
    img = img[::-1]
    h, w = img.shape
    return f"P5\n# lunar mapping sim\n{w} {h}\n255\n".encode() + img.tobytes()


def map_yaml(image: str, grid: OccupancyGrid) -> str:
    """map_server's YAML: the image, resolution, origin (lower-left corner), thresholds."""
    x0, y0 = grid.origin
    return (
        f"image: {image}\n"
        "mode: trinary\n"
        f"resolution: {grid.resolution:.6g}\n"
        f"origin: [{x0:.6f}, {y0:.6f}, 0.0]\n"
        "negate: 0\n"
        f"occupied_thresh: {YAML_OCCUPIED_THRESH}\n"
        f"free_thresh: {YAML_FREE_THRESH}\n"
    )


def write_outputs(result: MappingResult, out_dir: str | Path, bag: bool = True) -> dict[str, Path]:
    """Write map.pgm, map.yaml, preview.png, metrics.json and the run as a ROS 2 bag
    (`bag/bag.mcap` + `bag/metadata.yaml`, see `sim.rosbag`) into out_dir; returns the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "pgm": out / "map.pgm",
        "yaml": out / "map.yaml",
        "png": out / "preview.png",
        "json": out / "metrics.json",
    }
    paths["pgm"].write_bytes(pgm_bytes(result.map_trinary()))
    paths["yaml"].write_text(map_yaml(paths["pgm"].name, result.grid))
    preview(result).save(paths["png"])
    if bag:
        paths["bag"] = write_bag(result, out / BAG_DIR)
    metrics = result.metrics()
    metrics["files"] = {k: str(p.relative_to(out)) for k, p in paths.items()}
    paths["json"].write_text(json.dumps(metrics, indent=2) + "\n")
    return paths


def preview(result: MappingResult, scale: int | None = None) -> Image.Image:
    """The map with the hexagon outline, the planned path (blue) and the driven path (red)."""
    q = result.quality
    res = result.grid.resolution
    lines = [
        f"hexagon {result.hexagon.id}  robot {result.robot}  mode {result.mode}  {res * 100:g} cm/cell",
        f"driven {result.distance_m:.2f} m (planned {result.planned.distance_m:.2f} m)  "
        f"time {result.time_s:.1f} s  energy {result.energy_j:.0f} J",
        f"coverage {q.coverage_permille:.0f}/1000  accuracy {q.accuracy:.4f}  "
        f"(strict {q.accuracy_strict:.4f})  {result.stop_reason}",
        "blue: hexagon and planned path   red: driven path   green: start",
    ]
    return draw_map(
        result.map_trinary(),
        result.inside,
        result.grid.origin,
        res,
        result.hexagon.polygon,
        result.planned.path,
        result.trajectory[:, 1:3],
        lines,
        scale,
    )


def draw_map(
    trinary: np.ndarray,
    inside: np.ndarray,
    origin: tuple[float, float],
    res: float,
    polygon: np.ndarray,
    planned: np.ndarray,
    driven: np.ndarray,
    lines: list[str],
    scale: int | None = None,
) -> Image.Image:
    """A trinary map (row 0 = lowest y) drawn north up, cells outside the cell dimmed, with the
    cell's outline, a planned path (blue), a driven path (red, start green) and caption lines;
    all coordinates in the frame of `origin`."""
    ny, nx = trinary.shape
    scale = scale or max(1, math.ceil(600 / max(nx, ny)))
    t = trinary
    rgb = np.empty((ny, nx, 3), dtype=np.uint8)
    rgb[:] = (180, 180, 190)  # unknown
    rgb[t == 0] = (250, 250, 245)
    rgb[t == 100] = (20, 20, 20)
    outside = ~inside
    rgb[outside] = (rgb[outside] * 0.55 + np.array([120, 120, 135]) * 0.45).astype(np.uint8)
    img = Image.fromarray(rgb[::-1]).resize((nx * scale, ny * scale), Image.NEAREST)
    x0, y0 = origin

    def px(xy: np.ndarray) -> list[tuple[float, float]]:
        xy = np.asarray(xy, float).reshape(-1, 2)
        u = (xy[:, 0] - x0) / res * scale
        v = (ny - (xy[:, 1] - y0) / res) * scale
        return list(zip(u.tolist(), v.tolist(), strict=True))

    draw = ImageDraw.Draw(img)
    outline = px(polygon)
    draw.line([*outline, outline[0]], fill=(40, 90, 200), width=2)
    if len(planned) > 1:
        draw.line(px(planned), fill=(70, 130, 255), width=1)
    traj = np.asarray(driven, float).reshape(-1, 2)
    if len(traj) > 1:
        draw.line(px(traj), fill=(220, 40, 30), width=2)
    if len(traj):
        for (u, v), colour in ((px(traj[:1])[0], (0, 160, 0)), (px(traj[-1:])[0], (220, 40, 30))):
            draw.ellipse([u - 5, v - 5, u + 5, v + 5], outline=colour, width=2)
    # Caption below the map.
    font = ImageFont.load_default()
    line_h = 14
    canvas = Image.new("RGB", (img.width, img.height + line_h * len(lines) + 8), (255, 255, 255))
    canvas.paste(img, (0, 0))
    d = ImageDraw.Draw(canvas)
    for i, text in enumerate(lines):
        d.text((6, img.height + 4 + i * line_h), text, fill=(0, 0, 0), font=font)
    _scale_bar(d, img.width - 8, img.height - 10, scale / res)
    return canvas


def _scale_bar(d: ImageDraw.ImageDraw, right: float, y: float, px_per_m: float) -> None:
    """A 1 m bar at the lower right of the map."""
    d.rectangle([right - px_per_m - 2, y - 10, right + 2, y + 4], fill=(255, 255, 255))
    d.line([(right - px_per_m, y), (right, y)], fill=(0, 0, 0), width=3)
    d.text((right - px_per_m, y - 11), "1 m", fill=(0, 0, 0), font=ImageFont.load_default())


ROBOT_COLOURS = [(220, 40, 30), (30, 120, 220), (20, 150, 60), (200, 120, 0), (150, 50, 180)]


def overview(world: World, results: list[MappingResult], px_per_m: float = 24.0) -> Image.Image:
    """The whole patch: ground-truth obstacles, hexagons with their ids, every robot's paths."""
    xmin, ymin, xmax, ymax = world.bounds
    w, h = math.ceil((xmax - xmin) * px_per_m), math.ceil((ymax - ymin) * px_per_m)
    img = Image.new("RGB", (w, h + 40), (236, 234, 228))
    d = ImageDraw.Draw(img)

    def px(xy: np.ndarray) -> list[tuple[float, float]]:
        xy = np.asarray(xy, float).reshape(-1, 2)
        return list(
            zip(
                ((xy[:, 0] - xmin) * px_per_m).tolist(),
                ((ymax - xy[:, 1]) * px_per_m).tolist(),
                strict=True,
            )
        )

    font = ImageFont.load_default()
    mapped = {r.hexagon.id: r for r in results}
    for hexagon in world.hexagons.values():
        pts = px(hexagon.polygon)
        fill = (250, 248, 240) if hexagon.id in mapped else (225, 222, 214)
        d.polygon(pts, fill=fill, outline=(40, 90, 200))
    for poly, kind in zip(world.terrain.polygons, world.terrain.kinds, strict=True):
        if kind != "wall":
            d.polygon(px(poly), fill=(90, 86, 80))
    names = list(world.robots)
    for r in results:
        colour = ROBOT_COLOURS[names.index(r.robot) % len(ROBOT_COLOURS)]
        d.line(px(r.trajectory[:, 1:3]), fill=colour, width=2)
    for hexagon in world.hexagons.values():
        ((u, v),) = px(hexagon.centre)
        label = hexagon.id + (f" ({mapped[hexagon.id].robot})" if hexagon.id in mapped else "")
        d.text((u - 3 * len(label), v - 6), label, fill=(40, 90, 200), font=font)
    for i, name in enumerate(names):
        start = world.scenario.robots[i].pose
        ((u, v),) = px(np.array(start.xy))
        colour = ROBOT_COLOURS[i % len(ROBOT_COLOURS)]
        d.ellipse([u - 6, v - 6, u + 6, v + 6], outline=colour, width=3)
        d.text((u + 8, v - 6), name, fill=colour, font=font)
        d.text((8 + 110 * i, h + 6), f"-- {name}", fill=colour, font=font)
    d.text(
        (8, h + 22),
        f"{world.scenario.name}; seed {world.seed}; grey: rocks and crater rims; 1 m = {px_per_m:g} px",
        fill=(0, 0, 0),
        font=font,
    )
    return img

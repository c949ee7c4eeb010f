"""One ROS `map_server` map of a site, stitched from the delivered maps of its cells.

An ISRU planner wants one map of the whole site, not one file per hexagon. Each delivered map
is a map_server PGM + YAML whose origin is in the flat frame of the robot that made it (its
site's frame, `sim.scenario`, or the cell's own frame `cell_<id>` for an external map written
without an offset). map_server files record no frame, and the NFT metadata names the cell, not
the frame, so the exporter finds each map's frame from the map itself: of the candidate frames
(the orderer's site frame, the cell's own frame, the frame of the exported cells), the one in
which the map's extent frames its cell (centre within a few map cells of the cell's centre).

The export is one east-north tangent plane (`sim.grid.LocalFrame`, gnomonic, so cell sides are
straight and neighbouring hexagons share them exactly). Each export pixel belongs to the one
Goldberg cell its centre falls in (`grid.xyz_to_cell`) and takes that cell's map, resampled
(nearest) through the sphere, so cells never overlap and no precedence between neighbouring
maps is needed: a map's margin outside its hexagon is dropped, since neither its NFT's coverage
nor an audit vouches for ground outside the cell, and the neighbour's own map covers it. Ground
of no exported cell stays unknown. When two maps of ONE cell are given, the orderer's own
("mine") wins, then the finer resolution, then the later one: the orderer trusts what it
validated and paid for over a map it merely saw.

Pure numpy on arrays and bytes; reading the chain and the content store is the caller's job
(`export_held_maps` for the orderer CLI and the dashboard).
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from PIL import Image, ImageDraw, ImageFont

from sim.external_map import FREE_MAX, OCCUPIED_MIN, MapYaml
from sim.grid import GoldbergGrid, GridError, LocalFrame, frame_for_cells, local_frame
from sim.outputs import YAML_FREE_THRESH, YAML_OCCUPIED_THRESH, pgm_bytes

LOCATE_TOLERANCE_CELLS = 3  # a map's extent may sit this many of its cells off its cell's centre
MINE_OUTLINE = (176, 96, 32)  # the paper's brown
OTHER_OUTLINE = (40, 90, 200)
UNKNOWN_RGB, FREE_RGB, OCCUPIED_RGB = (180, 180, 190), (250, 250, 245), (20, 20, 20)


class SiteMapError(ValueError):
    """A map that cannot be read or placed: one line naming the cell."""


@dataclass(frozen=True)
class CellMap:
    """One delivered map of one cell, as map_server loads it."""

    cell_id: int
    occupancy: np.ndarray  # int8: -1 unknown, 0 free, 100 occupied; row 0 = lowest y
    resolution: float  # metres per map cell
    origin: tuple[float, float, float]  # x, y (m) and yaw (rad) of the lower-left corner
    mine: bool = True
    asset_id: int | None = None

    @property
    def centre(self) -> np.ndarray:
        """The centre of the map's extent, in the map's frame."""
        ny, nx = self.occupancy.shape
        x0, y0, yaw = self.origin
        hx, hy = nx * self.resolution / 2, ny * self.resolution / 2
        c, s = math.cos(yaw), math.sin(yaw)
        return np.array([x0 + c * hx - s * hy, y0 + s * hx + c * hy])


@dataclass(frozen=True)
class SiteMap:
    """The stitched map, in one frame: what site.pgm / site.yaml / site.png hold."""

    grid: GoldbergGrid
    frame: LocalFrame
    occupancy: np.ndarray  # int8 -1 / 0 / 100, row 0 = lowest y
    resolution: float
    origin: tuple[float, float]  # lower-left corner, frame metres
    cells: list[int]  # in the order given
    polygons: list[np.ndarray]  # each cell's corners, frame metres
    mine: list[bool]
    owner: np.ndarray  # int16 per pixel: index into `cells`, -1 outside every cell
    shifts: list[np.ndarray] = field(default_factory=list)  # each map's frame origin, frame metres


# ---------------------------------------------------------------------- reading map_server


def read_cell_map(
    cell_id: int, *, pgm: bytes, yaml_text: str | bytes, mine: bool = True, asset_id=None
) -> CellMap:
    """A map from its map_server files' bytes, with nav2 map_io's rules (mode, negate,
    thresholds); the image is the PGM given, whatever name the YAML's `image` says."""
    try:
        meta = yaml.safe_load(yaml_text)
    except yaml.YAMLError as exc:
        raise SiteMapError(f"cell {cell_id}: the map YAML is not YAML: {exc}") from None
    if not isinstance(meta, dict):
        raise SiteMapError(f"cell {cell_id}: the map YAML is not a mapping")
    try:
        keys = MapYaml.parse(meta)
    except (KeyError, TypeError, ValueError) as exc:
        raise SiteMapError(f"cell {cell_id}: missing or bad map YAML key: {exc}") from None
    try:
        with Image.open(io.BytesIO(pgm)) as im:
            pixels = np.asarray(im.convert("RGB"))
    except (OSError, ValueError) as exc:
        raise SiteMapError(f"cell {cell_id}: the map image is not readable: {exc}") from None
    values = keys.occupancy(pixels)[::-1]
    trinary = np.full(values.shape, -1, dtype=np.int8)
    trinary[(values >= 0) & (values <= FREE_MAX)] = 0  # scale/raw maps: map_saver's lines
    trinary[(values >= OCCUPIED_MIN) & (values <= 100)] = 100
    return CellMap(int(cell_id), trinary, keys.resolution, keys.origin, mine, asset_id)


# ---------------------------------------------------------------------- placing


def locate(grid: GoldbergGrid, cm: CellMap, candidates: Sequence[LocalFrame]) -> LocalFrame:
    """The frame, of `candidates` and the cell's own, in which the map's extent frames its cell."""
    frames = [*candidates, local_frame(grid, cm.cell_id)]
    best, best_d = None, math.inf
    for frame in frames:
        poly = frame.polygons([cm.cell_id])[0]
        centre = (poly.min(axis=0) + poly.max(axis=0)) / 2
        d = float(np.hypot(*(cm.centre - centre)))
        if d < best_d - 1e-6:
            best, best_d = frame, d
    limit = LOCATE_TOLERANCE_CELLS * cm.resolution + 0.01
    if best is None or best_d > limit:
        raise SiteMapError(
            f"cell {cm.cell_id}: the map's extent is {best_d:.2f} m off the cell in every frame "
            "known here (the site's, the cell's own): it is not a map of this cell"
        )
    return best


def _choose(maps: Sequence[CellMap]) -> list[CellMap]:
    """One map per cell: mine first, then the finer resolution, then the later one."""
    chosen: dict[int, tuple[tuple, CellMap]] = {}
    for i, cm in enumerate(maps):
        rank = (cm.mine, -cm.resolution, i)
        if cm.cell_id not in chosen or rank > chosen[cm.cell_id][0]:
            chosen[cm.cell_id] = (rank, cm)
    order = list(dict.fromkeys(cm.cell_id for cm in maps))
    return [chosen[c][1] for c in order]


def stitch(
    grid: GoldbergGrid,
    maps: Sequence[CellMap],
    *,
    frame: LocalFrame | None = None,
    candidates: Sequence[LocalFrame] = (),
    resolution: float | None = None,
    square: tuple[float, float, float] | None = None,
) -> SiteMap:
    """The maps in one frame (default: `frame_for_cells` of their cells), at the finest map
    resolution unless told, over the cells' bounds (aligned to the resolution) or over exactly
    the `square` (centre x, y and side, m: a picture to lay over a drawn cell); each map placed
    in the candidate frame (or its cell's own) in which it frames its cell."""
    maps = _choose(maps)
    if not maps:
        raise SiteMapError("no maps to stitch")
    cells = [cm.cell_id for cm in maps]
    ids = np.asarray(cells, dtype=np.uint64)
    try:
        frame = frame or frame_for_cells(grid, ids)
    except GridError as exc:
        raise SiteMapError(str(exc)) from None
    res = float(resolution or min(cm.resolution for cm in maps))
    polygons = frame.polygons(ids)
    if square is not None:
        cx, cy, side = square
        nx = ny = max(1, math.ceil(side / res))
        res = side / nx
        x0, y0 = cx - side / 2, cy - side / 2
    else:
        pts = np.concatenate(polygons)
        x0 = (math.floor(pts[:, 0].min() / res) - 1) * res
        y0 = (math.floor(pts[:, 1].min() / res) - 1) * res
        nx = math.ceil(pts[:, 0].max() / res) + 1 - round(x0 / res)
        ny = math.ceil(pts[:, 1].max() / res) + 1 - round(y0 / res)
    gx, gy = np.meshgrid(x0 + (np.arange(nx) + 0.5) * res, y0 + (np.arange(ny) + 0.5) * res)
    cell_of = frame.cell_at(gx, gy)
    owner = np.full((ny, nx), -1, dtype=np.int16)
    out = np.full((ny, nx), -1, dtype=np.int8)
    shifts = []
    own_candidates = [frame, *candidates]
    for i, cm in enumerate(maps):
        mask = cell_of == np.uint64(cm.cell_id)
        owner[mask] = i
        source = locate(grid, cm, own_candidates)
        xs, ys = source.xyz_to_local(frame.local_to_xyz(gx[mask], gy[mask]))
        out[mask] = _sample(cm, xs, ys)
        sx, sy = frame.xyz_to_local(source.origin[None])
        shifts.append(np.array([float(sx[0]), float(sy[0])]))
    return SiteMap(
        grid=grid,
        frame=frame,
        occupancy=out,
        resolution=res,
        origin=(x0, y0),
        cells=cells,
        polygons=polygons,
        mine=[cm.mine for cm in maps],
        owner=owner,
        shifts=shifts,
    )


def _sample(cm: CellMap, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The map's value at points of its own frame (nearest cell; unknown off the map)."""
    x0, y0, yaw = cm.origin
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = x - x0, y - y0
    col = np.floor((c * dx + s * dy) / cm.resolution).astype(np.int64)
    row = np.floor((-s * dx + c * dy) / cm.resolution).astype(np.int64)
    ny, nx = cm.occupancy.shape
    ok = (row >= 0) & (row < ny) & (col >= 0) & (col < nx)
    values = np.full(x.shape, -1, dtype=np.int8)
    values[ok] = cm.occupancy[row[ok], col[ok]]
    return values


# ---------------------------------------------------------------------- writing


def site_yaml(site: SiteMap, image: str = "site.pgm") -> str:
    """map_server's YAML, with the frame and the cells as comments (map_server reads no more)."""
    lat, lon = site.frame.origin_latlon
    g = site.grid
    x0, y0 = site.origin
    return (
        f"# site map of {len(site.cells)} cell(s) of the Goldberg grid GP({g.m},{g.n}), "
        f"body radius {g.radius_m:.1f} m\n"
        f"# frame: x east, y north (m), gnomonic tangent plane at lat {lat:.9f}, lon {lon:.9f}\n"
        f"# cells: {','.join(str(c) for c in site.cells)}\n"
        f"image: {image}\n"
        "mode: trinary\n"
        f"resolution: {site.resolution:.6g}\n"
        f"origin: [{x0:.6f}, {y0:.6f}, 0.0]\n"
        "negate: 0\n"
        f"occupied_thresh: {YAML_OCCUPIED_THRESH}\n"
        f"free_thresh: {YAML_FREE_THRESH}\n"
    )


def site_png(site: SiteMap, max_px: int = 1200) -> bytes:
    """A picture: the map north up, every cell's outline (mine brown, others blue) and id."""
    ny, nx = site.occupancy.shape
    scale = max(1, min(4, max_px // max(nx, ny)))
    rgb = np.empty((ny, nx, 3), dtype=np.uint8)
    rgb[:] = UNKNOWN_RGB
    rgb[site.occupancy == 0] = FREE_RGB
    rgb[site.occupancy == 100] = OCCUPIED_RGB
    outside = site.owner < 0
    rgb[outside] = (rgb[outside] * 0.5 + 110).astype(np.uint8)
    img = Image.fromarray(rgb[::-1]).resize((nx * scale, ny * scale), Image.NEAREST)
    x0, y0 = site.origin
    px_per_m = scale / site.resolution

    def px(xy: np.ndarray) -> list[tuple[float, float]]:
        u = (xy[:, 0] - x0) * px_per_m
        v = (ny * scale) - (xy[:, 1] - y0) * px_per_m
        return list(zip(u.tolist(), v.tolist(), strict=True))

    draw = ImageDraw.Draw(img)
    font = ImageFont.load_default()
    for poly, mine in sorted(zip(site.polygons, site.mine, strict=True), key=lambda t: t[1]):
        pts = px(poly)
        colour = MINE_OUTLINE if mine else OTHER_OUTLINE
        draw.line([*pts, pts[0]], fill=colour, width=3 if mine else 2)
    for cell, poly in zip(site.cells, site.polygons, strict=True):
        ((u, v),) = px(poly.mean(axis=0, keepdims=True))
        label = str(cell)
        draw.rectangle([u - 3 * len(label) - 2, v - 7, u + 3 * len(label) + 2, v + 7], fill="white")
        draw.text((u - 3 * len(label), v - 6), label, fill=(0, 0, 0), font=font)
    lat, lon = site.frame.origin_latlon
    caption = [
        f"site map: {len(site.cells)} cells, {site.resolution * 100:g} cm per map cell, "
        f"frame at {lat:.5f} N {lon:.5f} E (x east, y north)",
        "brown: my maps   blue: others'   black: occupied   white: free   grey: unknown",
    ]
    canvas = Image.new("RGB", (img.width, img.height + 14 * len(caption) + 8), "white")
    canvas.paste(img, (0, 0))
    d = ImageDraw.Draw(canvas)
    for i, text in enumerate(caption):
        d.text((6, img.height + 4 + 14 * i), text, fill=(0, 0, 0), font=font)
    bar = px_per_m  # 1 m
    right, y = img.width - 10, img.height - 12
    d.rectangle([right - bar - 4, y - 12, right + 4, y + 5], fill="white")
    d.line([(right - bar, y), (right, y)], fill=(0, 0, 0), width=3)
    d.text((right - bar, y - 12), "1 m", fill=(0, 0, 0), font=font)
    buf = io.BytesIO()
    canvas.save(buf, format="PNG")
    return buf.getvalue()


def overlay_png(site: SiteMap) -> bytes:
    """The map as an RGBA picture, north up, transparent outside its cells (to lay over a
    drawn map of cells)."""
    ny, nx = site.occupancy.shape
    rgba = np.zeros((ny, nx, 4), dtype=np.uint8)
    rgba[..., :3] = UNKNOWN_RGB
    rgba[site.occupancy == 0, :3] = FREE_RGB
    rgba[site.occupancy == 100, :3] = OCCUPIED_RGB
    rgba[..., 3] = np.where(site.owner >= 0, 255, 0)
    buf = io.BytesIO()
    Image.fromarray(rgba[::-1], "RGBA").save(buf, format="PNG")
    return buf.getvalue()


def site_files(site: SiteMap) -> dict[str, bytes]:
    """site.pgm, site.yaml and site.png, as bytes by name."""
    return {
        "site.pgm": pgm_bytes(site.occupancy),
        "site.yaml": site_yaml(site).encode(),
        "site.png": site_png(site),
    }


def write_site(site: SiteMap, out_dir: str | Path) -> dict[str, Path]:
    """Write the three files into out_dir; their paths by name."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {}
    for name, data in site_files(site).items():
        paths[name] = out / name
        paths[name].write_bytes(data)
    return paths

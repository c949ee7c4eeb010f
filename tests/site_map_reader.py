"""Reading a map back the way ROS map_server reads it, for the site map tests (offline and in the
dashboard): the YAML's keys and the PGM by trinary mode, written here apart from the exporter."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from sim.external_map import points_in_polygon
from sim.grid import GoldbergGrid, LocalFrame, local_frame_at
from sim.grid.sphere import latlon_to_xyz

STEPS = ((1, 0), (-1, 0), (0, 1), (0, -1))


def read_pgm(pgm: bytes) -> np.ndarray:
    """A binary PGM (P5, maxval 255) as its rows of bytes, top row first."""
    fields, pos = [], 0
    while len(fields) < 4:  # P5, width, height, maxval; comments run to the end of the line
        while pgm[pos : pos + 1].isspace():
            pos += 1
        if pgm[pos : pos + 1] == b"#":
            pos = pgm.index(b"\n", pos) + 1
            continue
        end = pos
        while not pgm[end : end + 1].isspace():
            end += 1
        fields.append(pgm[pos:end])
        pos = end
    assert fields[0] == b"P5" and fields[3] == b"255"
    w, h = int(fields[1]), int(fields[2])
    body = pgm[pos + 1 :]
    assert len(body) == w * h
    return np.frombuffer(body, dtype=np.uint8).reshape(h, w)


def load_as_map_server(yaml_text: str, pgm: bytes) -> tuple[dict, np.ndarray]:
    """What map_server loads: the YAML's keys, and the occupancy (-1 / 0 / 100, row 0 = lowest
    y) from the PGM by trinary mode: p = (255 - v) / 255, occupied above occupied_thresh, free
    below free_thresh, else unknown."""
    meta = yaml.safe_load(yaml_text)
    pixels = read_pgm(pgm)
    assert meta["mode"] == "trinary" and meta["negate"] == 0
    p = (255.0 - pixels) / 255.0
    occ = np.full(pixels.shape, -1, dtype=np.int8)
    occ[p > meta["occupied_thresh"]] = 100
    occ[p < meta["free_thresh"]] = 0
    return meta, occ[::-1]


def load_files(yaml_path: Path) -> tuple[dict, np.ndarray]:
    text = yaml_path.read_text()
    return load_as_map_server(text, (yaml_path.parent / yaml.safe_load(text)["image"]).read_bytes())


def lookup(meta: dict, occ: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Values at points, -2 off the map."""
    res, (x0, y0, _) = meta["resolution"], meta["origin"]
    col = np.floor((xy[:, 0] - x0) / res).astype(int)
    row = np.floor((xy[:, 1] - y0) / res).astype(int)
    ok = (row >= 0) & (row < occ.shape[0]) & (col >= 0) & (col < occ.shape[1])
    out = np.full(len(xy), -2, dtype=np.int16)
    out[ok] = occ[row[ok], col[ok]]
    return out


def export_frame(grid: GoldbergGrid, yaml_text: str) -> LocalFrame:
    """The export's frame, rebuilt from what its YAML says (lat, lon of the tangent point)."""
    line = next(x for x in yaml_text.splitlines() if x.startswith("# frame:"))
    lat = float(line.split("lat ")[1].split(",")[0])
    lon = float(line.split("lon ")[1])
    return local_frame_at(grid, latlon_to_xyz(np.array(lat), np.array(lon)))


def pixel_centres(meta: dict, occ: np.ndarray) -> np.ndarray:
    res = meta["resolution"]
    ys, xs = np.mgrid[0 : occ.shape[0], 0 : occ.shape[1]]
    x0, y0 = meta["origin"][:2]
    return np.stack([x0 + (xs + 0.5) * res, y0 + (ys + 0.5) * res], axis=-1).reshape(-1, 2)


def deep_inside(centres: np.ndarray, poly: np.ndarray, res: float) -> np.ndarray:
    """Pixels whose centre and four neighbours (one pixel away) are in the polygon."""
    deep = points_in_polygon(centres, poly)
    for dx, dy in STEPS:
        deep &= points_in_polygon(centres + [dx * res, dy * res], poly)
    return deep


@dataclass(frozen=True)
class Agreement:
    pixels: int  # well inside the hexagon
    differ: float  # share of them unlike the source map's cell at that place
    unexplained: int  # differing pixels that no neighbouring source cell explains either
    known: float  # share the export knows (free or occupied)
    occupied: int
    covered: bool  # the source map reaches every one of them


def agreement(
    site_meta: dict,
    site: np.ndarray,
    poly: np.ndarray,
    src_meta: dict,
    src: np.ndarray,
    shift: np.ndarray,
) -> Agreement:
    """Compare the export with a source map inside one hexagon (`poly`, export frame); `shift`
    carries export-frame points to the source map's frame (its frame origin is elsewhere)."""
    res = site_meta["resolution"]
    centres = pixel_centres(site_meta, site)
    deep = deep_inside(centres, poly, res)
    got = site.reshape(-1)[deep]
    pts = centres[deep] + shift
    want = lookup(src_meta, src, pts)
    differ = got != want
    # a pixel may land across a source cell's edge (the frames' origins are not a whole number
    # of cells apart); then a neighbour of that source cell agrees
    near = np.zeros(int(differ.sum()), dtype=bool)
    for dx, dy in STEPS:
        step = np.array([dx, dy]) * src_meta["resolution"]
        near |= lookup(src_meta, src, pts[differ] + step) == got[differ]
    return Agreement(
        pixels=int(deep.sum()),
        differ=float(differ.mean()),
        unexplained=int((~near).sum()),
        known=float((got >= 0).mean()),
        occupied=int((got == 100).sum()),
        covered=bool((want >= -1).all()),
    )

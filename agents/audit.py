"""The audit of a disputed map: where to look, and how well the delivered map agrees there.

Both parties and the auditor recompute the same sample spots from the dispute's `mix` (the
sha256 the contract fixed from the orderer's and the winner's seeds, `Dispute.mix`): spot j is
the j-th point of a counter-mode sha256 stream over the cell's bounding box that falls inside
the cell, in the cell's own frame (`sim.grid.local_frame`: east-north at the cell's centre), so
nobody can know them before both seeds are fixed and everybody gets the same ones.

Per spot the score is Birk and Carpin's acceptance index agr / (agr + dis) (agr: cells known in
both grids and equal, dis: known in both and different, unknown cells ignored), over the cells
the auditor knows within `SPOT_RADIUS_M` of the spot, as an integer per mille for the
contract's `report`. Lunar ground is about 99 % free, so one index over all cells would pass a
map painted free everywhere; the index is therefore taken per class the auditor saw (its
occupied cells, where a delivered occupied cell up to `TOLERANCE_M` away still agrees, since
both robots' odometry drifts, and its free cells)
and the lower of the two counts. A spot the delivered map does not cover (fewer than
`MIN_SUPPORT` of the auditor's known cells are known in it) scores 0: a map does not agree
where it says nothing.
"""

from __future__ import annotations

import hashlib
import io
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import yaml
from PIL import Image
from scipy import ndimage

from sim.geometry import points_in_polygon

SPOT_RADIUS_M = 1.0  # the disc around each sample spot the auditor surveys and scores
TOLERANCE_M = 0.5  # how far apart two surveys may put one rock's edge (both odometries drift)
MIN_SUPPORT = 0.5  # share of the auditor's known cells the delivered map must know too
MAX_DRAWS = 1 << 16  # sha256 blocks tried before giving up (a sane polygon needs ~2 per spot)
FREE, OCCUPIED, UNKNOWN = 0, 100, -1
PER_MILLE = 1000
# Declared coverage against coverage measured from the file: honest maps of the demo's cells
# measure 3-5 per mille below what the robot declares (edge cells), so 30 per mille is slack
# for them and still catches a 60 % survey claimed full.
COVERAGE_SLACK = 30


class AuditError(ValueError):
    """A map that cannot be read or aligned (the audit scores it 0 everywhere)."""


# ------------------------------------------------------------------ sample spots


def spot_stream(mix: bytes, j: int) -> tuple[float, float]:
    """The j-th pair of uniform numbers in [0, 1) of the stream keyed by `mix`."""
    block = hashlib.sha256(bytes(mix) + b"spot" + j.to_bytes(8, "big")).digest()
    return (
        int.from_bytes(block[0:8], "big") / 2**64,
        int.from_bytes(block[8:16], "big") / 2**64,
    )


def sample_spots(mix: bytes, polygon: np.ndarray, count: int) -> np.ndarray:
    """`count` spots (count, 2) inside `polygon` (the cell in its own frame), from `mix`."""
    poly = np.asarray(polygon, dtype=float)
    low, high = poly.min(axis=0), poly.max(axis=0)
    spots: list[np.ndarray] = []
    for j in range(MAX_DRAWS):
        if len(spots) == count:
            break
        u, v = spot_stream(mix, j)
        point = low + np.array([u, v]) * (high - low)
        if points_in_polygon(point[None], poly)[0]:
            spots.append(point)
    else:
        raise AuditError("the cell's polygon is too thin to sample")
    return np.array(spots).reshape(count, 2)


# ------------------------------------------------------------------ maps in a shared frame


@dataclass(frozen=True)
class GridMap:
    """A trinary occupancy grid (-1 / 0 / 100, row 0 = lowest y) placed in the cell's frame:
    cell (i, j) covers x = origin_x + j * res ... in the map's own frame, and a point p of the
    cell's frame is at p + `cell_offset` in the map's frame."""

    cells: np.ndarray
    origin: tuple[float, float]
    resolution: float
    cell_offset: tuple[float, float] = (0.0, 0.0)

    def values_at(self, points: np.ndarray) -> np.ndarray:
        """The map's value at each (..., 2) point of the cell's frame (-1 outside it)."""
        pts = np.asarray(points, dtype=float) + np.asarray(self.cell_offset)
        col = np.floor((pts[..., 0] - self.origin[0]) / self.resolution).astype(np.int64)
        row = np.floor((pts[..., 1] - self.origin[1]) / self.resolution).astype(np.int64)
        ny, nx = self.cells.shape
        inside = (row >= 0) & (row < ny) & (col >= 0) & (col < nx)
        out = np.full(pts.shape[:-1], UNKNOWN, dtype=np.int16)
        out[inside] = self.cells[row[inside], col[inside]]
        return out

    def around(self, point: np.ndarray, radius: float) -> GridMap:
        """The part of the map within `radius` (a square) of a point of the cell's frame."""
        x, y = np.asarray(point, dtype=float) + np.asarray(self.cell_offset)
        ny, nx = self.cells.shape
        c0 = max(0, math.floor((x - radius - self.origin[0]) / self.resolution))
        c1 = min(nx, math.floor((x + radius - self.origin[0]) / self.resolution) + 1)
        r0 = max(0, math.floor((y - radius - self.origin[1]) / self.resolution))
        r1 = min(ny, math.floor((y + radius - self.origin[1]) / self.resolution) + 1)
        origin = (self.origin[0] + c0 * self.resolution, self.origin[1] + r0 * self.resolution)
        cells = self.cells[r0 : max(r0, r1), c0 : max(c0, c1)]
        return GridMap(cells, origin, self.resolution, self.cell_offset)

    def centres(self) -> np.ndarray:
        """(ny, nx, 2) cell centres, in the cell's frame."""
        ny, nx = self.cells.shape
        xs = self.origin[0] + (np.arange(nx) + 0.5) * self.resolution - self.cell_offset[0]
        ys = self.origin[1] + (np.arange(ny) + 0.5) * self.resolution - self.cell_offset[1]
        gx, gy = np.meshgrid(xs, ys)
        return np.stack([gx, gy], axis=-1)


def read_delivered(pgm: bytes, yaml_text: bytes | str, cell_offset: tuple[float, float]) -> GridMap:
    """The delivered map (map_server PGM + YAML, as fetched by CID), read with nav2's rules."""
    from sim.external_map import MapYaml

    try:
        keys = MapYaml.parse(yaml.safe_load(yaml_text))
    except (yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
        raise AuditError(f"the map's YAML is not map_server's: {exc}") from None
    x0, y0, yaw = keys.origin
    if abs(yaw) > 1e-9:
        raise AuditError("the map's YAML needs an unrotated origin (yaw 0)")
    try:
        with Image.open(io.BytesIO(pgm)) as im:
            pixels = np.asarray(im.convert("RGB"))
    except (OSError, ValueError) as exc:
        raise AuditError(f"the map's image cannot be read: {exc}") from None
    cells = keys.occupancy(pixels)[::-1].copy()
    return GridMap(cells.astype(np.int16), (x0, y0), keys.resolution, cell_offset)


def measured_coverage(delivered: GridMap, polygon: np.ndarray) -> int:
    """Per mille of the cell's area (`polygon`, in the cell's frame) that the map classifies
    (free or occupied): the coverage a robot declares, measured from the map file itself.
    The cell is sampled on the map's own lattice, so each map cell inside counts once."""
    poly = np.asarray(polygon, dtype=float)
    low, high = poly.min(axis=0), poly.max(axis=0)
    step = delivered.resolution
    xs = np.arange(low[0] + step / 2, high[0], step)
    ys = np.arange(low[1] + step / 2, high[1], step)
    points = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    points = points[points_in_polygon(points, poly)]
    if not len(points):
        return 0
    known = delivered.values_at(points) != UNKNOWN
    return int(PER_MILLE * known.sum() // len(points))


def coverage_problem(*, declared: int, measured: int) -> str | None:
    """Why a map's declared coverage is not believed (None: it is, within `COVERAGE_SLACK`:
    a map cell on the cell's edge counts in one tally and not in the other)."""
    if measured + COVERAGE_SLACK >= declared:
        return None
    return f"the map file covers {measured} per mille of the cell, not the {declared} it declares"


# ------------------------------------------------------------------ scores


@dataclass(frozen=True)
class SpotScore:
    """One spot's figures: the score the contract sees and what it was made of."""

    score: int  # per mille
    agree: int
    disagree: int
    auditor_known: int
    support: int  # cells known in both

    def as_dict(self) -> dict[str, int]:
        return {
            "score": self.score,
            "agree": self.agree,
            "disagree": self.disagree,
            "auditor_known": self.auditor_known,
            "support": self.support,
        }


def _index(agree: int, disagree: int) -> int:
    return (PER_MILLE * agree) // (agree + disagree)


def spot_score(
    auditor: GridMap, delivered: GridMap, spot: np.ndarray, *, near_occupied: np.ndarray
) -> SpotScore:
    """The acceptance index of the delivered map against the auditor's around one spot;
    `near_occupied` is the delivered map's occupied cells grown by the position tolerance."""
    window = auditor.around(spot, SPOT_RADIUS_M)
    centres = window.centres()
    near = np.hypot(*(centres - np.asarray(spot)).transpose(2, 0, 1)) <= SPOT_RADIUS_M
    own = window.cells[near]
    known = own != UNKNOWN
    points = centres[near][known]
    own = own[known]
    theirs = delivered.values_at(points)
    both = theirs != UNKNOWN
    support = int(both.sum())
    if own.size == 0 or support < MIN_SUPPORT * own.size:
        return SpotScore(0, 0, int(own.size - support), int(own.size), support)
    grown = GridMap(near_occupied, delivered.origin, delivered.resolution, delivered.cell_offset)
    occupied_near = grown.values_at(points) == 1
    occ = (own == OCCUPIED) & both
    free = (own == FREE) & both
    occ_agree, occ_dis = int((occ & occupied_near).sum()), int((occ & ~occupied_near).sum())
    free_agree = int((free & (theirs == FREE)).sum())
    free_dis = int((free & (theirs == OCCUPIED)).sum())
    scores = [_index(a, d) for a, d in ((occ_agree, occ_dis), (free_agree, free_dis)) if a + d]
    return SpotScore(
        min(scores), occ_agree + free_agree, occ_dis + free_dis, int(own.size), support
    )


def grown_occupied(delivered: GridMap, tolerance_m: float) -> np.ndarray:
    """The delivered map's occupied cells grown by `tolerance_m` (a disc), as 0 / 1."""
    reach = max(1, round(tolerance_m / delivered.resolution))
    offsets = np.arange(-reach, reach + 1)
    disc = np.hypot(*np.meshgrid(offsets, offsets)) <= reach
    grown = ndimage.binary_dilation(delivered.cells == OCCUPIED, structure=disc)
    return grown.astype(np.int16)


def audit_scores(
    auditor: GridMap,
    delivered: GridMap | None,
    spots: np.ndarray,
    tolerance_m: float = TOLERANCE_M,
    near_occupied: np.ndarray | None = None,
) -> list[SpotScore]:
    """Every spot's score; a delivered map that could not be read agrees nowhere.
    `tolerance_m` is how far apart two surveys may place one rock's edge (both robots'
    odometry drifts), at least one map cell; `near_occupied` reuses `grown_occupied` of the
    same map when many samples are scored."""
    if delivered is None:
        return [SpotScore(0, 0, 0, 0, 0) for _ in spots]
    near = grown_occupied(delivered, tolerance_m) if near_occupied is None else near_occupied
    return [spot_score(auditor, delivered, s, near_occupied=near) for s in spots]


def passes(scores: list[int], rules: Any) -> bool:
    """The contract's verdict on the scores (`report`): enough spots at `spot_pass` or more."""
    good = sum(1 for s in scores if s >= int(rules.spot_pass))
    return good >= int(rules.spots_needed)

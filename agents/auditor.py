"""A robot's work as a drawn auditor: drive to the sample spots, map them, score the delivered
map there (agents.audit), and keep the evidence.

Before joining the audit pool the robot prices an audit like a job (`audit_estimate`): the audit
fee, fixed at market creation, must cover the cost function's cost of the drive, or serving as
an auditor would lose money on every draw.

The spots come from the dispute's mix in the cell's own frame; the robot's site draws the cell
in its flat frame, offset by the difference of the two polygons' centres (as for external
maps), so the spots are driven to in the site and the auditor's grid is placed back over the
cell. The delivered map is fetched by CID (the NFT's reserve names its metadata, the metadata
its PGM and YAML) and placed by the frame its metadata declares.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from agents.audit import (
    AuditError,
    GridMap,
    SpotScore,
    audit_scores,
    read_delivered,
    sample_spots,
)
from agents.cost import CostModel, format_algo
from sim.geometry import Hexagon
from sim.jobs import JobParams, JobRunner
from sim.world import World


@dataclass(frozen=True)
class Survey:
    """The auditor's own map of the spots (trinary, site frame) and what driving it took."""

    cells: np.ndarray
    origin: tuple[float, float]
    resolution: float
    distance_m: float
    time_s: float
    reached: int  # spots the robot got to


def spot_tour(start: np.ndarray, spots: np.ndarray) -> list[np.ndarray]:
    """The spots in nearest-next order from `start` (a short mission, not a cover tour)."""
    left, here, tour = [np.asarray(s, float) for s in spots], np.asarray(start, float), []
    while left:
        nearest = min(range(len(left)), key=lambda i: float(np.hypot(*(left[i] - here))))
        here = left.pop(nearest)
        tour.append(here)
    return tour


def tour_length(start: np.ndarray, spots: np.ndarray) -> float:
    """The straight-line length of `spot_tour` from `start` (rocks make the driven one a
    little longer; the survey records what was driven)."""
    points = [np.asarray(start, float), *spot_tour(start, spots)]
    return float(sum(np.hypot(*(b - a)) for a, b in zip(points, points[1:], strict=False)))


ESTIMATE_MIXES = 4  # sample draws per cell when estimating what an audit costs


@dataclass(frozen=True)
class AuditEstimate:
    """What auditing the site's cells would cost the robot (the cost function before its
    margin: the fee is a fixed pay, not a bid)."""

    mean_microalgo: int  # over the cells and draws: a draw picks a disputed cell at random
    max_microalgo: int
    mean_distance_m: float


def audit_estimate(
    cost: CostModel,
    start: np.ndarray,
    cells: Sequence[tuple[np.ndarray, np.ndarray]],
    spots: int,
) -> AuditEstimate:
    """The drive to `spots` sample spots of each cell, from `start` (site frame); `cells` are
    (polygon in the cell's own frame, the cell frame's origin in the site frame) pairs."""
    costs, distances = [], []
    for index, (polygon, offset) in enumerate(cells):
        for draw in range(ESTIMATE_MIXES):
            mix = hashlib.sha256(f"estimate {index} {draw}".encode()).digest()
            points = sample_spots(mix, polygon, spots) + np.asarray(offset)
            distance = tour_length(start, points)
            distances.append(distance)
            costs.append(cost.price(distance).cost_microalgo)
    if not costs:
        return AuditEstimate(0, 0, 0.0)
    return AuditEstimate(round(float(np.mean(costs))), round(max(costs)), float(np.mean(distances)))


def audit_fee_problem(*, fee: int, estimate: AuditEstimate) -> str | None:
    """Why the robot stays out of the audit pool (None: the fee covers an average audit)."""
    if fee >= estimate.mean_microalgo:
        return None
    return (
        f"the audit fee {format_algo(fee)} does not cover our average audit "
        f"({format_algo(estimate.mean_microalgo)} for {estimate.mean_distance_m:.0f} m)"
    )


def survey_spots(
    world: World, robot_name: str, hexagon: Hexagon, spots: np.ndarray, resolution_m: float
) -> Survey:
    """Drive `robot_name` to each spot (site frame) of `hexagon`, scanning on the way, with the
    mapping job's runner given the spots as its goals."""
    robot = world.robot(robot_name)
    runner = JobRunner(world, robot, hexagon, resolution_m, "centroids", JobParams(), None)
    runner.goals = spot_tour(np.array(robot.estimate().xy), spots)
    planned = len(runner.goals)
    tick = 1.0 / robot.spec.lidar.rate_hz
    while not runner.done:
        runner.sense(world.scan([robot])[0])
        runner.act(tick)
        world.step_physics(tick)
        runner.after_step()
    result = runner.result()
    return Survey(
        cells=result.grid.ros_trinary().astype(np.int16),
        origin=tuple(result.grid.origin),
        resolution=result.grid.resolution,
        distance_m=result.distance_m,
        time_s=result.time_s,
        reached=planned - runner.unreachable,
    )


def delivered_map(store: Any, metadata: Any, fallback_offset: tuple[float, float]) -> GridMap:
    """The delivered map, fetched by the CIDs its metadata names and placed by its frame (a
    map made before maps declared one is taken to be in this site's frame)."""
    pgm = store.get(metadata.files.pgm)
    yaml_text = store.get(metadata.files.yaml)
    frame = metadata.frame
    offset = frame.cell_centre_m if frame is not None else fallback_offset
    return read_delivered(pgm, yaml_text, offset)


def score_delivery(
    survey: Survey,
    offset: tuple[float, float],
    spots: np.ndarray,
    load_delivered: Any,
) -> tuple[list[SpotScore], str]:
    """Scores of the delivered map at the spots (cell frame), and why, if it could not be
    read (then it agrees nowhere)."""
    own = GridMap(survey.cells, survey.origin, survey.resolution, offset)
    problem = ""
    try:
        delivered = load_delivered()
    except (AuditError, Exception) as exc:  # unfetchable, unreadable, or no map at all
        delivered, problem = None, f"the delivered map cannot be read: {exc}"
    return audit_scores(own, delivered, spots), problem


def evidence_json(
    *, job_id: int, cell_id: int, spots: np.ndarray, scores: list[SpotScore], survey: Survey,
    problem: str,
) -> bytes:  # fmt: skip
    """What the auditor publishes beside its report (its CID digest goes on chain)."""
    doc = {
        "job_id": job_id,
        "cell_id": cell_id,
        "spots_m": np.round(spots, 3).tolist(),
        "scores": [s.as_dict() for s in scores],
        "reached": survey.reached,
        "distance_m": round(survey.distance_m, 3),
        "problem": problem,
    }
    return json.dumps(doc, sort_keys=True, separators=(",", ":")).encode()

"""Robots' live positions and paths, from the status each robot agent publishes about itself.

Every robot agent writes `<state_dir>/status.json` on each tick (pose in the site frame, the path
of its last job, its queue of won jobs, its view of the jobs it bid on). The dashboard only reads
those files: it never guesses where a robot is. A status older than `STALE_S` is shown as stale
(the robot process may have stopped); a file that cannot be read is reported, not hidden.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

STALE_S = 10.0


@dataclass(frozen=True)
class RobotStatus:
    name: str
    company: str
    address: str
    app_id: int
    round: int
    updated: float
    x: float
    y: float
    heading_rad: float
    last_path: list[list[float]] = field(default_factory=list)
    queue: list[int] = field(default_factory=list)
    jobs: dict[str, dict[str, Any]] = field(default_factory=dict)

    def age_s(self, now: float | None = None) -> float:
        return max(0.0, (time.time() if now is None else now) - self.updated)


@dataclass(frozen=True)
class RobotsReport:
    robots: list[RobotStatus]
    problems: list[str]  # one line per status file that could not be used


def _number(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"{what} is not a number")
    return float(value)


def parse_status(data: Any) -> RobotStatus:
    """One status file's content; ValueError names what is wrong."""
    if not isinstance(data, dict):
        raise ValueError("not a JSON object")
    pose = data.get("pose")
    if not isinstance(pose, list) or len(pose) != 3:
        raise ValueError("pose must be [x, y, heading]")
    x, y, heading = (_number(v, "pose") for v in pose)
    path = data.get("last_path") or []
    if not isinstance(path, list) or not all(isinstance(p, list) and len(p) == 2 for p in path):
        raise ValueError("last_path must be a list of [x, y]")
    points = [[_number(p[0], "last_path"), _number(p[1], "last_path")] for p in path]
    name = data.get("robot")
    if not isinstance(name, str) or not name:
        raise ValueError("robot name missing")
    jobs = data.get("jobs") or {}
    return RobotStatus(
        name=name,
        company=str(data.get("company", "")),
        address=str(data.get("address", "")),
        app_id=int(data.get("app_id", 0) or 0),
        round=int(data.get("round", 0) or 0),
        updated=_number(data.get("updated", 0), "updated"),
        x=x,
        y=y,
        heading_rad=heading,
        last_path=points,
        queue=[int(j) for j in data.get("queue") or []],
        jobs=jobs if isinstance(jobs, dict) else {},
    )


def read_robots(robots_dir: Path | None, app_id: int) -> RobotsReport:
    """Every `*/status.json` under `robots_dir` that belongs to market `app_id`."""
    if robots_dir is None:
        return RobotsReport([], [])
    if not robots_dir.is_dir():
        return RobotsReport([], [f"robots' status folder {robots_dir} does not exist"])
    robots, problems = [], []
    for path in sorted(robots_dir.glob("*/status.json")):
        try:
            status = parse_status(json.loads(path.read_text()))
        except (OSError, ValueError) as exc:  # JSONDecodeError is a ValueError
            problems.append(f"{path}: {exc}")
            continue
        if status.app_id != app_id:
            continue  # a robot of another market (an old run in the same folder)
        robots.append(status)
    return RobotsReport(robots, problems)

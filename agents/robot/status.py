"""The status a robot agent publishes about itself, `<state_dir>/status.json`, one schema for
the writer (the robot, every tick) and every reader (the dashboard, tests).

It is read-only for everybody but the robot: its pose in the site frame, the path of its last
job, its queue of won jobs and its view of the jobs it bid on. Readers get a `RobotStatus` or a
ValueError naming what is wrong, never a dict to index by string keys.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

STATUS_FILE = "status.json"


@dataclass(frozen=True)
class RobotStatus:
    name: str
    company: str
    address: str
    app_id: int
    round: int
    updated: float  # wall-clock time of the tick that wrote it
    x: float
    y: float
    heading_rad: float
    last_path: list[list[float]] = field(default_factory=list)
    queue: list[int] = field(default_factory=list)
    jobs: dict[str, dict[str, Any]] = field(default_factory=dict)  # job id -> cell, phase, ...

    def age_s(self, now: float | None = None) -> float:
        return max(0.0, (time.time() if now is None else now) - self.updated)

    def as_json(self) -> dict[str, Any]:
        """The file's content (the pose as [x, y, heading])."""
        return {
            "robot": self.name,
            "company": self.company,
            "address": self.address,
            "app_id": self.app_id,
            "round": self.round,
            "updated": self.updated,
            "pose": [self.x, self.y, self.heading_rad],
            "queue": list(self.queue),
            "last_path": [list(p) for p in self.last_path],
            "jobs": dict(self.jobs),
        }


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


def write_status(state_dir: Path, status: RobotStatus) -> None:
    """Replace the file at once (a reader never sees half of it)."""
    path = state_dir / STATUS_FILE
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(status.as_json(), indent=1))
    tmp.replace(path)


def read_status(state_dir: Path) -> RobotStatus:
    """The status in `state_dir`; OSError if there is none, ValueError if it is not one."""
    return parse_status(json.loads((state_dir / STATUS_FILE).read_text()))

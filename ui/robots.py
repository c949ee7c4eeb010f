"""Robots' live positions and paths, from the status each robot agent publishes about itself.

Every robot agent writes `<state_dir>/status.json` on each tick (its schema, shared by the writer
and every reader, is `agents.robot.status`): pose in the site frame, the path of its last job, its
queue of won jobs, its view of the jobs it bid on. The dashboard only reads those files: it never
guesses where a robot is. A status older than `STALE_S` is shown as stale (the robot process may
have stopped); a file that cannot be read is reported, not hidden.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from agents.robot.status import STATUS_FILE, RobotStatus, read_status

STALE_S = 10.0


@dataclass(frozen=True)
class RobotsReport:
    robots: list[RobotStatus]
    problems: list[str]  # one line per status file that could not be used


def read_robots(robots_dir: Path | None, app_id: int) -> RobotsReport:
    """Every `*/status.json` under `robots_dir` that belongs to market `app_id`."""
    if robots_dir is None:
        return RobotsReport([], [])
    if not robots_dir.is_dir():
        return RobotsReport([], [f"robots' status folder {robots_dir} does not exist"])
    robots, problems = [], []
    for path in sorted(robots_dir.glob(f"*/{STATUS_FILE}")):
        try:
            status = read_status(path.parent)
        except (OSError, ValueError) as exc:  # JSONDecodeError is a ValueError
            problems.append(f"{path}: {exc}")
            continue
        if status.app_id != app_id:
            continue  # a robot of another market (an old run in the same folder)
        robots.append(status)
    return RobotsReport(robots, problems)

"""`python -m sim.run` as the command-line tests start it, on a one-hexagon, one-robot scenario
that maps in seconds."""

from __future__ import annotations

import sys
from pathlib import Path


def small_scenario(name: str) -> str:
    """The scenario file's text; `name` shows in the progress lines."""
    return f"""
name = "{name}"
seed = 5
[terrain]
preset = "open"
[[hexagons.cells]]
id = "a"
centre = [0.0, 0.0]
edge_m = 1.5
[[robots]]
name = "r1"
start = [-2.0, 0.0, 0.0]
"""


def write_small(folder: Path, name: str) -> Path:
    path = folder / "small.toml"
    path.write_text(small_scenario(name))
    return path


def sim_run(*args: str) -> list[str]:
    """The command line of `python -m sim.run` with `args`, in this interpreter."""
    return [sys.executable, "-m", "sim.run", *args]

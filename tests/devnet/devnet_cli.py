"""The devnet's command line as the fault tests drive it: `python -m devnet ...` from the
project root, on free ports; the one error line a refusal must be; and whether the processes
a killed devnet left behind are still running."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from cli_runs import one_error_line as error_line  # noqa: F401  (the devnet tests' name)

ROOT = Path(__file__).resolve().parents[2]
PORTS = ["--port", "0", "--kmd-port", "0", "--indexer-port", "0", "--accounts", "1"]


def cli(
    *args: str, timeout: float = 180, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess:
    """`env`: variables to set on top of this process's environment."""
    return subprocess.run(
        [sys.executable, "-m", "devnet", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=timeout,
        env=None if env is None else os.environ | env,
    )


def group_alive(pgid: int) -> bool:
    """Whether process group `pgid` has a member that is not a zombie (an orphaned evaluator or
    spare still running)."""
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rpartition(")")[2].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            return True
    return False

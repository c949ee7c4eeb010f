"""The devnet's command line as the fault tests drive it: `python -m devnet ...` from the
project root, on free ports, and the one error line a refusal must be."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PORTS = ["--port", "0", "--kmd-port", "0", "--indexer-port", "0", "--accounts", "1"]


def cli(*args: str, timeout: float = 180) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "devnet", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=timeout,
    )


def error_line(proc: subprocess.CompletedProcess) -> str:
    """The refusal's only stderr line (and no traceback anywhere)."""
    assert proc.returncode != 0, proc.stdout
    assert "Traceback" not in proc.stderr + proc.stdout
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    return lines[0]

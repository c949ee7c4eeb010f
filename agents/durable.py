"""Crash-safe JSON state files for agents.

A robot must never lose the salt of a bid it has committed (it would lose its bond), so every
change is written to disk *before* the transaction that depends on it is sent: write a temporary
file, fsync it, rename it over the old one, fsync the folder. A reader sees the old state or the
new one, never half of either, even after `kill -9` or a power cut.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any


class StateFileError(RuntimeError):
    """The state file exists but cannot be read back (corrupt or not ours)."""


def write_json_atomic(path: Path, data: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = json.dumps(data, indent=2, sort_keys=True).encode() + b"\n"
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as tmp:
            tmp.write(payload)
            tmp.flush()
            os.fsync(tmp.fileno())
        os.replace(tmp_name, path)
    except BaseException:
        Path(tmp_name).unlink(missing_ok=True)
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def read_json(path: Path, default: Any = None) -> Any:
    try:
        text = path.read_text()
    except FileNotFoundError:
        return default
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise StateFileError(
            f"state file {path} is corrupt ({exc.msg} at line {exc.lineno})"
        ) from None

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
from collections.abc import Callable
from pathlib import Path
from typing import Any

from agents.errors import UserError


class StateFileError(UserError):
    """The state file exists but cannot be read back (corrupt or not ours)."""


ADVICE = "move it aside to start afresh (keep it: it may hold what the agent still owes)"


def write_json_atomic(path: Path, data: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    # No indent: json's C encoder runs only without one, three times as fast on a robot's
    # ledger of a few hundred jobs (`python -m json.tool` shows it indented).
    payload = json.dumps(data, sort_keys=True).encode() + b"\n"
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
    except UnicodeDecodeError:
        raise StateFileError(f"state file {path} is not text (not UTF-8): {ADVICE}") from None
    except OSError as exc:
        raise StateFileError(f"cannot read state file {path}: {exc.strerror}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise StateFileError(
            f"state file {path} is corrupt ({exc.msg} at line {exc.lineno}): {ADVICE}"
        ) from None


def load_state[T](path: Path, build: Callable[[dict[str, Any]], T]) -> T | None:
    """A state file read back through ``build`` (None when there is none); a file of the wrong
    shape (another program's JSON, a list, missing or unknown fields) is a StateFileError, not
    a TypeError."""
    data = read_json(path)
    if data is None:
        return None
    try:
        if not isinstance(data, dict):
            raise TypeError(f"a JSON {type(data).__name__}, not an object")
        return build(data)
    except (TypeError, ValueError, KeyError, AttributeError) as exc:
        raise StateFileError(
            f"state file {path} does not hold this agent's state ({exc}): {ADVICE}"
        ) from None

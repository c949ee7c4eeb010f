"""Failures that are nobody's request's fault: damaged or full storage, a stuck evaluator.

Each is answered with a clear status and one line that says what happened and what to do (algod's
``{"message": ...}``), never with a Go panic or a Python traceback, and the devnet keeps serving.
"""

from __future__ import annotations

import errno
import os
import sqlite3
from pathlib import Path

MIN_FREE_BYTES = 2 * 1024 * 1024  # below this, no new block is started
FULL_WORDS = ("no space left on device", "database or disk is full", "disk quota exceeded")
DAMAGE_WORDS = ("malformed", "file is not a database", "database corruption")


class ServiceError(Exception):
    """The devnet cannot serve this now; ``status`` is the HTTP status to answer with."""

    status = 503


class StorageFull(ServiceError):
    status = 507


class LedgerDamaged(ServiceError):
    status = 503


class EvaluatorStuck(ServiceError):
    status = 503


def free_bytes(path: Path) -> int:
    st = os.statvfs(path)
    return st.f_bavail * st.f_frsize


def full_message(data_dir: Path) -> str:
    return (
        f"no space left on device for the devnet's data in {data_dir}: free some space and send "
        "again (nothing confirmed was lost, and the devnet keeps serving reads)"
    )


def damaged_message(path: Path, data_dir: Path, detail: str) -> str:
    detail = " ".join(detail.split())  # one line, whatever the database said
    return (
        f"the devnet's database {path} is damaged ({detail}): "
        f"wipe the chain with `devnet reset --data-dir {data_dir}` and start again"
    )


def damaged_while_running(data_dir: Path, detail: str) -> str:
    return (
        f"the devnet's ledger in {data_dir / 'ledger'} is damaged ({detail}): stop the devnet "
        f"and wipe the chain with `devnet reset --data-dir {data_dir}`"
    )


def looks_full(text: str) -> bool:
    return any(word in text.lower() for word in FULL_WORDS)


def looks_damaged(text: str) -> bool:
    return any(word in text.lower() for word in DAMAGE_WORDS)


def is_full_error(exc: BaseException) -> bool:
    if isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return True
    return isinstance(exc, sqlite3.Error) and looks_full(str(exc))


def check_room(data_dir: Path) -> None:
    """Refuse to start a block that the disk has no room for (a block that fails half-way is
    safe, but one that is not started leaves nothing to recover)."""
    try:
        room = free_bytes(data_dir)
    except OSError:
        return
    if room < MIN_FREE_BYTES:
        raise StorageFull(full_message(data_dir))


def integrity_problem(path: Path) -> str | None:
    """SQLite's quick_check of one database file: None when it is sound, else what is wrong."""
    try:
        db = sqlite3.connect(f"file:{path}?mode=rw", uri=True)
    except sqlite3.Error as exc:
        return str(exc)
    try:
        rows = db.execute("PRAGMA quick_check").fetchall()
    except sqlite3.Error as exc:
        return str(exc)
    finally:
        db.close()
    results = [line for r in rows for line in str(r[0]).splitlines() if line.strip()]
    if results == ["ok"]:
        return None
    more = f" and {len(results) - 1} more problems" if len(results) > 1 else ""
    return f"{results[0][:160]}{more}"

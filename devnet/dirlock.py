"""One devnet per data directory, and a way to find it that a stale pid cannot fool.

A devnet holds an exclusive ``flock`` on ``DIR/devnet.lock`` for as long as it runs; the kernel
drops the lock when the process dies, however it dies, so no lock outlives its holder. A second
devnet on the same directory fails to take it and says so at once, instead of re-creating or
evaluating a ledger that the first one is using (which wedged both, and every devnet on the
machine behind them).

Which process is the devnet of a directory is read from ``/proc``: the process that has the lock
file open. A pid file can name a process that died long ago (and a pid that was reused by an
unrelated program); an open file cannot lie like that, and it still names the devnet after its
data directory was deleted (the link then reads ``... (deleted)``).
"""

from __future__ import annotations

import fcntl
import os
from dataclasses import dataclass
from pathlib import Path

LOCK_FILE = "devnet.lock"


class DataDirBusy(RuntimeError):
    """Another devnet holds this data directory."""

    def __init__(self, data_dir: Path, pids: list[int]) -> None:
        who = f" (pid {', '.join(map(str, pids))})" if pids else ""
        super().__init__(f"a devnet is already starting or running from {data_dir}{who}")
        self.pids = pids


@dataclass
class DataDirLock:
    path: Path
    fd: int | None

    @classmethod
    def acquire(cls, data_dir: Path) -> DataDirLock:
        """Take the directory's lock now or raise DataDirBusy; never waits."""
        data_dir.mkdir(parents=True, exist_ok=True)
        path = data_dir / LOCK_FILE
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise DataDirBusy(data_dir, holders(data_dir)) from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())  # for people; the code reads /proc
        return cls(path, fd)

    def release(self) -> None:
        if self.fd is not None:
            # Unlock first: a child this process is forking at this moment shares the open
            # file (until its exec closes it), and a close alone would leave the lock held.
            fcntl.flock(self.fd, fcntl.LOCK_UN)
            os.close(self.fd)
            self.fd = None


def _lock_names(data_dir: Path) -> set[str]:
    """What /proc/<pid>/fd/<n> reads for the lock file, present or deleted."""
    path = str(data_dir.resolve() / LOCK_FILE)
    return {path, f"{path} (deleted)"}


def _open_lock_inode(pid: int, names: set[str]) -> int | None:
    """The inode of the lock file if process ``pid`` has it open."""
    try:
        entries = list(os.scandir(f"/proc/{pid}/fd"))
    except OSError:
        return None
    for entry in entries:
        try:
            if os.readlink(entry.path) in names:
                return os.stat(entry.path).st_ino  # follows the link, even to a deleted file
        except OSError:
            continue
    return None


def _flock_holders() -> set[tuple[int, int]] | None:
    """(pid, inode) of every flock held on the machine, or None where /proc/locks is missing."""
    try:
        text = Path("/proc/locks").read_text()
    except OSError:
        return None
    held = set()
    for line in text.splitlines():
        fields = line.split()
        if "->" in fields or len(fields) < 6 or fields[1] != "FLOCK":  # "->": a waiter
            continue
        try:
            held.add((int(fields[4]), int(fields[5].rsplit(":", 1)[-1])))
        except ValueError:
            continue
    return held


def holders(data_dir: Path) -> list[int]:
    """The devnet of this directory: the processes that have its lock file open and hold the
    lock on it (a process that merely reads the file is not one). Looks at the pid the file
    names first, then at every process."""
    names = _lock_names(data_dir)
    try:
        hinted = int((data_dir / LOCK_FILE).read_text().split()[0])
    except (OSError, ValueError, IndexError):
        hinted = None
    locks = _flock_holders()

    def holding(pid: int) -> bool:
        inode = _open_lock_inode(pid, names)
        return inode is not None and (locks is None or (pid, inode) in locks)

    if hinted is not None and holding(hinted):
        return [hinted]
    return [int(e.name) for e in os.scandir("/proc") if e.name.isdigit() and holding(int(e.name))]


def cmdline(pid: int) -> list[str]:
    try:
        raw = Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return []
    return [part.decode(errors="replace") for part in raw.split(b"\0") if part]


def is_cli_devnet(pid: int) -> bool:
    """Whether the process is a devnet server started from the command line (``devnet start``,
    ``python -m devnet start``), as opposed to a devnet inside another program."""
    args = cmdline(pid)
    launcher = any(a == "devnet" or os.path.basename(a) == "devnet" for a in args[:3])
    return launcher and "start" in args


def alive(pid: int) -> bool:
    """Whether the process still runs (a zombie does not)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0]
    except (OSError, IndexError):
        return False
    return state not in ("Z", "X")

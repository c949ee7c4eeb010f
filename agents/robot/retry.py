"""How a robot waits out what goes wrong, and how it tells what went wrong.

A robot that cannot register (an unfunded account, say) or cannot write its own files used to
log "chain unreachable" forever, because every OSError looked like a network outage. Here a
failure is a *chain* problem (the node does not answer, or answers 5xx: wait for it) or a *local*
one (the robot's own disk or folder: an operator must act), and retries back off exponentially.
"""

from __future__ import annotations

import http.client
import socket
import time
from dataclasses import dataclass
from urllib.error import URLError

from algosdk.error import AlgodHTTPError

CHAIN = "chain"
LOCAL = "local"


def failure_kind(exc: BaseException) -> str | None:
    """CHAIN, LOCAL, or None for anything else (a bug: let it surface)."""
    if isinstance(exc, URLError | ConnectionError | TimeoutError | socket.gaierror):
        return CHAIN
    if isinstance(exc, http.client.HTTPException):
        return CHAIN
    if isinstance(exc, AlgodHTTPError) and (exc.code or 0) >= 500:
        return CHAIN
    if isinstance(exc, OSError):
        return LOCAL
    return None


def local_text(exc: OSError) -> str:
    """A local failure as one line, naming the file."""
    where = f" ({exc.filename})" if exc.filename else ""
    return f"{exc.strerror or exc}{where}"


@dataclass
class Backoff:
    """Exponential back-off between ``first_s`` and ``max_s``."""

    first_s: float = 1.0
    max_s: float = 60.0
    failures: int = 0
    next_at: float = 0.0

    def due(self, now: float | None = None) -> bool:
        return (time.time() if now is None else now) >= self.next_at

    def failed(self, now: float | None = None) -> float:
        """Note a failure; returns the wait before the next attempt."""
        self.failures += 1
        delay = min(self.max_s, self.first_s * 2 ** (self.failures - 1))
        self.next_at = (time.time() if now is None else now) + delay
        return delay

    def reset(self) -> None:
        self.failures = 0
        self.next_at = 0.0

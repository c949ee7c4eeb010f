"""Wall-clock deadlines of the tests, scaled by one environment factor.

The on-chain tests wait for robots, orderers and a browser: seconds that depend on how busy the
machine is (two pytest workers, and other people's devnets on a shared 2-core box). Every such
deadline is written for a quiet machine and multiplied by `TEST_TIME_FACTOR` (default 1), so a
slow machine or CI sets one variable instead of editing timeouts. Waits that can count blocks
(a number of rounds passing) do that instead and need no factor.
"""

from __future__ import annotations

import os


def time_factor() -> float:
    """TEST_TIME_FACTOR, a positive number (default 1)."""
    raw = os.environ.get("TEST_TIME_FACTOR", "1")
    try:
        factor = float(raw)
    except ValueError:
        raise ValueError(f"TEST_TIME_FACTOR must be a number, got {raw!r}") from None
    if not factor > 0:
        raise ValueError(f"TEST_TIME_FACTOR must be > 0, got {raw!r}")
    return factor


def seconds(quiet_machine_s: float) -> float:
    """A deadline: what a quiet machine needs, times the factor."""
    return quiet_machine_s * time_factor()

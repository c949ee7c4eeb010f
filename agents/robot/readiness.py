"""Whether a robot can honour a job before it bids: the bond it risks and the windows it must meet.

A bid commits the robot to reveal inside the reveal window (or lose its bond) and, if it wins, to
deliver inside the delivery window (or lose it too). So a robot bids only where it expects to
make both, from what it has measured itself: how long a chain round lasts (`ChainPace`, from the
rounds it watched go by), how long its transactions take to land, and how long its mappings take
(measured by the clock, so a machine shared with other robots' drives shows in it) -- and behind
how many other jobs it may have to map, counting every open bid as one it may win.
An orderer that sets windows too tight for the robot, or a bond above what it accepts, gets a
pass with the reason written down.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass


class ChainPace:
    """Seconds per round, measured from the rounds seen over the last `span_s` seconds.

    Until two rounds have passed it assumes `assumed_round_s` (TestNet's ~2.8 s, generous on a
    dev-mode chain), which errs towards bidding rather than refusing."""

    def __init__(self, assumed_round_s: float = 2.8, span_s: float = 60.0) -> None:
        self.assumed_round_s = assumed_round_s
        self.span_s = span_s
        self._seen: deque[tuple[float, int]] = deque()

    def observe(self, current_round: int, now: float | None = None) -> None:
        now = time.monotonic() if now is None else now
        if self._seen and self._seen[-1][1] == current_round:
            return
        self._seen.append((now, current_round))
        while len(self._seen) > 2 and now - self._seen[0][0] > self.span_s:
            self._seen.popleft()

    def round_s(self) -> float:
        if len(self._seen) < 3:
            return self.assumed_round_s
        (t0, r0), (t1, r1) = self._seen[0], self._seen[-1]
        return max((t1 - t0) / (r1 - r0), 1e-3)


class Smoothed:
    """An exponential moving average of a measured duration, with a prior before any sample."""

    def __init__(self, prior: float, weight: float = 0.3) -> None:
        self.value = prior
        self.weight = weight

    def add(self, sample: float) -> None:
        self.value += self.weight * (sample - self.value)


@dataclass(frozen=True)
class Capacity:
    """What the robot knows of itself when it looks at a job."""

    round_s: float  # seconds per chain round
    send_s: float  # seconds for one of its transactions to land
    poll_s: float  # seconds between two looks at the chain
    mapping_s: float  # seconds to map one hexagon and store it
    queue_ahead: int  # won jobs waiting to be mapped before this one
    bids_open: int  # bids of ours not yet decided: each may still win and join the queue
    hold_rounds: int  # rounds it waits after the auctions before driving
    max_bond: int  # the largest bond it accepts to risk, microalgo


def delivery_need_s(capacity: Capacity, *, jobs_ahead: int) -> float:
    """Seconds from the auction's end to a delivery that lands, behind `jobs_ahead` mappings."""
    c = capacity
    return (jobs_ahead + 1) * c.mapping_s + c.hold_rounds * c.round_s + 2 * c.poll_s + c.send_s


def jobs_ahead(capacity: Capacity) -> int:
    """The mappings a new job may wait behind: the won queue and, at worst, every open bid.

    Counting open bids is what keeps a robot from over-committing in a burst: 30 auctions that
    open in one round all see an empty queue, and a robot that bid on each and won half would
    owe 15 maps in a window that holds 5 (measured at 32 robots and 80 jobs, issue 19). Its
    bonds guarantee every bid, so it plans for the case where every bid wins."""
    return capacity.queue_ahead + capacity.bids_open


def too_busy(capacity: Capacity, *, delivery_rounds: int) -> bool:
    """The delivery window would fit an idle robot but not this one, with its won jobs and open
    bids: a reason to look again when some settle, not to pass the job for good."""
    window_s = delivery_rounds * capacity.round_s
    idle = delivery_need_s(capacity, jobs_ahead=0)
    return idle <= window_s < delivery_need_s(capacity, jobs_ahead=jobs_ahead(capacity))


def bid_problem(capacity: Capacity, *, bond: int, reveal_rounds: int, delivery_rounds: int) -> str:
    """Why the robot should not bid on a job (one line), or "" when it can honour it."""
    c = capacity
    if bond > c.max_bond:
        return f"bond {bond} above the {c.max_bond} microalgo we accept to risk"
    reveal_s = reveal_rounds * c.round_s
    need_reveal = (
        c.poll_s + c.send_s + c.round_s
    )  # notice it opened, land the reveal, a round spare
    if reveal_s < need_reveal:
        return (
            f"reveal window of {reveal_rounds} rounds ({reveal_s:.1f} s) is shorter than the "
            f"{need_reveal:.1f} s we need to reveal"
        )
    delivery_s = delivery_rounds * c.round_s
    need_delivery = delivery_need_s(c, jobs_ahead=jobs_ahead(c))
    if delivery_s < need_delivery:
        return (
            f"delivery window of {delivery_rounds} rounds ({delivery_s:.0f} s) is shorter than "
            f"the {need_delivery:.0f} s we need to map it after {c.queue_ahead} queued job(s) "
            f"and {c.bids_open} open bid(s)"
        )
    return ""

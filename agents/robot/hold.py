"""When a robot starts driving to its next won job: at once, or once the auctions are over.

A robot that drives the moment it wins has, by the time the next job of the same order is
auctioned, nothing left in its queue to re-sequence: its cheapest-insertion price
(`agents.pricing`) then degenerates to appending, and its route follows the order in which the
service orderer listed the cells. With `hold_rounds` > 0 the robot waits until no auction has
been open on the market for that many rounds, so an order's wins are gathered first and the
queue is driven in the order its planner chose. A deadline guard drives anyway once half of the
first job's delivery window has passed.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class QuietClock:
    """Counts the rounds since an auction was last seen open. Not persisted: after a restart
    the robot waits `hold_rounds` again, which is only later, never unsafe."""

    hold_rounds: int = 0
    quiet_since: int | None = None

    def observe(self, current_round: int, auction_open: bool) -> None:
        if auction_open:
            self.quiet_since = None
        elif self.quiet_since is None:
            self.quiet_since = current_round

    def may_drive(self, current_round: int, reveal_end: int, delivery_end: int) -> bool:
        """True when the robot should start the job whose delivery window is (reveal_end,
        delivery_end]."""
        if self.hold_rounds <= 0:
            return True
        if current_round >= reveal_end + (delivery_end - reveal_end) // 2:
            return True  # the deadline matters more than the route
        quiet = (
            self.quiet_since is not None and current_round - self.quiet_since >= self.hold_rounds
        )
        return quiet

"""The transaction ids of what the dashboard's orderer sent: order, accept, reject, buy, list,
delist.

Blocks carry the market's events but not the ids of the transactions that logged them, so the
dashboard keeps the ids of its own calls as they return (`market.client.CallResult.tx_ids`),
keyed by the market events each call logged: a job's "order" (JobCreated) and "accept", an NFT's
"buy" (Sold), "list" and "delist". The page makes them links to the explorer. Kept in memory:
a restarted dashboard knows the ids of what it sends from then on.
"""

from __future__ import annotations

import threading
from typing import Any

from market.client import CallResult

# event -> (what it is about, the id's argument, what the call did)
KINDS = {
    "JobCreated": ("job", "job_id", "order"),
    "Accepted": ("job", "job_id", "accept"),
    "Rejected": ("job", "job_id", "reject"),
    "SeedRevealed": ("job", "job_id", "reveal seed"),
    "Appealed": ("job", "job_id", "appeal"),
    "Sold": ("asset", "asset", "buy"),
    "Listed": ("asset", "asset", "list"),
    "Delisted": ("asset", "asset", "delist"),
}


class TxBook:
    def __init__(self) -> None:
        self._ids: dict[tuple[str, int], dict[str, str]] = {}
        self._lock = threading.Lock()

    def record(self, result: CallResult) -> CallResult:
        """Book the call's app transaction (the group's last) under each event it logged."""
        if not result.tx_ids:
            return result
        tx_id = result.tx_ids[-1]
        with self._lock:
            for event in result.events:
                kind = KINDS.get(event.name)
                if kind is not None:
                    what, arg, action = kind
                    self._ids.setdefault((what, int(event.args[arg])), {})[action] = tx_id
        return result

    def of_job(self, job_id: int) -> dict[str, str]:
        with self._lock:
            return dict(self._ids.get(("job", job_id), {}))

    def of_asset(self, asset_id: int) -> dict[str, str]:
        with self._lock:
            return dict(self._ids.get(("asset", asset_id), {}))


def recording(market: Any, book: TxBook) -> None:
    """Have every call `market` sends booked (the agent, selling and accepting all send
    through `Market.send`)."""
    send = market.send

    def booked(group: Any, populate: bool = False) -> CallResult:
        return book.record(send(group, populate))

    market.send = booked

"""Reputation beside every provider and orderer the dashboard names, from the chain's counters.

A provider's record is its `r` box (`Market.reputation`, kept for good from its first
registration) and its score `market.client.reputation_score`; an orderer's is its `o` box
(`Market.orderer_record`, from its first rejection) scored by `agents.reputation` (the share
of its settled rejections that stood). An identity with nothing counted yet shows "new (0.5)":
the neutral prior, not a figure that looks earned. Every counter moves with a market event, so
a party's boxes are read again only once the dashboard has read new events (`version`, the
history's event count): a page asks for them on every refresh, a round every fraction of a
second.
"""

from __future__ import annotations

import threading
from dataclasses import asdict
from typing import Any

from agents.reputation import from_orderer_box
from market.client import reputation_score

PROVIDER_GOOD = ("accepted", "accepted_by_timeout", "disputes_won", "audits_done")
PROVIDER_BAD = (
    "conceded", "disputes_lost", "defaults", "unrevealed", "audits_overturned", "audits_missed"
)  # fmt: skip


def label(score: float, counted: int) -> str:
    return "new (0.5)" if counted == 0 else f"{score:.2f}"


def provider_json(record: Any | None) -> dict[str, Any]:
    """Score, label and every counter of a provider's `r` box (None: no box yet)."""
    counters = {k: int(v) for k, v in asdict(record).items()} if record is not None else {}
    counted = sum(counters.get(k, 0) for k in PROVIDER_GOOD + PROVIDER_BAD)
    score = reputation_score(record)
    return {
        "score": score,
        "label": label(score, counted),
        "new": counted == 0,
        "counters": counters,
    }


def orderer_json(record: Any | None) -> dict[str, Any]:
    """Score, label and the rejection counters of an orderer's `o` box (None: never rejected)."""
    standing = from_orderer_box(record)
    counted = standing.rejections_upheld + standing.rejections_overturned
    return {
        "score": standing.score,
        "label": label(standing.score, counted),
        "new": counted == 0,
        "rejections": standing.rejections,
        "rejections_upheld": standing.rejections_upheld,
        "rejections_overturned": standing.rejections_overturned,
    }


class StandingBook:
    """The parties' records, each read from its box once per `version` of the history."""

    def __init__(self, market: Any) -> None:
        self.market = market
        self._cache: dict[tuple[str, str], tuple[int, dict[str, Any]]] = {}
        self._lock = threading.Lock()

    def _get(self, kind: str, address: str, version: int, read) -> dict[str, Any]:
        with self._lock:
            hit = self._cache.get((kind, address))
        if hit is not None and hit[0] == version:
            return hit[1]
        value = read(address)
        with self._lock:
            self._cache[(kind, address)] = (version, value)
        return value

    def provider(self, address: str, version: int) -> dict[str, Any] | None:
        if not address:
            return None
        return self._get(
            "provider", address, version, lambda a: provider_json(self.market.reputation(a))
        )

    def orderer(self, address: str, version: int) -> dict[str, Any] | None:
        if not address:
            return None
        return self._get(
            "orderer", address, version, lambda a: orderer_json(self.market.orderer_record(a))
        )

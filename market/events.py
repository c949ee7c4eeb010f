"""Following the market from the chain alone: the ARC-28 events in each block.

Every state change of the MappingMarket emits an event in the log of the app call that made it;
reading blocks in order and decoding the app's logs gives the market's history without any
off-chain source. `EventFollower` keeps a cursor (the next round to read), which agents persist
so that a restarted agent continues where it stopped.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import msgpack
from algokit_utils import AlgorandClient
from algosdk import encoding
from algosdk.error import AlgodHTTPError

from market.client import Event, MarketEvent, decode_event


def fetch_block(algorand: AlgorandClient, rnd: int) -> dict[str, Any]:
    """A block in its canonical msgpack form (algod's JSON form cannot carry binary logs:
    they are Go strings there). Keys become str, every value stays as the bytes it is."""
    raw = algorand.client.algod.block_info(rnd, response_format="msgpack")
    return _keys_to_str(msgpack.unpackb(raw, raw=True, strict_map_key=False))["block"]


def _keys_to_str(value: Any) -> Any:
    if isinstance(value, dict):
        return {
            (k.decode() if isinstance(k, bytes) else k): _keys_to_str(v) for k, v in value.items()
        }
    if isinstance(value, list):
        return [_keys_to_str(v) for v in value]
    return value


def sender(stxn: dict[str, Any]) -> str:
    snd = stxn.get("txn", {}).get("snd", b"")
    return encoding.encode_address(snd) if isinstance(snd, bytes) and len(snd) == 32 else ""


def _logs(apply_data: dict[str, Any]) -> list[bytes]:
    return [bytes(entry) for entry in apply_data.get("lg", []) or []]


def _app_logs(stxn: dict[str, Any], app_id: int) -> Iterator[bytes]:
    """Logs written by `app_id` in a signed transaction with its apply data (inner calls too)."""
    txn = stxn.get("txn", {})
    apply_data = stxn.get("dt", {}) or {}
    if txn.get("type") == b"appl" and int(txn.get("apid", 0) or stxn.get("apid", 0)) == app_id:
        yield from _logs(apply_data)
    for inner in apply_data.get("itx", []) or []:
        yield from _app_logs(inner, app_id)


def events_in_block(block: dict[str, Any], app_id: int) -> list[Event]:
    events = []
    for stxn in block.get("txns", []) or []:
        for log in _app_logs(stxn, app_id):
            event = decode_event(log)
            if event is not None:
                events.append(event)
    return events


@dataclass
class EventFollower:
    """Reads the market's events block by block from `next_round` on."""

    algorand: AlgorandClient
    app_id: int
    next_round: int = 0
    max_blocks_per_poll: int = 200
    lookback_rounds: int = 2000

    def __post_init__(self) -> None:
        if self.next_round <= 0:  # no cursor saved: start a while back ("recent" history)
            last = int(self.algorand.client.algod.status()["last-round"])
            self.next_round = max(1, last - self.lookback_rounds)

    def poll(self, *, last_round: int | None = None) -> list[MarketEvent]:
        """The events of the rounds made since the last call (none new: an empty list), up to
        `last_round` when the caller has read the round already (saves a status request)."""
        if last_round is None:
            last_round = int(self.algorand.client.algod.status()["last-round"])
        return self._read_to(last_round)

    def wait(self) -> list[MarketEvent]:
        """Like `poll`, but first waits (one long poll, `status/wait-for-block-after`) until
        the chain has a round it has not read, or the node's timeout passes: a follower at the
        tip then costs one long poll and one block read per round, however long the market's
        history is."""
        status = self.algorand.client.algod.status_after_block(max(0, self.next_round - 1))
        return self._read_to(int(status["last-round"]))

    def _read_to(self, last: int) -> list[MarketEvent]:
        found: list[MarketEvent] = []
        stop = min(last, self.next_round + self.max_blocks_per_poll - 1)
        while self.next_round <= stop:
            try:
                block = fetch_block(self.algorand, self.next_round)
            except AlgodHTTPError as exc:
                if exc.code != 404 and "not found" not in str(exc):
                    raise
                block = {}  # a round the node does not keep (before its first block)
            found.extend(
                MarketEvent(self.next_round, e) for e in events_in_block(block, self.app_id)
            )
            self.next_round += 1
        return found

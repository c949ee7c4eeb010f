"""Check a network's balances against its own block history, account by account.

From a snapshot of some accounts' balances at one round, every later block is replayed (fees,
payments, close-outs, rewards, and the inner transactions apps make) into the balance each account
must have; algod's answer for each account is then compared with it. A devnet that lost a
confirmed block, applied one twice, or served state that its blocks do not explain fails this.
It talks to algod over HTTP like any client, so it audits LocalNet or TestNet just the same.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import msgpack
from algokit_utils import AlgorandClient
from algosdk import encoding


@dataclass
class Mismatch:
    address: str
    expected: int
    served: int


@dataclass
class Audit:
    """Expected balances from ``start_round`` on; ``replay`` then ``check``."""

    algorand: AlgorandClient
    balances: dict[str, int]  # address -> expected microalgos
    next_round: int
    transactions: int = 0  # replayed, inner ones included
    newcomers: set[str] = field(default_factory=set)  # seen first after the snapshot

    @classmethod
    def snapshot(cls, algorand: AlgorandClient, addresses: list[str]) -> Audit:
        """Balances now; the chain must be quiet (no block may land while they are read)."""
        algod = algorand.client.algod
        last = int(algod.status()["last-round"])
        balances = {a: int(algod.account_info(a)["amount"]) for a in addresses}
        if int(algod.status()["last-round"]) != last:
            raise RuntimeError("a block landed during the snapshot: quiet the chain first")
        return cls(algorand, balances, last + 1)

    def replay(self, upto: int | None = None) -> int:
        """Apply every block up to ``upto`` (default: the last one); returns that round."""
        last = int(self.algorand.client.algod.status()["last-round"]) if upto is None else upto
        for rnd in range(self.next_round, last + 1):
            block = _block(self.algorand, rnd)
            fee_sink = _address(block.get("fees"))
            for stxn in block.get("txns") or []:
                self._apply(stxn, fee_sink)
        self.next_round = max(self.next_round, last + 1)
        return last

    def check(self) -> list[Mismatch]:
        """Every account's served balance against the expected one (the chain must be quiet
        and replayed to its last round)."""
        algod = self.algorand.client.algod
        wrong = []
        for address, expected in sorted(self.balances.items()):
            served = int(algod.account_info(address)["amount"])
            if served != expected:
                wrong.append(Mismatch(address, expected, served))
        return wrong

    def _credit(self, address: str, amount: int) -> None:
        if not address or not amount:
            return
        if address not in self.balances:
            self.balances[address] = 0
            self.newcomers.add(address)
        self.balances[address] += amount

    def _apply(self, stxn: dict[str, Any], fee_sink: str) -> None:
        self.transactions += 1
        txn = stxn.get("txn") or {}
        sender = _address(txn.get("snd"))
        fee = int(txn.get("fee") or 0)
        self._credit(sender, -fee)
        self._credit(fee_sink, fee)
        kind = txn.get("type")
        kind = kind.decode() if isinstance(kind, bytes) else kind
        self._credit(sender, int(stxn.get("rs") or 0))  # rewards (zero on a devnet)
        if kind == "pay":
            amount = int(txn.get("amt") or 0)
            self._credit(sender, -amount)
            self._credit(_address(txn.get("rcv")), amount + int(stxn.get("rr") or 0))
            if txn.get("close"):
                closing = int(stxn.get("ca") or 0)
                self._credit(sender, -closing)
                self._credit(_address(txn.get("close")), closing + int(stxn.get("rc") or 0))
        for inner in (stxn.get("dt") or {}).get("itx") or []:
            self._apply(inner, fee_sink)


def _block(algorand: AlgorandClient, rnd: int) -> dict[str, Any]:
    """A block in msgpack form (algod's JSON cannot carry every byte), keys as text."""
    raw = algorand.client.algod.block_info(rnd, response_format="msgpack")
    return _text_keys(msgpack.unpackb(raw, raw=True, strict_map_key=False))["block"]


def _text_keys(value: Any) -> Any:
    if isinstance(value, dict):
        return {
            (k.decode() if isinstance(k, bytes) else k): _text_keys(v) for k, v in value.items()
        }
    if isinstance(value, list):
        return [_text_keys(v) for v in value]
    return value


def _address(raw: Any) -> str:
    return encoding.encode_address(raw) if isinstance(raw, bytes) and len(raw) == 32 else ""

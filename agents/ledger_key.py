"""Which chain and market an agent's ledger belongs to, so it is never reused on another.

A fresh embedded devnet has the same genesis hash as every other (the evaluator's is fixed) and
deploys the market as the same app id again, so a ledger kept by app id alone takes a dead
chain's jobs for the new chain's: the orderer lists them as accepted, the robot calls the new
jobs lost. The key adds a digest of the network's genesis document (`GET /genesis`), which on the
devnet holds the second it was created and on a public network never changes.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

from algokit_utils import AlgorandClient

from agents.errors import UserError


class LedgerMismatch(UserError):
    """A ledger of another chain or market: one line saying which file to move aside."""


class KeyedLedger(Protocol):
    app_id: int
    genesis_hash: str
    genesis_digest: str


@dataclass(frozen=True)
class LedgerKey:
    genesis_hash: str  # base64, as algod reports it
    genesis_digest: str  # hex sha-256 of the genesis document ("" if the node serves none)
    app_id: int

    def describe(self) -> str:
        digest = f", genesis document {self.genesis_digest[:12]}" if self.genesis_digest else ""
        return f"market app {self.app_id} on genesis {self.genesis_hash[:12]}{digest}"


def ledger_key(algorand: AlgorandClient, app_id: int) -> LedgerKey:
    algod = algorand.client.algod
    genesis_hash = str(algod.suggested_params().gh)
    try:
        document = algod.genesis()
    except Exception:  # a node without /genesis: the genesis hash alone must do
        document = None
    digest = ""
    if document:
        text = document if isinstance(document, str) else json.dumps(document, sort_keys=True)
        digest = hashlib.sha256(text.encode()).hexdigest()
    return LedgerKey(genesis_hash=genesis_hash, genesis_digest=digest, app_id=int(app_id))


def bind_ledger(state: KeyedLedger, key: LedgerKey, path: Path, *, existed: bool) -> str | None:
    """Stamp `state` with `key`, or refuse it if it belongs to another chain or market.

    A ledger read from disk without a key (written before keys existed) adopts this chain once;
    the returned line says so, for the log. A new ledger is stamped silently (None)."""
    saved = LedgerKey(state.genesis_hash, state.genesis_digest, int(state.app_id))
    if existed and saved.app_id != key.app_id or _other_chain(saved, key):
        owner = saved.describe() if saved.genesis_hash else f"market app {saved.app_id}"
        raise LedgerMismatch(
            f"{path} belongs to {owner}, not to {key.describe()} that this agent is started on: move that file aside "
            f"(e.g. `mv {path} {path}.old`) to start afresh here, or point the agent at its chain"
        )
    state.app_id = key.app_id
    adopted = existed and not state.genesis_hash
    state.genesis_hash, state.genesis_digest = key.genesis_hash, key.genesis_digest
    if adopted:
        return (
            f"{path} names no chain (an older ledger): adopting this one, {key.describe()}; "
            "if it was kept on another chain, stop and move it aside"
        )
    return None


def _other_chain(saved: LedgerKey, key: LedgerKey) -> bool:
    if not saved.genesis_hash:
        return False  # unkeyed: adopted (or brand new)
    if saved.genesis_hash != key.genesis_hash:
        return True
    return bool(saved.genesis_digest and key.genesis_digest) and (
        saved.genesis_digest != key.genesis_digest
    )

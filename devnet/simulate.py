"""algod's simulate on a throw-away copy of the ledger.

The copy is a file copy of the ledger's SQLite files; the evaluator adds one block to it, and the
block's ApplyData are the results. Transactions without a signature (read-only ABI calls) are
signed by the devnet's own key after the copy's row for their sender is given that key as auth
address. The evaluator cannot report unnamed resources: a call that lacks a reference fails with
the evaluator's error naming it, and a hint to pass it.
"""

from __future__ import annotations

import copy
import hashlib
import re
import shutil
import sqlite3
from pathlib import Path
from typing import Any

import msgpack

from . import jig, views
from .chain import TXID_RE, Chain, RejectedError, Speculation, group_txids
from .codec import SignedTxn, pack, shape_problem

UNNAMED_RESOURCE_RE = re.compile(
    r"unavailable (Account|App|Asset|Local State|Holding)|invalid Box reference|"
    r"invalid (Account|App|Asset) reference"
)
UNNAMED_HINT = (
    " (the embedded devnet cannot discover unnamed resources in simulate: "
    "pass this reference in the transaction's accounts, apps, assets or boxes)"
)


def simulate(chain: Chain, request: dict[str, Any]) -> dict[str, Any]:
    """algod's simulate on a throw-away copy of the ledger. Transactions without a signature
    are signed by the devnet's key after pointing their sender's auth address at it."""
    groups = request.get("txn-groups") or []
    results = [
        _simulate_group(chain, g.get("txns") or [], request, len(groups) == 1) for g in groups
    ]
    response: dict[str, Any] = {
        "last-round": chain.last_round,
        "txn-groups": results,
        "version": 2,
    }
    overrides = {}
    if request.get("allow-empty-signatures"):
        overrides["allow-empty-signatures"] = True
    if request.get("allow-unnamed-resources"):
        overrides["allow-unnamed-resources"] = True
    if request.get("extra-opcode-budget"):
        overrides["extra-opcode-budget"] = request["extra-opcode-budget"]
    if request.get("allow-more-logging"):
        overrides["max-log-calls"] = 2048
        overrides["max-log-size"] = 65536
    if overrides:
        response["eval-overrides"] = overrides
    if request.get("exec-trace-config"):
        response["exec-trace-config"] = request["exec-trace-config"]
    return response


def _simulate_group(
    chain: Chain, stxns: list[dict[str, Any]], request: dict[str, Any], single_group: bool
) -> dict:
    if not stxns:
        return {"txn-results": [], "failure-message": "empty group", "failed-at": [0]}
    for i, st in enumerate(stxns):
        problem = shape_problem(st) if isinstance(st, dict) else "not a signed transaction"
        if problem:
            return _sim_failure([], f"simulate request: txns[{i}]: {problem}", i)
    try:
        signed_txns = [SignedTxn.of(st) for st in stxns]
    except (TypeError, ValueError, OverflowError):
        return _sim_failure([], "simulate request holds something that is not a signed txn", 0)
    ids = group_txids(signed_txns)
    unsigned = [i for i, st in enumerate(stxns) if not _is_signed(st)]
    if unsigned and not request.get("allow-empty-signatures"):
        return _sim_failure(
            stxns, f"transaction {ids[unsigned[0]]}: signedtxn has no sig", unsigned[0]
        )
    try:
        chain.check_basics(signed_txns)
    except RejectedError as exc:
        return _sim_failure(stxns, str(exc), 0)
    evaluated = [st.raw for st in signed_txns]
    promotable = not unsigned and single_group and chain.config.block_ms <= 0
    scratch, generation = chain.scratch_copy(chain.speculation_root if promotable else None)
    kept = False
    try:
        if unsigned:
            senders = {stxns[i]["txn"]["snd"] for i in unsigned}
            _point_auth(scratch, senders, chain.internal.public)
            for i in unsigned:
                txn = stxns[i]["txn"]
                signed = chain.internal.signed(txn)
                if txn["snd"] != chain.internal.public:
                    signed["sgnr"] = chain.internal.public
                evaluated[i] = pack(signed)
        data = b"".join(evaluated)
        chain.stats["scratch_evals"] += 1
        try:
            output = chain.evaluate_scratch(scratch, data)
        except jig.JigError as exc:
            message = chain.go_error(str(exc), signed_txns)
            if UNNAMED_RESOURCE_RE.search(message):
                message = _with_hint(message, UNNAMED_HINT)
            named = TXID_RE.findall(message)
            failed = next((i for i, t in enumerate(ids) if t in named), 0)
            return _sim_failure(stxns, message, failed)
        if promotable:
            chain.keep_speculation(Speculation(data, generation, scratch, output))
            kept = True
    finally:
        if not kept:
            shutil.rmtree(scratch, ignore_errors=True)
    block_txns = output.block.get("txns") or []
    txn_results = [
        {"txn-result": views.txn_result(block_txns[i], shown_stxn=stxns[i])}
        for i in range(len(stxns))
    ]
    return {"txn-results": txn_results}


def _with_hint(message: str, hint: str) -> str:
    """Put a hint where algokit-utils' LogicError keeps it: in the message, before the details."""
    head, sep, tail = message.partition(". Details: ")
    return f"{head}{hint}{sep}{tail}" if sep else message + hint


def _is_signed(stxn: dict[str, Any]) -> bool:
    return bool(stxn.get("sig") or stxn.get("msig") or stxn.get("lsig"))


def _sim_failure(stxns: list[dict[str, Any]], message: str, index: int) -> dict[str, Any]:
    return {
        "failed-at": [index],
        "failure-message": message,
        "txn-results": [
            {"txn-result": {"pool-error": "", "txn": views.json_value(st)}} for st in stxns
        ],
    }


def _point_auth(ledger_dir: Path, senders: set[bytes], auth: bytes) -> None:
    """In a scratch ledger, make ``auth`` the signer of each sender. An account newer than the
    tracker's base round has no row yet: an empty one with the auth address is added (the
    ledger replays the newer blocks on top of it when it opens)."""
    db = sqlite3.connect(ledger_dir / jig.TRACKER_DB)
    try:
        for sender in senders:
            row = db.execute("SELECT data FROM accountbase WHERE address = ?", [sender]).fetchone()
            data = msgpack.unpackb(row[0], strict_map_key=False) if row and row[0] else {}
            data["e"] = auth
            packed = msgpack.packb(data, use_bin_type=True)
            if row:
                db.execute("UPDATE accountbase SET data = ? WHERE address = ?", [packed, sender])
            else:
                db.execute(
                    "INSERT INTO accountbase (address, data) VALUES (?, ?)", [sender, packed]
                )
        db.commit()
    finally:
        db.close()


def simulate_cached(
    chain: Chain, request: dict[str, Any], body: bytes | None = None
) -> dict[str, Any]:
    """algod's ``POST /v2/transactions/simulate``. The same request against the same ledger
    gives the same answer, so answers are kept per ledger state (read-only calls that agents
    poll are then free)."""
    key = (chain._generation, hashlib.sha256(body).digest()) if body is not None else None
    if key is not None:
        with chain._state:
            cached = chain._simulated.get(key)
        if cached is not None:
            chain.stats["simulate_cache_hits"] += 1
            return copy.deepcopy(cached)
    response = simulate(chain, request)
    if key is not None and key[0] == chain._generation:
        with chain._state:
            chain._simulated[key] = copy.deepcopy(response)
            while len(chain._simulated) > 256:
                chain._simulated.popitem(last=False)
    return response

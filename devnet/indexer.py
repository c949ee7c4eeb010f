"""The part of the indexer API that AlgoKit uses: apps by creator, transaction search.

``AppFactory.deploy`` finds earlier deployments by name through these two calls, which makes
deploy-by-name idempotent on the devnet as on LocalNet.
"""

from __future__ import annotations

import base64
from typing import Any

from . import views
from .chain import Chain, NotFound, full_txn
from .codec import address, address_bytes, b64, is_address, txid
from .web import ApiError, Request, Router

ON_COMPLETION = ["noop", "optin", "closeout", "clear", "update", "delete"]
TX_TYPES = {"pay", "keyreg", "acfg", "axfer", "afrz", "appl", "stpf", "hb"}


def _addr(raw: bytes | None) -> str | None:
    return address(raw) if isinstance(raw, bytes) and len(raw) == 32 else None


def _schema(raw: dict[str, Any] | None) -> dict[str, int]:
    raw = raw or {}
    return {"num-byte-slice": raw.get("nbs", 0), "num-uint": raw.get("nui", 0)}


def indexer_txn(stxn: dict[str, Any], rnd: int, intra: int | None, block: dict) -> dict:
    """An indexer Transaction from a block's SignedTxnWithAD."""
    txn = stxn["txn"]
    kind = txn.get("type", "")
    full = full_txn(txn, stxn, block) if intra is not None else txn
    out: dict[str, Any] = {
        "close-rewards": stxn.get("rc", 0),
        "closing-amount": stxn.get("ca", 0),
        "confirmed-round": rnd,
        "fee": txn.get("fee", 0),
        "first-valid": txn.get("fv", 0),
        "last-valid": txn.get("lv", 0),
        "receiver-rewards": stxn.get("rr", 0),
        "round-time": block.get("ts", 0),
        "sender": address(txn["snd"]),
        "sender-rewards": stxn.get("rs", 0),
        "tx-type": kind,
    }
    if intra is not None:
        out["id"] = txid(full)
        out["intra-round-offset"] = intra
        out["genesis-hash"] = b64(full.get("gh", b""))
        if full.get("gen"):
            out["genesis-id"] = full["gen"]
    if txn.get("note"):
        out["note"] = b64(txn["note"])
    if txn.get("grp"):
        out["group"] = b64(txn["grp"])
    if txn.get("lx"):
        out["lease"] = b64(txn["lx"])
    if txn.get("rekey"):
        out["rekey-to"] = address(txn["rekey"])
    if stxn.get("sig"):
        out["signature"] = {"sig": b64(stxn["sig"])}
    if stxn.get("apid"):
        out["created-application-index"] = stxn["apid"]
    if stxn.get("caid"):
        out["created-asset-index"] = stxn["caid"]
    if kind == "pay":
        pay: dict[str, Any] = {"amount": txn.get("amt", 0), "close-amount": stxn.get("ca", 0)}
        pay["receiver"] = _addr(txn.get("rcv")) or address(bytes(32))
        if txn.get("close"):
            pay["close-remainder-to"] = address(txn["close"])
        out["payment-transaction"] = pay
    elif kind == "axfer":
        xfer: dict[str, Any] = {
            "amount": txn.get("aamt", 0),
            "asset-id": txn.get("xaid", 0),
            "close-amount": stxn.get("aca", 0),
            "receiver": _addr(txn.get("arcv")) or address(bytes(32)),
        }
        if txn.get("asnd"):
            xfer["sender"] = address(txn["asnd"])
        if txn.get("aclose"):
            xfer["close-to"] = address(txn["aclose"])
        out["asset-transfer-transaction"] = xfer
    elif kind == "acfg":
        params = txn.get("apar") or {}
        out["asset-config-transaction"] = {
            "asset-id": txn.get("caid", 0),
            "params": views.asset_params(txn["snd"], params) if params else {},
        }
    elif kind == "afrz":
        out["asset-freeze-transaction"] = {
            "address": _addr(txn.get("fadd")) or "",
            "asset-id": txn.get("faid", 0),
            "new-freeze-status": bool(txn.get("afrz", False)),
        }
    elif kind == "appl":
        app: dict[str, Any] = {
            "accounts": [address(a) for a in txn.get("apat") or []],
            "application-args": [b64(a) for a in txn.get("apaa") or []],
            "application-id": txn.get("apid", 0),
            "foreign-apps": list(txn.get("apfa") or []),
            "foreign-assets": list(txn.get("apas") or []),
            "global-state-schema": _schema(txn.get("apgs")),
            "local-state-schema": _schema(txn.get("apls")),
            "on-completion": ON_COMPLETION[txn.get("apan", 0)],
        }
        if txn.get("apap"):
            app["approval-program"] = b64(txn["apap"])
        if txn.get("apsu"):
            app["clear-state-program"] = b64(txn["apsu"])
        if txn.get("apep"):
            app["extra-program-pages"] = txn["apep"]
        if txn.get("apbx"):
            app["box-references"] = [
                {"app": ref.get("i", 0), "name": b64(ref.get("n", b""))} for ref in txn["apbx"]
            ]
        out["application-transaction"] = app
    delta = stxn.get("dt") or {}
    if delta.get("lg"):
        out["logs"] = [b64(entry) for entry in delta["lg"]]
    if delta.get("gd"):
        out["global-state-delta"] = views.state_delta(delta["gd"])
    if delta.get("itx"):
        out["inner-txns"] = [indexer_txn(i, rnd, None, block) for i in delta["itx"]]
    return out


def indexer_router(chain: Chain) -> Router:
    r = Router()

    def health(_: Request) -> dict[str, Any]:
        return {
            "db-available": True,
            "is-migrating": False,
            "message": str(chain.last_round),
            "round": chain.last_round,
            "version": "3.0.0-devnet",
        }

    def app_entry(app_id: int) -> dict[str, Any]:
        kind, creator, created, deleted = chain.creatables[app_id]
        entry: dict[str, Any] = {
            "created-at-round": created,
            "deleted": deleted is not None,
            "id": app_id,
        }
        if deleted is not None:
            entry["deleted-at-round"] = deleted
            entry["params"] = {
                "approval-program": "",
                "clear-state-program": "",
                "creator": address(creator),
            }
        else:
            try:
                creator_addr, raw = chain.app(app_id)
                entry["params"] = views.app_params(app_id, creator_addr, raw)
            except NotFound:
                entry["params"] = {
                    "approval-program": "",
                    "clear-state-program": "",
                    "creator": address(creator),
                }
        return entry

    def applications(req: Request) -> dict[str, Any]:
        creator = req.query.get("creator")
        if creator is not None and not is_address(creator):
            raise ApiError(400, f"invalid creator: {creator!r}")
        wanted = req.int_query("application-id")
        limit = req.int_query("limit", 1000) or 1000
        after = req.int_query("next", 0) or 0
        include_all = req.query.get("include-all", "").lower() == "true"
        ids = sorted(
            cid
            for cid, (kind, who, _, deleted) in list(chain.creatables.items())
            if kind == "app"
            and cid > after
            and (creator is None or who == address_bytes(creator))
            and (wanted is None or cid == wanted)
            and (include_all or deleted is None or creator is not None)
        )[:limit]
        out: dict[str, Any] = {
            "applications": [app_entry(i) for i in ids],
            "current-round": chain.last_round,
        }
        if len(ids) == limit:
            out["next-token"] = str(ids[-1])
        return out

    def application(req: Request) -> dict[str, Any]:
        app_id = req.int_param("app_id")
        if chain.creatables.get(app_id, ("",))[0] != "app":
            raise ApiError(404, f"no application found for application-id: {app_id}")
        return {"application": app_entry(app_id), "current-round": chain.last_round}

    def transactions(req: Request) -> dict[str, Any]:
        q = req.query
        sender = None
        if q.get("address"):
            if not is_address(q["address"]):
                raise ApiError(400, f"invalid address: {q['address']!r}")
            role = q.get("address-role", "sender")
            if role != "sender":
                raise ApiError(
                    400, "the embedded devnet's indexer searches address-role=sender only"
                )
            sender = address_bytes(q["address"])
        tx_type = q.get("tx-type")
        if tx_type is not None and tx_type not in TX_TYPES:
            raise ApiError(400, f"invalid tx-type: {tx_type!r}")
        note_prefix = None
        if q.get("note-prefix"):
            try:
                note_prefix = base64.b64decode(q["note-prefix"], validate=True)
            except Exception:
                raise ApiError(400, "note-prefix must be base64") from None
        after = None
        if q.get("next"):
            try:
                rnd, intra = (int(x) for x in q["next"].split(":"))
            except ValueError:
                raise ApiError(400, "invalid next token") from None
            after = (rnd, intra)
        limit = min(req.int_query("limit", 1000) or 1000, 10_000)
        found = chain.store.search_txns(
            sender=sender,
            app=req.int_query("application-id"),
            min_round=req.int_query("min-round"),
            max_round=req.int_query("max-round"),
            note_prefix=note_prefix,
            tx_type=tx_type,
            limit=limit,
            after=after,
        )
        txns = []
        for _, rnd, intra in found:
            stxn, block = chain.confirmed_txn(rnd, intra)
            txns.append(indexer_txn(stxn, rnd, intra, block))
        out: dict[str, Any] = {"current-round": chain.last_round, "transactions": txns}
        if len(found) == limit:
            out["next-token"] = f"{found[-1][1]}:{found[-1][2]}"
        return out

    def transaction(req: Request) -> dict[str, Any]:
        location = chain.store.txn_location(req.params["txid"])
        if location is None:
            raise ApiError(404, f"no transaction found for transaction id: {req.params['txid']}")
        stxn, block = chain.confirmed_txn(*location)
        return {
            "current-round": chain.last_round,
            "transaction": indexer_txn(stxn, location[0], location[1], block),
        }

    r.add("GET", "/health", health)
    r.add("GET", "/v2/applications", applications)
    r.add("GET", "/v2/applications/{app_id}", application)
    r.add("GET", "/v2/transactions", transactions)
    r.add("GET", "/v2/transactions/{txid}", transaction)
    return r

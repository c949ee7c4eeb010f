"""algod's JSON shapes (``algod.oas2.json``) built from go-algorand's msgpack objects.

algokit-utils builds some models with ``**fields`` and fails on unknown keys, so each function
here emits exactly the spec's field names, and the optional ones only when algod would.
"""

from __future__ import annotations

from typing import Any

from .codec import address, b64
from .jig import as_bytes

# Fields that hold a basics.Address: algod's JSON renders them as base32 strings.
ADDRESS_FIELDS = {"snd", "rcv", "close", "rekey", "arcv", "asnd", "aclose", "fadd", "sgnr"}
ASSET_PARAM_ADDRESS_FIELDS = {"m", "r", "f", "c"}
STATUS = {0: "Offline", 1: "Online", 2: "NotParticipating"}

# Consensus parameters of the binary's "future" protocol that set minimum balances.
MIN_BALANCE = 100_000
APP_FLAT_PARAMS_MIN = 100_000
APP_FLAT_OPTIN_MIN = 100_000
SCHEMA_ENTRY_MIN = 25_000
SCHEMA_UINT_MIN = 3_500
SCHEMA_BYTES_MIN = 25_000
BOX_FLAT_MIN = 2_500
BOX_BYTE_MIN = 400


def json_value(obj: Any, key: str | None = None) -> Any:
    """A msgpack transaction object as algod's JSON: bytes base64, addresses base32."""
    if isinstance(obj, dict):
        out = {}
        for k, v in obj.items():
            name = k if isinstance(k, str) else str(k)
            if name == "apar" and isinstance(v, dict):
                out[name] = {
                    pk: address(pv)
                    if pk in ASSET_PARAM_ADDRESS_FIELDS and isinstance(pv, bytes)
                    else json_value(pv, pk)
                    for pk, pv in v.items()
                }
            else:
                out[name] = json_value(v, name)
        return out
    if isinstance(obj, list):
        if key == "apat":
            return [address(a) for a in obj]
        return [json_value(v) for v in obj]
    if isinstance(obj, bytes):
        if key in ADDRESS_FIELDS and len(obj) == 32:
            return address(obj)
        return b64(obj)
    return obj


def schema(raw: dict[str, Any] | None) -> dict[str, int]:
    raw = raw or {}
    return {"num-byte-slice": raw.get("nbs", 0), "num-uint": raw.get("nui", 0)}


def teal_kv(raw: dict[str, Any] | None) -> list[dict[str, Any]]:
    """TealKeyValueStore: state keys and byte values base64, all three value fields present."""
    out = []
    for key, value in sorted((raw or {}).items(), key=lambda kv: as_bytes(kv[0])):
        out.append(
            {
                "key": b64(key),
                "value": {
                    "bytes": b64(value.get("tb", b"")),
                    "type": value.get("tt", 0),
                    "uint": value.get("ui", 0),
                },
            }
        )
    return out


def state_delta(raw: dict[str, Any] | None) -> list[dict[str, Any]]:
    out = []
    for key, value in sorted((raw or {}).items(), key=lambda kv: as_bytes(kv[0])):
        delta: dict[str, Any] = {"action": value.get("at", 0)}
        if "bs" in value:
            delta["bytes"] = b64(value["bs"])
        if "ui" in value:
            delta["uint"] = value["ui"]
        out.append({"key": b64(key), "value": delta})
    return out


def app_params(app_id: int, creator: bytes, raw: dict[str, Any]) -> dict[str, Any]:
    params: dict[str, Any] = {
        "approval-program": b64(raw.get("approv", b"")),
        "clear-state-program": b64(raw.get("clearp", b"")),
        "creator": address(creator),
        "global-state-schema": schema(raw.get("gsch")),
        "local-state-schema": schema(raw.get("lsch")),
    }
    if raw.get("epp"):
        params["extra-program-pages"] = raw["epp"]
    if raw.get("gs"):
        params["global-state"] = teal_kv(raw["gs"])
    if raw.get("v"):
        params["version"] = raw["v"]
    return params


def application(app_id: int, creator: bytes, raw: dict[str, Any]) -> dict[str, Any]:
    return {"id": app_id, "params": app_params(app_id, creator, raw)}


def _printable(raw: str | bytes | None) -> str | None:
    if not raw:
        return None
    try:
        text = as_bytes(raw).decode("utf-8")
    except UnicodeDecodeError:
        return None
    return text if text.isprintable() else None


def asset_params(creator: bytes, raw: dict[str, Any]) -> dict[str, Any]:
    params: dict[str, Any] = {
        "creator": address(creator),
        "decimals": raw.get("dc", 0),
        "default-frozen": bool(raw.get("df", False)),
        "total": raw.get("t", 0),
    }
    for field, name in (("c", "clawback"), ("f", "freeze"), ("m", "manager"), ("r", "reserve")):
        if raw.get(field):
            params[name] = address(raw[field])
    if raw.get("am"):
        params["metadata-hash"] = b64(raw["am"])
    for field, name in (("an", "name"), ("un", "unit-name"), ("au", "url")):
        if raw.get(field):
            text = _printable(raw[field])
            if text is not None:
                params[name] = text
            params[f"{name}-b64"] = b64(raw[field])
    return params


def asset(asset_id: int, creator: bytes, raw: dict[str, Any]) -> dict[str, Any]:
    return {"index": asset_id, "params": asset_params(creator, raw)}


def asset_holding(asset_id: int, raw: dict[str, Any]) -> dict[str, Any]:
    return {"amount": raw.get("a", 0), "asset-id": asset_id, "is-frozen": bool(raw.get("f", False))}


def local_state(app_id: int, raw: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {"id": app_id, "schema": schema(raw.get("hsch"))}
    if raw.get("tkv"):
        out["key-value"] = teal_kv(raw["tkv"])
    return out


def min_balance(data: dict[str, Any]) -> int:
    """go-algorand's MinBalance for an account's data (future protocol values)."""
    tsch = data.get("tsch") or {}
    nui, nbs = tsch.get("nui", 0), tsch.get("nbs", 0)
    total = MIN_BALANCE
    total += MIN_BALANCE * len(data.get("asset") or {})
    total += APP_FLAT_PARAMS_MIN * len(data.get("appp") or {})
    total += APP_FLAT_OPTIN_MIN * len(data.get("appl") or {})
    total += SCHEMA_ENTRY_MIN * (nui + nbs) + SCHEMA_UINT_MIN * nui + SCHEMA_BYTES_MIN * nbs
    total += APP_FLAT_PARAMS_MIN * data.get("teap", 0)
    total += BOX_FLAT_MIN * data.get("tbx", 0) + BOX_BYTE_MIN * data.get("tbxb", 0)
    return total


def account(
    addr: bytes, data: dict[str, Any], round_: int, exclude: str = "none"
) -> dict[str, Any]:
    """The Account model; ``exclude=all`` leaves out the asset/app lists as algod does."""
    amount = data.get("algo", 0)
    assets = data.get("asset") or {}
    created_assets = data.get("apar") or {}
    local_states = data.get("appl") or {}
    created_apps = data.get("appp") or {}
    out: dict[str, Any] = {
        "address": address(addr),
        "amount": amount,
        "amount-without-pending-rewards": amount,
        "apps-total-schema": schema(data.get("tsch")),
        "min-balance": min_balance(data),
        "pending-rewards": 0,
        "reward-base": data.get("ebase", 0),
        "rewards": data.get("ern", 0),
        "round": round_,
        "status": STATUS.get(data.get("onl", 0), "Offline"),
        "total-apps-opted-in": len(local_states),
        "total-assets-opted-in": len(assets),
        "total-created-apps": len(created_apps),
        "total-created-assets": len(created_assets),
    }
    if data.get("teap"):
        out["apps-total-extra-pages"] = data["teap"]
    if data.get("tbx"):
        out["total-boxes"] = data["tbx"]
    if data.get("tbxb"):
        out["total-box-bytes"] = data["tbxb"]
    if data.get("spend"):
        out["auth-addr"] = address(data["spend"])
    if data.get("ie"):
        out["incentive-eligible"] = True
    if data.get("lpr"):
        out["last-proposed"] = data["lpr"]
    if data.get("lhb"):
        out["last-heartbeat"] = data["lhb"]
    if exclude != "all":
        if assets:
            out["assets"] = [asset_holding(i, assets[i]) for i in sorted(assets)]
        if created_assets:
            out["created-assets"] = [
                asset(i, addr, created_assets[i]) for i in sorted(created_assets)
            ]
        if local_states:
            out["apps-local-state"] = [
                local_state(i, local_states[i]) for i in sorted(local_states)
            ]
        if created_apps:
            out["created-apps"] = [
                application(i, addr, created_apps[i]) for i in sorted(created_apps)
            ]
    return out


def _local_deltas(txn: dict[str, Any], raw: dict[int, Any]) -> list[dict[str, Any]]:
    accounts = [txn.get("snd", bytes(32))] + list(txn.get("apat") or [])
    shared = []
    out = []
    for index in sorted(raw):
        if index < len(accounts):
            who = accounts[index]
        else:
            who = (
                shared[index - len(accounts)] if index - len(accounts) < len(shared) else bytes(32)
            )
        out.append({"address": address(who), "delta": state_delta(raw[index])})
    return out


def txn_result(
    stxn_ad: dict[str, Any],
    shown_stxn: dict[str, Any] | None = None,
    confirmed_round: int | None = None,
    inner: bool = False,
) -> dict[str, Any]:
    """A PendingTransactionResponse from a SignedTxnWithAD (a confirmed or simulated txn).

    ``shown_stxn`` is the signed transaction to show (defaults to the one in ``stxn_ad``)."""
    txn = stxn_ad.get("txn", {})
    shown = shown_stxn if shown_stxn is not None else _signed_part(stxn_ad)
    out: dict[str, Any] = {"pool-error": "", "txn": json_value(shown)}
    if confirmed_round is not None:
        out["confirmed-round"] = confirmed_round
    out["asset-closing-amount"] = stxn_ad.get("aca", 0)
    out["close-rewards"] = stxn_ad.get("rc", 0)
    out["closing-amount"] = stxn_ad.get("ca", 0)
    out["receiver-rewards"] = stxn_ad.get("rr", 0)
    out["sender-rewards"] = stxn_ad.get("rs", 0)
    if stxn_ad.get("caid"):
        out["asset-index"] = stxn_ad["caid"]
    if stxn_ad.get("apid"):
        out["application-index"] = stxn_ad["apid"]
    delta = stxn_ad.get("dt") or {}
    if delta.get("gd"):
        out["global-state-delta"] = state_delta(delta["gd"])
    if delta.get("ld"):
        out["local-state-delta"] = _local_deltas(txn, delta["ld"])
    if delta.get("lg"):
        out["logs"] = [b64(entry) for entry in delta["lg"]]
    if delta.get("itx"):
        out["inner-txns"] = [txn_result(i, inner=True) for i in delta["itx"]]
    return out


SIGNED_TXN_FIELDS = ("sig", "msig", "lsig", "sgnr", "txn")


def _signed_part(stxn_ad: dict[str, Any]) -> dict[str, Any]:
    return {k: stxn_ad[k] for k in SIGNED_TXN_FIELDS if k in stxn_ad}


BLOCK_ADDRESS_FIELDS = {"fees", "rwd", "prp"}

# go-algorand's codec leaves a block header's zero fields out. On a public network the sortition
# seed (a VRF output) and the rewards recalculation round are never zero, so block readers such
# as algokit-subscriber read them as plain keys. This evaluator draws no seed and schedules no
# recalculation: the ledger holds zeros there, and they are served as the zeros they are (the
# AVM's `block BlkSeed` reads the same zeros). Round 0, the genesis block, has no parent: `prev`
# stays out of it, as on algod.
ZERO_HEADER_FIELDS: dict[str, Any] = {"seed": bytes(32), "rwcalr": 0}
PARENT_HASH = "prev"


def served_block(block: dict[str, Any]) -> dict[str, Any]:
    """A block as algod serves it: the header's always-present fields filled in."""
    missing = {k: v for k, v in ZERO_HEADER_FIELDS.items() if k not in block}
    if block.get("rnd", 0) > 0 and PARENT_HASH not in block:
        missing[PARENT_HASH] = bytes(32)
    if not missing:
        return block
    return dict(sorted({**block, **missing}.items()))


def json_block(block: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in block.items():
        if key in BLOCK_ADDRESS_FIELDS and isinstance(value, bytes) and len(value) == 32:
            out[key] = address(value)
        else:
            out[key] = json_value(value, key)
    return out

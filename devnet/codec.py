"""Canonical msgpack, transaction ids and signing, as go-algorand defines them.

Objects here are msgpack-decoded dicts with go-algorand's short field names (``snd``, ``apid``,
...). Strings are Python ``str`` with ``surrogateescape`` for bytes that are not UTF-8, so that
re-encoding reproduces go-algorand's bytes exactly (a transaction id is a hash of them).
"""

from __future__ import annotations

import base64
import hashlib
from dataclasses import dataclass
from typing import Any

import msgpack
from algosdk import encoding as sdk_encoding
from nacl.signing import SigningKey

from .jig import as_bytes

ZERO_ADDRESS = bytes(32)


def _sort_key(key: Any) -> Any:
    return as_bytes(key) if isinstance(key, str | bytes) else key


def canonical(obj: Any) -> Any:
    """Sort map keys (go-algorand's canonical encoding) and drop empty values (omitempty)."""
    if isinstance(obj, dict):
        items = [(k, canonical(v)) for k, v in obj.items()]
        items = [(k, v) for k, v in items if not _is_empty(v)]
        return dict(sorted(items, key=lambda kv: _sort_key(kv[0])))
    if isinstance(obj, list):
        return [canonical(v) for v in obj]
    return obj


def _is_empty(value: Any) -> bool:
    if value is None or value is False:
        return True
    if isinstance(value, int) and not isinstance(value, bool):
        return value == 0
    if isinstance(value, str | bytes | list | dict):
        return len(value) == 0
    return False


def pack(obj: Any) -> bytes:
    return msgpack.packb(canonical(obj), use_bin_type=True, unicode_errors="surrogateescape")


@dataclass(frozen=True)
class SignedTxn:
    """A signed transaction as decoded (``obj``), as sent (``raw`` msgpack) and its id."""

    obj: dict[str, Any]
    raw: bytes
    txid: str

    @classmethod
    def of(cls, obj: dict[str, Any]) -> SignedTxn:
        return cls(obj, pack(obj), txid(obj["txn"]))


# Fields the devnet itself reads before the evaluator sees a transaction, with their types.
_UINT_FIELDS = ("fee", "fv", "lv", "amt", "apid", "apan", "caid", "xaid", "aamt", "faid")
_ADDRESS_FIELDS = ("snd", "rcv", "close", "rekey", "arcv", "asnd", "aclose", "fadd", "gh", "grp")


def shape_problem(stxn: dict[str, Any]) -> str | None:
    """What is wrongly typed in a decoded SignedTxn, in the fields read here (a string where a
    round goes, say); None if nothing. The evaluator checks the rest itself."""
    txn = stxn.get("txn")
    if not isinstance(txn, dict):
        return "a signed transaction needs a txn map"
    for key in _UINT_FIELDS:
        value = txn.get(key)
        if value is not None and (
            isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < 2**64
        ):
            return f"field {key} must be an unsigned 64-bit integer, not {type(value).__name__}"
    for key in _ADDRESS_FIELDS:
        value = txn.get(key)
        if value is not None and not (isinstance(value, bytes) and len(value) == 32):
            return f"field {key} must be 32 bytes, not {type(value).__name__}"
    if not isinstance(txn.get("snd"), bytes):
        return "field snd (the sender) is missing"
    if not isinstance(txn.get("type"), str):
        return "field type must be a string such as pay or appl"
    gen = txn.get("gen")
    if gen is not None and not isinstance(gen, str):
        return f"field gen must be a string, not {type(gen).__name__}"
    if "sgnr" in stxn and not (isinstance(stxn["sgnr"], bytes) and len(stxn["sgnr"]) == 32):
        return "field sgnr must be 32 bytes"
    return None


def split_signed_txns(body: bytes) -> list[SignedTxn]:
    """The concatenated msgpack SignedTxns of a ``POST /v2/transactions`` body, each with the
    bytes it came as (the evaluator gets those, unchanged)."""
    unpacker = msgpack.Unpacker(
        raw=False, strict_map_key=False, unicode_errors="surrogateescape", max_buffer_size=0
    )
    unpacker.feed(body)
    out = []
    start = 0
    try:
        for obj in unpacker:
            end = unpacker.tell()
            if not isinstance(obj, dict) or not isinstance(obj.get("txn"), dict):
                raise ValueError
            out.append(SignedTxn(obj, body[start:end], txid(obj["txn"])))
            start = end
    except (ValueError, TypeError, OverflowError, msgpack.UnpackException):
        raise ValueError("body is not a sequence of msgpack-encoded signed transactions") from None
    if not out or start != len(body):
        raise ValueError("body is not a sequence of msgpack-encoded signed transactions")
    return out


def sha512_256(data: bytes) -> bytes:
    return hashlib.new("sha512_256", data).digest()


def txid(txn: dict[str, Any]) -> str:
    """go-algorand's transaction id. The fields below the top level come from canonical
    encoders (the SDKs, the evaluator), so only the top level is put in order here."""
    if all(isinstance(k, str) and k.isascii() for k in txn):
        top = {k: v for k, v in sorted(txn.items()) if v}
    else:
        top = canonical(txn)
    data = msgpack.packb(top, use_bin_type=True, unicode_errors="surrogateescape")
    return base64.b32encode(sha512_256(b"TX" + data)).decode().rstrip("=")


def address(raw: bytes) -> str:
    return sdk_encoding.encode_address(raw)


def address_bytes(addr: str) -> bytes:
    return sdk_encoding.decode_address(addr)


def is_address(addr: str) -> bool:
    return sdk_encoding.is_valid_address(addr)


def app_address(app_id: int) -> bytes:
    return sha512_256(b"appID" + app_id.to_bytes(8, "big"))


def b64(data: bytes | str) -> str:
    return base64.b64encode(as_bytes(data)).decode()


class DevKey:
    """An ed25519 key the devnet derives from a label, so genesis is the same on every machine."""

    def __init__(self, label: str) -> None:
        self.label = label
        seed = hashlib.sha256(f"lunar-mapping-market devnet key: {label}".encode()).digest()
        self._key = SigningKey(seed)
        self.public = bytes(self._key.verify_key)
        self.address = address(self.public)
        self.private_key = base64.b64encode(seed + self.public).decode()  # algosdk's format

    def sign_txn(self, txn: dict[str, Any]) -> bytes:
        return self._key.sign(b"TX" + pack(txn)).signature

    def signed(self, txn: dict[str, Any]) -> dict[str, Any]:
        return {"sig": self.sign_txn(txn), "txn": txn}

    @property
    def mnemonic(self) -> str:
        from algosdk import mnemonic

        return mnemonic.from_private_key(self.private_key)

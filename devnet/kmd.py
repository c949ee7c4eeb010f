"""The part of KMD that AlgoKit uses: wallets, handles, key list/export/generate, signing.

The devnet's keys are dev keys only: wallets have no passwords, and keys are kept in plain form
in the devnet's index. The default wallet holds the dispenser and the genesis dev accounts, as
LocalNet's ``unencrypted-default-wallet`` does.
"""

from __future__ import annotations

import base64
import secrets
import threading
from typing import Any

from algosdk import account as sdk_account

from .codec import DevKey
from .store import Store
from .web import ApiError, Request, Router, text_field

DEFAULT_WALLET = "unencrypted-default-wallet"
HANDLE_SECONDS = 60


def _wallet(wallet_id: str, name: str) -> dict[str, Any]:
    return {
        "driver_name": "sqlite",
        "driver_version": 1,
        "id": wallet_id,
        "mnemonic_ux": False,
        "name": name,
        "supported_txs": ["pay", "keyreg"],
    }


def seed_default_wallet(store: Store, keys: list[DevKey]) -> None:
    if any(name == DEFAULT_WALLET for _, name in store.kmd_wallets()):
        return
    wallet_id = secrets.token_hex(16)
    store.add_wallet(wallet_id, DEFAULT_WALLET)
    for key in keys:
        store.add_key(wallet_id, key.address, key.private_key)


def kmd_router(store: Store) -> Router:
    r = Router()
    handles: dict[str, str] = {}
    lock = threading.Lock()

    def wallet_of(body: dict[str, Any]) -> str:
        token = text_field(body, "wallet_handle_token")
        with lock:
            wallet_id = handles.get(token)
        if wallet_id is None:
            raise ApiError(400, "wallet handle token is invalid or expired")
        return wallet_id

    def find_wallet(wallet_id: str) -> tuple[str, str]:
        for wid, name in store.kmd_wallets():
            if wid == wallet_id:
                return wid, name
        raise ApiError(404, "wallet not found")

    def list_wallets(_: Request) -> dict[str, Any]:
        return {"wallets": [_wallet(wid, name) for wid, name in store.kmd_wallets()]}

    def create_wallet(req: Request) -> dict[str, Any]:
        name = text_field(req.json(), "wallet_name")
        if not name:
            raise ApiError(400, "wallet_name is required")
        if any(n == name for _, n in store.kmd_wallets()):
            raise ApiError(400, "wallet with same name already exists")
        wallet_id = secrets.token_hex(16)
        store.add_wallet(wallet_id, name)
        return {"wallet": _wallet(wallet_id, name)}

    def init(req: Request) -> dict[str, Any]:
        wallet_id, _ = find_wallet(text_field(req.json(), "wallet_id"))
        token = secrets.token_hex(32)
        with lock:
            handles[token] = wallet_id
        return {"wallet_handle_token": token}

    def release(req: Request) -> dict[str, Any]:
        with lock:
            handles.pop(text_field(req.json(), "wallet_handle_token"), None)
        return {}

    def info(req: Request) -> dict[str, Any]:
        wid, name = find_wallet(wallet_of(req.json()))
        return {"wallet_handle": {"expires_seconds": HANDLE_SECONDS, "wallet": _wallet(wid, name)}}

    def list_keys(req: Request) -> dict[str, Any]:
        wallet_id = wallet_of(req.json())
        return {"addresses": [addr for addr, _ in store.kmd_keys(wallet_id)]}

    def export_key(req: Request) -> dict[str, Any]:
        body = req.json()
        wallet_id = wallet_of(body)
        wanted = text_field(body, "address")
        for addr, private_key in store.kmd_keys(wallet_id):
            if addr == wanted:
                return {"private_key": private_key}
        raise ApiError(404, "key does not exist in this wallet")

    def generate_key(req: Request) -> dict[str, Any]:
        wallet_id = wallet_of(req.json())
        private_key, addr = sdk_account.generate_account()
        store.add_key(wallet_id, addr, private_key)
        return {"address": addr}

    def import_key(req: Request) -> dict[str, Any]:
        body = req.json()
        wallet_id = wallet_of(body)
        private_key = text_field(body, "private_key")
        try:
            addr = sdk_account.address_from_private_key(private_key)
        except Exception:
            raise ApiError(400, "private_key is not a base64 ed25519 private key") from None
        store.add_key(wallet_id, addr, private_key)
        return {"address": addr}

    def sign(req: Request) -> dict[str, Any]:
        from algosdk import encoding, transaction
        from algosdk.atomic_transaction_composer import AccountTransactionSigner

        body = req.json()
        wallet_id = wallet_of(body)
        try:
            txn = encoding.msgpack_decode(text_field(body, "transaction"))
        except Exception:
            raise ApiError(400, "transaction is not a base64 msgpack transaction") from None
        if not isinstance(txn, transaction.Transaction):
            raise ApiError(400, "transaction is not a base64 msgpack transaction")
        signer = text_field(body, "public_key")
        wanted = encoding.encode_address(_public_key(signer)) if signer else txn.sender
        for addr, private_key in store.kmd_keys(wallet_id):
            if addr == wanted:
                signed = AccountTransactionSigner(private_key).sign_transactions([txn], [0])[0]
                return {"signed_transaction": encoding.msgpack_encode(signed)}
        raise ApiError(404, "key does not exist in this wallet")

    r.add("GET", "/versions", lambda _: {"versions": ["v1"]})
    r.add("GET", "/health", lambda _: {})
    r.add("GET", "/v1/wallets", list_wallets)
    r.add("POST", "/v1/wallet", create_wallet)
    r.add("POST", "/v1/wallet/init", init)
    r.add("POST", "/v1/wallet/release", release)
    r.add("POST", "/v1/wallet/renew", info)
    r.add("POST", "/v1/wallet/info", info)
    r.add("POST", "/v1/key/list", list_keys)
    r.add("POST", "/v1/key/export", export_key)
    r.add("POST", "/v1/key", generate_key)
    r.add("POST", "/v1/key/import", import_key)
    r.add("POST", "/v1/transaction/sign", sign)
    return r


def _public_key(text: str) -> bytes:
    try:
        key = base64.b64decode(text, validate=True)
    except ValueError:
        key = b""
    if len(key) != 32:
        raise ApiError(400, "public_key must be a base64 ed25519 public key (32 bytes)")
    return key

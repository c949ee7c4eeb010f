"""`devnet fund ADDRESS ALGO`: pay an account from the devnet's dispenser.

A fresh devnet knows none of the accounts a config folder names (the demo's robots and orderers,
a user's own key), so the by-hand path needs one command that gives them ALGO. It talks to the
running devnet over its algod API like any client, signed with the dispenser's dev key.
"""

from __future__ import annotations

import base64
import json
import time
import urllib.error
import urllib.request
from decimal import Decimal, InvalidOperation
from pathlib import Path

from algosdk import encoding, transaction

from . import genesis
from .node import ENV_FILE, read_env_file

MICROALGOS_PER_ALGO = 1_000_000
CONFIRM_TIMEOUT_S = 30
MAX_FUND_ALGO = Decimal(1_000_000_000)  # the dispenser holds 10^10; a typo should not drain it


class FundError(ValueError):
    """A bad address or amount, or a devnet that cannot take the payment: one line."""


def parse_address(text: str) -> str:
    if not encoding.is_valid_address(text):
        raise FundError(
            f"{text!r} is not an Algorand address (58 characters of A-Z and 2-7, with a checksum)"
        )
    return text


def parse_algo(text: str) -> int:
    """An amount in ALGO (up to 6 decimals) as microalgos."""
    try:
        amount = Decimal(text)
    except InvalidOperation:
        raise FundError(f"ALGO must be a number, like 20 or 0.5, not {text!r}") from None
    if not amount.is_finite() or amount <= 0:
        raise FundError(f"ALGO must be more than 0, not {text}")
    if amount > MAX_FUND_ALGO:
        raise FundError(f"ALGO must be at most {MAX_FUND_ALGO:,} per payment, not {text}")
    micro = amount * MICROALGOS_PER_ALGO
    if micro != micro.to_integral_value():
        raise FundError(f"ALGO has at most 6 decimals (1 microalgo), not {text}")
    return int(micro)


def _request(env: dict[str, str], path: str, body: bytes | None = None) -> dict:
    url = f"{env['ALGOD_SERVER']}:{env['ALGOD_PORT']}{path}"
    headers = {"X-Algo-API-Token": env["ALGOD_TOKEN"]}
    if body is not None:
        headers["Content-Type"] = "application/x-binary"
    request = urllib.request.Request(url, data=body, headers=headers)
    try:
        with urllib.request.urlopen(request, timeout=60) as response:
            return json.loads(response.read() or b"null") or {}
    except urllib.error.HTTPError as exc:
        try:
            message = json.loads(exc.read() or b"{}").get("message", str(exc))
        except ValueError:
            message = str(exc)
        raise FundError(f"the devnet refused the payment: {message.splitlines()[0]}") from None


def fund(data_dir: Path, address: str, microalgos: int) -> tuple[str, int, int]:
    """Pay `microalgos` to `address` from the dispenser of the devnet running from `data_dir`;
    (transaction id, round it landed in, the account's balance after)."""
    env = read_env_file(data_dir / ENV_FILE)
    params = _request(env, "/v2/transactions/params")
    sp = transaction.SuggestedParams(
        fee=int(params.get("min-fee", 1000)),
        first=int(params["last-round"]),
        last=int(params["last-round"]) + 1000,
        gh=params["genesis-hash"],
        gen=params["genesis-id"],
        flat_fee=True,
    )
    key = genesis.dispenser_key()
    txn = transaction.PaymentTxn(key.address, sp, address, microalgos)
    signed = txn.sign(key.private_key)
    blob = base64.b64decode(encoding.msgpack_encode(signed))
    txid = _request(env, "/v2/transactions", body=blob)["txId"]
    landed = 0
    deadline = time.monotonic() + CONFIRM_TIMEOUT_S
    while not landed:  # dev mode: at once; batch mode: when the block is made
        pending = _request(env, f"/v2/transactions/pending/{txid}")
        if pending.get("pool-error"):
            raise FundError(f"the devnet refused the payment: {pending['pool-error']}")
        landed = int(pending.get("confirmed-round", 0))
        if not landed and time.monotonic() > deadline:
            raise FundError(f"payment {txid} not confirmed within {CONFIRM_TIMEOUT_S} s")
        if not landed:
            time.sleep(0.05)
    balance = int(_request(env, f"/v2/accounts/{address}").get("amount", 0))
    return txid, landed, balance

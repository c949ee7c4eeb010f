"""Whether an account can pay for what it is about to send, said in words a person can act on.

The chain refuses a transaction an account cannot cover with go-algorand's "overspend" or
"below min" text, which names neither the shortfall nor the fix. Agents check or explain with
the account's spendable balance (its amount less its minimum balance) and the cost of the very
group they would send, built but not sent: so the figures stay right whatever the contract
charges.
"""

from __future__ import annotations

from typing import Any

from algokit_utils import AlgorandClient
from algosdk.transaction import PaymentTxn

from agents.cost import format_algo

FUNDS_WORDS = ("overspend", "below min", "insufficient")


def spendable(algorand: AlgorandClient, address: str) -> int:
    """Microalgos the account can spend without going below its minimum balance: negative for
    an account that does not reach it (an empty one must first receive its minimum balance)."""
    info = algorand.client.algod.account_info(address)
    return int(info.get("amount", 0)) - int(info.get("min-balance", 0))


def group_cost(group: Any, sender: str) -> int:
    """Fees and payments that ``sender``'s transactions in a composed group carry (a typed
    client's composer or an algokit TransactionComposer; it is built, not sent)."""
    composer = group.composer() if hasattr(group, "composer") else group
    total = 0
    for txn in composer.build_transactions().transactions:
        if txn.sender == sender:
            total += int(txn.fee)
            if isinstance(txn, PaymentTxn):
                total += int(txn.amt)
    return total


def is_funds_error(exc: BaseException) -> bool:
    text = str(exc).lower()
    return any(word in text for word in FUNDS_WORDS)


def shortfall(address: str, have: int, need: int, what: str) -> str:
    """One line: what the account has, what ``what`` needs, and what to do."""
    short = max(0, need - have)
    return (
        f"account {address} has {format_algo(max(0, have))} to spend, {what} needs "
        f"{format_algo(need)}: fund it with at least {format_algo(short)} more"
    )

"""The signature rule in simulate, which a mutation showed no test guarded (issue 21): without
``allow-empty-signatures`` an unsigned transaction fails; with it, it is evaluated; and the
devnet's trick for evaluating it (pointing the sender's auth address at its own key on a copy of
the ledger) never reaches the real ledger. A kept simulate result never lets through a
transaction whose signature differs from the one simulated."""

from __future__ import annotations

import pytest
from algosdk import transaction
from algosdk.atomic_transaction_composer import AccountTransactionSigner
from algosdk.error import AlgodHTTPError
from algosdk.v2client.models import SimulateRequest, SimulateRequestTransactionGroup

from devnet import genesis

pytestmark = pytest.mark.devnet


def balance(chain, address: str) -> int:
    return chain.algorand.account.get_information(address).amount.micro_algo


def unsigned_payment(chain, sender: str, receiver: str, amount: int):
    sp = chain.algorand.client.algod.suggested_params()
    txn = transaction.PaymentTxn(sender, sp, receiver, amount)
    return txn, transaction.SignedTransaction(txn, None)


def sign_with(private_key: str, txn):
    return AccountTransactionSigner(private_key).sign_transactions([txn], [0])[0]


def simulate(chain, stxn, **flags) -> dict:
    request = SimulateRequest(txn_groups=[SimulateRequestTransactionGroup(txns=[stxn])], **flags)
    return chain.algorand.client.algod.simulate_transactions(request)


def test_simulate_refuses_an_unsigned_transaction_without_the_flag(chain) -> None:
    alice = chain.new_account(5)
    bob = chain.algorand.account.random().address
    _, unsigned = unsigned_payment(chain, alice.address, bob, 1_000_000)
    round_before = chain.last_round()
    response = simulate(chain, unsigned)
    (group,) = response["txn-groups"]
    assert "no sig" in group["failure-message"]
    assert group["failed-at"] == [0]
    assert "eval-overrides" not in response
    assert chain.last_round() == round_before
    assert balance(chain, bob) == 0


def test_simulate_evaluates_an_unsigned_transaction_with_the_flag(chain) -> None:
    alice = chain.new_account(5)
    bob = chain.algorand.account.random().address
    _, unsigned = unsigned_payment(chain, alice.address, bob, 1_000_000)
    response = simulate(chain, unsigned, allow_empty_signatures=True)
    (group,) = response["txn-groups"]
    assert "failure-message" not in group, group
    (result,) = group["txn-results"]
    assert result["txn-result"]["txn"]["txn"]["amt"] == 1_000_000
    assert response["eval-overrides"]["allow-empty-signatures"] is True
    assert balance(chain, bob) == 0  # simulated only


def test_simulating_unsigned_leaves_the_ledgers_auth_address_alone(chain) -> None:
    """After the signature-free simulate the sender still signs for itself, and the devnet's own
    key (the auth address the copy of the ledger was given) cannot sign for it."""
    alice = chain.new_account(5)
    bob = chain.algorand.account.random().address
    _, unsigned = unsigned_payment(chain, alice.address, bob, 1_000_000)
    for _ in range(2):
        simulate(chain, unsigned, allow_empty_signatures=True)
    info = chain.algorand.client.algod.account_info(alice.address)
    assert "auth-addr" not in info
    txn, _ = unsigned_payment(chain, alice.address, bob, 1_000_000)
    by_devnet_key = sign_with(genesis.internal_key().private_key, txn)
    with pytest.raises(AlgodHTTPError, match="should have been authorized by"):
        chain.algorand.client.algod.send_transaction(by_devnet_key)
    assert balance(chain, bob) == 0
    txn, _ = unsigned_payment(chain, alice.address, bob, 1_000_001)
    chain.algorand.client.algod.send_transaction(alice.signer.sign_transactions([txn], [0])[0])
    transaction.wait_for_confirmation(chain.algorand.client.algod, txn.get_txid(), 10)
    assert balance(chain, bob) == 1_000_001


def test_a_wrong_signature_sent_right_after_a_correct_simulate_is_refused(chain) -> None:
    """The devnet keeps a successful simulate's ledger for the same signed bytes; the same
    transaction with another signature must still be verified, and refused."""
    alice = chain.new_account(5)
    mallory = chain.algorand.account.random()
    txn, _ = unsigned_payment(chain, alice.address, mallory.address, 2_000_000)
    good = alice.signer.sign_transactions([txn], [0])[0]
    response = simulate(chain, good)
    assert "failure-message" not in response["txn-groups"][0]
    forged = transaction.SignedTransaction(txn, sign_with(mallory.private_key, txn).signature)
    with pytest.raises(AlgodHTTPError, match="signature didn't pass verification"):
        chain.algorand.client.algod.send_transaction(forged)
    assert balance(chain, mallory.address) == 0
    chain.algorand.client.algod.send_transaction(good)
    transaction.wait_for_confirmation(chain.algorand.client.algod, txn.get_txid(), 10)
    assert balance(chain, mallory.address) == 2_000_000

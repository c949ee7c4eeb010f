"""Payments, assets and the ledger's refusals, through algokit-utils as a user's code would."""

from __future__ import annotations

import base64

import algokit_utils
import pytest
from algokit_utils import (
    AlgoAmount,
    AssetCreateParams,
    AssetOptInParams,
    AssetOptOutParams,
    AssetTransferParams,
    PaymentParams,
)
from algosdk import encoding, transaction
from algosdk.error import AlgodHTTPError

pytestmark = pytest.mark.devnet


def balance(chain, address: str) -> int:
    return chain.algorand.account.get_information(address).amount.micro_algo


def test_payment_moves_algos_and_charges_the_fee(chain) -> None:
    alice = chain.new_account(10)
    bob = chain.algorand.account.random()
    result = chain.algorand.send.payment(
        PaymentParams(sender=alice.address, receiver=bob.address, amount=AlgoAmount.from_algo(2))
    )
    assert result.confirmation["confirmed-round"] >= 1
    assert result.confirmation["pool-error"] == ""
    assert balance(chain, bob.address) == 2_000_000
    assert balance(chain, alice.address) == 10_000_000 - 2_000_000 - 1000
    info = chain.algorand.account.get_information(bob.address)
    assert info.min_balance.micro_algo == 100_000
    assert info.status == "Offline"


def test_asset_create_opt_in_transfer_and_close(chain) -> None:
    creator = chain.new_account(10)
    holder = chain.new_account(10)
    created = chain.algorand.send.asset_create(
        AssetCreateParams(
            sender=creator.address, total=1000, decimals=2, asset_name="Regolith", unit_name="REG"
        )
    )
    asset_id = created.asset_id
    assert asset_id > 255  # ids start above the range the AVM refuses (<= 255)
    asset = chain.algorand.asset.get_by_id(asset_id)
    assert (asset.creator, asset.total, asset.decimals, asset.unit_name) == (
        creator.address,
        1000,
        2,
        "REG",
    )
    chain.algorand.send.asset_opt_in(AssetOptInParams(sender=holder.address, asset_id=asset_id))
    holder_info = chain.algorand.account.get_information(holder.address)
    assert holder_info.min_balance.micro_algo == 200_000  # one asset holding
    chain.algorand.send.asset_transfer(
        AssetTransferParams(
            sender=creator.address, receiver=holder.address, asset_id=asset_id, amount=250
        )
    )
    held = chain.algorand.asset.get_account_information(holder.address, asset_id)
    assert held.balance == 250
    chain.algorand.send.asset_opt_out(
        params=AssetOptOutParams(sender=holder.address, asset_id=asset_id, creator=creator.address),
        ensure_zero_balance=False,
    )
    assert chain.algorand.asset.get_account_information(creator.address, asset_id).balance == 1000
    with pytest.raises(AlgodHTTPError, match="account asset info not found"):
        chain.algorand.client.algod.account_asset_info(holder.address, asset_id)


def test_overspend_is_refused_with_algods_words(chain) -> None:
    poor = chain.new_account(1)
    with pytest.raises(Exception, match="overspend"):
        chain.algorand.send.payment(
            PaymentParams(
                sender=poor.address,
                receiver=chain.dispenser.address,
                amount=AlgoAmount.from_algo(5),
            )
        )
    assert balance(chain, poor.address) == 1_000_000


def test_spending_below_the_minimum_balance_is_refused(chain) -> None:
    alice = chain.new_account(1)
    keep = 100_000
    fee = 1000
    with pytest.raises(Exception, match="below min 100000"):
        chain.algorand.send.payment(
            PaymentParams(
                sender=alice.address,
                receiver=chain.dispenser.address,
                amount=AlgoAmount.from_micro_algo(1_000_000 - keep - fee + 1),
            )
        )
    chain.algorand.send.payment(
        PaymentParams(
            sender=alice.address,
            receiver=chain.dispenser.address,
            amount=AlgoAmount.from_micro_algo(1_000_000 - keep - fee),
        )
    )
    assert balance(chain, alice.address) == keep


def sign(txn: transaction.Transaction, account) -> transaction.SignedTransaction:
    return account.signer.sign_transactions([txn], [0])[0]


def test_bad_signature_is_refused(chain) -> None:
    alice = chain.new_account(1)
    mallory = chain.algorand.account.random()
    sp = chain.algorand.client.algod.suggested_params()
    txn = transaction.PaymentTxn(alice.address, sp, mallory.address, 500_000)
    forged = transaction.SignedTransaction(txn, sign(txn, mallory).signature)
    with pytest.raises(AlgodHTTPError, match="signature didn't pass verification"):
        chain.algorand.client.algod.send_transaction(forged)
    assert balance(chain, mallory.address) == 0


def test_wrong_genesis_hash_is_refused(chain) -> None:
    alice = chain.new_account(1)
    sp = chain.algorand.client.algod.suggested_params()
    sp.gh = base64.b64encode(b"\x01" * 32).decode()
    txn = transaction.PaymentTxn(alice.address, sp, chain.dispenser.address, 1000)
    with pytest.raises(AlgodHTTPError, match="GenesisHash"):
        chain.algorand.client.algod.send_transaction(sign(txn, alice))


def test_expired_transaction_is_refused(chain) -> None:
    alice = chain.new_account(1)
    chain.advance_rounds(2)
    sp = chain.algorand.client.algod.suggested_params()
    sp.first = sp.last = chain.last_round() - 1
    txn = transaction.PaymentTxn(alice.address, sp, chain.dispenser.address, 1000)
    with pytest.raises(AlgodHTTPError, match="txn dead"):
        chain.algorand.client.algod.send_transaction(sign(txn, alice))


def test_failing_group_leaves_no_trace(chain) -> None:
    alice = chain.new_account(5)
    bob = chain.algorand.account.random()
    round_before = chain.last_round()
    group = (
        chain.algorand.new_group()
        .add_payment(
            PaymentParams(
                sender=alice.address, receiver=bob.address, amount=AlgoAmount.from_algo(1)
            )
        )
        .add_payment(
            PaymentParams(
                sender=bob.address, receiver=alice.address, amount=AlgoAmount.from_algo(50)
            )
        )
    )
    with pytest.raises(Exception, match="overspend"):
        group.send()
    assert balance(chain, bob.address) == 0
    assert balance(chain, alice.address) == 5_000_000
    assert chain.last_round() == round_before


def test_group_of_payments_is_one_block(chain) -> None:
    alice = chain.new_account(5)
    receivers = [chain.algorand.account.random() for _ in range(3)]
    composer = chain.algorand.new_group()
    for r in receivers:
        composer.add_payment(
            PaymentParams(sender=alice.address, receiver=r.address, amount=AlgoAmount.from_algo(1))
        )
    result = composer.send()
    rounds = {c["confirmed-round"] for c in result.confirmations}
    assert len(rounds) == 1
    assert [balance(chain, r.address) for r in receivers] == [1_000_000] * 3


def test_pending_info_and_block_agree(chain) -> None:
    alice = chain.new_account(2)
    result = chain.algorand.send.payment(
        PaymentParams(
            sender=alice.address,
            receiver=chain.dispenser.address,
            amount=AlgoAmount.from_micro_algo(12345),
            note=b"moon",
        )
    )
    pending = chain.algorand.client.algod.pending_transaction_info(result.tx_id)
    assert pending["txn"]["txn"]["snd"] == alice.address
    assert pending["txn"]["txn"]["amt"] == 12345
    assert base64.b64decode(pending["txn"]["txn"]["note"]) == b"moon"
    block = chain.algorand.client.algod.block_info(pending["confirmed-round"])["block"]
    assert any(t["txn"].get("amt") == 12345 for t in block["txns"])
    assert encoding.is_valid_address(pending["txn"]["txn"]["rcv"])


def test_unknown_account_reads_as_empty(chain) -> None:
    nobody = chain.algorand.account.random()
    info = chain.algorand.account.get_information(nobody.address)
    assert info.amount.micro_algo == 0
    assert info.total_assets_opted_in == 0


def test_dispenser_is_funded(chain) -> None:
    assert isinstance(chain.dispenser, algokit_utils.SigningAccount)
    assert balance(chain, chain.dispenser.address) > 1_000_000_000


def test_rekeyed_account_signs_with_its_new_key(chain) -> None:
    alice = chain.new_account(3)
    new_key = chain.algorand.account.random()
    chain.algorand.account.rekey_account(alice.address, new_key)
    assert chain.algorand.account.get_information(alice.address).auth_addr == new_key.address
    bob = chain.algorand.account.random()
    rekeyed = chain.algorand.account.rekeyed(sender=alice.address, account=new_key)
    chain.algorand.send.payment(
        PaymentParams(
            sender=rekeyed.address,
            signer=rekeyed.signer,
            receiver=bob.address,
            amount=AlgoAmount.from_algo(1),
        )
    )
    assert balance(chain, bob.address) == 1_000_000
    sp = chain.algorand.client.algod.suggested_params()
    txn = transaction.PaymentTxn(alice.address, sp, bob.address, 1000)
    with pytest.raises(AlgodHTTPError, match="should have been authorized by"):
        chain.algorand.client.algod.send_transaction(sign(txn, alice))

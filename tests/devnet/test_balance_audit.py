"""The balance audit the soak script relies on (devnet.audit): replaying blocks gives
every account's balance exactly, inner payments and close-outs included, and an account that
does not match is reported."""

from __future__ import annotations

import dataclasses

import pytest
from algokit_utils import AlgoAmount, CommonAppCallParams, PaymentParams

from devnet.audit import Audit

pytestmark = pytest.mark.devnet


def test_replayed_blocks_give_every_balance(chain, probe_client) -> None:
    owner = chain.new_account(20)
    carol = chain.new_account(3)
    bob = chain.algorand.account.random().address
    app, _ = probe_client.ProbeFactory(
        chain.algorand, default_sender=owner.address, default_signer=owner.signer
    ).send.create.bare()
    fee_sink = chain.algorand.client.algod.block_info(1)["block"]["fees"]
    accounts = [owner.address, carol.address, app.app_address, fee_sink]
    audit = Audit.snapshot(chain.algorand, accounts)
    send = chain.algorand.send
    send.payment(PaymentParams(sender=owner.address, receiver=app.app_address,
                               amount=AlgoAmount.from_algo(2)))  # fmt: skip
    send.payment(PaymentParams(sender=owner.address, receiver=bob, amount=AlgoAmount.from_algo(1)))
    send.payment(PaymentParams(sender=carol.address, receiver=bob, amount=AlgoAmount(micro_algo=5),
                               close_remainder_to=owner.address))  # fmt: skip
    app.send.pay_out(
        args=(bob, 300_000),
        params=CommonAppCallParams(account_references=[bob], extra_fee=AlgoAmount(micro_algo=1000)),
    )
    audit.replay()
    assert audit.check() == []
    assert audit.balances[bob] == 1_300_005 and audit.newcomers == {bob}
    assert audit.balances[carol.address] == 0
    assert audit.transactions == 5  # four outer, one inner


def test_an_account_that_does_not_match_is_reported(chain) -> None:
    alice = chain.new_account(2)
    audit = Audit.snapshot(chain.algorand, [alice.address])
    audit.balances[alice.address] += 1  # as if a microalgo had gone missing
    (wrong,) = audit.check()
    assert dataclasses.astuple(wrong) == (alice.address, 2_000_001, 2_000_000)

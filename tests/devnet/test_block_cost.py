"""What one block costs: runs of the evaluator per operation (a regression guard, not a timing),
and the spare evaluator that starts the next block's binary before its transactions arrive."""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Iterator

import pytest
from algokit_utils import AlgoAmount, AppCallParams, AppCreateParams, PaymentParams
from algosdk import transaction
from devnet_cli import cli, group_alive

from deploy import network
from devnet import dirlock, jig, read_env_file
from devnet.chain import spares_wanted
from fleet.chain import ChainSession, chain_session, scratch_dir

pytestmark = pytest.mark.devnet

APPROVAL = "#pragma version 10\ntxn ApplicationID\nbz ok\nbyte 0x151f7c75\nlog\nok:\nint 1\n"
CLEAR = "#pragma version 10\nint 1\n"
NOOP = transaction.OnComplete.NoOpOC


@pytest.fixture
def own_devnet() -> Iterator[ChainSession]:
    """A private in-process devnet (never a network named by the environment: the test counts
    this devnet's own runs of the binary)."""
    with chain_session(env={}) as net:
        yield net


class RunCounter:
    """Counts runs of the binary (each block, each scratch evaluation, each compile)."""

    def __init__(self) -> None:
        self.runs = 0

    def __call__(self, pgid: int) -> None:
        self.runs += 1

    def during(self, action) -> int:
        before = self.runs
        action()
        return self.runs - before


def test_runs_of_the_evaluator_per_operation(own_devnet, monkeypatch) -> None:
    """A payment is one run; an app call through algokit-utils (simulate, then send the same
    bytes) is one run, the simulate's, whose ledger becomes the real one; a read-only call is
    one run and the same call again none. A change that adds a run to any of them fails here."""
    counter = RunCounter()
    monkeypatch.setattr(jig, "run_hooks", [counter])
    net = own_devnet
    algorand, me = net.algorand, net.dispenser.address
    bob = algorand.account.random().address
    pay = PaymentParams(sender=me, receiver=bob, amount=AlgoAmount.from_algo(1))
    assert counter.during(lambda: algorand.send.payment(pay)) == 1
    created = algorand.send.app_create(
        AppCreateParams(sender=me, approval_program=APPROVAL, clear_state_program=CLEAR)
    )
    call = AppCallParams(sender=me, app_id=created.app_id, on_complete=NOOP, note=b"guard")
    rounds = net.last_round()
    assert counter.during(lambda: algorand.send.app_call(call)) == 1
    assert net.last_round() == rounds + 1, "the app call made its block"
    stats = algorand.client.algod.algod_request("GET", "/devnet/stats")
    assert stats["blocks_promoted"] >= 1

    def read_only() -> None:
        composer = algorand.new_group().add_app_call(
            AppCallParams(sender=me, app_id=created.app_id, on_complete=NOOP, note=b"read")
        )
        composer.simulate(skip_signatures=True, allow_unnamed_resources=True)

    assert counter.during(read_only) == 1
    assert counter.during(read_only) == 0  # the same request on the same ledger: kept
    assert net.last_round() == rounds + 1, "simulate made no block"
    assert counter.during(lambda: network.advance_rounds(algorand, 3)) == 3
    assert algorand.account.get_information(bob).amount.micro_algo == 1_000_000


@pytest.mark.skipif(not spares_wanted(), reason="spare evaluators need mount namespaces")
def test_blocks_are_made_by_spares_and_stamped_when_made(own_devnet) -> None:
    """The spare's binary takes its block's timestamp when it starts: a spare is used only while
    young, so a block made seconds after the one before still carries its own time."""
    net = own_devnet
    chain = net.devnet.chain
    algorand, me = net.algorand, net.dispenser.address
    bob = algorand.account.random().address
    used = chain.stats["spares_used"]
    for i in range(3):
        algorand.send.payment(
            PaymentParams(sender=me, receiver=bob, amount=AlgoAmount(micro_algo=100_000 + i))
        )
    assert chain.stats["spares_used"] - used == 3, "every block was made by a waiting spare"
    time.sleep(jig.SPARE_MAX_AGE_S + 1.5)  # the spare of the last block is too old by now
    sent = time.time()
    result = algorand.send.payment(
        PaymentParams(sender=me, receiver=bob, amount=AlgoAmount(micro_algo=100_003))
    )
    block = algorand.client.algod.block_info(result.confirmation["confirmed-round"])["block"]
    assert block["ts"] >= int(sent - jig.SPARE_MAX_AGE_S) - 1
    assert algorand.account.get_information(bob).amount.micro_algo == 400_006


@pytest.mark.skipif(not spares_wanted(), reason="spare evaluators need mount namespaces")
def test_a_spare_left_by_a_killed_devnet_does_not_hold_up_its_restart(request) -> None:
    """A spare waits holding the data dir's evaluator lock, which a restarted devnet waits
    for (an evaluator inside a block must finish first). A spare holds no block: the restart
    stops it at once instead of waiting for its time limit."""
    data_dir = scratch_dir("devnet-spare-")
    ports = ["--port", "0", "--kmd-port", "0", "--indexer-port", "0", "--accounts", "0"]
    request.addfinalizer(lambda: cli("stop", "--data-dir", str(data_dir)))
    started = cli("start", "--data-dir", str(data_dir), *ports)
    assert started.returncode == 0, started.stderr
    env = read_env_file(data_dir / "devnet.env")
    algorand = network.algorand_client(env)
    network.advance_rounds(algorand, 1)  # a block, then a spare waits for the next one
    marker = data_dir / jig.SPARE_FILE
    deadline = time.time() + 10
    while not marker.exists() and time.time() < deadline:
        time.sleep(0.05)
    spare_group = int(marker.read_text())
    (devnet_pid,) = dirlock.holders(data_dir)
    os.kill(devnet_pid, signal.SIGKILL)
    began = time.time()
    again = cli("start", "--data-dir", str(data_dir), *ports)
    assert again.returncode == 0, again.stderr
    assert time.time() - began < jig.EVAL_TIMEOUT_S / 2, "the restart waited for the spare"
    assert not group_alive(spare_group), "the orphaned spare is still running"
    algorand = network.algorand_client(read_env_file(data_dir / "devnet.env"))
    dispenser = network.dispenser(algorand, read_env_file(data_dir / "devnet.env"))
    bob = algorand.account.random().address
    algorand.send.payment(
        PaymentParams(sender=dispenser.address, receiver=bob, amount=AlgoAmount.from_algo(1))
    )
    assert algorand.account.get_information(bob).amount.micro_algo == 1_000_000

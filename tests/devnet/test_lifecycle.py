"""The devnet as a program: CLI start/stop/status, persistence across restarts and kill -9,
two devnets on one machine, batch mode."""

from __future__ import annotations

import base64
import os
import shutil
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest
from algokit_utils import AlgoAmount, CommonAppCallParams, PaymentParams
from algosdk import encoding, transaction
from algosdk.error import AlgodHTTPError
from devnet_cli import cli, group_alive

from deploy import network
from devnet import Devnet, DevnetConfig, dirlock, jig, read_env_file
from fleet.chain import chain_session, scratch_dir

pytestmark = pytest.mark.devnet


def devnet_cli(
    *args: str, check: bool = True, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess:
    proc = cli(*args, env=env)
    if check and proc.returncode != 0:
        raise AssertionError(f"devnet {' '.join(args)} failed: {proc.stdout}{proc.stderr}")
    return proc


class CliDevnet:
    """A devnet run by the CLI in the background, on free ports, in its own data dir."""

    def __init__(self, data_dir: Path) -> None:
        self.data_dir = data_dir

    def start(self, env: dict[str, str] | None = None) -> None:
        devnet_cli(
            "start",
            "--data-dir",
            str(self.data_dir),
            "--port",
            "0",
            "--kmd-port",
            "0",
            "--indexer-port",
            "0",
            "--accounts",
            "2",
            env=env,
        )
        self.env = read_env_file(self.data_dir / "devnet.env")
        self.algorand = network.algorand_client(self.env)
        self.dispenser = network.dispenser(self.algorand, self.env)

    def pid(self) -> int:
        (pid,) = dirlock.holders(self.data_dir)
        return pid

    def stop(self) -> None:
        devnet_cli("stop", "--data-dir", str(self.data_dir))

    def balance(self, address: str) -> int:
        return self.algorand.account.get_information(address).amount.micro_algo


@pytest.fixture
def cli_devnet():
    data_dir = scratch_dir("devnet-cli-test-")
    net = CliDevnet(data_dir)
    yield net
    devnet_cli("stop", "--data-dir", str(data_dir), check=False)
    shutil.rmtree(data_dir, ignore_errors=True)


@pytest.mark.slow
def test_stop_and_start_keep_state(cli_devnet, probe_client) -> None:
    net = cli_devnet
    net.start()
    status = devnet_cli("status", "--data-dir", str(net.data_dir))
    assert "running" in status.stdout
    bob = net.algorand.account.random()
    paid = net.algorand.send.payment(
        PaymentParams(
            sender=net.dispenser.address, receiver=bob.address, amount=AlgoAmount.from_algo(3)
        )
    )
    factory = probe_client.ProbeFactory(
        net.algorand, default_sender=net.dispenser.address, default_signer=net.dispenser.signer
    )
    app, _ = factory.send.create.bare()
    app.send.increment(args=(9,))
    round_before = network.last_round(net.algorand)
    net.stop()
    assert devnet_cli("status", "--data-dir", str(net.data_dir), check=False).returncode == 3

    net.start()
    assert network.last_round(net.algorand) == round_before
    assert net.balance(bob.address) == 3_000_000
    assert net.algorand.client.algod.pending_transaction_info(paid.tx_id)["confirmed-round"] > 0
    reopened = probe_client.ProbeClient(
        algorand=net.algorand, app_id=app.app_id, default_sender=net.dispenser.address
    )
    assert reopened.state.global_state.count == 9
    assert reopened.send.increment(args=(1,)).abi_return == 10


@pytest.mark.slow
def test_kill_9_in_the_middle_of_a_block_loses_nothing_confirmed(cli_devnet, request) -> None:
    """The devnet is killed while its evaluator is inside a block (held there by the
    fault-injection hook, not guessed with a sleep); the orphaned evaluator finishes the block
    on its own, and the restarted devnet indexes it from the ledger."""
    net = cli_devnet
    trigger = net.data_dir / "fault-stop-eval"
    net.start(env={jig.FAULT_STOP_ENV: str(trigger)})
    receiver = net.algorand.account.random().address
    algod = net.algorand.client.algod
    confirmed: list[str] = []
    sent: dict[str, int] = {}
    stop = threading.Event()
    failures: list[Exception] = []

    def pay(i: int) -> None:
        sp = algod.suggested_params()
        txn = transaction.PaymentTxn(net.dispenser.address, sp, receiver, 100_000 + i)
        signed = net.dispenser.signer.sign_transactions([txn], [0])[0]
        sent[txn.get_txid()] = 100_000 + i
        algod.send_transaction(signed)  # dev mode: returns once the block is made
        confirmed.append(txn.get_txid())

    def stream() -> None:
        i = 0
        while not stop.is_set():
            try:
                pay(i)
            except Exception as exc:
                failures.append(exc)
                return
            i += 1

    thread = threading.Thread(target=stream)
    thread.start()
    deadline = time.time() + 30
    while len(confirmed) < 5 and time.time() < deadline:
        time.sleep(0.01)
    trigger.touch()  # the next evaluator run is stopped as it starts
    pgid_file = Path(f"{trigger}.pgid")
    while not pgid_file.exists() and time.time() < deadline + 30:
        time.sleep(0.01)
    pgid = int(pgid_file.read_text())
    request.addfinalizer(lambda: group_alive(pgid) and os.killpg(pgid, signal.SIGKILL))
    os.kill(net.pid(), signal.SIGKILL)  # the devnet dies with a block under way
    stop.set()
    os.killpg(pgid, signal.SIGCONT)  # the orphaned evaluator carries on alone
    thread.join(timeout=30)
    assert len(confirmed) >= 5, f"payments failed before the kill: {failures}"
    while group_alive(pgid) and time.time() < deadline + 90:
        time.sleep(0.05)
    assert not group_alive(pgid), "the orphaned evaluator did not finish"
    in_flight = set(sent) - set(confirmed)
    assert len(in_flight) == 1, "exactly one payment was inside the interrupted block"

    net.start()
    landed = []
    for txid in sent:
        try:
            info = net.algorand.client.algod.pending_transaction_info(txid)
        except AlgodHTTPError:
            continue
        assert info["confirmed-round"] > 0
        landed.append(txid)
    assert set(confirmed) <= set(landed), "a confirmed payment was lost"
    assert in_flight <= set(landed), "the block the evaluator finished alone was not indexed"
    assert net.balance(receiver) == sum(sent[t] for t in landed)
    bob = net.algorand.account.random()
    net.algorand.send.payment(
        PaymentParams(
            sender=net.dispenser.address, receiver=bob.address, amount=AlgoAmount.from_algo(1)
        )
    )
    assert net.balance(bob.address) == 1_000_000


@pytest.mark.parametrize("isolation", ["mount namespaces", "exclusive symlink lock"])
def test_two_devnets_at_once_do_not_mix(isolation, monkeypatch) -> None:
    if isolation == "mount namespaces" and not jig.namespaces_work():
        pytest.skip("this machine does not allow private mount namespaces (unshare)")
    monkeypatch.setattr(jig, "_namespaces", isolation == "mount namespaces")
    with chain_session(env={}) as a, chain_session(env={}) as b:
        a_accounts, b_accounts = [], []
        errors: list[BaseException] = []

        def work(session, out) -> None:
            try:
                for _ in range(4):
                    out.append(session.new_account(3))
            except BaseException as exc:
                errors.append(exc)

        threads = [
            threading.Thread(target=work, args=(a, a_accounts)),
            threading.Thread(target=work, args=(b, b_accounts)),
        ]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert not errors
        for mine, theirs, other in ((a, a_accounts, b), (b, b_accounts, a)):
            for account in theirs:
                assert mine.algorand.account.get_information(account.address).amount.micro_algo == (
                    3_000_000
                )
                assert (
                    other.algorand.account.get_information(account.address).amount.micro_algo == 0
                )
        assert a.devnet.chain.ledger_dir != b.devnet.chain.ledger_dir


def test_batch_mode_drops_only_the_bad_group() -> None:
    with chain_session(env={}, block_ms=300) as net:
        algod = net.algorand.client.algod
        senders = [net.dispenser] + [net.new_account(1) for _ in range(2)]
        # new_account waits for its block; now queue several groups into one block
        round_before = net.last_round()
        sp = algod.suggested_params()
        receiver = net.algorand.account.random().address
        good = []
        for i, sender in enumerate(senders):
            txn = transaction.PaymentTxn(sender.address, sp, receiver, 200_000 + i)
            algod.send_transaction(sender.signer.sign_transactions([txn], [0])[0])
            good.append(txn.get_txid())
        poor = net.algorand.account.random()
        bad = transaction.PaymentTxn(poor.address, sp, receiver, 5_000_000)
        algod.send_transaction(poor.signer.sign_transactions([bad], [0])[0])
        rounds = {transaction.wait_for_confirmation(algod, t, 10)["confirmed-round"] for t in good}
        assert len(rounds) == 1 and rounds.pop() == round_before + 1
        with pytest.raises(Exception, match="overspend"):
            transaction.wait_for_confirmation(algod, bad.get_txid(), 10)
        assert net.algorand.account.get_information(receiver).amount.micro_algo == sum(
            200_000 + i for i in range(len(senders))
        )


def test_the_pending_pool_lists_what_waits_for_its_block() -> None:
    """`GET /v2/transactions/pending` (algod's pool) lists the groups queued for the next
    block, in the order they came, and is empty once they landed; it always said empty."""
    with chain_session(env={}, block_ms=3000) as net:
        algod = net.algorand.client.algod
        sender = net.new_account(2)  # waits for its block: the pool is empty after it
        sp = algod.suggested_params()
        receiver = net.algorand.account.random().address
        sent = []
        for amount in (200_000, 300_000):
            txn = transaction.PaymentTxn(sender.address, sp, receiver, amount)
            algod.send_transaction(sender.signer.sign_transactions([txn], [0])[0])
            sent.append(txn.get_txid())
        queued = algod.pending_transactions()
        if net.last_round() == sp.first:  # still before the batch's block (3 s)
            assert queued["total-transactions"] == 2
            assert [t["txn"]["amt"] for t in queued["top-transactions"]] == [200_000, 300_000]
            assert len(algod.pending_transactions(max_txns=1)["top-transactions"]) == 1
        for tid in sent:
            transaction.wait_for_confirmation(algod, tid, 10)
        assert algod.pending_transactions() == {"top-transactions": [], "total-transactions": 0}


def test_steady_mode_keeps_the_rounds_pace_whatever_is_sent() -> None:
    """`steady`: a block every block_ms, empty or not, so that a burst of groups lands in the
    next rounds without making extra ones (batch mode makes a block per batch that waits, so
    its rounds run faster the more is sent)."""
    with chain_session(env={}, block_ms=250, steady=True) as net:
        algod = net.algorand.client.algod
        first, t0 = net.last_round(), time.monotonic()
        time.sleep(2.0)  # nothing sent: the rounds come anyway
        idle_rounds = net.last_round() - first
        idle_s = time.monotonic() - t0
        # Rounds come though nothing is sent (batch mode makes none), never faster than the
        # interval; slower only when the machine delays the evaluator (a loaded CI runner).
        assert 2 <= idle_rounds <= idle_s / 0.25 + 1, (idle_rounds, idle_s)
        receiver = net.algorand.account.random().address
        sp = algod.suggested_params()
        sent, first, t0 = [], net.last_round(), time.monotonic()
        for i in range(40):  # 40 groups as fast as they go: as many rounds as the time took
            txn = transaction.PaymentTxn(net.dispenser.address, sp, receiver, 100_000 + i)
            algod.send_transaction(net.dispenser.signer.sign_transactions([txn], [0])[0])
            sent.append(txn.get_txid())
            time.sleep(0.02)
        rounds = [transaction.wait_for_confirmation(algod, t, 10)["confirmed-round"] for t in sent]
        took_s = time.monotonic() - t0
        assert len(set(rounds)) < len(sent) / 3  # several groups to a block
        assert net.last_round() - first <= took_s / 0.25 + 2, (net.last_round() - first, took_s)
        assert net.algorand.account.get_information(receiver).amount.micro_algo == sum(
            100_000 + i for i in range(40)
        )


def test_cli_refuses_bad_input_with_one_line() -> None:
    proc = devnet_cli("start", "--port", "70000", check=False)
    assert proc.returncode == 1
    assert proc.stderr.strip().splitlines() == [
        "error: --port must be a port number (0-65535), not 70000"
    ]
    proc = devnet_cli("start", "--steady", check=False)
    assert proc.returncode == 1
    assert proc.stderr.strip().splitlines() == [
        "error: --steady needs --block-ms: the interval of its blocks"
    ]
    data_dir = scratch_dir("devnet-cli-none-")
    proc = devnet_cli("advance", "3", "--data-dir", str(data_dir), check=False)
    assert proc.returncode == 1
    assert proc.stderr.startswith("error: no devnet running from")
    assert "Traceback" not in proc.stderr
    os.rmdir(data_dir)


def test_blocks_the_index_missed_are_recovered(probe_client) -> None:
    """A devnet killed after the ledger took a block but before its index did: on start the
    block is indexed again, with everything it changed (here an app's global state)."""
    data_dir = scratch_dir("devnet-recover-")
    config = DevnetConfig(data_dir=data_dir, algod_port=0, kmd_port=0, indexer_port=0)
    net = Devnet(config).start()
    try:
        algorand = network.algorand_client(net.env())
        owner = network.dispenser(algorand, net.env())
        app, _ = probe_client.ProbeFactory(
            algorand, default_sender=owner.address, default_signer=owner.signer
        ).send.create.bare()
        app.send.increment(args=(1,))
        caller = network.new_funded_account(algorand, 1_000_000)  # not the app's creator
        built = app.create_transaction.increment(
            args=(5,), params=CommonAppCallParams(sender=caller.address, signer=caller.signer)
        )
        (call,) = built.transactions
        signed = built.signers[0].sign_transactions([call], [0])[0]
        chain = net.chain
        with chain._write:  # straight into the ledger, as if the index write never happened
            chain._drop_spare()  # one binary on a ledger at a time, as the devnet runs them
            jig.evaluate(chain.ledger_dir, base64.b64decode(encoding.msgpack_encode(signed)))
        round_in_index = chain.last_round
    finally:
        net.stop()
    net = Devnet(config).start()
    try:
        algorand = network.algorand_client(net.env())
        assert network.last_round(algorand) == round_in_index + 1
        info = algorand.client.algod.pending_transaction_info(call.get_txid())
        assert info["confirmed-round"] == round_in_index + 1
        reopened = probe_client.ProbeClient(algorand=algorand, app_id=app.app_id)
        assert reopened.state.global_state.count == 6
    finally:
        net.stop()
        shutil.rmtree(data_dir, ignore_errors=True)

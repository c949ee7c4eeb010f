"""Damaged and full storage: a damaged ledger is refused at start with one line naming the file
and the way out (`devnet reset`); damage found while running, and a full disk, are answered as
such (never a Go panic), the devnet keeps serving, and nothing confirmed is lost."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from algokit_utils import AlgoAmount, PaymentParams
from algosdk.error import AlgodHTTPError
from devnet_cli import PORTS, ROOT, cli

from deploy import network
from devnet import Devnet, DevnetConfig, jig
from devnet.node import LOCALNET_TOKEN
from fleet.chain import scratch_dir

pytestmark = pytest.mark.devnet


def corrupt(path: Path) -> None:
    """Garbage over the start of every third page after the first (the header stays)."""
    data = bytearray(path.read_bytes())
    for offset in range(4096, len(data), 3 * 4096):
        data[offset : offset + 200] = os.urandom(200)
    path.write_bytes(bytes(data))


def pay(algorand, sender, receiver: str, micro: int) -> None:
    algorand.send.payment(
        PaymentParams(sender=sender.address, receiver=receiver, amount=AlgoAmount(micro_algo=micro))
    )


@pytest.fixture
def chain_dir(request):
    """A data dir holding a small chain: a payment of 1 ALGO to `bob` (returned)."""
    data_dir = scratch_dir("devnet-storage-")

    def cleanup() -> None:  # a failing test leaves no devnet running
        cli("stop", "--data-dir", str(data_dir))
        shutil.rmtree(data_dir, ignore_errors=True)

    request.addfinalizer(cleanup)
    config = DevnetConfig(data_dir=data_dir, algod_port=0, kmd_port=0, indexer_port=0, accounts=1)
    with Devnet(config) as net:
        algorand = network.algorand_client(net.env())
        bob = algorand.account.random().address
        pay(algorand, network.dispenser(algorand, net.env()), bob, 1_000_000)
    return data_dir, bob


@pytest.mark.parametrize("damaged", [jig.TRACKER_DB, jig.BLOCK_DB, "index.sqlite"])
def test_a_damaged_database_is_refused_at_start_with_the_way_out(chain_dir, damaged) -> None:
    data_dir, _ = chain_dir
    path = data_dir / "ledger" / damaged if damaged.startswith("jig") else data_dir / damaged
    corrupt(path)
    started = cli("start", "--data-dir", str(data_dir), *PORTS)
    assert started.returncode == 1, started.stdout
    assert "Traceback" not in started.stderr + started.stdout
    (line,) = [line for line in started.stderr.splitlines() if line.strip()]
    assert str(path) in line and "is damaged" in line
    assert f"devnet reset --data-dir {data_dir}" in line
    wiped = cli("reset", "--data-dir", str(data_dir))
    assert wiped.returncode == 0, wiped.stderr
    assert cli("start", "--data-dir", str(data_dir), *PORTS).returncode == 0
    assert cli("stop", "--data-dir", str(data_dir)).returncode == 0


def test_damage_found_while_running_is_answered_as_such(chain_dir) -> None:
    data_dir, bob = chain_dir
    config = DevnetConfig(data_dir=data_dir, algod_port=0, kmd_port=0, indexer_port=0, accounts=1)
    with Devnet(config) as net:
        algorand = network.algorand_client(net.env())
        dispenser = network.dispenser(algorand, net.env())
        corrupt(data_dir / "ledger" / jig.TRACKER_DB)
        with pytest.raises(AlgodHTTPError) as refused:
            pay(algorand, dispenser, bob, 5)
        assert refused.value.code == 503
        assert "is damaged" in str(refused.value) and "devnet reset" in str(refused.value)
        assert "panic" not in str(refused.value)
        assert algorand.account.get_information(bob).amount.micro_algo == 1_000_000


def _tmpfs_works() -> bool:
    probe = subprocess.run(
        [*jig._UNSHARE, "sh", "-c", 'd=$(mktemp -d) && mount -t tmpfs -o size=1m tmpfs "$d"'],
        capture_output=True,
    )
    return probe.returncode == 0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_a_full_disk_is_reported_and_the_devnet_stays_up_and_consistent(tmp_path) -> None:
    """The devnet runs on a small tmpfs of its own (a private mount namespace); the test fills
    it up from outside (through /proc/PID/root) and frees it again."""
    if not _tmpfs_works():
        pytest.skip("this machine does not allow private mount namespaces (unshare)")
    data_dir = tmp_path / "small-disk"
    data_dir.mkdir()
    ports = [_free_port() for _ in range(3)]
    script = (
        'mount -t tmpfs -o size=8m tmpfs "$0" || exit 97; '
        'exec "$@"'
    )  # fmt: skip
    command = [
        *jig._UNSHARE, "sh", "-c", script, str(data_dir),
        sys.executable, "-m", "devnet", "start", "--foreground", "--data-dir",
        str(data_dir), "--port", str(ports[0]), "--kmd-port", str(ports[1]),
        "--indexer-port", str(ports[2]), "--accounts", "1",
    ]  # fmt: skip
    log = (tmp_path / "devnet.log").open("wb")
    proc = subprocess.Popen(command, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)
    try:
        env = {"ALGOD_SERVER": "http://127.0.0.1", "ALGOD_PORT": str(ports[0]),
               "ALGOD_TOKEN": LOCALNET_TOKEN, "KMD_SERVER": "http://127.0.0.1",
               "KMD_PORT": str(ports[1]), "KMD_TOKEN": LOCALNET_TOKEN}  # fmt: skip
        algorand = network.algorand_client(env)
        deadline = time.time() + 90
        while True:
            assert proc.poll() is None, (tmp_path / "devnet.log").read_text()
            try:
                algorand.client.algod.status()
                break
            except Exception:
                assert time.time() < deadline, "the devnet did not start"
                time.sleep(0.2)
        dispenser = network.dispenser(algorand, env)
        bob = algorand.account.random().address
        pay(algorand, dispenser, bob, 1_000_000)
        round_before = algorand.client.algod.status()["last-round"]
        balance_before = algorand.account.get_information(dispenser.address).amount.micro_algo

        filler = Path(f"/proc/{proc.pid}/root") / str(data_dir).lstrip("/") / "filler"
        fd = os.open(filler, os.O_WRONLY | os.O_CREAT)
        for size in (1 << 16, 512, 1):
            try:
                while True:
                    os.write(fd, b"\0" * size)
            except OSError:
                pass
        os.close(fd)

        for _ in range(3):
            with pytest.raises(AlgodHTTPError) as refused:
                pay(algorand, dispenser, bob, 2_000_000)
            assert refused.value.code == 507
            assert "no space left on device" in str(refused.value)
        assert algorand.client.algod.status()["last-round"] == round_before
        assert algorand.account.get_information(bob).amount.micro_algo == 1_000_000
        assert (
            algorand.account.get_information(dispenser.address).amount.micro_algo == balance_before
        )

        filler.unlink()
        pay(algorand, dispenser, bob, 3_000_000)
        assert algorand.account.get_information(bob).amount.micro_algo == 4_000_000
        assert algorand.client.algod.status()["last-round"] == round_before + 1
        assert algorand.client.algod.block_info(round_before + 1)["block"]["txns"]
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        log.close()
    text = (tmp_path / "devnet.log").read_text()
    assert "Traceback" not in text and "panic" not in text, text

"""Operator mistakes around the devnet's processes: two starts on one data dir, a stale pid,
a deleted data dir, a stuck evaluator. The devnet never wedges, never kills a stranger's process,
and never leaves a lock or a process behind."""

from __future__ import annotations

import fcntl
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from algokit_utils import AlgoAmount, PaymentParams
from devnet_cli import PORTS, ROOT, cli, error_line, group_alive

from deploy import network
from devnet import Devnet, DevnetConfig, dirlock, jig, read_env_file
from fleet.chain import chain_session, scratch_dir

pytestmark = pytest.mark.devnet


def processes_using(data_dir: Path) -> list[int]:
    """Every process with a file open under the data dir, or with it in its command line."""
    needle = str(data_dir.resolve())
    found = []
    for proc in Path("/proc").glob("[0-9]*"):
        if int(proc.name) == os.getpid():
            continue
        try:
            if needle in proc.joinpath("cmdline").read_bytes().decode(errors="replace"):
                found.append(int(proc.name))
                continue
            for fd in proc.joinpath("fd").iterdir():
                if os.readlink(fd).startswith(needle):
                    found.append(int(proc.name))
                    break
        except OSError:
            continue
    return found


@pytest.fixture
def data_dir(request):
    path = scratch_dir("devnet-proc-faults-")

    def cleanup() -> None:
        cli("stop", "--data-dir", str(path))
        for pid in processes_using(path):  # a failing test leaves nothing running
            if dirlock.is_cli_devnet(pid):
                os.kill(pid, signal.SIGKILL)
        shutil.rmtree(path, ignore_errors=True)

    request.addfinalizer(cleanup)
    return path


@pytest.mark.slow
def test_two_starts_on_one_data_dir_one_runs_the_other_says_so(data_dir: Path) -> None:
    """Both used to hang for 120 s and survive their terminate, their evaluator holding the
    machine-wide lock for minutes; a later start hung too."""
    command = [sys.executable, "-m", "devnet", "start", "--data-dir", str(data_dir)]
    starts = [
        subprocess.Popen(
            command + PORTS, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        for _ in range(2)
    ]
    began = time.time()
    results = [p.communicate(timeout=150) for p in starts]
    codes = sorted(p.returncode for p in starts)
    assert codes == [0, 1], results
    loser = next(err for p, (_, err) in zip(starts, results, strict=True) if p.returncode)
    # the loser meets the winner's lock or its pid file, depending on how far the winner got
    said = ("already starting or running", "a devnet is already starting")
    assert any(words in loser for words in said) and "Traceback" not in loser, loser
    assert time.time() - began < 90
    env = read_env_file(data_dir / "devnet.env")
    algorand = network.algorand_client(env)
    assert network.last_round(algorand) >= 1
    again = cli("start", "--data-dir", str(data_dir), *PORTS, timeout=30)
    assert "already running" in error_line(again)
    assert cli("stop", "--data-dir", str(data_dir)).returncode == 0
    assert processes_using(data_dir) == []  # no devnet, no evaluator (it holds DIR/*.lock)
    single = cli("start", "--data-dir", str(data_dir), *PORTS, timeout=90)
    assert single.returncode == 0, single.stderr
    assert cli("stop", "--data-dir", str(data_dir)).returncode == 0


def _waits_for_flock(pid: int) -> bool:
    """Whether the process waits for a flock (a "->" line of /proc/locks names it)."""
    for line in Path("/proc/locks").read_text().splitlines():
        fields = line.split()
        if "->" in fields:
            at = fields.index("->")
            if fields[at + 1 : at + 2] == ["FLOCK"] and fields[at + 4 : at + 5] == [str(pid)]:
                return True
    return False


def test_sigterm_while_starting_ends_the_start_and_leaves_a_usable_data_dir(data_dir) -> None:
    """A start used to ignore SIGTERM while it waited in flock, and a later start hung.

    The test holds the data dir's evaluator lock, as an evaluator left by a killed devnet
    would, so the start is surely waiting in flock when the signal comes (a sleep guessed it,
    and lost on a quiet machine that opened the ledger in under 0.3 s)."""
    command = [sys.executable, "-m", "devnet", "start", "--foreground"]
    data_dir.mkdir(parents=True, exist_ok=True)
    held = os.open(data_dir / jig.EVAL_LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
    fcntl.flock(held, fcntl.LOCK_EX)
    proc = subprocess.Popen(
        [*command, "--data-dir", str(data_dir), *PORTS],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        assert "creating or opening the ledger" in proc.stdout.readline()
        waiting = time.time() + 20
        while not _waits_for_flock(proc.pid) and time.time() < waiting:
            time.sleep(0.05)
        assert _waits_for_flock(proc.pid), "the start never reached the evaluator lock"
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        os.close(held)
    assert proc.returncode == 130 and "stopped before it was ready" in out, out
    assert processes_using(data_dir) == []
    started = cli("start", "--data-dir", str(data_dir), *PORTS, timeout=90)
    assert started.returncode == 0, started.stderr
    env = read_env_file(data_dir / "devnet.env")
    algorand = network.algorand_client(env)
    dispenser = network.dispenser(algorand, env)
    assert algorand.account.get_information(dispenser.address).amount.algo == 10**10


def test_stop_and_status_ignore_a_stale_pid_that_names_a_stranger(data_dir: Path) -> None:
    stranger = subprocess.Popen(["sleep", "300"])
    try:
        for name in ("devnet.pid", "devnet.lock"):
            (data_dir / name).write_text(f"{stranger.pid}\n")
        stopped = cli("stop", "--data-dir", str(data_dir))
        assert stopped.returncode == 0 and "no devnet running" in stopped.stdout
        assert cli("status", "--data-dir", str(data_dir)).returncode == 3
        time.sleep(0.2)
        assert stranger.poll() is None, "devnet stop killed an unrelated process"
    finally:
        stranger.kill()
        stranger.wait()


@pytest.mark.slow
def test_a_devnet_whose_data_dir_was_deleted_can_still_be_stopped(data_dir: Path) -> None:
    assert cli("start", "--data-dir", str(data_dir), *PORTS).returncode == 0
    (pid,) = dirlock.holders(data_dir)
    shutil.rmtree(data_dir)
    status = cli("status", "--data-dir", str(data_dir))
    assert "stop it with" in error_line(status)
    stopped = cli("stop", "--data-dir", str(data_dir))
    assert stopped.returncode == 0, stopped.stderr
    assert f"devnet stopped (pid {pid})" in stopped.stdout
    assert not Path(f"/proc/{pid}").exists() or dirlock.cmdline(pid) == []


def test_stop_refuses_to_signal_a_devnet_inside_another_program(data_dir: Path) -> None:
    """An in-process devnet (a test run, a notebook) is this data dir's devnet, but stopping it
    means killing its host program: refused, with who it is."""
    config = DevnetConfig(data_dir=data_dir, algod_port=0, kmd_port=0, indexer_port=0, accounts=0)
    with Devnet(config) as net:
        line = error_line(cli("stop", "--data-dir", str(data_dir)))
        assert "inside another program" in line and str(os.getpid()) in line
        started = cli("start", "--data-dir", str(data_dir), *PORTS, timeout=30)
        assert "already running" in error_line(started)
        assert network.last_round(network.algorand_client(net.env())) >= 1


@pytest.mark.parametrize("isolation", ["mount namespaces", "exclusive symlink lock"])
def test_a_stuck_evaluator_is_stopped_and_no_other_devnet_waits_on_it(
    isolation: str, monkeypatch
) -> None:
    """Another process holds the ledger's database (what two devnets on one ledger did): the
    evaluator waits forever. Its time limit stops it, its lock is freed, the devnet answers
    with what happened and carries on; a second devnet on the machine is not held up for
    longer than that limit."""
    if isolation == "mount namespaces" and not jig.namespaces_work():
        pytest.skip("this machine does not allow private mount namespaces (unshare)")
    monkeypatch.setattr(jig, "_namespaces", isolation == "mount namespaces")
    # A binary that waits forever on opening the ledger: a spare evaluator would have opened it
    # before the database was taken.
    monkeypatch.setenv("DEVNET_NO_SPARE", "1")
    groups: list[int] = []
    monkeypatch.setattr(jig, "run_hooks", [groups.append])
    data_dir = scratch_dir("devnet-stuck-")
    limit = 4.0
    config = DevnetConfig(
        data_dir=data_dir, algod_port=0, kmd_port=0, indexer_port=0, accounts=0,
        eval_timeout_s=limit,
    )  # fmt: skip
    try:
        with Devnet(config) as net, chain_session(env={}) as other:
            algorand = network.algorand_client(net.env())
            dispenser = network.dispenser(algorand, net.env())
            bob = algorand.account.random().address
            holder = sqlite3.connect(data_dir / "ledger" / jig.TRACKER_DB, isolation_level=None)
            holder.execute("BEGIN EXCLUSIVE")
            answers: list[tuple[int, str]] = []

            def pay() -> None:
                try:
                    algorand.send.payment(
                        PaymentParams(
                            sender=dispenser.address, receiver=bob, amount=AlgoAmount(micro_algo=5)
                        )
                    )
                    answers.append((200, "paid"))
                except Exception as exc:
                    answers.append((0, str(exc)))

            began = time.time()
            thread = threading.Thread(target=pay)
            thread.start()
            time.sleep(0.5)
            other_began = time.time()
            other.new_account(1)  # the other devnet is not wedged behind the stuck one
            other_took = time.time() - other_began
            thread.join(timeout=limit + 30)
            took = time.time() - began
            holder.execute("ROLLBACK")
            holder.close()
            assert not thread.is_alive(), "the devnet never answered"
            assert took < limit + 15
            assert other_took < limit + 15
            (_, text) = answers[0]
            assert "did not finish within 4 s" in text, text
            assert all(not group_alive(g) for g in groups), "an evaluator was left running"
            algorand.send.payment(  # the devnet carries on
                PaymentParams(
                    sender=dispenser.address, receiver=bob, amount=AlgoAmount(micro_algo=100_000)
                )
            )
            assert algorand.account.get_information(bob).amount.micro_algo == 100_000
    finally:
        shutil.rmtree(data_dir, ignore_errors=True)
    assert all(not group_alive(g) for g in groups)

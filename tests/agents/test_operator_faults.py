"""Operator mistakes around the agents (issue 15): an unfunded robot, a robot whose own folder is
in the way, an order the account cannot pay, an app id that is no market, a damaged state file.
Each is one sentence that says what is wrong and what to do, never an exception's name; a robot
keeps retrying on a back-off and tells a chain outage from a local error."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest
from algokit_utils import AlgoAmount, AppCreateParams, PaymentParams
from algosdk import account as sdk_account
from algosdk import mnemonic
from cli_runs import one_error_line
from cli_runs import run_module as run
from market_harness import network_env, seven_cells, wait_until

from fleet.folder import RobotSpecEntry, SiteSpec, prepare
from fleet.processes import robot_process
from market.client import Market

pytestmark = [pytest.mark.devnet, pytest.mark.timeout(240)]

ROOT = Path(__file__).resolve().parents[2]
EXCEPTION_NAMES = re.compile(r"\b[A-Z][a-z]+(Error|Exception)\b")


def sentence(proc: subprocess.CompletedProcess) -> str:
    """The one error line of a failed command, checked to be a sentence for a person."""
    line = one_error_line(proc)
    assert not EXCEPTION_NAMES.search(line), line
    return line


def fresh_key(path: Path) -> str:
    """A new account's key file (the account holds nothing); returns its address."""
    private_key, address = sdk_account.generate_account()
    path.write_text(mnemonic.from_private_key(private_key) + "\n")
    return address


@pytest.fixture
def folder(chain, market, tmp_path):
    robots = (RobotSpecEntry("west", "West Robotics", (-11.0, 0.0, 0.0)),)
    return prepare(
        tmp_path / "market", chain.algorand, market.app_id,
        SiteSpec(cells=seven_cells(market), seed=5), robots, ("so-1",), poll_s=0.1,
    )  # fmt: skip


def config_with(path: Path, old: str, new: str) -> Path:
    text = path.read_text()
    assert old in text
    out = path.with_name(f"edited-{path.name}")
    out.write_text(text.replace(old, new))
    return out


def test_a_robot_that_cannot_register_says_why_and_retries(chain, folder) -> None:
    """Used to log "chain unreachable (... status.tmp)" forever."""
    robot = folder.robot("west")
    key = folder.root / "keys" / "west.mnemonic"
    address = fresh_key(key)  # the robot's account is now an empty one
    proc = robot_process(folder, "west", network_env(chain)).start()
    try:
        wait_until(lambda: proc.log_path.read_text().count("registration failed") >= 2, 60,
                   "two failed registrations")  # fmt: skip
        log = proc.log_path.read_text()
        failed = [line for line in log.splitlines() if "registration failed" in line]
        assert f"account {address} has 0.000000 ALGO to spend" in failed[0]
        assert "needs" in failed[0] and "fund it with at least" in failed[0]
        waits = [int(w) for w in re.findall(r"retrying in (\d+) s", log)]
        assert waits[:2] == sorted(waits[:2]) and waits[1] > waits[0], waits
        assert "chain unreachable" not in log and "Traceback" not in log
        chain.algorand.send.payment(
            PaymentParams(
                sender=chain.dispenser.address, receiver=address, amount=AlgoAmount(algo=5)
            )
        )
        wait_until(lambda: "registered as a provider" in proc.log_path.read_text(), 90,
                   "the robot to register once funded")  # fmt: skip
        market = Market(chain.algorand, folder.app_id)
        assert market.provider(address) is not None
    finally:
        proc.stop()
    assert robot.config_path.exists()


def test_a_robot_tells_a_local_error_from_a_chain_outage(chain, folder) -> None:
    """Something in the way of the robot's status file is the operator's to fix, not the
    network's: said as such, retried, and forgotten once it is cleared."""
    blocker = folder.root / "state" / "west" / "status.json"
    blocker.mkdir(parents=True)
    (blocker / "keep").write_text("a folder where the robot writes its status")
    proc = robot_process(folder, "west", network_env(chain)).start()
    try:
        wait_until(lambda: "local error" in proc.log_path.read_text(), 60, "the local error")
        log = proc.log_path.read_text()
        line = next(line for line in log.splitlines() if "local error" in line)
        assert "not the chain" in line and "status" in line
        assert "chain unreachable" not in log
        (blocker / "keep").unlink()
        blocker.rmdir()
        wait_until(lambda: "local error cleared" in proc.log_path.read_text(), 60,
                   "the robot to carry on")  # fmt: skip
        assert (folder.root / "state" / "west" / "status.json").is_file()
        assert "Traceback" not in proc.log_path.read_text()
    finally:
        proc.stop()


def test_the_orderer_refuses_an_order_it_cannot_pay(chain, market, folder) -> None:
    """Used to exit 0 with "order 1 placed", then fail create_job on every step."""
    env = network_env(chain)
    so = folder.orderer("so-1")
    cells = ",".join(str(c) for c in seven_cells(market)[:3])
    jobs_before = market.job_count()

    rich = run(env, "agents.orderer", "order", "--config", str(so.config_path), "--cells",
               cells, "--max-price", str(10**12), "--no-wait")  # fmt: skip
    line = sentence(rich)
    assert "cannot pay for this order" in line and "short" in line
    assert "3 job(s)" in line

    broke_key = folder.root / "keys" / "broke.mnemonic"
    fresh_key(broke_key)
    broke = config_with(so.config_path, "so-1.mnemonic", "broke.mnemonic")
    line = sentence(
        run(env, "agents.orderer", "order", "--config", str(broke), "--cells", cells, "--no-wait")
    )
    assert "has 0.000000 ALGO to spend" in line and "short" in line

    assert market.job_count() == jobs_before
    status = run(env, "agents.orderer", "status", "--config", str(so.config_path))
    assert status.returncode == 0 and "no orders yet" in status.stdout

    fits = run(env, "agents.orderer", "order", "--config", str(so.config_path), "--cells",
               cells.split(",")[0], "--max-price", "1", "--no-wait")  # fmt: skip
    assert fits.returncode == 0, fits.stderr
    assert "order 1 placed" in fits.stdout


def test_an_app_id_that_is_no_market_is_one_sentence(chain, folder) -> None:
    env = network_env(chain)
    other = chain.algorand.send.app_create(
        AppCreateParams(
            sender=chain.dispenser.address,
            approval_program="#pragma version 10\nint 1\n",
            clear_state_program="#pragma version 10\nint 1\n",
        )
    ).app_id
    robot = folder.robot("west").config_path
    so = folder.orderer("so-1").config_path
    for app_id, words in (
        (other, "is not a mapping market"),
        (2**64 - 1, "does not exist on this network"),
        (2**64, "must be <="),
    ):
        line = f"app_id = {folder.app_id}"
        for args in (("agents.robot", "check"), ("agents.orderer", "status")):
            cfg = config_with(robot if args[0] == "agents.robot" else so, line,
                              f"app_id = {app_id}")  # fmt: skip
            message = sentence(run(env, *args, "--config", str(cfg)))
            assert words in message, message
            assert "app_id" in message


@pytest.mark.parametrize(
    "content",
    [b"\xff\xfe\x00not text", b"[1, 2, 3]", b'{"jobs": 5}', b'{"robot": "west", "colour": 1}'],
)
def test_a_damaged_state_file_is_one_sentence(chain, folder, content: bytes) -> None:
    env = network_env(chain)
    for agent, name in (("agents.robot", "west"), ("agents.orderer", "so-1")):
        state = folder.root / "state" / name / "state.json"
        state.parent.mkdir(parents=True, exist_ok=True)
        state.write_bytes(content)
        participant = folder.robot(name) if agent == "agents.robot" else folder.orderer(name)
        message = sentence(run(env, agent, "status", "--config", str(participant.config_path)))
        assert f"state/{name}/state.json" in message and "move it aside" in message

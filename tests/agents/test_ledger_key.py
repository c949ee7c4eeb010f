"""An agent's ledger belongs to one chain and one market: never reused on another (offline)."""

from __future__ import annotations

from pathlib import Path

import pytest

from agents.ledger_key import LedgerKey, LedgerMismatch, bind_ledger
from agents.orderer.state import OrdererState
from agents.robot.state import RobotState, StateStore

HERE = LedgerKey(genesis_hash="GH=", genesis_digest="d1" * 32, app_id=1001)


def test_a_new_ledger_is_stamped_silently(tmp_path: Path) -> None:
    state = OrdererState(address="A", app_id=1001)
    assert bind_ledger(state, HERE, tmp_path / "s.json", existed=False) is None
    assert (state.genesis_hash, state.genesis_digest, state.app_id) == ("GH=", "d1" * 32, 1001)


def test_an_unkeyed_old_ledger_adopts_this_chain_once_and_says_so(tmp_path: Path) -> None:
    store = StateStore(tmp_path / "state.json")
    old = RobotState(robot="r1", address="A", app_id=1001)
    store.save(old)
    raw = (tmp_path / "state.json").read_text()
    for name in ("genesis_hash", "genesis_digest"):  # what a ledger of the older version holds
        raw = raw.replace(f'"{name}": "",\n', "")
    (tmp_path / "state.json").write_text(raw)
    state = store.load("r1", "A", 1001)
    line = bind_ledger(state, HERE, store.path, existed=True)
    assert line is not None and "adopting" in line and "app 1001" in line
    store.save(state)
    again = store.load("r1", "A", 1001)
    assert bind_ledger(again, HERE, store.path, existed=True) is None  # once only


@pytest.mark.parametrize(
    "elsewhere",
    [
        LedgerKey(genesis_hash="GH=", genesis_digest="d2" * 32, app_id=1001),  # a fresh devnet
        LedgerKey(genesis_hash="OTHER=", genesis_digest="d1" * 32, app_id=1001),  # TestNet, say
        LedgerKey(genesis_hash="GH=", genesis_digest="d1" * 32, app_id=1002),  # another market
    ],
)
def test_a_ledger_of_another_chain_or_market_is_refused_naming_the_file(
    tmp_path: Path, elsewhere: LedgerKey
) -> None:
    path = tmp_path / "state" / "so-1" / "state.json"
    state = OrdererState(address="A", app_id=1001, genesis_hash="GH=", genesis_digest="d1" * 32)
    with pytest.raises(LedgerMismatch) as caught:
        bind_ledger(state, elsewhere, path, existed=True)
    message = str(caught.value)
    assert str(path) in message and "move that file aside" in message
    assert "\n" not in message
    assert state.genesis_digest == "d1" * 32 and state.app_id == 1001  # left as it was


def test_an_unkeyed_ledger_of_another_app_is_refused(tmp_path: Path) -> None:
    state = RobotState(robot="r1", address="A", app_id=1001)
    with pytest.raises(LedgerMismatch, match="market app 1001"):
        bind_ledger(state, LedgerKey("GH=", "", 1005), tmp_path / "s.json", existed=True)

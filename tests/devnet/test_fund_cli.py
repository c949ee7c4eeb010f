"""`devnet fund ADDRESS ALGO` refuses a bad address, a bad amount or a devnet that is not running
with one error line (paying works: tests/agents/test_byhand_cli.py funds the demo's accounts)."""

from __future__ import annotations

from pathlib import Path

import pytest
from devnet_cli import cli, error_line

from devnet import genesis
from devnet.fund import FundError, parse_algo

ADDRESS = genesis.dev_key(0).address


@pytest.mark.parametrize(
    ("text", "microalgos"), [("20", 20_000_000), ("0.5", 500_000), ("0.000001", 1)]
)
def test_amounts_are_algo(text: str, microalgos: int) -> None:
    assert parse_algo(text) == microalgos


@pytest.mark.parametrize(
    ("text", "words"),
    [("0", "more than 0"), ("-3", "more than 0"), ("1e-7", "at most 6 decimals"),
     ("nan", "more than 0"), ("ten", "must be a number"), ("2e9", "at most 1,000,000,000")],
)  # fmt: skip
def test_bad_amounts_are_named(text: str, words: str) -> None:
    with pytest.raises(FundError, match=words):
        parse_algo(text)


def test_fund_refuses_with_one_line(tmp_path: Path) -> None:
    broken = ADDRESS[:-1] + ("B" if ADDRESS.endswith("A") else "A")  # its checksum fails
    line = error_line(cli("fund", broken, "5", "--data-dir", str(tmp_path)))
    assert "is not an Algorand address" in line
    line = error_line(cli("fund", ADDRESS, "0.0000001", "--data-dir", str(tmp_path)))
    assert "at most 6 decimals" in line
    line = error_line(cli("fund", ADDRESS, "5", "--data-dir", str(tmp_path)))
    assert f"no devnet running from {tmp_path}" in line and "devnet start" in line

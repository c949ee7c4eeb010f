"""Bad configuration and bad command-line input: one clear line, a non-zero exit, no traceback,
and a mnemonic never echoed back."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from cli_runs import one_error_line

ROOT = Path(__file__).resolve().parents[2]
GOOD_PHRASE = (
    "abandon abandon abandon abandon abandon abandon abandon abandon abandon abandon abandon "
    "abandon abandon abandon abandon abandon abandon abandon abandon abandon abandon abandon "
    "abandon abandon invest"
)


def run(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    base = {"PATH": "/usr/bin:/bin", "HOME": str(ROOT), "ALGOD_SERVER": "http://127.0.0.1",
            "ALGOD_PORT": "9", "ALGOD_TOKEN": "x"}  # fmt: skip
    return subprocess.run(
        [sys.executable, "-m", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env=base | (env or {}),
        timeout=60,
    )


@pytest.fixture()
def site(tmp_path: Path) -> Path:
    path = tmp_path / "site.toml"
    path.write_text(
        'name = "t"\nseed = 1\n[hexagons]\nlayout = "grid"\nbody = "moon"\nedge_m = 4.0\n'
        'near = [10.0, 20.0]\n[[robots]]\nname = "r1"\nstart = [-11.0, 0.0, 0.0]\n'
    )
    return path


def robot_config(tmp_path: Path, site: Path, extra: str = "", account: str | None = None) -> Path:
    key = tmp_path / "r1.mnemonic"
    key.write_text(GOOD_PHRASE)
    account = account if account is not None else f'mnemonic_file = "{key.name}"'
    path = tmp_path / "r1.toml"
    path.write_text(
        f'name = "r1"\ncompany = "Acme"\nsite = "{site.name}"\n{extra}\n[account]\n{account}\n'
        "[market]\napp_id = 1001\n"
    )
    return path


def test_missing_config_file(tmp_path: Path) -> None:
    line = one_error_line(run("agents.robot", "run", "--config", str(tmp_path / "nope.toml")))
    assert line.startswith("error: config file") and "does not exist" in line


def test_config_that_is_not_toml(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("name = [unclosed\n")
    line = one_error_line(run("agents.robot", "check", "--config", str(bad)))
    assert "not valid TOML" in line


def test_unknown_key_and_bad_values_are_named(tmp_path: Path, site: Path) -> None:
    cfg = robot_config(tmp_path, site, extra='colour = "red"')
    assert "unknown key 'colour'" in one_error_line(
        run("agents.robot", "check", "--config", str(cfg))
    )
    cfg = robot_config(tmp_path, site, extra='[mapping]\nmode = "spiral"')
    assert "'mode' must be one of" in one_error_line(
        run("agents.robot", "check", "--config", str(cfg))
    )
    cfg = robot_config(tmp_path, site, extra="[mapping]\nhold_rounds = -2")
    assert "hold_rounds" in one_error_line(run("agents.robot", "check", "--config", str(cfg)))
    cfg = robot_config(tmp_path, site, extra="[cost]\nspeed_m_per_s = -1")
    assert "speed_m_per_s" in one_error_line(run("agents.robot", "check", "--config", str(cfg)))


def test_a_bad_mnemonic_is_refused_without_being_echoed(tmp_path: Path, site: Path) -> None:
    key = tmp_path / "bad.mnemonic"
    secret_words = "zebra " * 24 + "zoo"
    key.write_text(secret_words)
    cfg = robot_config(tmp_path, site, account=f'mnemonic_file = "{key.name}"')
    proc = run("agents.robot", "check", "--config", str(cfg))
    line = one_error_line(proc)
    assert "does not hold a valid 25-word mnemonic" in line
    assert "zebra" not in proc.stderr + proc.stdout


def test_missing_mnemonic_variable(tmp_path: Path, site: Path) -> None:
    cfg = robot_config(tmp_path, site, account='mnemonic_env = "NO_SUCH_VARIABLE_HERE"')
    assert "NO_SUCH_VARIABLE_HERE is not set" in one_error_line(
        run("agents.robot", "check", "--config", str(cfg))
    )


def test_robot_not_in_the_site(tmp_path: Path, site: Path) -> None:
    cfg = robot_config(tmp_path, site)
    cfg.write_text(cfg.read_text().replace('name = "r1"', 'name = "r9"'))
    assert "no robot named 'r9'" in one_error_line(
        run("agents.robot", "check", "--config", str(cfg))
    )


def test_unreachable_network_is_one_line(tmp_path: Path, site: Path) -> None:
    cfg = robot_config(tmp_path, site)
    line = one_error_line(run("agents.robot", "check", "--config", str(cfg)))
    assert line == "error: cannot reach the Algorand node at http://127.0.0.1:9: Connection refused"


@pytest.mark.parametrize(
    "args, words",
    [
        (["quote", "--cells", "12,abc"], "cell ids are integers"),
        (["quote", "--seven", "100,20"], "out of range"),
        (["order", "--cells", "1", "--radius-m", "-3"], "--radius-m must be >= 0"),
        (["quote"], "one of the arguments"),
    ],
)
def test_orderer_refuses_bad_arguments(tmp_path: Path, args: list[str], words: str) -> None:
    cfg = tmp_path / "so.toml"
    cfg.write_text('name = "so"\n[account]\nmnemonic_env = "X"\n')
    proc = run("agents.orderer", *args, "--config", str(cfg))
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert words in proc.stderr


def test_orderer_config_errors_are_named(tmp_path: Path) -> None:
    cfg = tmp_path / "so.toml"
    cfg.write_text('name = "so"\n[order]\nmode = "dutch"\n[account]\nmnemonic_env = "X"\n')
    line = one_error_line(run("agents.orderer", "status", "--config", str(cfg)))
    assert "'mode' must be one of sequential, parallel" in line


def test_bad_minimum_scores_are_one_named_config_error(tmp_path: Path, site: Path) -> None:
    """In process: a ConfigError is what the CLIs print as their one line (tests above)."""
    from agents.errors import ConfigError
    from agents.orderer.config import load_orderer_config
    from agents.robot.config import load_robot_config

    cfg = robot_config(tmp_path, site, extra="[bidding]\nmin_orderer_score = 1.5")
    with pytest.raises(ConfigError, match=r"\[bidding\]: 'min_orderer_score' is a score from 0"):
        load_robot_config(cfg)
    cfg = tmp_path / "so.toml"
    cfg.write_text('name = "so"\n[order]\nmin_seller_score = 2\n[account]\nmnemonic_env = "X"\n')
    with pytest.raises(ConfigError, match="'min_seller_score' is a score from 0 to 1, got 2"):
        load_orderer_config(cfg)

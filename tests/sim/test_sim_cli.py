"""python -m sim.run: writes every file, and fails with one clear line on bad input."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

from small_run import sim_run, small_scenario, write_small


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(sim_run(*args), capture_output=True, text=True, timeout=120)


def test_cli_maps_a_scenario_and_writes_everything(tmp_path: Path) -> None:
    scenario = write_small(tmp_path, "cli test")
    out = tmp_path / "out"
    done = _run("--scenario", str(scenario), "--out", str(out), "--mode", "frontier")
    assert done.returncode == 0, done.stderr
    for name in ("map.pgm", "map.yaml", "preview.png", "metrics.json", "bag/bag.mcap"):
        assert (out / "a" / name).is_file()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["mode"] == "frontier" and summary["totals"]["hexagons"] == 1
    assert summary["jobs"][0]["coverage_permille"] >= 950
    assert (out / "overview.png").is_file()
    assert "cli test" in done.stderr  # progress went to stderr
    again = _run(
        "--scenario",
        str(out / "scenario.json"),
        "--out",
        str(tmp_path / "again"),
        "--quiet",
        "--mode",
        "frontier",
    )
    assert again.returncode == 0 and again.stderr == ""
    m1 = json.loads((out / "a" / "metrics.json").read_text())
    m2 = json.loads((tmp_path / "again" / "a" / "metrics.json").read_text())
    m1.pop("wall_time_s"), m2.pop("wall_time_s")
    assert m1 == m2  # the written scenario reproduces the run


def test_cli_errors_are_one_line(tmp_path: Path) -> None:
    missing = _run("--scenario", str(tmp_path / "none.toml"), "--out", str(tmp_path / "o"))
    assert missing.returncode == 2
    assert missing.stderr.strip().count("\n") == 0 and "not found" in missing.stderr
    bad = tmp_path / "bad.toml"
    bad.write_text(small_scenario("cli test").replace("start = [-2.0, 0.0, 0.0]", 'start = "west"'))
    wrong = _run("--scenario", str(bad), "--out", str(tmp_path / "o"))
    assert wrong.returncode == 2
    assert (
        wrong.stderr.startswith("error:")
        and "start" in wrong.stderr
        and "Traceback" not in wrong.stderr
    )
    neg = _run("--out", str(tmp_path / "o"), "--resolution", "-1")
    assert neg.returncode == 2 and "resolution_m" in neg.stderr

"""The commands: a --quick run end to end with the records it must give, and bad input as one
error line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from experiments import paper, sweep
from experiments.analysis import read_rows
from experiments.cli import CSV_FIELDS, run_cli

ROOT = Path(__file__).resolve().parents[2]
# The records `python -m experiments.paper --quick` gave when they were last checked by hand;
# after a change that is meant to change results, regenerate with
#   python -m experiments.paper --quick --out out/quick && cp out/quick/runs.csv <this file>
# and say in the commit which figures moved and why.
PINNED_QUICK_RUNS = Path(__file__).parent / "pinned" / "paper_quick_runs.csv"
WALL_CLOCK = {"decide_wall_s", "sim_wall_s"}  # the only columns that differ between runs
# The two tests that read the quick run share one xdist worker, so the run (35 s on both cores)
# is made once per `make test`, not once per worker.
ON_THE_QUICK_RUNS_WORKER = pytest.mark.xdist_group("paper_quick_run")


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    out = tmp_path_factory.mktemp("quick") / "paper"
    done = subprocess.run(
        [sys.executable, "-m", "experiments.paper", "--quick", "--out", str(out), "--workers", "2"],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    return out, done


@pytest.mark.slow
@ON_THE_QUICK_RUNS_WORKER
def test_paper_quick_runs_end_to_end(quick_run):
    out, done = quick_run
    assert done.returncode == 0, done.stderr[-2000:]
    assert "improvement over random" in done.stdout
    assert "[drive" in done.stderr  # progress
    for name in ("runs.csv", "allocations.jsonl", "summary.json", "table.md"):
        assert (out / name).stat().st_size > 0, name
    for name in ("fig4.png", "ratio_to_optimum.png", "cost_ratio.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    summary = json.loads((out / "summary.json").read_text())
    rows = read_rows(out / "runs.csv")
    assert set(rows[0]) == set(CSV_FIELDS)
    assert {r["k"] for r in rows} == {1, 2, 3}
    assert {r["method"] for r in rows} == set(summary["setup"]["methods"])
    for key in (
        "improvement_vs_random_pct",
        "auction_to_optimal_ratio",
        "contracted_to_real_cost_ratio",
    ):
        assert isinstance(summary[key], float), key
    assert summary["auction_to_optimal_ratio"] >= 1.0
    assert 1.5 < summary["contracted_to_real_cost_ratio"] < 3.5
    assert summary["setup"]["runtime_s"] > 0
    assert "| k | draws |" in (out / "table.md").read_text()


@pytest.mark.slow
@ON_THE_QUICK_RUNS_WORKER
def test_paper_quick_run_gives_the_pinned_records(quick_run):
    """Seeded: every allocation, distance, time, price and ratio of the short run is the pinned
    one (a change to pricing, planning, the award rule or the simulation shows up here)."""
    out, done = quick_run
    assert done.returncode == 0, done.stderr[-2000:]
    got, pinned = read_rows(out / "runs.csv"), read_rows(PINNED_QUICK_RUNS)
    assert len(got) == len(pinned)
    for new, old in zip(got, pinned, strict=True):
        assert set(new) == set(old)
        where = f"{old['method']} k={old['k']} draw={old['draw']}"
        for column in set(old) - WALL_CLOCK:
            a, b = new[column], old[column]
            if isinstance(b, float) and isinstance(a, float | int):
                assert a == pytest.approx(b, rel=1e-9, abs=1e-6, nan_ok=True), (where, column)
            else:
                assert a == b, (where, column)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--k", "0"], "k must be between 1 and 7"),
        (["--k", "1-9"], "k must be between 1 and 7"),
        (["--k", "two"], "expected numbers like"),
        (["--draws", "0"], "must be at least 1"),
        (["--methods", "random,best"], "unknown method 'best'"),
        (["--scenario", "nope.toml"], "scenario file not found"),
        (["--bogus"], "unrecognized arguments"),
    ],
)
def test_paper_bad_input_is_one_error_line(tmp_path, capsys, argv, message):
    code = _run(paper.main, [*argv, "--out", str(tmp_path), "--quiet"])
    err = capsys.readouterr().err
    assert code != 0
    assert err.count("\n") == 1 and err.startswith("error: ") and message in err, err
    assert not any(tmp_path.iterdir())  # nothing written


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--only", "planets"], "unknown sweep 'planets'"),
        (["--workers", "-1"], "must be at least 1"),
    ],
)
def test_sweep_bad_input_is_one_error_line(tmp_path, capsys, argv, message):
    code = _run(sweep.main, [*argv, "--out", str(tmp_path), "--quiet"])
    err = capsys.readouterr().err
    assert code != 0 and err.count("\n") == 1 and message in err, err


def test_no_traceback_from_the_real_command(tmp_path):
    done = subprocess.run(
        [sys.executable, "-m", "experiments.paper", "--k", "8", "--out", str(tmp_path)],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        "error: k must be between 1 and 7 (the set T), got 8"
    ], done.stderr


def _run(main, argv) -> int:
    try:
        return run_cli(main, argv)
    except SystemExit as exc:  # argparse errors exit from inside parse_args
        return int(exc.code)

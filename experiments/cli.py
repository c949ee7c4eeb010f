"""What the experiment commands share: argument parsing that fails in one line, writing the
records, and turning every expected failure into `error: ...` and a non-zero exit."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

from experiments.allocation import ExperimentError
from experiments.analysis import jsonable, read_rows, write_rows
from experiments.executors import EXECUTORS, ExecutorChoice, ExecutorError
from experiments.methods import FULLSTACK_METHODS
from experiments.protocol import LABEL_FIELDS, TrialResults, default_workers
from experiments.runner import RECORD_FIELDS
from sim.scenario import ScenarioError

CSV_FIELDS = (*LABEL_FIELDS, *RECORD_FIELDS)


class Parser(argparse.ArgumentParser):
    """argparse, but a bad argument is one line on stderr (no usage dump) and exit code 2."""

    def error(self, message: str) -> NoReturn:
        print(f"error: {message} (see --help)", file=sys.stderr)
        raise SystemExit(2)


def positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1: {v}")
    return v


def int_list(text: str) -> list[int]:
    """'1,3,5' or '1-7' or '1-3,7' -> [1, 3, 5] ..."""
    out: list[int] = []
    try:
        for part in text.split(","):
            if "-" in part.strip()[1:]:
                a, b = part.split("-", 1)
                lo, hi = int(a), int(b)
                if hi < lo:
                    raise ValueError
                out.extend(range(lo, hi + 1))
            else:
                out.append(int(part))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected numbers like 1,3,5 or 1-7, got {text!r}"
        ) from None
    return out


def name_list(text: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise argparse.ArgumentTypeError("expected a comma-separated list of names")
    return names


def add_executor_options(p: Parser) -> None:
    """--workers, --executor and --scheduler: where the trials run."""
    p.add_argument(
        "--workers",
        type=positive_int,
        default=default_workers(),
        help="local processes (default: the CPU count, at most 8); with --executor dask and "
        "no --scheduler, the processes of the local Dask cluster",
    )
    p.add_argument(
        "--executor",
        choices=EXECUTORS,
        default="local",
        help="local (default): processes on this machine; dask: tasks on the Dask cluster "
        "--scheduler names or, without --scheduler, on a local Dask cluster of --workers "
        "processes started for this run",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="with --executor dask: the address of a running scheduler, e.g. "
        "tcp://10.0.0.5:8786 (its workers, of the same checkout, do the work; --workers is "
        "then unused)",
    )


def executor_choice(args: argparse.Namespace, methods: Sequence[str]) -> ExecutorChoice:
    """The executor the options name. The full-stack methods run one devnet and the robots'
    processes from this process: they refuse a Dask cluster and other local processes before
    any work (`FullStackAuction` refuses them too, from inside a worker)."""
    on_chain = [m for m in methods if m in FULLSTACK_METHODS]
    if on_chain and args.executor == "dask":
        raise ValueError(
            f"{on_chain[0]} runs the market on one devnet from this process: it cannot run "
            "with --executor dask (use --executor local --workers 1)"
        )
    if on_chain and args.workers > 1:
        raise ExperimentError(
            f"{on_chain[0]} runs one devnet for the whole experiment: use --workers 1"
        )
    return ExecutorChoice(args.executor, args.workers, args.scheduler)


def write_results(out: Path, results: TrialResults) -> list[dict[str, Any]]:
    """runs.csv (every run) and allocations.jsonl (every allocation, bids and awards)."""
    out.mkdir(parents=True, exist_ok=True)
    rows = results.rows()
    write_rows(out / "runs.csv", rows, CSV_FIELDS)
    with open(out / "allocations.jsonl", "w") as fh:
        for entry in results.allocation_log():
            fh.write(json.dumps(jsonable(entry), sort_keys=True) + "\n")
    return rows


def write_json(path: Path, data: Any) -> None:
    path.write_text(json.dumps(jsonable(data), indent=2, sort_keys=False) + "\n")


def add_report_options(p: Parser) -> None:
    """--quiet and --report-only, shared by the commands that keep their runs in runs.csv."""
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument(
        "--report-only",
        action="store_true",
        help="rewrite summary, table and plots from <out>/runs.csv without running",
    )


def recorded_runs(out: Path) -> tuple[list[dict[str, Any]], list[str], dict]:
    """What --report-only reports from: the rows of <out>/runs.csv, their methods in the order
    first seen, and the setup the full run wrote into summary.json ({} without one)."""
    rows = read_rows(out / "runs.csv")
    old = out / "summary.json"
    setup = json.loads(old.read_text()).get("setup", {}) if old.exists() else {}
    return rows, list(dict.fromkeys(r["method"] for r in rows)), setup


def run_cli(main: Callable[[Sequence[str] | None], int], argv: Sequence[str] | None) -> int:
    """Call main; expected failures become one `error:` line (with the trial a failing job
    came from) and exit code 2 (1 for I/O and a failed experiment)."""
    try:
        return main(argv)
    except (ScenarioError, ValueError, ExecutorError) as exc:
        print(f"error: {_with_notes(exc, str(exc))}", file=sys.stderr)
        return 2
    except ExperimentError as exc:
        print(f"error: {_with_notes(exc, str(exc))}", file=sys.stderr)
        return 1
    except OSError as exc:
        text = f"{exc.strerror or exc}: {exc.filename or ''}".rstrip(": ")
        print(f"error: {_with_notes(exc, text)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130


def _with_notes(exc: BaseException, text: str) -> str:
    """The error's text and, in parentheses, its notes (the trial a failing job came from)."""
    notes = getattr(exc, "__notes__", ())
    return f"{text} ({'; '.join(notes)})" if notes else text

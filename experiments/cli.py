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
from experiments.protocol import LABEL_FIELDS, TrialResults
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
    """Call main; expected failures become one `error:` line and exit code 2 (1 for I/O)."""
    try:
        return main(argv)
    except (ScenarioError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except ExperimentError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        print(f"error: {exc.strerror or exc}: {exc.filename or ''}".rstrip(": "), file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130

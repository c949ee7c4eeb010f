"""Tealer (the TEAL static analyser `algokit task analyze` wraps) on the compiled approval program,
summarised into a baseline kept under version control.

The summary holds, per detector, the number of execution paths it flags and how they split over
the ABI methods, so a change in findings (a new path, a method newly flagged) shows as a diff.
Every detector that flags anything must have an explanation in `EXPLAINED` (the README says more);
a finding without one is treated as real.

    python -m contracts.mapping_market.analyze           # print the summary
    python -m contracts.mapping_market.analyze --check   # fail if it differs from the baseline
    python -m contracts.mapping_market.analyze --update  # rewrite the baseline

The clear-state program (`pushint 1; return`) is not analysed: Tealer has no notion of a
clear-state program and flags it as an approve-everything logic signature, but it runs only for
ClearState calls and the app keeps no local state.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
APPROVAL = HERE.parent / "artifacts" / "mapping_market" / "MappingMarket.approval.teal"
SPEC = HERE.parent / "artifacts" / "mapping_market" / "MappingMarket.arc56.json"
BASELINE = HERE / "tealer-baseline.json"
TEALER_VERSION = "0.1.2"

# Why each detector that fires is a false positive for this app (details in README.md).
EXPLAINED = {
    "is-updatable": "every path starts `txn OnCompletion; !; assert` (NoOp only); Tealer does "
    "not read `!` as a test of OnCompletion. An UpdateApplication call is refused (on-chain test).",
    "is-deletable": "as is-updatable: DeleteApplication fails the NoOp guard (on-chain test).",
    "unprotected-updatable": "as is-updatable, on the paths without a sender comparison.",
    "unprotected-deletable": "as is-deletable, on the paths without a sender comparison.",
    "missing-fee-check": "a logic-signature detector: an app call's fee is paid by its signer, "
    "and every inner transaction sets Fee 0, so the app account never pays a fee.",
    "rekey-to": "a logic-signature detector: an app call's RekeyTo can only rekey its own "
    "signer; the app never rekeys itself, and RekeyTo of every payment or transfer it receives "
    "is checked (on-chain test).",
}


class AnalysisError(RuntimeError):
    pass


def tealer_path() -> str:
    found = Path(sys.executable).parent / "tealer"
    if found.exists():
        return str(found)
    which = shutil.which("tealer")
    if which is None:
        raise AnalysisError(f"tealer is not installed: pip install tealer=={TEALER_VERSION}")
    return which


def methods() -> set[str]:
    return {m["name"] for m in json.loads(SPEC.read_text())["methods"]}


def run_tealer(teal: Path = APPROVAL) -> list[dict]:
    """Tealer's raw JSON results for one program."""
    with tempfile.TemporaryDirectory() as tmp:
        source = Path(tmp) / "approval.teal"
        # Tealer 0.1.2 does not know puya's `#pragma typetrack` (a no-op for the assembler).
        lines = [
            ln for ln in teal.read_text().splitlines() if not ln.startswith("#pragma typetrack")
        ]
        source.write_text("\n".join(lines) + "\n")
        proc = subprocess.run(
            [tealer_path(), "--json", "out.json", "detect", "--contracts", source.name],
            cwd=tmp,
            capture_output=True,
            text=True,
            timeout=3600,  # every path of a 6.8 KB program: minutes on two cores
        )
        report = Path(tmp) / "tealer-export" / "approval" / "out.json"
        if proc.returncode != 0 or not report.exists():
            raise AnalysisError(f"tealer failed: {(proc.stdout + proc.stderr).strip()[-500:]}")
        return json.loads(report.read_text())["result"]


def _method_of(path: dict, names: set[str]) -> str:
    for block in path.get("blocks", []):
        match = re.match(r"^\d+: (\w+):$", block[0]) if block else None
        if match and match.group(1) in names:
            return match.group(1)
    return "(router)"


def summarise(results: list[dict]) -> dict:
    names = methods()
    findings = {}
    for result in results:
        per_method: dict[str, int] = {}
        for path in result.get("paths", []):
            name = _method_of(path, names)
            per_method[name] = per_method.get(name, 0) + 1
        findings[result["check"]] = {
            "impact": result.get("impact"),
            "confidence": result.get("confidence"),
            "paths": int(result.get("count", 0)),
            "paths_per_method": dict(sorted(per_method.items())),
        }
    return {"tealer": TEALER_VERSION, "program": APPROVAL.name, "findings": findings}


def unexplained(summary: dict) -> list[str]:
    return sorted(
        check for check, f in summary["findings"].items() if f["paths"] and check not in EXPLAINED
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m contracts.mapping_market.analyze")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--check", action="store_true", help="compare with the baseline")
    group.add_argument("--update", action="store_true", help="rewrite the baseline")
    args = parser.parse_args(argv)
    try:
        summary = summarise(run_tealer())
    except AnalysisError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    text = json.dumps(summary, indent=2, sort_keys=True) + "\n"
    if args.update:
        BASELINE.write_text(text)
        print(f"wrote {BASELINE}")
    elif args.check:
        if not BASELINE.exists() or json.loads(BASELINE.read_text()) != summary:
            print(
                "error: tealer findings differ from the baseline; review them, then "
                "run `python -m contracts.mapping_market.analyze --update`",
                file=sys.stderr,
            )
            return 1
        print("tealer findings match the baseline")
    else:
        print(text, end="")
    missing = unexplained(summary)
    if missing:
        print(f"error: unexplained tealer findings: {', '.join(missing)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

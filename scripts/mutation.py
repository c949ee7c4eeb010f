"""Mutation testing of the market's pure rules, with the score per module.

    .venv/bin/python scripts/mutation.py [--jobs 2] [--module NAME ...]  # --module: keep the rest
    .venv/bin/python scripts/mutation.py --survivors   # only last run's survivors (and unreached)
    .venv/bin/python scripts/mutation.py --report-only # the last run's scores again
    .venv/bin/python scripts/mutation.py --contract [NAME ...]  # the contract's hand-made mutants
    make mutation

Why: a green test suite is worth only the mistakes it would catch. mutmut (pinned in
pyproject.toml, configured in its `[tool.mutmut]` table) changes one operator, constant, argument
or call at a time in the modules below (each change is a "mutant") and runs the tests that cover
the changed function. A mutant the tests do not notice "survives": either a test is missing, or
the change means the same thing (an equivalent mutant). Each survivor must be killed by a test
that checks what a user would see, or be listed in `scripts/mutation_equivalents.py` with the
reason it cannot be told apart; the script exits 1 while any survivor is neither.

The contract runs as TEAL, not as Python: `--contract` takes the hand-made mutants of
`scripts/contract_mutants.py` (each breaks one rule that moves money), rebuilds the TEAL with each
in a scratch copy of the tree and runs, on the devnet, the tests that must catch it.

Not part of `make test`: it takes several minutes (each mutant runs its own tests).
`sim/estimate.py` (plan_job) is not on it: it plans on a pymunk world, and the tests that pin its
numbers drive simulations (tens of seconds per mutant, hours for its mutants); the experiments'
pinned records cover it instead.
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import shutil
import subprocess
import sys
import time
import tomllib
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))

from mutation_equivalents import EQUIVALENT  # noqa: E402  (a data file beside this script)

# mutmut's exit codes per mutant (mutmut.stats.status_by_exit_code, 3.8).
KILLED, SURVIVED, NO_TESTS, TIMEOUT = "killed", "survived", "no tests", "timeout"
STATUS = {1: KILLED, 3: KILLED, 0: SURVIVED, 5: NO_TESTS, 33: NO_TESTS, 36: TIMEOUT, 24: TIMEOUT,
          -24: TIMEOUT, 152: TIMEOUT, 255: TIMEOUT, 37: KILLED, None: "not run"}  # fmt: skip

GRID_ID_METHODS = ("_canonical", "_fields", "_decode", "_encode_interior", "_as_ids", "is_valid",
                   "is_pentagon", "pentagons")  # fmt: skip


@dataclass(frozen=True)
class Module:
    """One row of the report: the files mutated and the mutant names (globs) that count."""

    name: str
    files: tuple[str, ...]
    mutants: tuple[str, ...]


MODULES = (
    Module("cost function", ("agents/cost.py",), ("agents.cost.*",)),
    Module("pricing (agents)", ("agents/pricing.py",), ("agents.pricing.*",)),
    Module("make-or-buy", ("agents/make_or_buy.py",), ("agents.make_or_buy.*",)),
    Module(
        "grid ids",
        ("sim/grid/ids.py", "sim/grid/grid.py"),
        ("sim.grid.ids.*", *(f"sim.grid.grid.xǁGoldbergGridǁ{m}*" for m in GRID_ID_METHODS)),
    ),
    Module("award rule", ("market/award.py",), ("market.award.*",)),
    Module(
        "CID",
        ("market/content/cid.py", "market/content/dagpb.py"),
        ("market.content.cid.*", "market.content.dagpb.*"),
    ),
)


def check_config() -> None:
    """pyproject's [tool.mutmut] must mutate exactly the files of MODULES (one list to keep)."""
    with open(ROOT / "pyproject.toml", "rb") as fh:
        configured = set(tomllib.load(fh)["tool"]["mutmut"]["only_mutate"])
    wanted = {f for m in MODULES for f in m.files}
    if configured != wanted:
        sys.exit(
            f"error: [tool.mutmut] only_mutate in pyproject.toml is {sorted(configured)}, "
            f"scripts/mutation.py mutates {sorted(wanted)}"
        )


def run_mutmut(patterns: list[str], jobs: int, log: Path, fresh: bool = True) -> None:
    """A mutmut run of the mutants these names or globs match; its own output goes to `log`.
    Fresh: from nothing (no stale stats or mutants); otherwise mutmut finds the tests added since
    the last run and reruns just the mutants named."""
    if fresh:
        shutil.rmtree(ROOT / "mutants", ignore_errors=True)
    cmd = [sys.executable, "-m", "mutmut", "run", "--max-children", str(jobs), *patterns]
    print(f"mutmut: {len(patterns)} names or patterns, {jobs} workers; its log: {log}", flush=True)
    started = time.monotonic()
    log.parent.mkdir(parents=True, exist_ok=True)
    with log.open("w") as out:
        done = subprocess.run(cmd, cwd=ROOT, stdout=out, stderr=subprocess.STDOUT)
    print(f"mutmut: finished in {time.monotonic() - started:.0f} s", flush=True)
    if done.returncode != 0:
        tail = log.read_text(errors="replace")[-2000:]
        sys.exit(f"error: mutmut exited {done.returncode}; the end of {log}:\n{tail}")


def results() -> dict[str, str]:
    """Every mutant mutmut ran, by name, with its status."""
    out: dict[str, str] = {}
    for meta in (ROOT / "mutants").rglob("*.py.meta"):
        data = json.loads(meta.read_text())
        for name, code in data["exit_code_by_key"].items():
            out[name] = STATUS.get(code, f"suspicious ({code})")
    return out


def changed_lines(name: str) -> list[str]:
    """The mutant's added lines, as `mutmut show` prints them (to match explanations)."""
    shown = subprocess.run(
        [sys.executable, "-m", "mutmut", "show", name],
        cwd=ROOT,
        capture_output=True,
        text=True,
    ).stdout
    return [
        line[1:].strip()
        for line in shown.splitlines()
        if line.startswith("+") and not line.startswith("+++")
    ]


def belongs(name: str, module: Module) -> bool:
    return any(fnmatch.fnmatch(name, p) for p in module.mutants)


def report(modules: list[Module], status: dict[str, str]) -> int:
    """Print the score per module and every survivor; 1 if a survivor is unexplained."""
    header = f"{'module':<18} {'mutants':>7} {'killed':>6} {'survived':>8} {'no tests':>8} "
    header += f"{'timeout':>7} {'score':>7} {'equivalent':>10} {'unexplained':>11}"
    print()
    print(header)
    unexplained: list[str] = []
    stale: list[str] = []
    for module in modules:
        names = sorted(n for n in status if belongs(n, module))
        counts = Counter(status[n] for n in names)
        alive = [n for n in names if status[n] in (SURVIVED, NO_TESTS)]
        explained = 0
        for name in alive:
            known = EQUIVALENT.get(name)
            if known is not None and known[0] in changed_lines(name):
                explained += 1
                continue
            if known is not None:
                stale.append(name)
            unexplained.append(name)
        killed = counts[KILLED] + counts[TIMEOUT]
        score = 100.0 * killed / len(names) if names else float("nan")
        print(
            f"{module.name:<18} {len(names):>7} {counts[KILLED]:>6} {counts[SURVIVED]:>8} "
            f"{counts[NO_TESTS]:>8} {counts[TIMEOUT]:>7} {score:>6.1f}% {explained:>10} "
            f"{len(alive) - explained:>11}"
        )
    print("\nscore = (killed + timeout) / mutants; equivalent: survivors explained in "
          "scripts/mutation_equivalents.py")  # fmt: skip
    for name in stale:
        print(f"stale explanation (the mutant changed): {name}")
    if unexplained:
        print(f"\n{len(unexplained)} survivor(s) neither killed nor explained (the change: "
              "`.venv/bin/python -m mutmut show NAME`):")  # fmt: skip
        for name in unexplained:
            print(f"  {name} ({status[name]})")
        return 1
    print("every surviving mutant is explained")
    return 0


def scratch_tree(where: Path) -> Path:
    """A copy of the tracked files (as they are in the working tree), where a mutant can be
    built and tested without touching the checkout's committed artifacts."""
    shutil.rmtree(where, ignore_errors=True)
    listed = subprocess.run(
        ["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True
    ).stdout.split(b"\0")
    for raw in filter(None, listed):
        source = ROOT / raw.decode()
        if source.is_file():
            target = where / raw.decode()
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target)
    return where


def run_step(cmd: list[str], cwd: Path, log: Path, timeout_s: float) -> int | None:
    """Run one build or test command, its output appended to `log`; None when it timed out."""
    with log.open("a") as out:
        out.write(f"\n$ {' '.join(cmd)}\n")
        out.flush()
        try:
            return subprocess.run(
                cmd, cwd=cwd, stdout=out, stderr=subprocess.STDOUT, timeout=timeout_s
            ).returncode
        except subprocess.TimeoutExpired:
            return None


def baseline_selection(mutants: list) -> dict[str, str]:
    """Per test file, one `-k` expression selecting every test some mutant counts on: they must
    pass unmutated, or a mutant's failure would prove nothing."""
    chosen: dict[str, list[str]] = {}
    for mutant in mutants:
        test_file, _, selection = mutant.tests
        chosen.setdefault(test_file, []).append(f"({selection})")
    return {test_file: " or ".join(parts) for test_file, parts in chosen.items()}


def contract_mutation(names: list[str], log: Path) -> int:
    """Build each chosen contract mutant and run its tests on the devnet: 0 when every mutant is
    killed, 1 when one survives, 2 when the list is stale or the unmutated tests fail."""
    from contract_mutants import CONTRACT, MUTANTS

    unknown = sorted(set(names) - {m.name for m in MUTANTS})
    if unknown:
        print(f"error: no contract mutant named {', '.join(unknown)}", file=sys.stderr)
        return 2
    chosen = [m for m in MUTANTS if not names or m.name in names]
    original = (ROOT / CONTRACT).read_text()
    stale = [m.name for m in chosen if original.count(m.old) != 1]
    if stale:
        print(f"error: stale contract mutants (their text is not found once in {CONTRACT}): "
              f"{', '.join(stale)}", file=sys.stderr)  # fmt: skip
        return 2
    log.parent.mkdir(parents=True, exist_ok=True)
    log.write_text("")
    tree = scratch_tree(ROOT / "out" / "mutation" / "contract-tree")
    pytest = [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", "-p",
              "no:randomly", "-n", "0"]  # fmt: skip
    print(f"contract mutants: {len(chosen)}; scratch tree {tree}; log {log}", flush=True)
    started = time.monotonic()
    for test_file, selection in baseline_selection(chosen).items():
        baseline = run_step([*pytest, test_file, "-k", selection], tree, log, 1800)
        if baseline != 0:
            print(f"error: the unmutated tests of {test_file} do not pass (exit {baseline}); "
                  f"see {log}")  # fmt: skip
            return 2
    print(f"unmutated: the tests pass ({time.monotonic() - started:.0f} s)", flush=True)
    survived: list[str] = []
    print(f"\n{'mutant':<32} {'verdict':<9} {'s':>5}  rule")
    for mutant in chosen:
        began = time.monotonic()
        (tree / CONTRACT).write_text(original.replace(mutant.old, mutant.new))
        built = run_step([sys.executable, "-m", "contracts.build"], tree, log, 900)
        if built != 0:
            verdict = "no build"  # a mutant puyapy refuses is caught before any test
        else:
            code = run_step([*pytest, *mutant.tests], tree, log, 900)
            verdict = {0: "SURVIVED", 1: "killed", None: "timeout"}.get(code, f"exit {code}")
        if verdict in ("SURVIVED",) or verdict.startswith("exit"):
            survived.append(mutant.name)
        print(f"{mutant.name:<32} {verdict:<9} {time.monotonic() - began:>5.0f}  {mutant.rule}",
              flush=True)  # fmt: skip
    (tree / CONTRACT).write_text(original)
    killed = len(chosen) - len(survived)
    print(f"\ncontract: {killed} of {len(chosen)} mutants killed "
          f"({time.monotonic() - started:.0f} s)")  # fmt: skip
    for name in survived:
        print(f"  survived or errored: {name} (the change and the tests' output: {log})")
    return 1 if survived else 0


def main(argv: list[str] | None = None) -> int:
    names = [m.name for m in MODULES]
    p = argparse.ArgumentParser(prog="scripts/mutation.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--jobs", type=int, default=2, help="parallel mutant runs (default 2)")
    p.add_argument("--module", action="append", choices=names, help="only these (repeatable)")
    p.add_argument(
        "--report-only", action="store_true", help="report the last run's results from mutants/"
    )
    p.add_argument(
        "--survivors",
        action="store_true",
        help="rerun only the last run's surviving mutants (with the tests added since) and the "
        "ones it did not reach (an interrupted run goes on)",
    )
    p.add_argument(
        "--contract",
        nargs="*",
        metavar="NAME",
        help="the contract's hand-made mutants instead (all, or these), rebuilt and run on the "
        "devnet",
    )
    p.add_argument("--log", type=Path, default=ROOT / "out" / "mutation" / "mutmut.log")
    args = p.parse_args(argv)
    if args.jobs < 1:
        p.error("--jobs must be >= 1")
    if args.contract is not None:
        return contract_mutation(args.contract, args.log.with_name("contract.log"))
    check_config()
    modules = [m for m in MODULES if not args.module or m.name in args.module]
    if (args.report_only or args.survivors) and not (ROOT / "mutants").is_dir():
        print("error: no mutants/ folder: run without --report-only first", file=sys.stderr)
        return 2
    if args.survivors:
        earlier = results()
        alive = [
            name
            for name, status in earlier.items()
            if status in (SURVIVED, NO_TESTS, "not run") and any(belongs(name, m) for m in modules)
        ]
        if alive:
            run_mutmut(sorted(alive), args.jobs, args.log, fresh=False)
        # mutmut forgets the verdicts of mutants it was not asked to run (a changed test
        # selection resets them): a kill stays a kill, since tests are only ever added
        now = {n: s for n, s in results().items() if s != "not run"}
        return report(modules, {**earlier, **now})
    elif not args.report_only:
        # one module at a time keeps the others' verdicts (mutmut resets those of changed
        # functions itself), so --report-only scores every module after module-by-module runs
        patterns = [p for m in modules for p in m.mutants]
        run_mutmut(patterns, args.jobs, args.log, fresh=not args.module)
    return report(modules, results())


if __name__ == "__main__":
    sys.exit(main())

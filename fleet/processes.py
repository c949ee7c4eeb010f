"""The market's OS processes: the devnet and each robot or orderer agent, started the way a user
would start them (its own config, the network from the environment) and stopped for sure."""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from agents.errors import UserError
from devnet.node import read_env_file
from fleet.folder import MarketFolder, Participant, free_port, slug
from market.content.node import NodePlan, wait_ready
from market.content.store import ContentStoreError

PROJECT_ROOT = Path(__file__).resolve().parent.parent

# Every process started here ends with the program that started it, however that program ends:
# `stop()`/`kill()` reach the child's whole process group (anything it started too); a normal
# exit (a failed test, an uncaught error) stops what is still running through `atexit`; and on
# Linux each child asks the kernel for SIGTERM when its parent dies (PR_SET_PDEATHSIG), which
# covers SIGKILL and `os._exit` of the parent, where no Python code runs. A robot agent treats
# SIGTERM as Ctrl-C: it stops cleanly and its ledger is intact.

_RUNNING: dict[int, AgentProcess | DevnetProcess] = {}  # id() -> started, not yet stopped
_RUNNING_LOCK = threading.Lock()
_PR_SET_PDEATHSIG = 1
try:
    _prctl = ctypes.CDLL(None, use_errno=True).prctl  # resolved here, not in the forked child
except (OSError, AttributeError):  # not Linux: the atexit cleanup still applies
    _prctl = None


def _die_with_parent() -> None:
    """In the child between fork and exec: SIGTERM when the parent dies."""
    if _prctl is not None:
        _prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


def _track(process: AgentProcess | DevnetProcess, running: bool) -> None:
    with _RUNNING_LOCK:
        if running:
            _RUNNING[id(process)] = process
        else:
            _RUNNING.pop(id(process), None)


def running_processes() -> list[AgentProcess | DevnetProcess]:
    """The agent and devnet processes this program started and has not stopped yet."""
    with _RUNNING_LOCK:
        return list(_RUNNING.values())


def stop_all_processes() -> None:
    """Stop every process still running that this program started (robots first)."""
    for process in sorted(running_processes(), key=lambda p: isinstance(p, DevnetProcess)):
        with contextlib.suppress(Exception):  # keep stopping the others
            process.stop()


atexit.register(stop_all_processes)


class DevnetProcess:
    """The embedded devnet as a background process of its own (as a user would run it)."""

    def __init__(self, data_dir: Path) -> None:
        self.data_dir = data_dir
        self.ports = [free_port() for _ in range(3)]  # kept across a restart

    def start(self) -> dict[str, str]:
        cmd = [
            sys.executable, "-m", "devnet", "start", "--data-dir", str(self.data_dir),
            "--port", str(self.ports[0]), "--kmd-port", str(self.ports[1]),
            "--indexer-port", str(self.ports[2]), "--accounts", "2",
        ]  # fmt: skip
        _track(self, True)  # stopped at exit even if `start` fails half-way
        done = subprocess.run(cmd, cwd=PROJECT_ROOT, capture_output=True, text=True)
        if done.returncode != 0:
            raise RuntimeError(f"the devnet did not start: {done.stderr.strip() or done.stdout}")
        return read_env_file(self.data_dir / "devnet.env")

    def stop(self) -> None:
        subprocess.run(
            [sys.executable, "-m", "devnet", "stop", "--data-dir", str(self.data_dir)],
            cwd=PROJECT_ROOT,
            capture_output=True,
        )
        _track(self, False)


@dataclass
class AgentProcess:
    name: str
    command: list[str]
    log_path: Path
    env: dict[str, str]
    on_line: Callable[[str, str], None] | None = None
    proc: subprocess.Popen | None = None
    _log: IO[str] | None = None
    _reader: threading.Thread | None = None

    def start(self) -> AgentProcess:
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log = self.log_path.open("a")
        self.proc = subprocess.Popen(
            self.command,
            cwd=PROJECT_ROOT,
            env=self.env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
            process_group=0,  # its own group: stop() reaches whatever it starts
            preexec_fn=_die_with_parent,
        )
        _track(self, True)
        self._reader = threading.Thread(target=self._pump, daemon=True)
        self._reader.start()
        return self

    def _pump(self) -> None:
        assert self.proc is not None and self.proc.stdout is not None and self._log is not None
        for line in self.proc.stdout:
            self._log.write(line)
            self._log.flush()
            if self.on_line is not None:
                self.on_line(self.name, line.rstrip("\n"))

    @property
    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def _signal_group(self, sig: int) -> None:
        assert self.proc is not None
        with contextlib.suppress(ProcessLookupError, PermissionError):  # the group is gone
            os.killpg(self.proc.pid, sig)

    def stop(self, timeout_s: float = 5.0) -> int | None:
        """SIGTERM to the process group (the agent and anything it started), SIGKILL to the
        group after `timeout_s`; the exit code. (The group is signalled only while its leader
        is not yet reaped, so its id cannot have been reused.)"""
        if self.proc is None:
            return None
        if self.alive:
            self._signal_group(signal.SIGTERM)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self._signal_group(signal.SIGKILL)
                self.proc.wait()
        _track(self, False)
        if self._reader is not None:
            self._reader.join(timeout=2)
        if self._log is not None:
            self._log.close()
        return self.proc.returncode

    def kill(self) -> None:
        """`kill -9`: no chance to clean up (for the fault tests)."""
        if self.proc is not None and self.alive:
            self._signal_group(signal.SIGKILL)
            self.proc.wait()
        _track(self, False)
        if self._reader is not None:
            self._reader.join(timeout=2)


def child_env(network_env: Mapping[str, str]) -> dict[str, str]:
    env = dict(os.environ)
    env.update(network_env)
    env["PYTHONUNBUFFERED"] = "1"
    env.setdefault("AGENTS_DEBUG", "1")  # logs keep the traceback of anything unexpected
    return env


def robot_process(
    folder: MarketFolder,
    name: str,
    network_env: Mapping[str, str],
    on_line: Callable[[str, str], None] | None = None,
) -> AgentProcess:
    return _agent_process(folder, folder.robot(name), ["agents.robot", "run"], network_env, on_line)


def company_process(
    folder: MarketFolder,
    company: str,
    network_env: Mapping[str, str],
    on_line: Callable[[str, str], None] | None = None,
    robots: Sequence[str] | None = None,
) -> AgentProcess:
    """Every robot of `company` in `folder` (or only `robots`, by name) in one process
    (`python -m agents.robot company`, agents/robot/company.py), logged to
    logs/company-<company>.log, each line naming its robot."""
    select = ["--robots", ",".join(robots)] if robots else ["--company", company]
    return AgentProcess(
        name=f"company {company}",
        command=[sys.executable, "-m", "agents.robot", "company", "--folder", str(folder.root)]
        + select,
        log_path=folder.root / "logs" / f"company-{slug(company)}.log",
        env=child_env(network_env),
        on_line=on_line,
    )


def orderer_process(
    folder: MarketFolder,
    name: str,
    args: Sequence[str],
    network_env: Mapping[str, str],
    on_line: Callable[[str, str], None] | None = None,
) -> AgentProcess:
    return _agent_process(
        folder, folder.orderer(name), ["agents.orderer", *args], network_env, on_line
    )


def _agent_process(
    folder: MarketFolder,
    participant: Participant,
    module_args: Sequence[str],
    network_env: Mapping[str, str],
    on_line: Callable[[str, str], None] | None,
) -> AgentProcess:
    """`python -m <module_args> --config <the agent's config>`, logged to logs/<name>.log."""
    name = participant.name
    return AgentProcess(
        name=name,
        command=[sys.executable, "-m", *module_args, "--config", str(participant.config_path)],
        log_path=folder.root / "logs" / f"{name}.log",
        env=child_env(network_env),
        on_line=on_line,
    )


def node_process(
    folder: MarketFolder, plan: NodePlan, on_line: Callable[[str, str], None] | None = None
) -> AgentProcess:
    """A company's IPFS node host (`python -m market.content.node`) as a process of its own."""
    return AgentProcess(
        name=f"ipfs {plan.name}",
        command=plan.command(),
        log_path=folder.root / "logs" / f"ipfs-{slug(plan.name)}.log",
        env=plan.environment(),
        on_line=on_line,
    )


def start_nodes(folder: MarketFolder) -> list[AgentProcess]:
    """The folder's IPFS nodes (one per company, if any), returned once each answers; one
    that does not is a UserError, and then none of them is left running."""
    processes: list[AgentProcess] = []
    try:
        processes.extend(node_process(folder, plan).start() for plan in folder.nodes)
        for plan in folder.nodes:
            wait_ready(plan.api_url)
    except BaseException as exc:
        for p in processes:
            p.stop()
        if isinstance(exc, ContentStoreError):
            raise UserError(str(exc)) from None
        raise
    return processes


class BlockClock:
    """Makes the chain advance with time, like a real network's block interval: on a dev-mode
    chain rounds only move with transactions, and the market's windows are counted in rounds."""

    def __init__(self, advance: Callable[[], Any], interval_s: float = 0.25) -> None:
        self.advance = advance
        self.interval_s = interval_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self.errors = 0

    def _run(self) -> None:
        while not self._stop.wait(self.interval_s):
            try:
                self.advance()
            except Exception:  # the chain restarting, say: keep ticking
                self.errors += 1
                time.sleep(self.interval_s)

    def __enter__(self) -> BlockClock:
        self._thread.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self._stop.set()
        self._thread.join(timeout=5)

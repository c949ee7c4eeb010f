"""Setting up a market run: a site, companies' robot accounts and configs, orderers, processes.

The demo, the fault tests and the experiments' full-stack mode all need the same thing: a folder
holding a site file (the shared operating area), one key file and one config per robot and per
orderer, and the robot agents running as separate OS processes against one network. This module
writes that folder and starts and stops the processes; the agents themselves only ever see their
own config file and the network named by the environment.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from algokit_utils import AlgorandClient, SigningAccount
from algosdk import mnemonic

from agents.accounts import write_mnemonic_file
from agents.content.ipfs_repo import NodeIdentity
from agents.content.node import NodePlan, mesh
from deploy.devnet.node import read_env_file
from deploy.network import new_funded_account

PROJECT_ROOT = Path(__file__).resolve().parent.parent


@dataclass(frozen=True)
class RobotSpecEntry:
    """One robot of one company: its name, depot (x, y metres, heading degrees in the site frame),
    simulation spec overrides and cost parameters."""

    name: str
    company: str
    depot: tuple[float, float, float]
    spec: Mapping[str, Any] = field(default_factory=dict)
    cost: Mapping[str, Any] = field(default_factory=dict)
    mode: str = "centroids"
    survey: Mapping[str, Any] = field(default_factory=dict)  # agents.robot.config [survey]
    hold_rounds: int = 0  # agents.robot.config [mapping]: gather an order's wins before driving
    bidding: Mapping[str, Any] = field(default_factory=dict)  # agents.robot.config [bidding]


# The demo's market: a site on the western edge of Mare Tranquillitatis, two companies with one
# robot each, of different speeds, energy use and margins; Beta's robot surveys when idle.
DEMO_LAT_LON = (10.0, 20.0)

DEMO_ROBOTS = (
    RobotSpecEntry(
        "alpha-1", "Alpha Robotics", (-11.0, 0.0, 0.0), cost={"margin": 1.0, "energy_j_per_m": 40.0}
    ),
    RobotSpecEntry(
        "beta-1",
        "Beta Mapping",
        (11.0, 0.0, 180.0),
        spec={"max_speed_mps": 0.18, "power": {"idle_w": 2.5, "drive_w_per_mps": 11.0}},
        cost={"margin": 1.1, "energy_j_per_m": 32.0, "speed_m_per_s": 0.18},
        survey={"enabled": True, "max_surveys": 1, "idle_s": 10.0},
    ),
)


@dataclass(frozen=True)
class SiteSpec:
    """The operating area: Goldberg cells (explicit ids) on the market's grid, and terrain."""

    cells: Sequence[int]
    seed: int = 11
    edge_m: float = 4.0
    body: str = "moon"
    terrain: Mapping[str, Any] = field(default_factory=dict)
    name: str = "lunar site"


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} as TOML")


def toml_text(data: Mapping[str, Any]) -> str:
    """A small TOML writer for the configs this module makes (tables and arrays of tables)."""
    lines: list[str] = []

    def emit(table: Mapping[str, Any], prefix: str) -> None:
        scalars = {
            k: v
            for k, v in table.items()
            if not isinstance(v, Mapping | list)
            or (isinstance(v, list) and not (v and isinstance(v[0], Mapping)))
        }
        for k, v in scalars.items():
            lines.append(f"{k} = {_toml_value(v)}")
        for k, v in table.items():
            if isinstance(v, Mapping):
                lines.append("")
                lines.append(f"[{prefix}{k}]")
                emit(v, f"{prefix}{k}.")
            elif isinstance(v, list) and v and isinstance(v[0], Mapping):
                for item in v:
                    lines.append("")
                    lines.append(f"[[{prefix}{k}]]")
                    emit(item, f"{prefix}{k}.")

    emit(data, "")
    return "\n".join(lines).lstrip("\n") + "\n"


def write_site(path: Path, site: SiteSpec, robots: Sequence[RobotSpecEntry]) -> Path:
    data: dict[str, Any] = {
        "name": site.name,
        "seed": site.seed,
        "mode": "centroids",
        "terrain": dict(site.terrain),
        "hexagons": {
            "layout": "grid",
            "body": site.body,
            "edge_m": site.edge_m,
            "cells": [int(c) for c in site.cells],
        },
        "robots": [
            {"name": r.name, "start": list(r.depot), **({"spec": dict(r.spec)} if r.spec else {})}
            for r in robots
        ],
    }
    if not data["terrain"]:
        del data["terrain"]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(toml_text(data))
    return path


@dataclass
class Participant:
    name: str
    account: SigningAccount
    config_path: Path


@dataclass
class MarketFolder:
    """What `prepare` wrote: the site, and the robots' and orderers' accounts and configs."""

    root: Path
    site_path: Path
    app_id: int
    robots: list[Participant]
    orderers: list[Participant]
    content_dir: Path
    nodes: list[NodePlan] = field(default_factory=list)  # one IPFS node per company, if any

    def robot(self, name: str) -> Participant:
        return next(p for p in self.robots if p.name == name)

    def orderer(self, name: str) -> Participant:
        return next(p for p in self.orderers if p.name == name)


def prepare(
    root: Path,
    algorand: AlgorandClient,
    app_id: int,
    site: SiteSpec,
    robots: Sequence[RobotSpecEntry],
    orderers: Sequence[str] = ("so-1",),
    robot_funds_microalgo: int = 20_000_000,
    orderer_funds_microalgo: int = 100_000_000,
    order_defaults: Mapping[str, Any] | None = None,
    poll_s: float = 0.15,
    ipfs: bool = False,
) -> MarketFolder:
    """Write the folder and fund one fresh account per robot and per orderer.

    With `ipfs`, every company (each robot company, and each orderer as a company of its own)
    gets an IPFS node of its own under `ipfs/` (`nodes`, started with `node_process`), and its
    agents' [content] tables point at that node's API: no two companies share a folder.
    Otherwise every agent uses the one local folder `content/`."""
    root.mkdir(parents=True, exist_ok=True)
    site_path = write_site(root / "site.toml", site, robots)
    content_dir = root / "content"
    content_dir.mkdir(exist_ok=True)
    companies = list(dict.fromkeys([r.company for r in robots] + list(orderers)))
    nodes = ipfs_nodes(root / "ipfs", companies) if ipfs else []
    by_company = {n.name: n for n in nodes}

    def content(company: str) -> dict[str, Any]:
        if company not in by_company:
            return {"store": "local", "dir": "../content"}
        return {"store": "kubo", "api_url": by_company[company].api_url, "timeout_s": 20}

    made_robots, made_orderers = [], []
    for r in robots:
        account = new_funded_account(algorand, robot_funds_microalgo)
        key = root / "keys" / f"{r.name}.mnemonic"
        write_mnemonic_file(key, mnemonic.from_private_key(account.private_key))
        config = {
            "name": r.name,
            "company": r.company,
            "site": "../site.toml",
            "account": {"mnemonic_file": f"../keys/{r.name}.mnemonic"},
            "market": {"app_id": app_id},
            "mapping": {"mode": r.mode, "hold_rounds": r.hold_rounds},
            "content": content(r.company),
            "agent": {
                "state_dir": f"../state/{r.name}",
                "out_dir": f"../maps/{r.name}",
                "poll_s": poll_s,
            },
        }
        if r.cost:
            config["cost"] = dict(r.cost)
        if r.survey:
            config["survey"] = dict(r.survey)
        if r.bidding:
            config["bidding"] = dict(r.bidding)
        path = root / "robots" / f"{r.name}.toml"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(toml_text(config))
        made_robots.append(Participant(r.name, account, path))
    for name in orderers:
        account = new_funded_account(algorand, orderer_funds_microalgo)
        write_mnemonic_file(
            root / "keys" / f"{name}.mnemonic", mnemonic.from_private_key(account.private_key)
        )
        config = {
            "name": name,
            "site": "../site.toml",
            "account": {"mnemonic_file": f"../keys/{name}.mnemonic"},
            "market": {"app_id": app_id},
            "content": content(name),
            "order": dict(order_defaults or {}),
            "agent": {"state_dir": f"../state/{name}", "poll_s": poll_s},
        }
        if not config["order"]:
            del config["order"]
        path = root / "orderers" / f"{name}.toml"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(toml_text(config))
        made_orderers.append(Participant(name, account, path))
    return MarketFolder(root, site_path, app_id, made_robots, made_orderers, content_dir, nodes)


def ipfs_nodes(root: Path, companies: Sequence[str]) -> list[NodePlan]:
    """One IPFS node per company on free loopback ports, each keeping the others connected;
    their repositories are written (identities made here, so every peer id is known)."""
    plans = mesh(
        [
            NodePlan(company, root / _slug(company), NodeIdentity.new(), free_port(), free_port())
            for company in companies
        ]
    )
    for plan in plans:
        plan.write()
    return plans


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() else "-" for c in name.lower()).strip("-") or "node"


# ---------------------------------------------------------------------- processes
#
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


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class DevnetProcess:
    """The embedded devnet as a background process of its own (as a user would run it)."""

    def __init__(self, data_dir: Path) -> None:
        self.data_dir = data_dir
        self.ports = [free_port() for _ in range(3)]  # kept across a restart

    def start(self) -> dict[str, str]:
        cmd = [
            sys.executable, "-m", "deploy.devnet", "start", "--data-dir", str(self.data_dir),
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
            [sys.executable, "-m", "deploy.devnet", "stop", "--data-dir", str(self.data_dir)],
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
    p = folder.robot(name)
    return AgentProcess(
        name=name,
        command=[sys.executable, "-m", "agents.robot", "run", "--config", str(p.config_path)],
        log_path=folder.root / "logs" / f"{name}.log",
        env=child_env(network_env),
        on_line=on_line,
    )


def node_process(
    folder: MarketFolder, plan: NodePlan, on_line: Callable[[str, str], None] | None = None
) -> AgentProcess:
    """A company's IPFS node host (`python -m agents.content.node`) as a process of its own."""
    return AgentProcess(
        name=f"ipfs {plan.name}",
        command=plan.command(),
        log_path=folder.root / "logs" / f"ipfs-{_slug(plan.name)}.log",
        env=plan.environment(),
        on_line=on_line,
    )


def orderer_process(
    folder: MarketFolder,
    name: str,
    args: Sequence[str],
    network_env: Mapping[str, str],
    on_line: Callable[[str, str], None] | None = None,
) -> AgentProcess:
    p = folder.orderer(name)
    return AgentProcess(
        name=name,
        command=[sys.executable, "-m", "agents.orderer", *args, "--config", str(p.config_path)],
        log_path=folder.root / "logs" / f"{name}.log",
        env=child_env(network_env),
        on_line=on_line,
    )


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

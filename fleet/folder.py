"""Setting up a market run: a site, companies' robot accounts and configs, orderers, processes.

The demo, the fault tests and the experiments' full-stack mode all need the same thing: a folder
holding a site file (the shared operating area), one key file and one config per robot and per
orderer, and the robot agents running as separate OS processes against one network. This module
writes that folder and starts and stops the processes; the agents themselves only ever see their
own config file and the network named by the environment.
"""

from __future__ import annotations

import json
import socket
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from algokit_utils import AlgorandClient, SigningAccount
from algosdk import mnemonic

from agents.accounts import write_mnemonic_file
from agents.durable import load_state
from agents.orderer.state import OrdererState
from agents.robot.state import RobotState
from deploy.network import new_funded_account
from market.content.ipfs_repo import NodeIdentity
from market.content.node import NodePlan, mesh
from sim.grid import GoldbergGrid, seven_hexagons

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


def demo_cells(grid: GoldbergGrid) -> tuple[list[int], list[int]]:
    """The demo's cells on the market's grid: the paper's seven hexagons around DEMO_LAT_LON,
    and the site of two rings around the first of them (which holds the seven)."""
    seven = [int(c) for c in seven_hexagons(grid, *DEMO_LAT_LON).cells]
    return seven, [int(c) for c in grid.disk(seven[0], 2)]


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

    def state_path(self, name: str) -> Path:
        """Where the agent `name` keeps its ledger (its config's [agent] state_dir)."""
        return self.root / "state" / name / "state.json"

    def robot_state(self, name: str) -> RobotState:
        """The robot's ledger as it last saved it (empty before its first save)."""
        p = self.robot(name)
        saved = load_state(self.state_path(name), RobotState.from_json)
        return saved or RobotState(robot=name, address=p.account.address, app_id=self.app_id)

    def orderer_state(self, name: str) -> OrdererState:
        """The orderer's ledger as it last saved it (empty before its first save)."""
        p = self.orderer(name)
        saved = load_state(self.state_path(name), OrdererState.from_json)
        return saved or OrdererState(address=p.account.address, app_id=self.app_id)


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
        made_robots.append(_participant(algorand, root / "robots", config, robot_funds_microalgo))
    for name in orderers:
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
        made_orderers.append(
            _participant(algorand, root / "orderers", config, orderer_funds_microalgo)
        )
    return MarketFolder(root, site_path, app_id, made_robots, made_orderers, content_dir, nodes)


def _participant(
    algorand: AlgorandClient, config_dir: Path, config: dict[str, Any], microalgos: int
) -> Participant:
    """A fresh funded account for the agent `config` names: its key in keys/ (the config's
    mnemonic file), its address beside it, its config in `config_dir`."""
    name = config["name"]
    account = new_funded_account(algorand, microalgos)
    key = config_dir.parent / "keys" / f"{name}.mnemonic"
    write_mnemonic_file(key, mnemonic.from_private_key(account.private_key))
    write_address_file(key, account.address)
    path = config_dir / f"{name}.toml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(toml_text(config))
    return Participant(name, account, path)


def write_address_file(key_path: Path, address: str) -> Path:
    """`<name>.address` beside the key: what `devnet fund $(cat ...) ALGO` needs on a new chain
    (the address is public; the mnemonic file stays the only secret)."""
    path = key_path.with_suffix(".address")
    path.write_text(address + "\n")
    return path


def ipfs_nodes(root: Path, companies: Sequence[str]) -> list[NodePlan]:
    """One IPFS node per company on free loopback ports, each keeping the others connected;
    their repositories are written (identities made here, so every peer id is known)."""
    plans = mesh(
        [
            NodePlan(company, root / slug(company), NodeIdentity.new(), free_port(), free_port())
            for company in companies
        ]
    )
    for plan in plans:
        plan.write()
    return plans


def slug(name: str) -> str:
    return "".join(c if c.isalnum() else "-" for c in name.lower()).strip("-") or "node"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]

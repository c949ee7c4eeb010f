"""A robot agent's configuration file.

    name = "alpha-1"                 # the robot's name in the site file (its depot)
    company = "Alpha Robotics"
    site = "site.toml"               # the shared operating area (sim scenario, grid cells)

    [account]                        # the company's key for this robot: one of
    mnemonic_file = "alpha-1.mnemonic"
    # mnemonic_env = "ALPHA_1_MNEMONIC"

    [market]
    app_id = 1002                    # optional: else the deployment recorded for the network

    [cost]                           # agents.cost.CostParams fields; function = "pkg.mod:fn"
    margin = 1.0

    [mapping]
    mode = "centroids"               # or "frontier"
    hold_rounds = 0                  # start driving only after no auction was open for this
                                     # many rounds (gathers an order's wins; 0 = at once)
    expected_s = 10.0                # how long one mapping takes, until the robot has measured it
    backend = "simulation"           # or "external": a real robot's SLAM maps, see
                                     # agents.robot.mapping_backend ([mapping.external], live)

    [bidding]                        # jobs the robot accepts to bid on
    max_bond_algo = 2.0              # never risk a bid bond above this
    reach_m = 0.0                    # bid only on hexagons whose centre lies this close to the
                                     # robot's depot: its service area (0: the whole site)
    min_orderer_score = 0.0          # skip orderers whose rejections were overturned too often:
                                     # agents.reputation's orderer score, 0..1 (a new orderer
                                     # scores 0.5; 0 bids for everyone)

    [content]                        # market.content: store = "local" (dir) or "kubo" (api_url)
    dir = "content"

    [survey]                         # map unordered cells of the site when idle, list them for sale
    enabled = false
    max_surveys = 1
    idle_s = 5.0                     # after this long with no job to bid on or map
    list_factor = 2.0                # ask = this x the survey's real cost ...
    undercut = 0.9                   # ... but at most this x the market's median auction price
    resolution_m = 0.05

    [audit]                          # serve as an auditor of other companies' disputed maps
    enabled = false                  # join the market's audit pool (stakes its audit_stake)
                                     # if its audit fee covers our average drive to the spots;
                                     # when drawn, drive to the sample spots, score, report

    [cheat]                          # TEST AND DEMO ONLY, off by default: a dishonest robot
    junk_deliveries = 0              # its first N deliveries since the agent started name 32
                                     # random bytes as the map's metadata CID and claim full
                                     # coverage (the junk the dispute path exists for);
                                     # `python -m fleet.demo --dishonest` turns it on

    [agent]
    state_dir = "state/alpha-1"      # crash-safe state: open bids' salts, won jobs, pose
    out_dir = "maps/alpha-1"         # the map files of each delivered job
    poll_s = 0.25                    # between ticks while the robot has work of its own
    round_wait_s = 3.0               # idle: long-poll the next round this long at most (0: poll)
    max_queue = 8                    # stop bidding while this many won jobs wait to be mapped

The network comes from the environment (ALGOD_SERVER ... or the devnet's devnet.env).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents.config import MAX_UINT64, REQUIRED, Table, root_table
from agents.cost import CostModel
from agents.errors import ConfigError
from sim.geometry import Pose
from sim.scenario import MODES

# Where a robot's maps come from (agents.robot.mapping_backend): the simulation, or a real
# robot's SLAM maps; and an optional live view.
BACKENDS = ("simulation", "external")


@dataclass(frozen=True)
class BackendConfig:
    kind: str = "simulation"
    live: tuple[str, int] | None = None
    live_speed: float = 4.0
    maps_dir: Path | None = None
    topic: str = "/map"
    wait_s: float = 30.0
    frame_pose: Pose | None = None
    accuracy_m: float | None = None


SIMULATION = BackendConfig()


def parse_backend(mapping: Table) -> BackendConfig:
    """The backend keys of a robot config's [mapping] table (and its [mapping.external])."""
    kind = mapping.choice("backend", BACKENDS, "simulation")
    live = mapping.text("live", None)
    address = None
    if live is not None:
        host, _, port = live.rpartition(":")
        if not host or not port.isdigit():
            raise ConfigError(f"{mapping.where}: 'live' must be host:port, got {live!r}")
        address = (host, int(port))
    external = mapping.sub("external").only(
        "maps_dir", "topic", "wait_s", "frame_pose", "accuracy_m"
    )
    if kind == "external" and not external.has("maps_dir"):
        raise ConfigError(f"{mapping.where}: backend 'external' needs [mapping.external] maps_dir")
    pose = external.numbers("frame_pose", 3, None)
    return BackendConfig(
        kind=kind,
        live=address,
        live_speed=mapping.number("live_speed", 4.0, minimum=0.0),
        maps_dir=external.path("maps_dir", None),
        topic=external.text("topic", "/map"),
        wait_s=external.number("wait_s", 30.0, minimum=0.0),
        frame_pose=None if pose is None else Pose(pose[0], pose[1], math.radians(pose[2])),
        accuracy_m=external.number("accuracy_m", None, minimum=0.0),
    )


@dataclass(frozen=True)
class AuditPolicy:
    enabled: bool = False  # in the audit pool: drawn to audit other companies' maps


@dataclass(frozen=True)
class RobotConfig:
    path: Path
    name: str
    company: str
    site_path: Path
    account: Table
    app_id: int | None
    cost: CostModel
    mode: str
    hold_rounds: int
    expected_mapping_s: float
    max_bond_microalgo: int
    content: dict[str, Any]
    content_base: Path
    state_dir: Path
    out_dir: Path
    poll_s: float
    max_queue: int
    survey: SurveyPolicy
    backend: BackendConfig = SIMULATION
    audit: AuditPolicy = AuditPolicy()
    min_orderer_score: float = 0.0  # agents.reputation.orderer_problem
    reach_m: float = 0.0  # metres from the depot to a hexagon's centre; 0: the whole site
    # A test and demo cheat, never a policy: the first N deliveries are junk ([cheat]).
    cheat_junk_deliveries: int = 0
    round_wait_s: float = 3.0  # the longest an idle robot long-polls for the next round


@dataclass(frozen=True)
class SurveyPolicy:
    enabled: bool = False
    max_surveys: int = 1
    idle_s: float = 5.0
    list_factor: float = 2.0
    undercut: float = 0.9
    resolution_m: float = 0.05


def load_robot_config(path: str | Path) -> RobotConfig:
    root = root_table(path).only(
        "name", "company", "site", "account", "market", "cost", "mapping", "content", "agent",
        "survey", "bidding", "audit", "cheat",
    )  # fmt: skip
    cheat = root.sub("cheat").only("junk_deliveries")
    audit = root.sub("audit").only("enabled")
    survey = root.sub("survey").only(
        "enabled", "max_surveys", "idle_s", "list_factor", "undercut", "resolution_m"
    )
    market = root.sub("market").only("app_id")
    mapping = root.sub("mapping").only(
        "mode", "hold_rounds", "expected_s", "backend", "live", "live_speed", "external"
    )
    bidding = root.sub("bidding").only("max_bond_algo", "min_orderer_score", "reach_m")
    agent = root.sub("agent").only("state_dir", "out_dir", "poll_s", "round_wait_s", "max_queue")
    name = root.text("name", REQUIRED)
    min_orderer_score = bidding.number("min_orderer_score", 0.0, minimum=0.0)
    if min_orderer_score > 1.0:
        raise ConfigError(
            f"{bidding.where}: 'min_orderer_score' is a score from 0 to 1, got {min_orderer_score:g}"
        )
    try:
        cost = CostModel.from_config(dict(root.data.get("cost", {})))
    except ValueError as exc:
        raise ConfigError(f"{root.where} [cost]: {exc}") from None
    return RobotConfig(
        path=Path(path),
        name=name,
        company=root.text("company", REQUIRED),
        site_path=root.path("site", REQUIRED),
        account=root.sub("account"),
        app_id=market.integer("app_id", None, minimum=1, maximum=MAX_UINT64),
        cost=cost,
        mode=mapping.choice("mode", MODES, "centroids"),
        hold_rounds=mapping.integer("hold_rounds", 0, minimum=0),
        expected_mapping_s=mapping.number("expected_s", 10.0, minimum=0.0),
        max_bond_microalgo=round(bidding.number("max_bond_algo", 2.0, minimum=0.0) * 1e6),
        content=dict(root.data.get("content", {})),
        content_base=root.base_dir,
        state_dir=agent.path("state_dir", f"state/{name}"),
        out_dir=agent.path("out_dir", f"maps/{name}"),
        poll_s=agent.number("poll_s", 0.25, minimum=0.01),
        round_wait_s=agent.number("round_wait_s", 3.0, minimum=0.0),
        max_queue=agent.integer("max_queue", 8, minimum=1),
        survey=SurveyPolicy(
            enabled=survey.flag("enabled", False),
            max_surveys=survey.integer("max_surveys", 1, minimum=0),
            idle_s=survey.number("idle_s", 5.0, minimum=0.0),
            list_factor=survey.number("list_factor", 2.0, minimum=1.0),
            undercut=survey.number("undercut", 0.9, minimum=0.01),
            resolution_m=survey.number("resolution_m", 0.05, minimum=0.005),
        ),
        backend=parse_backend(mapping),
        audit=AuditPolicy(enabled=audit.flag("enabled", False)),
        min_orderer_score=min_orderer_score,
        reach_m=bidding.number("reach_m", 0.0, minimum=0.0),
        cheat_junk_deliveries=cheat.integer("junk_deliveries", 0, minimum=0),
    )

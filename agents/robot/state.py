"""What a robot agent must remember across restarts, written before every transaction.

Above all the salt and price of each committed bid: without them the robot cannot reveal, and an
unrevealed bid's bond is burned. Also the jobs it won (in the order it will map them),
where its last job left it, and what it earned.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from enum import StrEnum
from pathlib import Path
from typing import Any

from agents.durable import load_state, write_json_atomic

STATE_VERSION = 3  # 2: typed map results (MappedJob), one name for the metadata digest;
# 3: the jobs looked at are `seen_to` and `watching` (version 2 kept one `scan_from`)


class JobPhase(StrEnum):
    """A job in the robot's ledger (stored as its value).

    (new job) --price and windows ok--> COMMITTING --lands--> COMMITTED --> REVEALED --> WON
    --> DELIVERED --> DONE; or PASSED, LOST, FORFEITED (not revealed: bond burned), FAILED.
    A rejected delivery: DELIVERED --own check passes--> DEFENDED (audit fee prepaid) --> DONE
    (the map was found good) or CONCEDED; DELIVERED --own check fails--> CONCEDED (the orderer
    is refunded, the bid bond burned)."""

    PASSED = "passed"  # looked at, not bid on (reason recorded)
    COMMITTING = "committing"  # salt and price saved; the commit may or may not have landed
    COMMITTED = "committed"
    REVEALED = "revealed"
    WON = "won"  # queued for mapping
    DELIVERED = "delivered"
    DONE = "done"  # paid (accepted or claimed)
    LOST = "lost"  # another bid won; bond settled back
    FORFEITED = "forfeited"  # not revealed in time: the bond is burned
    FAILED = "failed"  # won but could not deliver a map that meets the order
    DEFENDED = "defended"  # rejected; we stand by the map and prepaid its audit
    CONCEDED = "conceded"  # rejected and found bad (by us, by silence, or by the audit)

    @property
    def terminal(self) -> bool:
        return self in TERMINAL_PHASES

    @property
    def delivered(self) -> bool:
        """A map of this job went out (paid or still waiting)."""
        return self in (JobPhase.DELIVERED, JobPhase.DONE, JobPhase.DEFENDED)


TERMINAL_PHASES = frozenset(
    {
        JobPhase.PASSED,
        JobPhase.DONE,
        JobPhase.LOST,
        JobPhase.FORFEITED,
        JobPhase.FAILED,
        JobPhase.CONCEDED,
    }
)


class SurveyPhase(StrEnum):
    """A map the robot made on its own initiative: PUBLISHING (metadata stored, publish sent or
    not) --> LISTED; an expired listing goes RELISTING --> LISTED; FAILED: below the market's
    least coverage."""

    PUBLISHING = "publishing"
    LISTED = "listed"
    RELISTING = "relisting"
    FAILED = "failed"


class AuditPhase(StrEnum):
    """An audit the robot was drawn for: SURVEYING (driving to the spots) --> SCORED (scores
    and evidence on disk; the report may or may not have landed) --> REPORTED; MISSED: the
    deadline passed first (the stake is burned)."""

    SURVEYING = "surveying"
    SCORED = "scored"
    REPORTED = "reported"
    MISSED = "missed"


@dataclass
class AuditEntry:
    job_id: int
    cell_id: int
    phase: AuditPhase
    mix: str  # hex: the dispute's randomness, which fixes the spots
    deadline: int = 0
    scores: list[int] = field(default_factory=list)
    evidence_cid: str = ""
    reason: str = ""

    def __post_init__(self) -> None:
        self.phase = AuditPhase(self.phase)


@dataclass
class MappedJob:
    """What making one cell's map gave: the figures the robot measured (and prices and declares
    from), and the digests it delivers or publishes."""

    distance_m: float
    time_s: float
    energy_j: float
    coverage_permille: int
    odometry_error_m: float  # the map's estimated position error (declared as its accuracy)
    wall_s: float  # how long making it took here (the robot learns its pace from it)
    real_cost_microalgo: int
    accuracy: float | None = None  # against ground truth: the simulation only
    path: list[list[float]] = field(default_factory=list)  # every tenth pose, metres
    backend: str = "simulation"  # or "external": a real robot's SLAM map (source, distance_from)
    source: str = ""
    distance_from: str = ""
    cid_digest: str = ""  # hex sha2-256 of the ARC-3 metadata: ARC-19 reserve, NFT metadata hash
    content_hash: str = ""  # hex sha2-256 of map.pgm

    @classmethod
    def from_json(cls, data: dict[str, Any] | None) -> MappedJob | None:
        if not data:
            return None
        data = dict(data)
        if "metadata_sha256" in data:  # the name ledgers before version 2 used
            data["cid_digest"] = data.pop("metadata_sha256")
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in names})


@dataclass
class JobEntry:
    cell_id: int
    phase: JobPhase
    price: int = 0
    salt: str = ""  # hex
    reason: str = ""
    quote: dict[str, Any] = field(default_factory=dict)
    asset: int = 0
    metadata_cid: str = ""
    paid: int = 0
    map_dir: str = ""
    result: MappedJob | None = None
    bid_settled: bool = False
    in_flight_until: int = 0  # a commit or reveal sent: it lands by this round or never
    in_flight_tx: str = ""  # its first transaction's id (the node says why it did not land)

    def __post_init__(self) -> None:
        self.phase = JobPhase(self.phase)  # a ledger stores the value


@dataclass
class SurveyEntry:
    """A map the robot made on its own initiative, published and listed for sale."""

    cell_id: int
    phase: SurveyPhase
    price: int = 0
    asset: int = 0
    metadata_cid: str = ""
    map_dir: str = ""
    result: MappedJob | None = None  # its cid_digest finds the NFT if the robot stopped early
    expires_round: int = 0  # the listing can be bought until this round


@dataclass
class RobotState:
    robot: str
    address: str
    app_id: int
    pose: list[float] | None = None  # where the last mapped job left the robot
    seen_to: int = 0  # every job id up to this one has been looked at once
    watching: list[int] = field(default_factory=list)  # ids up to seen_to that may need us still
    jobs: dict[str, JobEntry] = field(default_factory=dict)
    queue: list[int] = field(default_factory=list)  # won jobs, in mapping order
    registered: bool = False
    surveys: dict[str, SurveyEntry] = field(default_factory=dict)  # by cell id
    events_round: int = 0  # the next block to read for market events
    award_prices: list[int] = field(default_factory=list)  # recent winning prices (any job)
    audits: dict[str, AuditEntry] = field(default_factory=dict)  # by job id
    genesis_hash: str = ""  # the chain the ledger belongs to (agents.ledger_key)
    genesis_digest: str = ""

    def entry(self, job_id: int) -> JobEntry | None:
        return self.jobs.get(str(job_id))

    def set(self, job_id: int, entry: JobEntry) -> JobEntry:
        self.jobs[str(job_id)] = entry
        return entry

    def to_json(self) -> dict[str, Any]:
        data = asdict(self)
        data["version"] = STATE_VERSION
        return data

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> RobotState:
        data = dict(data)
        data.pop("version", None)
        if "scan_from" in data:  # a version-2 ledger: ids from scan_from on are looked at again
            data["seen_to"] = int(data.pop("scan_from")) - 1
        jobs = {k: _entry(JobEntry, JobPhase, v) for k, v in data.pop("jobs", {}).items()}
        surveys = {
            k: _entry(SurveyEntry, SurveyPhase, v) for k, v in data.pop("surveys", {}).items()
        }
        audits = {k: AuditEntry(**v) for k, v in data.pop("audits", {}).items()}
        return cls(jobs=jobs, surveys=surveys, audits=audits, **data)


def _entry(cls: type, phases: type[StrEnum], values: dict[str, Any]) -> Any:
    values = dict(values)
    result = MappedJob.from_json(values.get("result"))
    if result is not None and values.get("cid_digest"):  # a survey of a version-1 ledger
        result.cid_digest = values["cid_digest"]
    values.pop("cid_digest", None)
    return cls(**{**values, "phase": phases(values["phase"]), "result": result})


class StateStore:
    def __init__(self, path: Path) -> None:
        self.path = path

    def load(self, robot: str, address: str, app_id: int) -> RobotState:
        state = load_state(self.path, RobotState.from_json)
        if state is None:
            return RobotState(robot=robot, address=address, app_id=app_id)
        if state.address != address:
            # Another account: this ledger is not about it. Keep it aside. (Another market or
            # chain is refused by agents.ledger_key: the file may hold what the robot owes.)
            self.path.rename(self.path.with_suffix(f".{state.app_id}.{state.address[:8]}.json"))
            return RobotState(robot=robot, address=address, app_id=app_id)
        return state

    def save(self, state: RobotState) -> None:
        write_json_atomic(self.path, state.to_json())

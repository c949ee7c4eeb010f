"""Deploy the MappingMarket idempotently on any network, and find it again.

`deploy_market` goes through the generated typed factory (`MappingMarketFactory.deploy`): an app of
the same name by the same creator with the same programs is reused, a changed program makes a new
app beside the old one (the market is immutable, so jobs open on the old one finish there). The
app account is funded to its minimum balance, and the app id is recorded per network, keyed by
genesis hash, in `DEPLOYMENTS_FILE`.

A record is trusted only after checking it against the chain: the app must exist, have the
recorded creator and run the recorded approval program. That matters on the embedded devnet,
whose genesis hash never changes: after a reset an old record names an app that is gone, or an
id that now belongs to another app.
"""

from __future__ import annotations

import base64
import hashlib
import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import algokit_utils
from algokit_utils import AlgoAmount, AlgorandClient, OnSchemaBreak, OnUpdate, SigningAccount
from algosdk.error import AlgodHTTPError

from contracts.artifacts.mapping_market.mapping_market_client import (
    APP_SPEC,
    CreateArgs,
    Grid,
    MappingMarketClient,
    MappingMarketFactory,
    MappingMarketMethodCallCreateParams,
)
from deploy.network import PROJECT_ROOT, dispenser

APP_NAME = "MappingMarket"
DEPLOYMENTS_FILE = Path(
    os.environ.get("DEPLOYMENTS_FILE", PROJECT_ROOT / "out" / "deployments.json")
)
DEFAULT_BOND = 250_000  # microalgo: a bid bond worth losing for a bidder who does not reveal
# The paper's grid: the Moon (radius 1,737.4 km) as GP(m, 0) with 4 m hexagon edges, as
# sim.grid's GoldbergGrid.for_cell_size(1_737_400, 4.0) picks it (a test keeps them equal).
MOON_GRID = Grid(m=302_078, n=0, radius_m=1_737_400)


class DeployError(RuntimeError):
    """Deployment cannot proceed (one line for the user)."""


@dataclass(frozen=True)
class MarketConfig:
    bond: int = DEFAULT_BOND
    grid: Grid = MOON_GRID
    name: str = APP_NAME

    def __post_init__(self) -> None:
        if self.bond < 0:
            raise DeployError("the bid bond cannot be negative")
        if self.grid.m < 1 or self.grid.n < 0 or self.grid.radius_m < 1:
            raise DeployError("the grid needs m >= 1, n >= 0 and a radius of at least 1 m")


@dataclass(frozen=True)
class Deployment:
    """What is recorded per network."""

    genesis_id: str
    app_id: int
    app_name: str
    creator: str
    approval_sha256: str

    @property
    def app_address(self) -> str:
        from algosdk import logic

        return logic.get_application_address(self.app_id)


def approval_sha256(program: bytes) -> str:
    return hashlib.sha256(program).hexdigest()


def _genesis(algorand: AlgorandClient) -> tuple[str, str]:
    params = algorand.client.algod.suggested_params()
    return params.gen, params.gh


def read_records(path: Path = DEPLOYMENTS_FILE) -> dict[str, dict]:
    if not path.exists():
        return {}
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise DeployError(f"cannot read {path}: {exc}") from None
    return data if isinstance(data, dict) else {}


def write_record(deployment: Deployment, genesis_hash: str, path: Path = DEPLOYMENTS_FILE) -> None:
    records = read_records(path)
    records[genesis_hash] = asdict(deployment)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(records, indent=2, sort_keys=True) + "\n")
    tmp.replace(path)


def verify(algorand: AlgorandClient, record: Deployment) -> str | None:
    """None if the recorded app is live and is the one recorded; else why not."""
    try:
        info = algorand.client.algod.application_info(record.app_id)
    except AlgodHTTPError as exc:
        if exc.code == 404:
            return f"app {record.app_id} no longer exists (was the network reset?)"
        raise
    params = info["params"]
    if params.get("creator") != record.creator:
        return f"app {record.app_id} now belongs to {params.get('creator')}, not the market"
    program = base64.b64decode(params.get("approval-program", ""))
    if approval_sha256(program) != record.approval_sha256:
        return f"app {record.app_id} runs another program than the recorded market"
    return None


def recorded_market(
    algorand: AlgorandClient, name: str = APP_NAME, path: Path = DEPLOYMENTS_FILE
) -> Deployment:
    """The market recorded for this network, checked against the chain."""
    genesis_id, genesis_hash = _genesis(algorand)
    raw = read_records(path).get(genesis_hash)
    if raw is None or raw.get("app_name") != name:
        raise DeployError(f"no {name} recorded for network {genesis_id}; run `python -m deploy`")
    record = Deployment(**raw)
    problem = verify(algorand, record)
    if problem is not None:
        raise DeployError(f"the recorded {name}: {problem}; run `python -m deploy`")
    return record


def find_market(algorand: AlgorandClient, name: str = APP_NAME) -> MappingMarketClient:
    """The typed client of the market recorded for this network (what the agents use)."""
    record = recorded_market(algorand, name)
    return MappingMarketClient(algorand=algorand, app_id=record.app_id)


def deployer_account(algorand: AlgorandClient) -> SigningAccount:
    """`DEPLOYER_MNEMONIC` if set; else the local network's dispenser."""
    phrase = os.environ.get("DEPLOYER_MNEMONIC")
    if phrase:
        try:
            return algorand.account.from_mnemonic(mnemonic=phrase)
        except Exception:
            raise DeployError("DEPLOYER_MNEMONIC is not a valid 25-word mnemonic") from None
    return dispenser(algorand)


def _existing_from_record(
    algorand: AlgorandClient, creator: str, name: str, path: Path
) -> algokit_utils.ApplicationLookup:
    """Without an indexer, the factory learns of the existing app from the (checked) record."""
    lookup = algokit_utils.ApplicationLookup(creator=creator)
    _, genesis_hash = _genesis(algorand)
    raw = read_records(path).get(genesis_hash)
    if raw is None or raw.get("app_name") != name or raw.get("creator") != creator:
        return lookup
    record = Deployment(**raw)
    if verify(algorand, record) is not None:
        return lookup
    info = algorand.client.algod.application_info(record.app_id)
    created = int(info["params"].get("created-at-round", 0) or 0)
    lookup.apps[name] = algokit_utils.ApplicationMetaData(
        reference=algokit_utils.ApplicationReference(record.app_id, record.app_address),
        deploy_metadata=algokit_utils.AppDeploymentMetaData(
            name=name, version=_version(), deletable=False, updatable=False
        ),
        created_round=created,
        updated_round=created,
    )
    return lookup


def _version() -> str:
    """The deploy version: a digest of the approval TEAL, so a changed program is visible."""
    return hashlib.sha256(APP_SPEC.source.approval.encode()).hexdigest()[:12]


@dataclass(frozen=True)
class DeployResult:
    deployment: Deployment
    operation: str  # "created", "reused" (or another algokit operation)
    funded: int  # microalgos paid into the app account now


def deploy_market(
    algorand: AlgorandClient,
    deployer: SigningAccount,
    config: MarketConfig = MarketConfig(),  # noqa: B008
    path: Path = DEPLOYMENTS_FILE,
) -> DeployResult:
    factory = MappingMarketFactory(
        algorand,
        app_name=config.name,
        default_sender=deployer.address,
        default_signer=deployer.signer,
        version=_version(),
    )
    existing = None
    if algorand.client.indexer_if_present is None:
        existing = _existing_from_record(algorand, deployer.address, config.name, path)
    client, result = factory.deploy(
        on_update=OnUpdate.AppendApp,
        on_schema_break=OnSchemaBreak.AppendApp,
        create_params=MappingMarketMethodCallCreateParams(
            args=CreateArgs(bond=config.bond, grid=config.grid)
        ),
        existing_deployments=existing,
    )
    funded = _fund_app(algorand, deployer, client.app_address)
    genesis_id, genesis_hash = _genesis(algorand)
    program = base64.b64decode(
        algorand.client.algod.application_info(client.app_id)["params"]["approval-program"]
    )
    deployment = Deployment(
        genesis_id=genesis_id,
        app_id=client.app_id,
        app_name=config.name,
        creator=deployer.address,
        approval_sha256=approval_sha256(program),
    )
    write_record(deployment, genesis_hash, path)
    operation = {
        algokit_utils.OperationPerformed.Create: "created",
        algokit_utils.OperationPerformed.Nothing: "reused",
    }.get(result.operation_performed, result.operation_performed.name.lower())
    return DeployResult(deployment, operation, funded)


def _fund_app(algorand: AlgorandClient, deployer: SigningAccount, app_address: str) -> int:
    """Bring the app account to its own minimum balance (boxes and NFTs are paid by callers)."""
    funded = algorand.account.ensure_funded(
        account_to_fund=app_address,
        dispenser_account=deployer,
        min_spending_balance=AlgoAmount(micro_algo=0),
    )
    return 0 if funded is None else int(funded.amount_funded.micro_algo)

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
    Bounds,
    CreateArgs,
    DisputeRules,
    Grid,
    MappingMarketFactory,
    MappingMarketMethodCallCreateParams,
    Rules,
)
from deploy.network import PROJECT_ROOT, dispenser

APP_NAME = "MappingMarket"
DEPLOYMENTS_FILE = Path(
    os.environ.get("DEPLOYMENTS_FILE", PROJECT_ROOT / "out" / "deployments.json")
)
# The protocol every job of a market follows, fixed at creation. The window bounds suit both the
# embedded devnet's dev mode (the demo's block clock makes a round every 0.25 s) and TestNet or
# MainNet (a round every ~2.8 s): at least 4 rounds to commit and to reveal (11 s on TestNet),
# at least 20 rounds to deliver after the award, at most ~6 days to deliver and ~1 day to
# accept, so no winner's price and bond are locked for longer.
DEFAULT_RULES = Rules(
    commit=Bounds(min_rounds=4, max_rounds=2_000),
    reveal=Bounds(min_rounds=4, max_rounds=2_000),
    delivery=Bounds(min_rounds=20, max_rounds=200_000),
    accept=Bounds(min_rounds=10, max_rounds=30_000),
    bond_floor=250_000,  # microalgo: worth losing for a bidder who does not reveal
    bond_bps=500,  # 5 % of max_price, once that is more than the floor
    provider_stake=1_000_000,  # 1 ALGO locked per registered robot: an identity costs something
    min_coverage=800,  # per mille: no map in this market claims less
    max_resolution_mm=100,  # no map in this market has coarser cells than 10 cm
    listing_rounds=200_000,  # a listing can be bought for about a week on TestNet
)
# The dispute protocol (contracts/mapping_market/README.md, "Disputes"), fixed at creation with
# an arbiter account (`MarketConfig.arbiter`; the deployer when none is named). Windows suit
# TestNet's ~2.8 s rounds: about 1.5 h to answer a rejection, to reveal a seed or to appeal,
# about 15 h for an auditor's robot to reach and map its sample spots, a day for the arbiter.
# A rejection bonds max(0.5 ALGO, 10 % of the price); a defence prepays the 0.3 ALGO audit; a
# map passes when 7 of 8 spots agree at 700 per mille or more (the acceptance index of Birk and
# Carpin); half of what a losing orderer's bond has left after the audit is burned.
DEFAULT_DISPUTE_TERMS = dict(
    answer_rounds=2_000,
    seed_rounds=2_000,
    audit_rounds=20_000,
    appeal_rounds=2_000,
    arbiter_rounds=30_000,
    challenge_floor=500_000,
    challenge_bps=1_000,
    audit_fee=300_000,
    audit_stake=1_000_000,
    appeal_fee=200_000,
    burn_bps=5_000,
    spots=8,
    spot_pass=700,
    spots_needed=7,
    max_draws=8,
)


def dispute_rules(**change: int) -> DisputeRules:
    """The default dispute rules with any term changed."""
    return DisputeRules(**{**DEFAULT_DISPUTE_TERMS, **change})


DEFAULT_DISPUTE_RULES = dispute_rules()


MAX_WINDOW_ROUNDS = 1 << 32  # the contract's limit on any window
MAX_GRID_BITS = 28  # the contract's limit on bit_length(m + 2n)
# The paper's grid: the Moon (radius 1,737.4 km) as GP(m, 0) with 4 m hexagon edges, as
# sim.grid's GoldbergGrid.for_cell_size(1_737_400, 4.0) picks it (a test keeps them equal).
MOON_GRID = Grid(m=302_078, n=0, radius_m=1_737_400)


class DeployError(RuntimeError):
    """Deployment cannot proceed (one line for the user)."""


@dataclass(frozen=True)
class MarketConfig:
    rules: Rules = DEFAULT_RULES
    grid: Grid = MOON_GRID
    name: str = APP_NAME
    disputes: DisputeRules = DEFAULT_DISPUTE_RULES
    arbiter: str | None = None  # hears appeals; None: the deployer

    def __post_init__(self) -> None:
        if self.grid.m < 1 or self.grid.n < 0 or self.grid.radius_m < 1:
            raise DeployError("the grid needs m >= 1, n >= 0 and a radius of at least 1 m")
        if (self.grid.m + 2 * self.grid.n).bit_length() > MAX_GRID_BITS:
            raise DeployError(
                f"the grid GP({self.grid.m}, {self.grid.n}) is too fine: the market checks cell "
                f"ids of grids with m + 2n below 2^{MAX_GRID_BITS}"
            )
        problem = rules_problem(self.rules) or dispute_rules_problem(self.disputes)
        if problem:
            raise DeployError(problem)


def dispute_rules_problem(rules: DisputeRules) -> str | None:
    """Why `create` would refuse these dispute rules (one line), or None."""
    for name in ("answer", "seed", "audit", "appeal", "arbiter"):
        value = int(getattr(rules, f"{name}_rounds"))
        if not 1 <= value <= MAX_WINDOW_ROUNDS:
            return f"the {name} window of {value} rounds needs 1 to 2^32 rounds"
    if rules.audit_fee < 1:
        return "audits need a fee of at least 1 microalgo"
    if rules.challenge_floor < rules.audit_fee:
        return "the challenge floor must cover the audit fee"
    if not (0 <= rules.challenge_bps <= 10_000 and 0 <= rules.burn_bps <= 10_000):
        return "challenge_bps and burn_bps are between 0 and 10,000 basis points"
    if not 1 <= rules.spots <= 32:
        return "an audit samples 1 to 32 spots"
    if not 0 <= rules.spot_pass <= 1_000:
        return "spot_pass is per mille (0 to 1000)"
    if not 1 <= rules.spots_needed <= rules.spots:
        return "spots_needed must be 1 to spots"
    if rules.max_draws < 1:
        return "at least one auditor draw"
    return None


def rules_problem(rules: Rules) -> str | None:
    """Why `create` would refuse these rules (one line, as the contract checks them), or None."""
    for name in ("commit", "reveal", "delivery", "accept"):
        bounds = getattr(rules, name)
        low, high = int(bounds.min_rounds), int(bounds.max_rounds)
        if not 1 <= low <= high <= MAX_WINDOW_ROUNDS:
            return f"the {name} window bounds {low}..{high} need 1 <= min <= max <= 2^32 rounds"
    if rules.bond_floor < 1:
        return "bonds need a floor of at least 1 microalgo"
    if not 0 <= rules.bond_bps <= 10_000:
        return "bond_bps is between 0 and 10,000 basis points"
    if rules.provider_stake < 0:
        return "the provider stake cannot be negative"
    if not 0 <= rules.min_coverage <= 1_000:
        return "min_coverage is per mille (0 to 1000)"
    if rules.max_resolution_mm < 1:
        return "max_resolution_mm must be at least 1"
    if not 1 <= rules.listing_rounds <= MAX_WINDOW_ROUNDS:
        return "listing_rounds must be 1 to 2^32"
    return None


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
            args=CreateArgs(
                grid=config.grid,
                rules=config.rules,
                disputes=config.disputes,
                arbiter=config.arbiter or deployer.address,
            )
        ),
        existing_deployments=existing,
    )
    if client.state.global_state.rules != config.rules:
        raise DeployError(
            f"{config.name} (app {client.app_id}) was created under other rules, and a market's "
            "rules never change: deploy these under another --name"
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

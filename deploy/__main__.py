"""`python -m deploy`: deploy the MappingMarket to the network the environment names.

The same command serves `make deploy`, `algokit project deploy localnet|testnet` and the embedded
devnet (the default when ALGOD_SERVER is unset and the devnet is running). Running it again with
the same contract does nothing but report the app; the app id is recorded per network.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from decimal import Decimal, InvalidOperation
from pathlib import Path
from urllib.error import URLError

from algosdk.error import AlgodHTTPError

from contracts.artifacts.mapping_market.mapping_market_client import Grid
from deploy.market import (
    APP_NAME,
    DEFAULT_RULES,
    DEPLOYMENTS_FILE,
    MOON_GRID,
    DeployError,
    MarketConfig,
    deploy_market,
    deployer_account,
)
from deploy.network import NetworkError, algorand_client, network_env


def parse_grid(text: str) -> Grid:
    try:
        m, n, radius = (int(part) for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"grid must be M,N,RADIUS_M (three integers), got {text!r}"
        ) from None
    return Grid(m=m, n=n, radius_m=radius)


def algo_amount(text: str) -> int:
    """An amount in ALGO (up to 6 decimals) as microalgos."""
    try:
        amount = Decimal(text)
    except InvalidOperation:
        raise argparse.ArgumentTypeError(f"expected ALGO, like 0.1, not {text!r}") from None
    micro = amount * 1_000_000
    if not amount.is_finite() or amount < 0 or micro != micro.to_integral_value():
        raise argparse.ArgumentTypeError(f"ALGO is >= 0 with at most 6 decimals, not {text!r}")
    return int(micro)


def _amount(algo: int | None, micro: int | None, old: str, new: str, default: int) -> int:
    """The new ALGO flag's value, else the deprecated microalgo flag's (said once), else the
    default."""
    if algo is not None:
        return algo
    if micro is not None:
        print(f"note: {old} (microalgo) is deprecated: use {new} {micro / 1e6:g} (ALGO)")
        return micro
    return default


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m deploy",
        description=__doc__.split("\n")[0],
        epilog="example:\n  python -m deploy --bond 0.1 --provider-stake 1",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    rules = DEFAULT_RULES
    parser.add_argument(
        "--bond",
        type=algo_amount,
        default=None,
        metavar="ALGO",
        help=f"least bid bond, ALGO (default {rules.bond_floor / 1e6:g}), e.g. --bond 0.1",
    )
    parser.add_argument(
        "--bond-floor", type=int, default=None, help="deprecated: --bond in ALGO (microalgo)"
    )
    parser.add_argument(
        "--bond-bps",
        type=int,
        default=rules.bond_bps,
        help="bid bond as basis points of a job's max_price, when above the floor",
    )
    parser.add_argument(
        "--provider-stake",
        type=algo_amount,
        default=None,
        metavar="ALGO",
        help=f"what a robot stakes to register, ALGO (default {rules.provider_stake / 1e6:g})",
    )
    parser.add_argument(
        "--stake", type=int, default=None, help="deprecated: --provider-stake in ALGO (microalgo)"
    )
    parser.add_argument(
        "--grid",
        type=parse_grid,
        default=MOON_GRID,
        help="Goldberg grid M,N,RADIUS_M (default: the Moon at 4 m hexagons, "
        f"{MOON_GRID.m},{MOON_GRID.n},{MOON_GRID.radius_m})",
    )
    parser.add_argument("--name", default=APP_NAME, help="app name (deploys are idempotent by it)")
    parser.add_argument(
        "--deployments", type=Path, default=DEPLOYMENTS_FILE, help="where app ids are recorded"
    )
    args = parser.parse_args(argv)
    bond_floor = _amount(args.bond, args.bond_floor, "--bond-floor", "--bond", rules.bond_floor)
    stake = _amount(
        args.provider_stake, args.stake, "--stake", "--provider-stake", rules.provider_stake
    )
    settings = network_env()
    server = settings.get("ALGOD_SERVER", "?") + (
        f":{settings['ALGOD_PORT']}" if settings.get("ALGOD_PORT") else ""
    )
    try:
        chosen = dataclasses.replace(
            rules, bond_floor=bond_floor, bond_bps=args.bond_bps, provider_stake=stake
        )
        config = MarketConfig(rules=chosen, grid=args.grid, name=args.name)
        algorand = algorand_client()
        try:
            algorand.client.algod.status()
        except Exception as exc:  # any failure to talk to algod is the same news for the user
            raise DeployError(f"cannot reach algod at {server}: {exc}") from None
        deployer = deployer_account(algorand)
        result = deploy_market(algorand, deployer, config, path=args.deployments)
    except (DeployError, NetworkError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except (URLError, ConnectionError, TimeoutError) as exc:
        print(f"error: cannot reach algod at {server}: {exc}", file=sys.stderr)
        return 1
    except AlgodHTTPError as exc:
        print(f"error: algod at {server} refused: {exc}", file=sys.stderr)
        return 1
    d = result.deployment
    print(
        f"{d.app_name} app {d.app_id} ({d.app_address}) on {d.genesis_id}: {result.operation}"
        + (f", funded {result.funded} microalgo" if result.funded else "")
    )
    print(f"recorded in {args.deployments}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

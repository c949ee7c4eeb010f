"""`orderer`: a service orderer on the market (make or buy maps of lunar hexagons).

    orderer quote  --config so.toml --seven 10,20          # make-or-buy per cell, with reasons
    orderer order  --config so.toml --cells 123,456         # buy listed maps, open jobs, follow
    orderer order  --config so.toml --near 10,20 --radius-m 8 --mode parallel --no-wait
    orderer follow --config so.toml                         # resume following open orders
    orderer status --config so.toml                         # every order and job
    orderer accept --config so.toml JOB_ID                  # validate a delivery and accept it
    orderer export-site --config so.toml --out site/        # one map_server map of held maps

Cells are the market's Goldberg grid cells: by id (--cells), the cells whose centre lies within
--radius-m of a point (--near LAT,LON), or the paper's seven adjacent hexagons (--seven LAT,LON).
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from pathlib import Path

from algokit_utils import AlgorandClient

from agents.accounts import load_account
from agents.cli_types import latlon
from agents.cost import format_algo, short_algo
from agents.errors import ConfigError, UserError, run_cli
from agents.make_or_buy import Decision, Order
from agents.market_check import open_market
from agents.market_view import owned_maps
from agents.orderer.agent import OrdererAgent, ended_plainly
from agents.orderer.config import MODES, load_orderer_config
from agents.orderer.state import JobState
from deploy.network import algorand_client
from market.client import PROVIDER_PREFIX, Market, Status, Windows
from market.content import content_store_from_config

log = logging.getLogger("orderer")


def _cells(text: str) -> list[int]:
    try:
        cells = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"cell ids are integers, got {text!r}") from None
    if not cells or any(c < 0 for c in cells):
        raise argparse.ArgumentTypeError("give at least one cell id >= 0")
    return cells


def select_cells(market: Market, args: argparse.Namespace) -> list[int]:
    from sim.grid import GridError, seven_hexagons

    grid = market.goldberg_grid()
    try:
        if args.cells:
            bad = [c for c in args.cells if not grid.is_valid(c)]
            if bad:
                raise UserError(
                    f"cell {bad[0]} is not a cell of the market's grid GP({grid.m}, {grid.n})"
                )
            return list(dict.fromkeys(args.cells))
        if args.seven:
            return [int(c) for c in seven_hexagons(grid, *args.seven).cells]
        lat, lon = args.near
        centre = int(grid.latlon_to_cell(lat, lon))
        radius = args.radius_m or 0.0
        k = math.ceil(radius / (1.5 * grid.nominal_edge_m)) + 1
        candidates = grid.disk(centre, k)
        clat, clon = grid.cell_tolatlon(candidates)
        dist = _great_circle_m(lat, lon, clat, clon, grid.radius_m)
        chosen = [int(c) for c, d in zip(candidates, dist, strict=True) if d <= radius]
        return chosen or [centre]
    except GridError as exc:
        raise UserError(str(exc)) from None


def _great_circle_m(lat, lon, lats, lons, radius_m):
    import numpy as np

    p1, p2 = np.radians(lat), np.radians(lats)
    dl = np.radians(lons - lon)
    c = np.sin(p1) * np.sin(p2) + np.cos(p1) * np.cos(p2) * np.cos(dl)
    return radius_m * np.arccos(np.clip(c, -1.0, 1.0))


def build_agent(
    config_path: str | Path,
    algorand: AlgorandClient | None = None,
    agent_class: type[OrdererAgent] = OrdererAgent,
) -> OrdererAgent:
    """The orderer of a config file, on `algorand` (default: the network the environment
    names). `agent_class` lets a front end (the web dashboard) add its own policies."""
    config = load_orderer_config(config_path)
    try:
        store = content_store_from_config(config.content, base_dir=config.content_base)
    except ValueError as exc:
        raise ConfigError(f"{config.path} [content]: {exc}") from None
    algorand = algorand or algorand_client()
    account = load_account(config.account, algorand)
    app_id = config.app_id
    where = f"{config.path} [market] app_id"
    if app_id is None:
        from deploy.market import DeployError, recorded_market

        try:
            app_id = recorded_market(algorand).app_id
        except DeployError as exc:
            raise UserError(str(exc)) from None
        where = "the recorded market"
    return agent_class(config, algorand, account, open_market(algorand, app_id, where), store)


def _order_from_args(agent: OrdererAgent, args: argparse.Namespace) -> Order:
    d = agent.config.order
    cells = select_cells(agent.market, args)
    max_price = d.max_price_microalgo if args.max_price is None else round(args.max_price * 1e6)
    try:
        return Order(
            cells=tuple(cells),
            resolution_m=args.resolution if args.resolution is not None else d.resolution_m,
            min_coverage_permille=(
                args.min_coverage if args.min_coverage is not None else d.min_coverage_permille
            ),
            max_price_microalgo=max_price,
            min_seller_score=d.min_seller_score,
        )
    except ValueError as exc:
        raise UserError(str(exc)) from None


def print_decisions(decisions) -> None:
    print(f"{'cell':>14}  {'decision':<8}  {'buy':>12}  {'make (est.)':>12}  reasons")
    for d in decisions:
        buy = format_algo(d.listing.price_microalgo) if d.listing else "-"
        make = format_algo(d.make_estimate.price_microalgo) if d.make_estimate else "-"
        print(f"{d.cell_id:>14}  {str(d.decision):<8}  {buy:>12}  {make:>12}  {d.reasons[-1]}")
        for reason in d.reasons[:-1]:
            print(f"{'':>54}  {reason}")


def print_status(agent: OrdererAgent) -> None:
    if not agent.state.orders:
        print(f"{agent.config.name}: no orders yet")
        return
    for order in agent.state.orders:
        state = "done" if order.done else "open"
        print(f"order {order.order_id} ({state}, {order.mode}): {len(order.cells)} cells")
        for cell in order.cells:
            key = str(cell)
            if key in order.purchases:
                p = order.purchases[key]
                print(f"  cell {cell}: bought NFT {p['asset']} for {format_algo(p['price'])}")
            elif key in order.jobs:
                j = agent.state.jobs[str(order.jobs[key])]
                if j.state == JobState.RECLAIMED:
                    print(f"  cell {cell}: job {j.job_id} ended: {ended_plainly(j)}")
                    continue
                price = f" at {format_algo(j.price)}" if j.price else ""
                nft = f", NFT {j.asset}" if j.asset else ""
                notes = f" ({'; '.join(j.notes)})" if j.notes else ""
                print(f"  cell {cell}: job {j.job_id} {j.state}{price}{nft}{notes}")
            elif cell in order.to_make:
                print(f"  cell {cell}: job not open yet")
            else:
                decision = next((d for d in order.decisions if d["cell_id"] == cell), None)
                why = decision["reasons"][-1] if decision else ""
                print(f"  cell {cell}: {decision['decision'] if decision else '?'} ({why})")


def _quiet_libraries() -> None:
    """algokit-utils logs a traceback for every refused transaction; the agent already reports
    each failure in one line (and retries), so keep only its own words."""
    from algokit_utils.config import config

    config.logger.setLevel(logging.CRITICAL)


def _follow(agent: OrdererAgent, timeout_s: float | None) -> int:
    """Follow the open orders; 0 when all finished, else 3 with one line saying what is left."""
    finished = agent.follow(timeout_s=timeout_s)
    print_status(agent)
    if finished:
        return 0
    left = sum(1 for o in agent.state.orders if not o.done)
    print(
        f"error: stopped following after {timeout_s or 0:.0f} s with {left} order(s) unfinished "
        f"({agent.waiting_for().split(': ', 1)[-1]}); resume with `orderer follow`",
        file=sys.stderr,
    )
    return 3


def _export_site(agent: OrdererAgent, cells: list[int] | None, out: Path) -> int:
    from agents.orderer.site_export import export_held
    from agents.orderer.site_map import write_site

    print(f"fetching and verifying the maps of {len(cells) if cells else 'every'} held cell(s)")
    site = export_held(agent, cells)
    paths = write_site(site, out)
    ny, nx = site.occupancy.shape
    print(f"site map of {len(site.cells)} cell(s), {nx} x {ny} at {site.resolution:g} m per cell:")
    for path in paths.values():
        print(f"  {path}")
    return 0


CONFIG = "out/demo/orderers/so-1.toml"
EXAMPLES = {
    "quote": f"orderer quote --config {CONFIG} --seven 10,20 --max-price 0.5",
    "order": f"orderer order --config {CONFIG} --cells 1149015056628,1149015580917 --timeout 300",
    "follow": f"orderer follow --config {CONFIG} --timeout 600",
    "status": f"orderer status --config {CONFIG}",
    "sell": f"orderer sell --config {CONFIG} --asset 1029 --price 0.8",
    "delist": f"orderer delist --config {CONFIG} --asset 1029",
    "accept": f"orderer accept --config {CONFIG} 3",
    "export-site": f"orderer export-site --config {CONFIG} --out out/site-map",
}


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="orderer",
        description=__doc__.split("\n")[0],
        epilog="amounts are in ALGO, windows in rounds, distances in metres; e.g.\n  "
        + EXAMPLES["quote"],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", required=True)

    def add(name: str, help_text: str) -> argparse.ArgumentParser:
        p = sub.add_parser(
            name,
            help=help_text,
            description=help_text[0].upper() + help_text[1:] + ".",
            epilog=f"example:\n  {EXAMPLES[name]}",
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        p.add_argument("--config", required=True, metavar="PATH", help="the orderer's TOML config")
        return p

    for name in ("quote", "order"):
        p = add(
            name,
            "make-or-buy per cell, with reasons (nothing is paid)"
            if name == "quote"
            else "order maps of cells: buy listed ones, open a job for each to make, follow",
        )
        where = p.add_mutually_exclusive_group(required=True)
        where.add_argument(
            "--cells", type=_cells, metavar="ID,ID", help="cell ids, comma separated (integers)"
        )
        where.add_argument(
            "--near", type=latlon, metavar="LAT,LON", help="LAT,LON in degrees: cells around it"
        )
        where.add_argument(
            "--seven",
            type=latlon,
            metavar="LAT,LON",
            help="LAT,LON in degrees: the 7 hexagons there",
        )
        p.add_argument(
            "--radius-m", type=float, default=None, metavar="M", help="with --near: radius, metres"
        )
        p.add_argument(
            "--resolution",
            type=float,
            default=None,
            metavar="M",
            help="metres per map cell, at most",
        )
        p.add_argument(
            "--min-coverage",
            type=int,
            default=None,
            metavar="PERMILLE",
            help="per mille of the cell, 0-1000",
        )
        p.add_argument(
            "--max-price", type=float, default=None, metavar="ALGO", help="budget per cell, ALGO"
        )
        if name == "order":
            p.epilog = (
                "each job asks its bidders for the config's [order] min_provider_jobs (paid jobs\n"
                "on the robot's record) and min_provider_score (0 to 1; a new robot scores 0.5),\n"
                "checked on chain when a robot commits; 0 and 0 (the default): any robot bids\n\n"
                + p.epilog
            )
            p.add_argument("--mode", choices=MODES, default=None, help="one job at a time or all")
            p.add_argument("--no-wait", action="store_true", help="return once the order is placed")
            p.add_argument(
                "--timeout",
                type=float,
                default=None,
                metavar="S",
                help="stop following after this, seconds",
            )
            p.add_argument(
                "--anyway",
                action="store_true",
                help="also open jobs for cells nobody serves (outside the robots' site)",
            )
    p = add("follow", "follow open orders until they finish")
    p.add_argument(
        "--timeout", type=float, default=None, metavar="S", help="stop after this, seconds"
    )
    add("status", "every order and job")
    p = add("sell", "list a map NFT we hold for sale on the market")
    p.add_argument(
        "--asset", type=int, required=True, metavar="ASSET_ID", help="the map NFT's asset id"
    )
    p.add_argument("--price", type=float, required=True, metavar="ALGO", help="asking price, ALGO")
    p = add("delist", "take a listed map NFT back")
    p.add_argument(
        "--asset", type=int, required=True, metavar="ASSET_ID", help="the map NFT's asset id"
    )
    p = add("accept", "validate a delivered job and accept it (pays the robot)")
    p.add_argument("job_id", type=int, help="the job's id (see `orderer status`)")
    p.add_argument("--force", action="store_true", help="accept even if validation fails")
    p = add("export-site", "stitch the maps we hold into one map_server map (PGM, YAML, PNG)")
    p.add_argument(
        "--cells", type=_cells, default=None, metavar="ID,ID", help="cell ids (default: all held)"
    )
    p.add_argument(
        "--out", type=Path, required=True, metavar="DIR", help="folder for site.pgm, .yaml, .png"
    )
    return parser


def _our_listing(agent: OrdererAgent, asset: int):
    """This orderer's listing of `asset`, or None (also for an asset that is no market map)."""
    try:
        listings = agent.market.listings_for_cell(agent.market.cell_of_asset(asset))
    except Exception:
        return None
    listing = listings.get(asset)
    return listing if listing is not None and str(listing.seller) == agent.address else None


def _confirm_unserved(agent: OrdererAgent, order: Order) -> bool:
    """Ask before opening jobs nobody would bid on: a yes on a terminal; else refuse (nothing
    is placed) and name --anyway. False: there are none, go on without them."""
    decisions = agent.quote(order)
    unserved = [d for d in decisions if d.decision is Decision.UNSERVED]
    if not _registered_providers(agent.market):
        print(f"note: no robot is registered on market app {agent.market.app_id} yet")
    if not unserved:
        return False
    cells = ", ".join(str(d.cell_id) for d in unserved)
    why = unserved[0].reasons[-2].removeprefix("service: ")
    print_decisions(decisions)
    if sys.stdin.isatty():
        answer = input(f"{len(unserved)} cell(s) ({cells}): {why}. Order anyway? [y/N] ")
        if answer.strip().lower() in ("y", "yes"):
            return True
        raise UserError("order not placed (nothing paid)")
    raise UserError(
        f"{len(unserved)} cell(s) ({cells}): {why}; nothing placed: order them anyway with "
        "--anyway (each escrows its budget until its auction ends without a bid)"
    )


def _registered_providers(market: Market) -> int:
    return sum(
        1
        for name in market.box_names()
        if name.startswith(PROVIDER_PREFIX) and len(name) == len(PROVIDER_PREFIX) + 32
    )


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    _quiet_libraries()
    if getattr(args, "radius_m", None) is not None and args.radius_m < 0:
        parser.error("--radius-m must be >= 0")

    logging.basicConfig(
        level=logging.INFO,
        format="%(asctime)s orderer: %(message)s",
        datefmt="%H:%M:%S",
        stream=sys.stdout,
    )
    agent = build_agent(args.config)
    if args.command == "quote":
        print_decisions(agent.quote(_order_from_args(agent, args)))
        return 0
    if args.command == "order":
        d = agent.config.order
        order = _order_from_args(agent, args)
        windows = Windows(
            commit=d.commit_rounds,
            reveal=d.reveal_rounds,
            delivery=d.delivery_rounds,
            accept=d.accept_rounds,
        )
        anyway = args.anyway or _confirm_unserved(agent, order)
        record, decisions = agent.place_order(order, args.mode or d.mode, windows, anyway=anyway)
        print_decisions(decisions)
        print(
            f"order {record.order_id} placed: {len(record.to_make)} job(s) to open, "
            f"{len(record.purchases)} map(s) bought"
        )
        if args.no_wait:
            agent.step()
            return 0
        return _follow(agent, args.timeout)
    if args.command == "follow":
        return _follow(agent, args.timeout)
    if args.command == "status":
        print_status(agent)
        return 0
    if args.command == "export-site":
        return _export_site(agent, args.cells, args.out)
    if args.command == "sell":
        if args.price <= 0:
            raise UserError("--price must be > 0 ALGO")
        held = {
            m.asset_id: m
            for m in owned_maps(agent.algorand, agent.market, agent.store, agent.address)
        }
        if args.asset not in held:
            listed = _our_listing(agent, args.asset)
            if listed is not None:
                raise UserError(
                    f"NFT {args.asset} is already listed by {agent.config.name} at "
                    f"{short_algo(int(listed.price))} (until round {listed.expires_round}); "
                    "to change the price, `orderer delist` it and sell it again"
                )
            raise UserError(f"{agent.config.name} holds no map NFT {args.asset} of this market")
        agent.market.list_map(agent.address, args.asset, price=round(args.price * 1e6))
        print(f"listed NFT {args.asset} (cell {held[args.asset].cell_id}) for {args.price} ALGO")
        return 0
    if args.command == "delist":
        listing = agent.market.listings_for_cell(agent.market.cell_of_asset(args.asset))
        if args.asset not in listing or str(listing[args.asset].seller) != agent.address:
            raise UserError(f"NFT {args.asset} is not listed by {agent.config.name}")
        agent.market.delist_map(agent.address, args.asset)
        print(f"NFT {args.asset} delisted and back with {agent.config.name}")
        return 0
    # accept
    job = agent.state.jobs.get(str(args.job_id))
    if job is None:
        raise UserError(f"job {args.job_id} is not one of {agent.config.name}'s jobs")
    onchain = agent.market.job(args.job_id)
    if onchain is None or onchain.status not in (Status.DELIVERED, Status.PAID):
        raise UserError(f"job {args.job_id} has no delivery waiting for acceptance")
    job.asset = int(onchain.asset)
    problems = agent.validate(job, onchain)
    if problems and not args.force:
        raise UserError(f"job {args.job_id} fails validation: {'; '.join(problems)} (--force)")
    print(agent.accept_delivery(job))
    agent.save()
    return 0


def entry_point() -> None:
    sys.exit(run_cli(main))


if __name__ == "__main__":
    entry_point()

"""`robot-agent`: run one robot of one company on the market.

robot-agent run --config robots/alpha-1.toml      # until stopped (Ctrl-C or SIGTERM)
robot-agent check --config robots/alpha-1.toml    # validate the config, show the account
robot-agent status --config robots/alpha-1.toml   # what the robot's ledger holds
robot-agent company --folder out/demo --company "Alpha Robotics"   # a company's robots, one process
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import time

from agents.accounts import load_account
from agents.cost import short_algo
from agents.durable import load_state
from agents.errors import UserError, run_cli
from agents.market_check import open_market
from agents.robot.config import load_robot_config
from agents.robot.startup import open_store_and_state_dir, say_started
from agents.robot.state import RobotState, StateStore
from agents.site import load_site
from deploy.network import algorand_client


def _market_app_id(config, algorand) -> int:
    if config.app_id is not None:
        return config.app_id
    from deploy.market import DeployError, recorded_market

    try:
        return recorded_market(algorand).app_id
    except DeployError as exc:
        raise UserError(str(exc)) from None


def build_agent(config_path: str):
    from agents.robot.agent import RobotAgent

    config = load_robot_config(config_path)
    site = load_site(config.site_path)
    site.depot(config.name)
    store = open_store_and_state_dir(config)
    algorand = algorand_client()
    account = load_account(config.account, algorand)
    where = f"{config.path} [market] app_id" if config.app_id else "the recorded market"
    market = open_market(algorand, _market_app_id(config, algorand), where)
    return RobotAgent(config, algorand, account, market, store, site)


def _configure_logging(name: str) -> None:
    logging.basicConfig(
        level=logging.INFO,
        format=f"%(asctime)s {name}: %(message)s",
        datefmt="%H:%M:%S",
        stream=sys.stdout,
    )


def _quiet_libraries() -> None:
    """algokit-utils logs a traceback for every refused transaction; the agent already reports
    each failure in one line (and retries), so keep only its own words."""
    from algokit_utils.config import config

    config.logger.setLevel(logging.CRITICAL)


def main(argv: list[str] | None = None) -> int:
    config = "out/demo/robots/alpha-1.toml"
    parser = argparse.ArgumentParser(
        prog="robot-agent",
        description=__doc__.split("\n")[0],
        epilog=f"amounts are in ALGO (the config's [bidding] max_bond_algo too); e.g.\n"
        f"  robot-agent run --config {config}",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for name, help_text, example in (
        ("run", "run the robot until stopped", "--for-seconds 600"),
        ("check", "validate the config and show the account", ""),
        ("status", "show the robot's ledger (prices in ALGO)", ""),
    ):
        p = sub.add_parser(
            name,
            help=help_text,
            description=help_text[0].upper() + help_text[1:] + ".",
            epilog=f"example:\n  robot-agent {name} --config {config} {example}".rstrip(),
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        p.add_argument("--config", required=True, metavar="PATH", help="the robot's TOML config")
        if name == "run":
            p.add_argument(
                "--for-seconds",
                type=float,
                default=None,
                metavar="S",
                help="stop after this many seconds (default: until Ctrl-C or SIGTERM)",
            )
    _add_company_command(sub)
    args = parser.parse_args(argv)
    _quiet_libraries()

    if args.command == "company":
        return _run_company(args)

    if args.command == "status":
        config = load_robot_config(args.config)
        data = StateStore(config.state_dir / "state.json").path
        if not data.exists():
            print(f"{config.name}: no ledger yet ({data})")
            return 0
        state = load_state(data, RobotState.from_json)
        print(f"{config.name} ({state.address}) on app {state.app_id}")
        for job_id, entry in sorted(state.jobs.items(), key=lambda kv: int(kv[0])):
            print(
                f"  job {job_id:>4}  cell {entry.cell_id}  {entry.phase:<10}"
                f"  price {short_algo(entry.price) if entry.price else '-'}  {entry.reason}"
            )
        return 0

    agent = build_agent(args.config)
    if args.command == "check":
        print(
            f"{agent.config.name} of {agent.config.company}: account {agent.address}, "
            f"market app {agent.market.app_id}, site {agent.site.path} "
            f"({len(agent.site.cell_ids)} cells)"
        )
        return 0

    _configure_logging(agent.config.name)
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    log = logging.getLogger("robot")
    say_started(agent, log)
    until = None if args.for_seconds is None else time.time() + args.for_seconds
    try:
        agent.run(until)
    except KeyboardInterrupt:
        logging.getLogger("robot").info("stopping; the ledger is saved")
    return 0


def _add_company_command(sub) -> None:
    help_text = "run every robot of one company of a market folder in one process"
    p = sub.add_parser(
        "company",
        help=help_text,
        description=help_text[0].upper() + help_text[1:] + " (each with its own key, "
        "ledger, status.json and pricing; see agents/robot/company.py).",
        epilog='examples:\n  robot-agent company --folder out/demo --company "Alpha Robotics"\n'
        "  robot-agent company --folder out/demo --robots alpha-1,alpha-2 --for-seconds 600",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--folder", required=True, metavar="DIR", help="the market folder (its robots/*.toml)"
    )
    p.add_argument("--company", metavar="NAME", help="the company whose robots to run")
    p.add_argument("--robots", metavar="A,B", help="the robots to run, by name (robots/NAME.toml)")
    p.add_argument(
        "--for-seconds",
        type=float,
        default=None,
        metavar="S",
        help="stop after this many seconds (default: until Ctrl-C or SIGTERM)",
    )


def _run_company(args) -> int:
    from pathlib import Path

    from agents.robot.company import company_configs, run_company

    if args.company is None and args.robots is None:
        raise UserError("name the robots to run: --company NAME or --robots A,B")
    robots = [n.strip() for n in args.robots.split(",") if n.strip()] if args.robots else None
    if args.robots is not None and not robots:
        raise UserError("--robots: give robot names separated by commas, e.g. alpha-1,alpha-2")
    paths = company_configs(Path(args.folder), args.company, robots)
    until = None if args.for_seconds is None else time.time() + args.for_seconds
    return run_company(paths, until)


def entry_point() -> None:
    sys.exit(run_cli(main))


if __name__ == "__main__":
    entry_point()

"""The README's "by hand" path, command by command, from a fresh devnet with the demo's configs.

The demo's folder (site, keys, robot and orderer configs, the orderer's ledger) is made the way
`python -m fleet.demo --content local` makes it, on a devnet of its own that is then gone. A new
devnet is started with the CLI, the market deployed with `python -m deploy`, and from there only
the commands the README lists are run: the old ledger is refused until moved aside, `devnet fund`
pays the demo's accounts, a robot registers and bids, `orderer order` refuses a cell nobody
serves and makes one the robot serves, and selling twice says the map is already listed.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from cli_runs import one_error_line as error_line
from cli_runs import run_module as run
from market_harness import wait_until

from agents.orderer.config import load_orderer_config
from deploy.market import MarketConfig, deploy_market
from deploy.network import algorand_client, dispenser
from devnet.node import read_env_file
from fleet.demo import DEMO_LAT_LON, ORDER_DEFAULTS, ROBOTS
from fleet.folder import SiteSpec, prepare
from fleet.processes import robot_process
from market.client import Market

pytestmark = [pytest.mark.devnet, pytest.mark.timeout(300)]

ROOT = Path(__file__).resolve().parents[2]
PORTS = ["--port", "0", "--kmd-port", "0", "--indexer-port", "0", "--accounts", "1"]


def start_devnet(data_dir: Path, *extra: str) -> dict[str, str]:
    started = run({}, "devnet", "start", "--data-dir", str(data_dir), *PORTS, *extra)
    assert started.returncode == 0, started.stderr
    return read_env_file(data_dir / "devnet.env")


def stop_devnet(data_dir: Path) -> None:
    run({}, "devnet", "stop", "--data-dir", str(data_dir))


def demo_folder(root: Path, devnet_dir: Path):
    """What the demo leaves behind: its folder, written on its own (now stopped) devnet, with
    the orderer's ledger of that chain."""
    from agents.orderer.__main__ import build_agent
    from sim.grid import seven_hexagons

    env = start_devnet(devnet_dir)
    try:
        algorand = algorand_client(env)
        deployed = deploy_market(
            algorand, dispenser(algorand, env), MarketConfig(), path=root / "deployments.json"
        )
        app_id = deployed.deployment.app_id
        grid = Market(algorand, app_id).goldberg_grid()
        seven = [int(c) for c in seven_hexagons(grid, *DEMO_LAT_LON).cells]
        site = [int(c) for c in grid.disk(seven[0], 2)]
        folder = prepare(
            root, algorand, app_id, SiteSpec(cells=site), ROBOTS[:1], ("so-1",),
            order_defaults=ORDER_DEFAULTS, ipfs=False,
        )  # fmt: skip
        build_agent(folder.orderer("so-1").config_path, algorand).save()  # the demo's ledger
        outside = next(int(c) for c in grid.disk(seven[0], 4) if int(c) not in site)
        return folder, seven[0], outside
    finally:
        stop_devnet(devnet_dir)


def test_the_readme_by_hand_path_from_a_fresh_devnet(tmp_path: Path) -> None:
    demo = tmp_path / "demo"
    folder, inside, outside = demo_folder(demo, tmp_path / "demo-devnet")
    so = str(folder.orderer("so-1").config_path)
    robot = folder.robots[0]

    # devnet start --round-s 0.25 ; python -m deploy
    chain_dir = tmp_path / "devnet"
    env = start_devnet(chain_dir, "--round-s", "0.25")
    try:
        env["DEPLOYMENTS_FILE"] = str(tmp_path / "deployments.json")
        deployed = run(env, "deploy")
        assert deployed.returncode == 0, deployed.stderr
        assert f"app {folder.app_id} " in deployed.stdout  # the demo's configs name this app

        # The demo's ledger is of the demo's chain: refused, naming the file to move aside.
        line = error_line(run(env, "agents.orderer", "status", "--config", so))
        ledger = load_orderer_config(so).state_dir / "state.json"
        assert str(ledger) in line and "move that file aside" in line
        shutil.move(demo / "state", demo / "state.demo")

        # devnet fund $(cat out/demo/keys/NAME.address) ALGO
        for name, algo in ((robot.name, "20"), ("so-1", "100")):
            address = (demo / "keys" / f"{name}.address").read_text().strip()
            funded = run({}, "devnet", "fund", address, algo, "--data-dir", str(chain_dir))
            assert funded.returncode == 0, funded.stderr
            assert f"funded {address} with {algo}.000000 ALGO" in funded.stdout

        # robot-agent run --config out/demo/robots/alpha-1.toml
        proc = robot_process(folder, robot.name, env).start()
        wait_until(lambda: "registered as a provider" in proc.log_path.read_text(), 90,
                   "the robot to say it registered")  # fmt: skip

        # A cell outside the robots' site: refused, nothing placed.
        refused = run(env, "agents.orderer", "order", "--config", so, "--cells", str(outside))
        line = error_line(refused)
        assert f"({outside})" in line and "nobody serves this cell" in line and "--anyway" in line
        assert f"{outside}  unserved" in refused.stdout, refused.stdout
        market = Market(algorand_client(env), folder.app_id)
        assert market.job_count() == 0 and not ledger.exists()  # no job, no order queued

        # orderer order --cells INSIDE: made, delivered, accepted, with a line per step.
        ordered = run(env, "agents.orderer", "order", "--config", so, "--cells", str(inside),
                      "--timeout", "150", timeout=200)  # fmt: skip
        assert ordered.returncode == 0, ordered.stdout + ordered.stderr
        out = ordered.stdout
        assert f"cell 1 of 1 ({inside}): job 1 open, 1.000000 ALGO escrowed" in out, out
        assert "awarded to" in out and "delivery validated and accepted" in out, out
        log = proc.log_path.read_text()
        for step in ("committed a sealed bid", "revealed our bid of", "job 1: WON cell"):
            assert step in log, log
        asset = out.split("accepted: NFT ", 1)[1].split()[0]

        # orderer sell, twice
        sold = run(env, "agents.orderer", "sell", "--config", so, "--asset", asset,
                   "--price", "0.5")  # fmt: skip
        assert sold.returncode == 0 and f"listed NFT {asset}" in sold.stdout, sold.stderr
        again = run(env, "agents.orderer", "sell", "--config", so, "--asset", asset,
                    "--price", "0.7")  # fmt: skip
        line = error_line(again)
        assert f"NFT {asset} is already listed by so-1 at 0.5 ALGO" in line
        proc.stop()
    finally:
        stop_devnet(chain_dir)

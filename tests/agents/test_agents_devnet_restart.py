"""The chain stops and starts again in the middle of an order: the agents ride it out.

This test runs its own devnet process (it has to stop and start the network), whatever network
the environment names for the other tests.
"""

from __future__ import annotations

import time

import pytest
from deadlines import seconds
from market_harness import TWO_ROBOTS, LiveMarket, fees_since, seven_cells, wait_until

from agents.make_or_buy import Order
from agents.orderer.agent import OrdererAgent
from agents.orderer.config import load_orderer_config
from deploy.market import MarketConfig, deploy_market
from deploy.network import advance_rounds, algorand_client, dispenser
from fleet.chain import ChainSession
from fleet.folder import SiteSpec, prepare
from fleet.processes import BlockClock, DevnetProcess, robot_process
from market.client import Market, Windows
from market.content import LocalContentStore

pytestmark = [pytest.mark.devnet, pytest.mark.slow, pytest.mark.timeout(240)]


def test_agents_reconnect_after_the_devnet_restarts(tmp_path):
    devnet = DevnetProcess(tmp_path / "devnet")
    live: LiveMarket | None = None
    env = devnet.start()
    try:
        algorand = algorand_client(env)
        funder = dispenser(algorand, env)
        app_id = deploy_market(
            algorand, funder, MarketConfig(), tmp_path / "deployments.json"
        ).deployment.app_id
        market = Market(algorand, app_id)
        cells = seven_cells(market)
        folder = prepare(
            tmp_path / "market", algorand, app_id, SiteSpec(cells=cells, seed=5), TWO_ROBOTS,
            ("so-1",), poll_s=0.1,
        )  # fmt: skip
        chain = ChainSession(algorand, funder, True)
        live = LiveMarket(chain, market, folder, env, cells)
        with BlockClock(lambda: advance_rounds(algorand, 1), interval_s=0.2) as clock:
            for robot in folder.robots:
                live.processes[robot.name] = robot_process(folder, robot.name, env).start()
            wait_until(
                lambda: all(market.provider(p.account.address) for p in folder.robots),
                60,
                "the robots to register",
            )
            first_round, before = chain.last_round() + 1, live.balances()
            participant = folder.orderer("so-1")
            so = OrdererAgent(
                load_orderer_config(participant.config_path), algorand, participant.account,
                market, LocalContentStore(folder.content_dir),
            )  # fmt: skip
            so.place_order(
                Order(tuple(cells[:2]), 0.05, 900, 1_000_000), "sequential",
                Windows(commit=12, reveal=12, delivery=300, accept=100),
            )  # fmt: skip
            so.follow(timeout_s=1.0)
            assert so.state.jobs, "the first job is open"

            devnet.stop()  # the whole network goes away for a while
            time.sleep(3.0)
            errors_during_outage = clock.errors
            env_again = devnet.start()
            assert env_again["ALGOD_PORT"] == env["ALGOD_PORT"]

            assert so.follow(timeout_s=seconds(150)), "the order finished after the restart"
            assert errors_during_outage > 0  # the outage was real
            for robot in folder.robots:
                assert live.processes[robot.name].alive, f"{robot.name} survived the outage"
                assert "chain unreachable" in live.log(robot.name)
            states = sorted(j.state for j in so.state.jobs.values())
            assert states == ["accepted", "accepted"]
            live.stop_all()
            fees = fees_since(chain, set(live.addresses()), first_round)
            assert sum(before.values()) == sum(live.balances().values()) + fees
    finally:
        if live is not None:
            live.stop_all()  # the robots first: they would only retry a chain that is gone
        devnet.stop()

"""Fixtures for the agents' tests: one market app per session on the `chain` network."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from deploy.market import MarketConfig, deploy_market
from market.client import Market


@pytest.fixture(scope="session")
def market(chain, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Market]:
    records = tmp_path_factory.mktemp("deploy") / "deployments.json"
    result = deploy_market(
        chain.algorand,
        chain.dispenser,
        MarketConfig(name="AgentsTestMarket"),
        records,
    )
    yield Market(chain.algorand, result.deployment.app_id)

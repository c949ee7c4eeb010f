"""Fixtures for the devnet tests: the Probe test contract, compiled once per session."""

from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path
from types import ModuleType

import pytest
from algokit_utils import AlgoAmount, PaymentParams

from contracts import build

PROBE_SOURCE = Path(__file__).parent / "contracts" / "probe"


@pytest.fixture(scope="session")
def probe_build(tmp_path_factory: pytest.TempPathFactory) -> build.BuiltContract:
    """Compile tests/devnet/contracts/probe with the project's pipeline (puyapy, AVM 10)."""
    root = tmp_path_factory.mktemp("probe-project")
    (root / "contracts").mkdir()
    shutil.copy(build.PROJECT_ROOT / "contracts" / "__init__.py", root / "contracts")
    shutil.copytree(PROBE_SOURCE, root / "contracts" / "probe")
    (built,) = build.build_all(root=root)
    return built


@pytest.fixture(scope="session")
def probe_client(probe_build: build.BuiltContract) -> ModuleType:
    """The typed client algokit-client-generator wrote for Probe."""
    spec = importlib.util.spec_from_file_location("probe_client", probe_build.client)
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def new_probe(probe_client):
    """Deploy a Probe app for an owner account and fund it with 2 ALGO (for its boxes)."""

    def deploy(chain, owner):
        factory = probe_client.ProbeFactory(
            chain.algorand, default_sender=owner.address, default_signer=owner.signer
        )
        client, _ = factory.send.create.bare()
        pay = PaymentParams(
            sender=owner.address, receiver=client.app_address, amount=AlgoAmount.from_algo(2)
        )
        chain.algorand.send.payment(pay)
        return client

    return deploy

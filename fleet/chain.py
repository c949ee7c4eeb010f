"""A chain to run against, for tests and scripts: the network the environment names, or a
private devnet on free ports in a temporary directory that is removed afterwards."""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import algokit_utils
from algokit_utils import AlgorandClient

from deploy import network
from devnet.chain import new_temp_dir
from devnet.node import Devnet, DevnetConfig


@dataclass
class ChainSession:
    algorand: AlgorandClient
    dispenser: algokit_utils.SigningAccount
    is_devnet: bool
    devnet: Devnet | None = None  # set when this session started its own devnet

    def new_account(self, algos: float = 100.0) -> algokit_utils.SigningAccount:
        """A fresh account funded with ``algos`` from the dispenser."""
        return network.new_funded_account(self.algorand, round(algos * 1_000_000))

    def advance_rounds(self, n: int) -> int:
        return network.advance_rounds(self.algorand, n)

    def last_round(self) -> int:
        return network.last_round(self.algorand)


def scratch_dir(prefix: str) -> Path:
    """A temporary directory, in memory (/dev/shm) where there is one: the ledger's fsyncs
    are then free. Left-overs of processes that were killed are removed."""
    return new_temp_dir(prefix)


@contextmanager
def chain_session(
    env: Mapping[str, str] | None = None, block_ms: int = 0, steady: bool = False
) -> Iterator[ChainSession]:
    """The network ``ALGOD_SERVER`` names, or else a private devnet for the duration."""
    environ = os.environ if env is None else env
    if environ.get("ALGOD_SERVER"):
        algorand = network.algorand_client(environ)
        yield ChainSession(
            algorand, network.dispenser(algorand, environ), network.is_devnet(algorand)
        )
        return
    data_dir = scratch_dir("devnet-session-")
    devnet = Devnet(
        DevnetConfig(
            data_dir=data_dir,
            algod_port=0,
            kmd_port=0,
            indexer_port=0,
            block_ms=block_ms,
            steady=steady,
        )
    ).start()
    try:
        net_env = devnet.env()
        algorand = network.algorand_client(net_env)
        yield ChainSession(algorand, network.dispenser(algorand, net_env), True, devnet)
    finally:
        devnet.stop()
        shutil.rmtree(data_dir, ignore_errors=True)

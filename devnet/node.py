"""A whole devnet in one process: the chain and its algod, KMD and indexer servers."""

from __future__ import annotations

import errno
import threading
from dataclasses import dataclass, field
from pathlib import Path

from . import genesis, jig
from .algod import algod_router
from .chain import Chain, ChainConfig
from .codec import DevKey
from .httpguard import IDLE_TIMEOUT_S
from .indexer import indexer_router
from .kmd import kmd_router, seed_default_wallet
from .web import make_server, serve_in_thread

LOCALNET_TOKEN = "a" * 64
ENV_FILE = "devnet.env"


class DevnetError(RuntimeError):
    """A devnet cannot start (a port in use, an unusable data dir)."""


@dataclass
class DevnetConfig:
    data_dir: Path = Path(".devnet")
    host: str = "127.0.0.1"
    algod_port: int = 4001  # 0 picks a free port (tests)
    kmd_port: int = 4002
    indexer_port: int = 8980
    token: str = LOCALNET_TOKEN
    block_ms: int = 0  # 0: dev mode, one block per group
    steady: bool = (
        False  # with block_ms: one block every block_ms, empty or not (chain.ChainConfig)
    )
    accounts: int = 10
    algos_each: int = 1_000_000
    eval_timeout_s: float = jig.EVAL_TIMEOUT_S  # each run of the evaluator, at most
    http_timeout_s: float = IDLE_TIMEOUT_S  # an idle or half-open connection is closed then
    wait_for_block_s: float = 10.0  # the longest a status/wait-for-block-after long poll waits


@dataclass
class Devnet:
    config: DevnetConfig
    chain: Chain | None = None
    ports: dict[str, int] = field(default_factory=dict)
    _servers: list = field(default_factory=list)
    _threads: list[threading.Thread] = field(default_factory=list)

    def start(self) -> Devnet:
        cfg = self.config
        self.chain = Chain(
            ChainConfig(
                data_dir=Path(cfg.data_dir),
                block_ms=cfg.block_ms,
                steady=cfg.steady,
                n_accounts=cfg.accounts,
                algos_each=cfg.algos_each,
                eval_timeout_s=cfg.eval_timeout_s,
                wait_for_block_s=cfg.wait_for_block_s,
            )
        )
        try:  # this devnet owns the data dir now: the settings of an earlier run are stale
            (Path(cfg.data_dir) / ENV_FILE).unlink(missing_ok=True)
            seed_default_wallet(self.chain.store, self.genesis_keys())
            for name, port, router, headers in (
                ("algod", cfg.algod_port, algod_router(self.chain), ("X-Algo-API-Token",)),
                ("kmd", cfg.kmd_port, kmd_router(self.chain.store), ("X-KMD-API-Token",)),
                (
                    "indexer",
                    cfg.indexer_port,
                    indexer_router(self.chain),
                    ("X-Indexer-API-Token", "X-Algo-API-Token"),
                ),
            ):
                server = _bind(cfg.host, port, router, cfg.token, headers, name, cfg.http_timeout_s)
                self._servers.append(server)
                self.ports[name] = server.server_address[1]
        except BaseException:
            self.stop()
            raise
        self._threads = [serve_in_thread(s) for s in self._servers]
        self.write_env_file()
        return self

    def stop(self) -> None:
        for server in self._servers:
            if self._threads:  # shutdown() waits for serve_forever: only if it ever ran
                server.shutdown()
            server.server_close()
        self._servers.clear()
        self._threads.clear()
        if self.chain is not None:
            self.chain.close()
            self.chain = None

    def __enter__(self) -> Devnet:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- what clients need to connect ----------------------------------------------------------
    def url(self, name: str) -> str:
        return f"http://{self.config.host}:{self.ports[name]}"

    def genesis_keys(self) -> list[DevKey]:
        return [genesis.dispenser_key()] + [genesis.dev_key(i) for i in range(self.config.accounts)]

    def env(self) -> dict[str, str]:
        host = f"http://{self.config.host}"
        token = self.config.token
        return {
            "ALGOD_SERVER": host,
            "ALGOD_PORT": str(self.ports["algod"]),
            "ALGOD_TOKEN": token,
            "KMD_SERVER": host,
            "KMD_PORT": str(self.ports["kmd"]),
            "KMD_TOKEN": token,
            "INDEXER_SERVER": host,
            "INDEXER_PORT": str(self.ports["indexer"]),
            "INDEXER_TOKEN": token,
            "DISPENSER_MNEMONIC": genesis.dispenser_key().mnemonic,
        }

    def write_env_file(self) -> Path:
        path = Path(self.config.data_dir) / ENV_FILE
        lines = ["# The embedded devnet's connection settings (dev keys only). `source` it, or"]
        lines.append("# let deploy.network read it.")
        lines += [f'{k}="{v}"' if " " in v else f"{k}={v}" for k, v in self.env().items()]
        path.write_text("\n".join(lines) + "\n")
        return path


def _bind(
    host: str,
    port: int,
    router,
    token: str,
    headers: tuple[str, ...],
    name: str,
    idle_timeout_s: float,
):
    try:
        return make_server(host, port, router, token, headers, name, idle_timeout_s)
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            raise DevnetError(
                f"port {port} ({name}) is in use: is LocalNet or another devnet running? "
                f"Stop it or choose other ports."
            ) from None
        raise DevnetError(f"cannot listen on {host}:{port} for {name}: {exc.strerror}") from None


def read_env_file(path: Path) -> dict[str, str]:
    """Parse a devnet.env (KEY=value lines, optional double quotes, # comments)."""
    env: dict[str, str] = {}
    for line in path.read_text().splitlines():
        line = line.strip()
        if not line or line.startswith("#") or "=" not in line:
            continue
        key, _, value = line.partition("=")
        env[key.strip()] = value.strip().strip('"')
    return env

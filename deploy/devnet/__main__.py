"""``python -m deploy.devnet`` (also the ``devnet`` console script): run the embedded devnet.

devnet start   [--data-dir DIR] [--port 4001] [--kmd-port 4002] [--indexer-port 8980]
               [--block-ms 0] [--accounts 10] [--foreground]
devnet stop    [--data-dir DIR]
devnet status  [--data-dir DIR]
devnet reset   [--data-dir DIR]       wipe the chain (restarts it if it was running)
devnet advance N [--data-dir DIR]     make N empty blocks
devnet accounts [--data-dir DIR]      the funded dev accounts and their mnemonics
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

from . import genesis
from .node import ENV_FILE, Devnet, DevnetConfig, DevnetError, read_env_file

DEFAULT_DATA_DIR = Path(__file__).resolve().parents[2] / ".devnet"  # the project's, git-ignored
PID_FILE = "devnet.pid"
LOG_FILE = "devnet.log"
CONFIG_FILE = "devnet.json"
START_TIMEOUT_S = 120


class CliError(Exception):
    """One line for the user, exit status 1."""


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="devnet", description="The embedded Algorand devnet.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def with_dir(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
        p.add_argument(
            "--data-dir",
            type=Path,
            default=DEFAULT_DATA_DIR,
            help=f"where the chain lives (default: {DEFAULT_DATA_DIR})",
        )
        return p

    start = with_dir(sub.add_parser("start", help="start the devnet (in the background)"))
    start.add_argument("--port", type=int, default=4001, help="algod port (default 4001)")
    start.add_argument("--kmd-port", type=int, default=4002)
    start.add_argument("--indexer-port", type=int, default=8980)
    start.add_argument("--host", default="127.0.0.1")
    start.add_argument("--token", default="a" * 64, help="API token (default: LocalNet's)")
    start.add_argument(
        "--block-ms",
        type=int,
        default=0,
        help="0 (default): a block per transaction group; N: gather groups for N ms per block",
    )
    start.add_argument("--accounts", type=int, default=10, help="funded dev accounts at genesis")
    start.add_argument("--foreground", action="store_true", help="run in this terminal")
    with_dir(sub.add_parser("stop", help="stop the devnet"))
    with_dir(sub.add_parser("status", help="is it running, at which round"))
    with_dir(sub.add_parser("reset", help="wipe the chain; restart it if it was running"))
    advance = with_dir(sub.add_parser("advance", help="make N empty blocks"))
    advance.add_argument("rounds", type=int)
    with_dir(sub.add_parser("accounts", help="the genesis dev accounts and mnemonics"))
    return parser


# -- process bookkeeping -------------------------------------------------------------------------
def _running_pid(data_dir: Path) -> int | None:
    try:
        pid = int((data_dir / PID_FILE).read_text().strip())
    except (FileNotFoundError, ValueError):
        return None
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return None
    except PermissionError:
        return pid
    return None if _is_zombie(pid) else pid


def _is_zombie(pid: int) -> bool:
    """A killed devnet whose parent never reaped it still answers os.kill(pid, 0)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rpartition(")")[2].split()[0] in ("Z", "X")


def _algod_get(data_dir: Path, path: str, method: str = "GET") -> dict:
    env = read_env_file(data_dir / ENV_FILE)
    url = f"{env['ALGOD_SERVER']}:{env['ALGOD_PORT']}{path}"
    request = urllib.request.Request(
        url, method=method, headers={"X-Algo-API-Token": env["ALGOD_TOKEN"]}
    )
    with urllib.request.urlopen(request, timeout=60) as response:
        return json.loads(response.read() or b"null") or {}


def _config_from_args(args: argparse.Namespace) -> DevnetConfig:
    for name in ("port", "kmd_port", "indexer_port"):
        value = getattr(args, name)
        if not 0 <= value <= 65535:
            raise CliError(
                f"--{name.replace('_', '-')} must be a port number (0-65535), not {value}"
            )
    if args.block_ms < 0:
        raise CliError("--block-ms must be 0 (dev mode) or a positive number of milliseconds")
    if not 0 <= args.accounts <= 1000:
        raise CliError("--accounts must be between 0 and 1000")
    return DevnetConfig(
        data_dir=args.data_dir,
        host=args.host,
        algod_port=args.port,
        kmd_port=args.kmd_port,
        indexer_port=args.indexer_port,
        token=args.token,
        block_ms=args.block_ms,
        accounts=args.accounts,
    )


def _save_config(cfg: DevnetConfig) -> None:
    saved = {k: (str(v) if isinstance(v, Path) else v) for k, v in cfg.__dict__.items()}
    (cfg.data_dir / CONFIG_FILE).write_text(json.dumps(saved, indent=1))


def _load_config(data_dir: Path) -> DevnetConfig:
    saved = json.loads((data_dir / CONFIG_FILE).read_text())
    saved["data_dir"] = Path(saved["data_dir"])
    return DevnetConfig(**saved)


def _print_banner(net: Devnet) -> None:
    cfg = net.config
    mode = (
        "dev mode (a block per group)"
        if cfg.block_ms <= 0
        else f"batch mode ({cfg.block_ms} ms blocks)"
    )
    print(f"devnet running: {mode}, round {net.chain.last_round if net.chain else '?'}")
    print(f"  algod   {net.url('algod')}  token {cfg.token[:8]}...")
    print(f"  kmd     {net.url('kmd')}")
    print(f"  indexer {net.url('indexer')}")
    print(f"  data    {cfg.data_dir}  (connection settings: {cfg.data_dir / ENV_FILE})")
    _print_accounts(cfg.accounts)


def _print_accounts(n: int) -> None:
    print("\nAvailable accounts (dev keys only: never use them on a public network)")
    keys = [("dispenser", genesis.dispenser_key(), 10**10)]
    keys += [(f"({i})", genesis.dev_key(i), None) for i in range(n)]
    for label, key, algos in keys:
        amount = f"{algos:,} ALGO" if algos else "1,000,000 ALGO"
        print(f"  {label:<10} {key.address}  {amount}")
        print(f"             {key.mnemonic}")


# -- commands ------------------------------------------------------------------------------------
def run_foreground(cfg: DevnetConfig, quiet: bool = False) -> int:
    cfg.data_dir.mkdir(parents=True, exist_ok=True)
    if _running_pid(cfg.data_dir) not in (None, os.getpid()):
        raise CliError(f"a devnet is already running from {cfg.data_dir}")
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(levelname)s %(message)s")
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    print(f"creating or opening the ledger in {cfg.data_dir} ...", flush=True)
    try:
        net = Devnet(cfg).start()
    except DevnetError as exc:
        raise CliError(str(exc)) from None
    _save_config(cfg)
    (cfg.data_dir / PID_FILE).write_text(str(os.getpid()))
    try:
        if not quiet:
            _print_banner(net)
        print("ready", flush=True)
        stop.wait()
    finally:
        net.stop()
        (cfg.data_dir / PID_FILE).unlink(missing_ok=True)
        print("devnet stopped", flush=True)
    return 0


def start(args: argparse.Namespace) -> int:
    cfg = _config_from_args(args)
    if args.foreground:
        return run_foreground(cfg)
    data_dir = cfg.data_dir
    if _running_pid(data_dir):
        try:
            last = _algod_get(data_dir, "/v2/status")["last-round"]
        except (OSError, KeyError, ValueError) as exc:
            raise CliError(
                f"a devnet process runs from {data_dir} but does not answer: {exc}"
            ) from None
        print(f"devnet already running from {data_dir} (round {last})")
        return 0
    data_dir.mkdir(parents=True, exist_ok=True)
    log_path = data_dir / LOG_FILE
    (data_dir / PID_FILE).unlink(missing_ok=True)
    command = [sys.executable, "-m", "deploy.devnet", "start", "--foreground"]
    command += ["--data-dir", str(data_dir), "--port", str(cfg.algod_port)]
    command += ["--kmd-port", str(cfg.kmd_port), "--indexer-port", str(cfg.indexer_port)]
    command += ["--host", cfg.host, "--token", cfg.token, "--block-ms", str(cfg.block_ms)]
    command += ["--accounts", str(cfg.accounts)]
    with open(log_path, "ab") as log:
        proc = subprocess.Popen(
            command,
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
            cwd=os.getcwd(),
        )
    print(f"starting the devnet in {data_dir} (log: {log_path}) ...", flush=True)
    deadline = time.time() + START_TIMEOUT_S
    while time.time() < deadline:
        if proc.poll() is not None:
            lines = [line for line in log_path.read_text().splitlines() if line.strip()]
            reason = lines[-1].removeprefix("error: ") if lines else f"see {log_path}"
            raise CliError(f"the devnet did not start: {reason}")
        if (data_dir / PID_FILE).exists():
            try:
                status = _algod_get(data_dir, "/v2/status")
                break
            except (OSError, urllib.error.URLError):
                pass
        time.sleep(0.1)
    else:
        proc.terminate()
        raise CliError(f"the devnet did not answer within {START_TIMEOUT_S} s; see {log_path}")
    env = read_env_file(data_dir / ENV_FILE)
    print(f"devnet running (pid {proc.pid}), round {status['last-round']}")
    print(f"  algod   {env['ALGOD_SERVER']}:{env['ALGOD_PORT']}  token {env['ALGOD_TOKEN'][:8]}...")
    print(f"  kmd     {env['KMD_SERVER']}:{env['KMD_PORT']}")
    print(f"  indexer {env['INDEXER_SERVER']}:{env['INDEXER_PORT']}")
    print(f"  settings for clients: {data_dir / ENV_FILE}   stop with: devnet stop")
    _print_accounts(cfg.accounts)
    return 0


def stop(args: argparse.Namespace) -> int:
    pid = _running_pid(args.data_dir)
    if pid is None:
        print(f"no devnet running from {args.data_dir}")
        (args.data_dir / PID_FILE).unlink(missing_ok=True)
        return 0
    os.kill(pid, signal.SIGTERM)
    deadline = time.time() + 30
    while time.time() < deadline and _running_pid(args.data_dir) == pid:
        time.sleep(0.05)
    if _running_pid(args.data_dir) == pid:
        raise CliError(f"devnet (pid {pid}) did not stop within 30 s")
    print(f"devnet stopped (pid {pid})")
    return 0


def status(args: argparse.Namespace) -> int:
    pid = _running_pid(args.data_dir)
    if pid is None:
        print(f"stopped (no devnet running from {args.data_dir})")
        return 3
    try:
        st = _algod_get(args.data_dir, "/v2/status")
    except (OSError, urllib.error.URLError) as exc:
        raise CliError(f"devnet pid {pid} is running but does not answer: {exc}") from None
    env = read_env_file(args.data_dir / ENV_FILE)
    print(
        f"running (pid {pid}), round {st['last-round']}, algod {env['ALGOD_SERVER']}:{env['ALGOD_PORT']}"
    )
    return 0


def reset(args: argparse.Namespace) -> int:
    data_dir = args.data_dir
    was_running = _running_pid(data_dir) is not None
    cfg = _load_config(data_dir) if was_running and (data_dir / CONFIG_FILE).exists() else None
    if was_running:
        stop(args)
    for name in ("ledger", "index.sqlite", "index.sqlite-wal", "index.sqlite-shm", "genesis.json"):
        path = data_dir / name
        if path.is_dir():
            shutil.rmtree(path)
        elif path.exists():
            path.unlink()
    print(f"devnet chain wiped in {data_dir}")
    if cfg is not None:
        ns = argparse.Namespace(
            data_dir=cfg.data_dir, port=cfg.algod_port, kmd_port=cfg.kmd_port,
            indexer_port=cfg.indexer_port, host=cfg.host, token=cfg.token,
            block_ms=cfg.block_ms, accounts=cfg.accounts, foreground=False,
        )  # fmt: skip
        return start(ns)
    return 0


def advance(args: argparse.Namespace) -> int:
    if args.rounds <= 0:
        raise CliError("N must be a positive number of rounds")
    if _running_pid(args.data_dir) is None:
        raise CliError(f"no devnet running from {args.data_dir}: start it with `devnet start`")
    try:
        result = _algod_get(args.data_dir, f"/v2/devnet/advance/{args.rounds}", method="POST")
    except urllib.error.HTTPError as exc:
        raise CliError(json.loads(exc.read() or b"{}").get("message", str(exc))) from None
    print(f"advanced {args.rounds} rounds: last round {result['last-round']}")
    return 0


def accounts(args: argparse.Namespace) -> int:
    n = _load_config(args.data_dir).accounts if (args.data_dir / CONFIG_FILE).exists() else 10
    _print_accounts(n)
    return 0


COMMANDS = {
    "start": start,
    "stop": stop,
    "status": status,
    "reset": reset,
    "advance": advance,
    "accounts": accounts,
}


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except CliError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())

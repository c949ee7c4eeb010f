"""``python -m devnet`` (also the ``devnet`` console script): run the embedded devnet.

devnet start   [--data-dir DIR] [--port 4001] [--kmd-port 4002] [--indexer-port 8980]
               [--block-ms 0] [--round-s 0] [--accounts 10] [--foreground]
devnet stop    [--data-dir DIR]
devnet status  [--data-dir DIR]
devnet reset   [--data-dir DIR]       wipe the chain (restarts it if it was running)
devnet advance N [--data-dir DIR]     make N empty blocks
devnet accounts [--data-dir DIR]      the funded dev accounts and their mnemonics
devnet fund ADDRESS ALGO [--data-dir DIR]   pay ALGO to ADDRESS from the dispenser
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

from . import dirlock, genesis, jig
from .faults import ServiceError
from .fund import FundError, fund, parse_address, parse_algo
from .node import ENV_FILE, Devnet, DevnetConfig, DevnetError, read_env_file

DEFAULT_DATA_DIR = Path(__file__).resolve().parents[1] / ".devnet"  # the project's, git-ignored
PID_FILE = "devnet.pid"  # written by earlier versions; removed when found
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
    start.add_argument(
        "--steady",
        action="store_true",
        help="with --block-ms N: exactly one block every N ms, empty or not, so that rounds keep "
        "their pace under load as a real network's do (no --round-s needed)",
    )
    start.add_argument(
        "--round-s",
        type=float,
        default=0.0,
        help="also make an empty block every S seconds, a clock for the market's round-based "
        "windows (default 0: rounds move only with transactions), e.g. --round-s 0.5",
    )
    start.add_argument("--accounts", type=int, default=10, help="funded dev accounts at genesis")
    start.add_argument(
        "--eval-timeout",
        type=float,
        default=jig.EVAL_TIMEOUT_S,
        help=f"seconds one run of the evaluator may take (default {jig.EVAL_TIMEOUT_S:g})",
    )
    start.add_argument("--foreground", action="store_true", help="run in this terminal")
    with_dir(sub.add_parser("stop", help="stop the devnet"))
    with_dir(sub.add_parser("status", help="is it running, at which round"))
    with_dir(sub.add_parser("reset", help="wipe the chain; restart it if it was running"))
    advance = with_dir(sub.add_parser("advance", help="make N empty blocks"))
    advance.add_argument("rounds", type=int)
    with_dir(sub.add_parser("accounts", help="the genesis dev accounts and mnemonics"))
    pay = with_dir(
        sub.add_parser(
            "fund",
            help="pay ALGO to an account from the dispenser",
            description="Pay ALGO to ADDRESS from the devnet's dispenser, e.g. "
            "`devnet fund $(cat out/demo/keys/so-1.address) 100`.",
        )
    )
    pay.add_argument("address", metavar="ADDRESS", help="the account to fund (58 characters)")
    pay.add_argument("algo", metavar="ALGO", help="how much, in ALGO (up to 6 decimals)")
    return parser


# -- process bookkeeping -------------------------------------------------------------------------
def _devnet_pid(data_dir: Path) -> int | None:
    """The process that is this data dir's devnet (it holds the dir's lock), or None. Never a
    pid file's word alone: a stale one may name a reused pid."""
    pids = dirlock.holders(data_dir)
    return pids[0] if pids else None


def _answers(data_dir: Path) -> int | None:
    """The devnet's last round, if it answers on the ports its env file names."""
    try:
        return int(_algod_get(data_dir, "/v2/status")["last-round"])
    except (OSError, KeyError, ValueError, urllib.error.URLError):
        return None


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
    if getattr(args, "steady", False) and args.block_ms == 0:
        raise CliError("--steady needs --block-ms: the interval of its blocks")
    if not 0 <= args.accounts <= 1000:
        raise CliError("--accounts must be between 0 and 1000")
    if not 1 <= args.eval_timeout <= 3600:
        raise CliError("--eval-timeout must be between 1 and 3600 seconds")
    if not (args.round_s == 0 or 0.05 <= args.round_s <= 3600):
        raise CliError("--round-s must be 0 (off) or between 0.05 and 3600 seconds")
    return DevnetConfig(
        data_dir=args.data_dir,
        host=args.host,
        algod_port=args.port,
        kmd_port=args.kmd_port,
        indexer_port=args.indexer_port,
        token=args.token,
        block_ms=args.block_ms,
        steady=getattr(args, "steady", False),
        accounts=args.accounts,
        eval_timeout_s=args.eval_timeout,
    )


def _save_config(cfg: DevnetConfig) -> None:
    saved = {k: (str(v) if isinstance(v, Path) else v) for k, v in cfg.__dict__.items()}
    (cfg.data_dir / CONFIG_FILE).write_text(json.dumps(saved, indent=1))


def _load_config(data_dir: Path) -> DevnetConfig:
    path = data_dir / CONFIG_FILE
    try:
        saved = json.loads(path.read_text())
        saved["data_dir"] = Path(saved["data_dir"])
        return DevnetConfig(**saved)
    except (OSError, ValueError, TypeError, KeyError) as exc:
        raise CliError(
            f"{path} is not a devnet config ({exc}): delete it and start again"
        ) from None


def _print_banner(net: Devnet) -> None:
    cfg = net.config
    mode = (
        "dev mode (a block per group)"
        if cfg.block_ms <= 0
        else f"steady mode (a block every {cfg.block_ms} ms)"
        if cfg.steady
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
def _clock(net: Devnet, round_s: float, stop: threading.Event) -> None:
    """An empty block every `round_s` seconds: deadlines counted in rounds then pass with time,
    as on a real network, though nobody sends a transaction."""
    while not stop.wait(round_s):
        try:
            net.chain.advance(1)
        except Exception as exc:  # the evaluator busy or restarting: the next tick tries again
            logging.warning("round clock: %s", exc)


def run_foreground(cfg: DevnetConfig, quiet: bool = False, round_s: float = 0.0) -> int:
    cfg.data_dir.mkdir(parents=True, exist_ok=True)
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(levelname)s %(message)s")
    stop = threading.Event()
    serving = threading.Event()

    def on_signal(*_: object) -> None:
        if serving.is_set():
            stop.set()
        else:  # still opening the ledger (maybe waiting for the evaluator lock): give up now
            raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    print(f"creating or opening the ledger in {cfg.data_dir} ...", flush=True)
    try:
        net = Devnet(cfg).start()
    except dirlock.DataDirBusy as exc:
        raise CliError(
            f"{exc}: stop it first with `devnet stop --data-dir {cfg.data_dir}`"
        ) from None
    except (DevnetError, ServiceError, jig.JigCrash) as exc:
        raise CliError(str(exc)) from None
    except KeyboardInterrupt:
        print("devnet stopped before it was ready", flush=True)
        return 130
    (cfg.data_dir / PID_FILE).unlink(missing_ok=True)
    _save_config(cfg)
    serving.set()
    if round_s > 0:
        threading.Thread(target=_clock, args=(net, round_s, stop), daemon=True).start()
    try:
        if not quiet:
            _print_banner(net)
            if round_s > 0:
                print(f"  clock   an empty block every {round_s:g} s")
        print("ready", flush=True)
        stop.wait()
    finally:
        net.stop()
        print("devnet stopped", flush=True)
    return 0


def start(args: argparse.Namespace) -> int:
    cfg = _config_from_args(args)
    round_s = getattr(args, "round_s", 0.0)
    if args.foreground:
        return run_foreground(cfg, round_s=round_s)
    data_dir = cfg.data_dir
    pid = _devnet_pid(data_dir)
    if pid is not None:
        last = _answers(data_dir)
        state = (
            f"running (pid {pid}, round {last})" if last is not None else f"starting (pid {pid})"
        )
        raise CliError(
            f"a devnet is already {state} from {data_dir}: "
            f"stop it first with `devnet stop --data-dir {data_dir}`"
        )
    data_dir.mkdir(parents=True, exist_ok=True)
    log_path = data_dir / LOG_FILE
    command = [sys.executable, "-m", "devnet", "start", "--foreground"]
    command += ["--data-dir", str(data_dir), "--port", str(cfg.algod_port)]
    command += ["--kmd-port", str(cfg.kmd_port), "--indexer-port", str(cfg.indexer_port)]
    command += ["--host", cfg.host, "--token", cfg.token, "--block-ms", str(cfg.block_ms)]
    command += ["--accounts", str(cfg.accounts), "--eval-timeout", f"{cfg.eval_timeout_s:g}"]
    command += ["--round-s", f"{round_s:g}"] + (["--steady"] if cfg.steady else [])
    spawned = time.time()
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
    last = _wait_until_ready(proc, data_dir, spawned)
    env = read_env_file(data_dir / ENV_FILE)
    print(f"devnet running (pid {proc.pid}), round {last}")
    print(f"  algod   {env['ALGOD_SERVER']}:{env['ALGOD_PORT']}  token {env['ALGOD_TOKEN'][:8]}...")
    print(f"  kmd     {env['KMD_SERVER']}:{env['KMD_PORT']}")
    print(f"  indexer {env['INDEXER_SERVER']}:{env['INDEXER_PORT']}")
    if round_s > 0:
        print(f"  clock   an empty block every {round_s:g} s")
    print(f"  settings for clients: {data_dir / ENV_FILE}   stop with: devnet stop")
    _print_accounts(cfg.accounts)
    return 0


def _wait_until_ready(proc: subprocess.Popen, data_dir: Path, spawned: float) -> int:
    """The round of the devnet we spawned once it answers; its own error line if it exits."""
    log_path = data_dir / LOG_FILE
    env_path = data_dir / ENV_FILE
    deadline = time.time() + START_TIMEOUT_S
    while time.time() < deadline:
        if proc.poll() is not None:
            other = _devnet_pid(data_dir)
            if other is not None:  # another start won the data dir (the log is shared)
                raise CliError(
                    f"a devnet is already starting or running from {data_dir} (pid {other}): "
                    f"stop it first with `devnet stop --data-dir {data_dir}`"
                )
            lines = [line for line in log_path.read_text().splitlines() if line.strip()]
            reason = lines[-1].removeprefix("error: ") if lines else f"see {log_path}"
            raise CliError(f"the devnet did not start: {reason}")
        fresh_env = env_path.exists() and env_path.stat().st_mtime >= spawned - 1
        if fresh_env and proc.pid in dirlock.holders(data_dir):
            last = _answers(data_dir)
            if last is not None:
                return last
        time.sleep(0.1)
    _end(proc)
    raise CliError(f"the devnet did not answer within {START_TIMEOUT_S} s; see {log_path}")


def _end(proc: subprocess.Popen) -> None:
    """Stop a devnet this command spawned (its own session): TERM, then KILL."""
    proc.terminate()
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


def stop(args: argparse.Namespace) -> int:
    data_dir = args.data_dir
    pid = _devnet_pid(data_dir)
    (data_dir / PID_FILE).unlink(missing_ok=True)
    if pid is None:
        print(f"no devnet running from {data_dir}")
        return 0
    if not dirlock.is_cli_devnet(pid):
        program = " ".join(dirlock.cmdline(pid))[:120] or "?"
        raise CliError(
            f"the devnet of {data_dir} runs inside another program (pid {pid}: {program}); "
            "stop it there"
        )
    os.kill(pid, signal.SIGTERM)
    if not _gone(data_dir, pid, 30):
        os.kill(pid, signal.SIGKILL)  # proven to be this data dir's devnet
        _gone(data_dir, pid, 10)
        print(f"devnet (pid {pid}) did not stop within 30 s: killed it")
        return 0
    print(f"devnet stopped (pid {pid})")
    return 0


def _gone(data_dir: Path, pid: int, within_s: float) -> bool:
    deadline = time.time() + within_s
    while time.time() < deadline:
        if not dirlock.alive(pid) or pid not in dirlock.holders(data_dir) and _exited(pid, 5):
            return True
        time.sleep(0.05)
    return False


def _exited(pid: int, within_s: float) -> bool:
    """The lock is released: the process itself ends a moment later."""
    deadline = time.time() + within_s
    while dirlock.alive(pid) and time.time() < deadline:
        time.sleep(0.02)
    return not dirlock.alive(pid)


def status(args: argparse.Namespace) -> int:
    data_dir = args.data_dir
    pid = _devnet_pid(data_dir)
    if pid is None:
        print(f"stopped (no devnet running from {data_dir})")
        return 3
    if not (data_dir / ENV_FILE).exists():
        raise CliError(
            f"devnet pid {pid} runs from {data_dir}, but its settings are gone (was the data "
            f"dir deleted?): stop it with `devnet stop --data-dir {data_dir}`"
        )
    try:
        st = _algod_get(data_dir, "/v2/status")
    except (OSError, urllib.error.URLError) as exc:
        raise CliError(f"devnet pid {pid} is running but does not answer: {exc}") from None
    env = read_env_file(data_dir / ENV_FILE)
    print(
        f"running (pid {pid}), round {st['last-round']}, algod {env['ALGOD_SERVER']}:{env['ALGOD_PORT']}"
    )
    return 0


def reset(args: argparse.Namespace) -> int:
    data_dir = args.data_dir
    was_running = _devnet_pid(data_dir) is not None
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
            eval_timeout=cfg.eval_timeout_s, round_s=0.0, steady=cfg.steady,
        )  # fmt: skip
        return start(ns)
    return 0


def advance(args: argparse.Namespace) -> int:
    if args.rounds <= 0:
        raise CliError("N must be a positive number of rounds")
    if _devnet_pid(args.data_dir) is None:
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


def fund_account(args: argparse.Namespace) -> int:
    try:
        address, microalgos = parse_address(args.address), parse_algo(args.algo)
    except FundError as exc:
        raise CliError(str(exc)) from None
    if _devnet_pid(args.data_dir) is None or _answers(args.data_dir) is None:
        raise CliError(f"no devnet running from {args.data_dir}: start it with `devnet start`")
    try:
        txid, landed, balance = fund(args.data_dir, address, microalgos)
    except FundError as exc:
        raise CliError(str(exc)) from None
    except (OSError, urllib.error.URLError) as exc:
        raise CliError(f"the devnet of {args.data_dir} does not answer: {exc}") from None
    print(
        f"funded {address} with {microalgos / 1e6:,.6f} ALGO from the dispenser in round "
        f"{landed} (txn {txid}); its balance is {balance / 1e6:,.6f} ALGO"
    )
    return 0


COMMANDS = {
    "start": start,
    "stop": stop,
    "status": status,
    "reset": reset,
    "advance": advance,
    "accounts": accounts,
    "fund": fund_account,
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

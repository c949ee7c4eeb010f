"""Benchmark the embedded devnet; prints figures (not a test).

    python benchmarks/devnet_bench.py [--payments 100] [--batch-txns 6000] [--block-ms 100]

1. dev mode: p50/p99 confirmation latency of one payment (algosdk over HTTP: POST, then
   wait_for_confirmation), and of an app call and a read-only call through algokit-utils
   (both simulate first);
2. batch mode: sustained signed payments per second through the REST API;
3. the raw evaluator: payments per second in one block, no HTTP (the ceiling);
4. what a long run costs: ledger and index sizes, the copy a simulate makes.

Each part starts its own devnet (a separate process, as `devnet start` runs it) on free ports,
with its data in memory (/dev/shm), and stops it at the end.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import algokit_utils  # noqa: E402
from algokit_utils import AlgoAmount, AppCallParams, AppCreateParams, PaymentParams  # noqa: E402
from algosdk import transaction  # noqa: E402

from deploy import network  # noqa: E402
from devnet import genesis, jig, read_env_file  # noqa: E402
from devnet.codec import DevKey, pack  # noqa: E402
from fleet.chain import ChainSession, chain_session, scratch_dir  # noqa: E402

APPROVAL = b"#pragma version 10\ntxn ApplicationID\nbz ok\nbyte 0x151f7c75\nlog\nok:\nint 1\n"
CLEAR = b"#pragma version 10\nint 1\n"
NOOP = transaction.OnComplete.NoOpOC


@contextmanager
def devnet_process(block_ms: int = 0) -> Iterator[ChainSession]:
    """A devnet started by the CLI, in its own process, on free ports."""
    data_dir = scratch_dir("devnet-bench-")
    cli = [sys.executable, "-m", "devnet"]
    subprocess.run(
        [*cli, "start", "--data-dir", str(data_dir), "--port", "0", "--kmd-port", "0"]
        + ["--indexer-port", "0", "--accounts", "0", "--block-ms", str(block_ms)],
        check=True,
        capture_output=True,
    )
    try:
        env = read_env_file(data_dir / "devnet.env")
        algorand = network.algorand_client(env)
        yield ChainSession(algorand, network.dispenser(algorand, env), True)
    finally:
        subprocess.run([*cli, "stop", "--data-dir", str(data_dir)], capture_output=True)
        shutil.rmtree(data_dir, ignore_errors=True)


def percentiles(samples: list[float]) -> str:
    ms = sorted(1000 * s for s in samples)
    p50 = statistics.median(ms)
    p99 = ms[min(len(ms) - 1, round(0.99 * (len(ms) - 1)))]
    return f"p50 {p50:6.1f} ms   p99 {p99:6.1f} ms   (n={len(ms)})"


def progress(label: str, i: int, n: int) -> None:
    if i % max(1, n // 10) == 0 or i == n:
        print(f"\r  {label}: {i}/{n}", end="" if i < n else "\n", flush=True)


def dev_mode_latency(net: ChainSession, n: int) -> None:
    algod = net.algorand.client.algod
    sender = net.dispenser
    samples = []
    for i in range(n):
        sp = algod.suggested_params()
        txn = transaction.PaymentTxn(sender.address, sp, sender.address, 0, note=b"p%d" % i)
        signed = sender.signer.sign_transactions([txn], [0])[0]
        t0 = time.perf_counter()
        txid = algod.send_transaction(signed)
        transaction.wait_for_confirmation(algod, txid, 10)
        samples.append(time.perf_counter() - t0)
        progress("payments", i + 1, n)
    print(f"  payment confirmation (dev mode)     {percentiles(samples)}")

    created = net.algorand.send.app_create(
        AppCreateParams(
            sender=sender.address,
            approval_program=APPROVAL.decode(),
            clear_state_program=CLEAR.decode(),
        )
    )
    app_id = created.app_id
    calls, reads, sims = [], [], []
    for i in range(max(10, n // 3)):
        t0 = time.perf_counter()
        net.algorand.send.app_call(
            AppCallParams(sender=sender.address, app_id=app_id, on_complete=NOOP, note=b"c%d" % i)
        )
        calls.append(time.perf_counter() - t0)
        composer = net.algorand.new_group().add_app_call(
            AppCallParams(sender=sender.address, app_id=app_id, on_complete=NOOP, note=b"r%d" % i)
        )
        t0 = time.perf_counter()
        composer.simulate(skip_signatures=True, allow_unnamed_resources=True)
        reads.append(time.perf_counter() - t0)
        composer = net.algorand.new_group().add_app_call(
            AppCallParams(sender=sender.address, app_id=app_id, on_complete=NOOP, note=b"s%d" % i)
        )
        t0 = time.perf_counter()
        composer.simulate(allow_unnamed_resources=True)
        sims.append(time.perf_counter() - t0)
        progress("app calls", i + 1, max(10, n // 3))
    print(f"  app call, simulate + send (algokit) {percentiles(calls)}")
    print(f"  simulate, signed                    {percentiles(sims)}")
    print(f"  simulate, no signatures (read-only) {percentiles(reads)}")
    same = []
    for _ in range(10):
        composer = net.algorand.new_group().add_app_call(
            AppCallParams(sender=sender.address, app_id=app_id, on_complete=NOOP, note=b"same")
        )
        t0 = time.perf_counter()
        composer.simulate(skip_signatures=True, allow_unnamed_resources=True)
        same.append(time.perf_counter() - t0)
    print(f"  the same read-only call again       {percentiles(same)}")
    stats = net.algorand.client.algod.algod_request("GET", "/devnet/stats")
    print(
        f"  blocks made from a kept simulate: {stats['blocks_promoted']}, evaluated anew: "
        f"{stats['blocks_evaluated']}, scratch evaluations: {stats['scratch_evals']}, "
        f"simulate answers reused: {stats['simulate_cache_hits']}"
    )


def presign_payments(net: ChainSession, n: int, senders: int) -> list[list[bytes]]:
    """n payments from ``senders`` funded accounts, as groups of 16 (msgpack bytes)."""
    algod = net.algorand.client.algod
    keys = [DevKey(f"bench-{i}") for i in range(senders)]
    for key in keys:
        net.algorand.account.set_signer_from_account(
            algokit_utils.SigningAccount(private_key=key.private_key)
        )
        net.algorand.send.payment(
            PaymentParams(
                sender=net.dispenser.address,
                receiver=key.address,
                amount=AlgoAmount.from_algo(100),
            )
        )
    sp = algod.suggested_params()
    groups = []
    for g in range(0, n, 16):
        txns = []
        for i in range(g, min(n, g + 16)):
            key = keys[i % senders]
            txns.append(transaction.PaymentTxn(key.address, sp, key.address, 0, note=b"b%d" % i))
        transaction.assign_group_id(txns)
        groups.append(
            [
                pack(DevKey(f"bench-{i % senders}").signed(t.dictify()))
                for i, t in zip(range(g, g + len(txns)), txns, strict=True)
            ]
        )
    return groups


def batch_throughput(n: int, block_ms: int, threads: int) -> None:
    with devnet_process(block_ms) as net:
        groups = presign_payments(net, n, senders=8)
        algod = net.algorand.client.algod
        queue = list(range(len(groups)))
        lock = threading.Lock()
        txids: list[str] = []

        def worker() -> None:
            while True:
                with lock:
                    if not queue:
                        return
                    index = queue.pop()
                txid = algod.send_raw_transaction(
                    __import__("base64").b64encode(b"".join(groups[index])).decode()
                )
                with lock:
                    txids.append(txid)

        start_round = net.last_round()
        t0 = time.perf_counter()
        pool = [threading.Thread(target=worker) for _ in range(threads)]
        for t in pool:
            t.start()
        for t in pool:
            t.join()
        submitted = time.perf_counter() - t0
        for txid in txids:
            transaction.wait_for_confirmation(algod, txid, 20)
        elapsed = time.perf_counter() - t0
        blocks = net.last_round() - start_round
        print(
            f"  {n} signed payments in {len(groups)} groups of 16, {threads} HTTP clients, "
            f"{block_ms} ms blocks"
        )
        print(
            f"  submitted in {submitted:.2f} s, all confirmed in {elapsed:.2f} s, {blocks} blocks"
        )
        print(f"  sustained: {n / elapsed:,.0f} payments/s through the REST API")


def raw_evaluator(n: int) -> None:
    with chain_session(env={}) as net:
        chain = net.devnet.chain
        key = genesis.dispenser_key()
        nxt = chain.last_round + 1
        data = b"".join(
            pack(
                key.signed(
                    {
                        "fee": 1000,
                        "fv": nxt,
                        "gen": genesis.GENESIS_ID,
                        "gh": genesis.GENESIS_HASH,
                        "lv": nxt + 100,
                        "note": b"raw%d" % i,
                        "rcv": key.public,
                        "snd": key.public,
                        "type": "pay",
                    }
                )
            )
            for i in range(n)
        )
        scratch, _ = chain.scratch_copy()
        singles = []  # first: the ledger replays the last 4 blocks each time it opens
        for i in range(20):
            one = pack(key.signed({**_payment(key, chain.last_round + 1), "note": b"one%d" % i}))
            t0 = time.perf_counter()
            jig.evaluate(scratch, one)
            singles.append(time.perf_counter() - t0)
        print(f"  one-payment block, evaluator alone  {percentiles(singles)}")
        t0 = time.perf_counter()
        output = jig.evaluate(scratch, data)
        elapsed = time.perf_counter() - t0
        assert len(output.block["txns"]) == n
        print(f"  {n} payments in one block: {elapsed:.2f} s = {n / elapsed:,.0f} payments/s")


def _payment(key: DevKey, first_valid: int) -> dict:
    return {
        "fee": 1000,
        "fv": first_valid,
        "gen": genesis.GENESIS_ID,
        "gh": genesis.GENESIS_HASH,
        "lv": first_valid + 1000,
        "rcv": key.public,
        "snd": key.public,
        "type": "pay",
    }


def long_run_costs(blocks: int) -> None:
    with chain_session(env={}) as net:  # in-process: to look at its files
        chain = net.devnet.chain
        t0 = time.perf_counter()
        for i in range(blocks):
            net.algorand.send.payment(
                PaymentParams(
                    sender=net.dispenser.address,
                    receiver=net.dispenser.address,
                    amount=AlgoAmount.from_micro_algo(0),
                    note=b"l%d" % i,
                )
            )
            progress("blocks", i + 1, blocks)
        per_block = (time.perf_counter() - t0) / blocks
        sizes = {
            name: sum(f.stat().st_size for f in chain.ledger_dir.glob(f"{name}*")) / 1024
            for name in ("jig_ledger.sqlite3.block", "jig_ledger.sqlite3.tracker")
        }
        index = sum(f.stat().st_size for f in chain.data_dir.glob("index.sqlite*")) / 1024
        copies = []
        for _ in range(10):
            t1 = time.perf_counter()
            scratch, _ = chain.scratch_copy()
            copies.append(time.perf_counter() - t1)
        print(f"  after {chain.last_round} rounds ({per_block * 1000:.0f} ms per payment block):")
        print(
            f"  ledger block DB {sizes['jig_ledger.sqlite3.block']:,.0f} KiB, tracker DB "
            f"{sizes['jig_ledger.sqlite3.tracker']:,.0f} KiB, index {index:,.0f} KiB"
        )
        print(f"  scratch copy for a simulate: {percentiles(copies)}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--payments", type=int, default=100, help="dev-mode latency samples")
    parser.add_argument("--batch-txns", type=int, default=6000, help="batch-mode payments")
    parser.add_argument("--block-ms", type=int, default=100, help="batch-mode block interval")
    parser.add_argument("--threads", type=int, default=8, help="batch-mode HTTP clients")
    parser.add_argument("--raw-txns", type=int, default=4000, help="payments in the raw block")
    parser.add_argument("--long-run", type=int, default=300, help="blocks for the size check")
    args = parser.parse_args()
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}")
    print("1. dev mode (a block per group)")
    with devnet_process() as net:
        dev_mode_latency(net, args.payments)
    print(f"2. batch mode (--block-ms {args.block_ms})")
    batch_throughput(args.batch_txns, args.block_ms, args.threads)
    print("3. raw evaluator (the ceiling)")
    raw_evaluator(args.raw_txns)
    print("4. long run")
    long_run_costs(args.long_run)
    print(f"load average at the end {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

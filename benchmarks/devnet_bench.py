"""Benchmark the embedded devnet; prints figures (not a test).

    python benchmarks/devnet_bench.py [--payments 100] [--batch-txns 6000] [--block-ms 100]
        [--growth-rounds 10,1000,10000] [--growth-boxes 10000] [--parts 0,1,2,3,4,5]

0. where one block's time goes: each stage of one run of the binary, measured apart (process
   and Go start-up, mount namespace, ledger open, the block itself), the devnet's Python side;
1. dev mode: p50/p99 confirmation latency of one payment (algosdk over HTTP: POST, then
   wait_for_confirmation), and of an app call and a read-only call through algokit-utils
   (both simulate first);
2. batch mode: sustained signed payments per second through the REST API;
3. the raw evaluator: payments per second in one block, no HTTP (the ceiling);
4. what a long run costs: ledger and index sizes, the copy a simulate makes;
5. growth: a one-payment block at several ledger ages (rounds), after 10,000 payments (the
   transaction counter) and with 10,000 boxes.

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
import tempfile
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
from devnet.codec import (  # noqa: E402
    DevKey,
    SignedTxn,
    address,
    app_address,
    pack,
    sha512_256,
)
from fleet.chain import ChainSession, chain_session, scratch_dir  # noqa: E402

APPROVAL = b"#pragma version 10\ntxn ApplicationID\nbz ok\nbyte 0x151f7c75\nlog\nok:\nint 1\n"
CLEAR = b"#pragma version 10\nint 1\n"
NOOP = transaction.OnComplete.NoOpOC


@contextmanager
def devnet_process(block_ms: int = 0, spare: bool = True) -> Iterator[ChainSession]:
    """A devnet started by the CLI, in its own process, on free ports (``spare=False``: with
    ``DEVNET_NO_SPARE=1``, every block starts its binary from nothing)."""
    data_dir = scratch_dir("devnet-bench-")
    cli = [sys.executable, "-m", "devnet"]
    env = dict(os.environ)
    env.pop("DEVNET_NO_SPARE", None)
    if not spare:
        env["DEVNET_NO_SPARE"] = "1"
    subprocess.run(
        [*cli, "start", "--data-dir", str(data_dir), "--port", "0", "--kmd-port", "0"]
        + ["--indexer-port", "0", "--accounts", "0", "--block-ms", str(block_ms)],
        check=True,
        capture_output=True,
        env=env,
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


def dev_mode_latency(net: ChainSession, n: int, think_s: float, label: str = "") -> None:
    algod = net.algorand.client.algod
    sender = net.dispenser
    samples = []
    for i in range(n):
        time.sleep(think_s)  # a client that does something between its transactions
        sp = algod.suggested_params()
        txn = transaction.PaymentTxn(sender.address, sp, sender.address, 0, note=b"p%d" % i)
        signed = sender.signer.sign_transactions([txn], [0])[0]
        t0 = time.perf_counter()
        txid = algod.send_transaction(signed)
        transaction.wait_for_confirmation(algod, txid, 10)
        samples.append(time.perf_counter() - t0)
        progress("payments", i + 1, n)
    print(f"  payment confirmation (dev mode){label:5s}{percentiles(samples)}")
    if label:
        return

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
        time.sleep(think_s)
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
        f"simulate answers reused: {stats['simulate_cache_hits']}, blocks made by a spare "
        f"evaluator: {stats.get('spares_used', 0)}"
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


def _payments(key: DevKey, first_valid: int, n: int, tag: bytes) -> bytes:
    return b"".join(
        pack(key.signed({**_payment(key, first_valid), "note": tag + b"%d" % i})) for i in range(n)
    )


def _timed(action, n: int) -> list[float]:
    samples = []
    for _ in range(n):
        t0 = time.perf_counter()
        action()
        samples.append(time.perf_counter() - t0)
    return samples


def _spare_block(ledger: Path, data: bytes, settle_s: float) -> tuple[float, float]:
    """A spare evaluator on ``ledger``: (seconds until it waits for transactions, seconds
    from feeding it to its block)."""
    t0 = time.perf_counter()
    spare = jig.Spare(ledger, 60.0, None, None)
    if settle_s <= 0:  # fed at once: what it waited for is its start-up and the ledger's open
        fed = time.perf_counter()
        jig._eval_output(spare.feed(data))
        return fed - t0 + spare.waited_s, 0.0
    time.sleep(settle_s)
    t1 = time.perf_counter()
    jig._eval_output(spare.feed(data))
    return 0.0, time.perf_counter() - t1


def breakdown(n: int) -> None:
    """Each stage of one run of the binary, measured apart, on a copy of a devnet's ledger."""
    with chain_session(env={}) as net:
        chain = net.devnet.chain
        key = genesis.dispenser_key()
        ledger, _ = chain.scratch_copy()
        binary = str(jig.binary_path())
        spawn = _timed(lambda: subprocess.run([binary, "-"], capture_output=True), n)
        print(f"  process spawn + Go start-up         {percentiles(spawn)}")
        with tempfile.TemporaryDirectory() as a, tempfile.TemporaryDirectory() as b:
            script = 'mount --bind "$0" "$1"'
            ns = _timed(lambda: subprocess.run([*jig._UNSHARE, "sh", "-c", script, a, b]), n)
        print(f"  mount namespace + bind mount        {percentiles(ns)}")
        rnd = chain.last_round + 1
        cold = []
        for i in range(n):
            data = _payments(key, rnd + i, 1, b"cold%d-" % i)
            t0 = time.perf_counter()
            jig.evaluate(ledger, data)
            cold.append(time.perf_counter() - t0)
        rnd += n
        ready = []
        for i in range(n):
            data = _payments(key, rnd + i, 1, b"ready%d-" % i)
            ready.append(_spare_block(ledger, data, 0)[0])
        rnd += n
        block = []
        for i in range(n):
            data = _payments(key, rnd + i, 1, b"block%d-" % i)
            block.append(_spare_block(ledger, data, 1.0)[1])
        rnd += n
        print(f"  start-up + ledger open (to ready)   {percentiles(ready)}")
        print(f"  the block itself (fed to a spare)   {percentiles(block)}")
        print(f"  one whole run (the evaluator floor) {percentiles(cold)}")
        tc = jig.evaluate(ledger, b"").block.get("tc", 0)
        big = _payments(key, rnd + 1, 10_000, b"counter")
        t0 = time.perf_counter()
        jig.evaluate(ledger, big)
        print(f"  (10,000 payments in one block: {time.perf_counter() - t0:.2f} s)")
        rnd += 2
        later = []
        for i in range(n):
            data = _payments(key, rnd + i, 1, b"later%d-" % i)
            later.append(_spare_block(ledger, data, 1.0)[1])
        slope = (statistics.median(later) - statistics.median(block)) / 10_000
        print(
            f"  the block itself at counter {tc + 10_001:,}  {percentiles(later)}\n"
            f"  -> every transaction ever made adds {slope * 1e6:.0f} us to every later block "
            f"(the binary looks up the creator of each id below the counter, tc was {tc:,})"
        )
        shutil.rmtree(ledger, ignore_errors=True)
        evals: list[float] = []
        real_evaluate = jig.evaluate

        def timed_evaluate(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return real_evaluate(*args, **kwargs)
            finally:
                evals.append(time.perf_counter() - t0)

        jig.evaluate = timed_evaluate
        try:
            whole = []
            for i in range(n):
                time.sleep(0.5)  # the spare is ready, as for a client that thinks
                txn = {**_payment(key, chain.last_round + 1), "note": b"py%d" % i}
                stxn = SignedTxn.of(key.signed(txn))
                t0 = time.perf_counter()
                chain.submit([stxn])
                whole.append(time.perf_counter() - t0)
        finally:
            jig.evaluate = real_evaluate
        python_side = [w - e for w, e in zip(whole, evals, strict=True)]
        print(f"  a dev-mode block in the devnet      {percentiles(whole)}")
        print(f"  of which the devnet's Python side   {percentiles(python_side)}")


def growth(rounds: list[int], boxes: int) -> None:
    """A one-payment block (fed to a waiting spare, and a whole cold run) as the ledger ages."""
    with chain_session(env={}) as net:
        chain = net.devnet.chain
        key = genesis.dispenser_key()

        def measure(label: str) -> None:
            ledger, _ = chain.scratch_copy()
            rnd = chain.last_round + 1
            fed = [
                _spare_block(ledger, _payments(key, rnd + i, 1, b"g%d-" % i), 0.8)[1]
                for i in range(5)
            ]
            rnd += 5
            cold = []
            for i in range(5):
                data = _payments(key, rnd + i, 1, b"c%d-" % i)
                t0 = time.perf_counter()
                jig.evaluate(ledger, data)
                cold.append(time.perf_counter() - t0)
            shutil.rmtree(ledger, ignore_errors=True)
            tc = chain.last_header.get("tc", 0)
            print(
                f"  {label:34s} round {chain.last_round:6,}  counter {tc:6,}  boxes "
                f"{len(chain.boxes):6,}  block {statistics.median(fed) * 1000:6.1f} ms  "
                f"whole run {statistics.median(cold) * 1000:6.1f} ms",
                flush=True,
            )

        for target in rounds:
            todo = target - chain.last_round
            for i in range(max(0, todo)):
                chain.advance(1)
                progress(f"advancing to round {target}", i + 1, todo)
            measure(f"after {target:,} rounds")
        accounts = [DevKey(f"growth-{i}").public for i in range(10_000)]
        rnd = chain.last_round + 1
        pays = [
            SignedTxn.of(
                key.signed({**_payment(key, rnd), "rcv": a, "amt": 200_000, "note": b"a%d" % i})
            )
            for i, a in enumerate(accounts)
        ]
        chain.submit(pays)
        measure("10,000 more accounts (+10,000 txns)")
        if boxes:
            make_boxes(net, boxes)
            measure(f"{boxes:,} boxes")


BOX_APPROVAL = (
    "#pragma version 10\ntxn ApplicationID\nbz ok\nint 0\nloop:\ndup\ntxn NumAppArgs\n"
    "==\nbnz done\ndup\ntxnas ApplicationArgs\nint 8\nbox_create\npop\nint 1\n+\nb loop\n"
    "done:\npop\nok:\nint 1\n"
)


def make_boxes(net: ChainSession, n: int) -> int:
    """``n`` boxes of 8 bytes in one new app, 8 per call, in groups of 16 calls, one block each;
    returns the app's id."""
    chain = net.devnet.chain
    key = genesis.dispenser_key()
    created = net.algorand.send.app_create(
        AppCreateParams(
            sender=net.dispenser.address,
            approval_program=BOX_APPROVAL,
            clear_state_program=CLEAR.decode(),
        )
    )
    app_id = created.app_id
    net.algorand.send.payment(
        PaymentParams(
            sender=net.dispenser.address,
            receiver=address(app_address(app_id)),
            amount=AlgoAmount.from_micro_algo(100_000 + n * (2500 + 400 * (10 + 8))),
        )
    )
    made = 0
    while made < n:
        rnd = chain.last_round + 1
        txns = []
        for _ in range(16):
            names = [b"box%07d" % (made + j) for j in range(min(8, n - made))]
            if not names:
                break
            made += len(names)
            txns.append(
                {
                    **_payment(key, rnd),
                    "type": "appl",
                    "apid": app_id,
                    "apaa": names,
                    "apbx": [{"n": name} for name in names],
                }
            )
        for txn in txns:
            del txn["rcv"]
        digest = sha512_256(b"TG" + pack({"txlist": [sha512_256(b"TX" + pack(t)) for t in txns]}))
        chain.submit([SignedTxn.of(key.signed({**t, "grp": digest})) for t in txns])
        progress("boxes", made, n)
    return app_id


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--payments", type=int, default=100, help="dev-mode latency samples")
    parser.add_argument("--think-ms", type=int, default=100, help="client pause between sends")
    parser.add_argument("--batch-txns", type=int, default=6000, help="batch-mode payments")
    parser.add_argument("--block-ms", type=int, default=100, help="batch-mode block interval")
    parser.add_argument("--threads", type=int, default=8, help="batch-mode HTTP clients")
    parser.add_argument("--raw-txns", type=int, default=4000, help="payments in the raw block")
    parser.add_argument("--long-run", type=int, default=300, help="blocks for the size check")
    parser.add_argument("--growth-rounds", default="10,1000,10000", help="ledger ages to measure")
    parser.add_argument("--growth-boxes", type=int, default=10_000, help="boxes to measure at")
    parser.add_argument("--parts", default="0,1,2,3,4,5", help="which parts to run")
    args = parser.parse_args()
    try:
        parts = {int(p) for p in args.parts.split(",")}
        rounds = [int(r) for r in args.growth_rounds.split(",") if r]
    except ValueError:
        print("error: --parts and --growth-rounds take comma-separated integers", file=sys.stderr)
        return 2
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}")
    if 0 in parts:
        print("0. where one block's time goes (medians of 10)")
        breakdown(10)
    if 1 in parts:
        think = args.think_ms / 1000
        print(
            f"1. dev mode (a block per group; the client pauses {args.think_ms} ms between sends)"
        )
        with devnet_process(spare=False) as net:
            dev_mode_latency(net, max(10, args.payments // 3), think, label=", cold")
        with devnet_process() as net:
            dev_mode_latency(net, args.payments, think)
        with devnet_process() as net:
            dev_mode_latency(net, max(10, args.payments // 3), 0, label=", b2b")
    if 2 in parts:
        print(f"2. batch mode (--block-ms {args.block_ms})")
        batch_throughput(args.batch_txns, args.block_ms, args.threads)
    if 3 in parts:
        print("3. raw evaluator (the ceiling)")
        raw_evaluator(args.raw_txns)
    if 4 in parts:
        print("4. long run")
        long_run_costs(args.long_run)
    if 5 in parts:
        print("5. growth: a one-payment block as the ledger ages")
        growth(rounds, args.growth_boxes)
    print(f"load average at the end {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

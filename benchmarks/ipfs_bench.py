"""IPFS between two companies' nodes: node start, add and fetch times of map-sized files.

Two node hosts (`python -m market.content.node`, go-kubo in-process) on loopback ports; the
seller adds through its node's RPC API, the buyer fetches by CID from its own node over bitswap.
Prints the figures; asserts nothing.

    .venv/bin/python benchmarks/ipfs_bench.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fleet.folder import free_port  # noqa: E402
from market.content import KuboContentStore  # noqa: E402
from market.content.ipfs_repo import NodeIdentity  # noqa: E402
from market.content.node import NodePlan, mesh, wait_ready  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        plans = mesh(
            [
                NodePlan(n, Path(tmp) / n, NodeIdentity.new(), free_port(), free_port())
                for n in ("seller", "buyer")
            ]  # fmt: skip
        )
        procs = []
        try:
            for plan in plans:
                start = time.perf_counter()
                plan.write()
                procs.append(
                    subprocess.Popen(
                        plan.command(), env=plan.environment(), stdout=subprocess.PIPE, text=True
                    )
                )
                wait_ready(plan.api_url)
                line = procs[-1].stdout.readline().strip()
                print(f"{plan.name} node: process to API ready {time.perf_counter() - start:.2f} s"
                      f" ({line.rsplit(', ', 1)[-1]})")  # fmt: skip
            seller, buyer = (KuboContentStore(p.api_url, timeout_s=20) for p in plans)
            time.sleep(1.5)  # the hosts dial each other every second
            for size in (25_000, 300_000, 2_000_000):
                adds, fetches = [], []
                for _ in range(args.repeat):
                    data = os.urandom(size)
                    t = time.perf_counter()
                    cid = seller.put(data)
                    adds.append(time.perf_counter() - t)
                    t = time.perf_counter()
                    assert buyer.get(cid) == data
                    fetches.append(time.perf_counter() - t)
                    assert buyer.fetches[-1].served_by == (plans[0].identity.peer_id,)
                print(f"{size / 1000:>6.0f} KB map: add {statistics.median(adds) * 1000:6.1f} ms, "
                      f"fetch from the other node {statistics.median(fetches) * 1000:6.1f} ms "
                      f"(medians of {args.repeat})")  # fmt: skip
        finally:
            for proc in procs:
                proc.terminate()
                proc.wait(timeout=10)
    return 0


if __name__ == "__main__":
    sys.exit(main())

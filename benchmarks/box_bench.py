"""Box reads on the embedded devnet as the ledger's boxes grow; prints figures (not a test).

    python benchmarks/box_bench.py [--totals 100,1000,10000] [--reads 200]

A private devnet (in memory) holds one small app of 100 boxes, then other apps' boxes are added
until the ledger holds each total. At each total, through HTTP (algosdk): one box read
(`GET /v2/applications/{id}/box`), one page of the small app's names (`/boxes?limit=100`), the
whole unpaged list of the small app, and one block read (`GET /v2/blocks/{r}`). The last column
times, on the same boxes in the same process, the scan the devnet did before its box index (all
boxes filtered by app on every read): it is what each box read cost then, on top of HTTP.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from devnet_bench import make_boxes  # noqa: E402

from fleet.chain import chain_session  # noqa: E402

SMALL_APP_BOXES = 100


def median_ms(fn, n: int) -> float:
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1000 * statistics.median(times)


def flat_boxes(chain) -> dict[tuple[int, bytes], bytes]:
    """The devnet's boxes as it kept them before the index: one dict over every app."""
    return {
        (app, name): value
        for app, boxes in chain.boxes.apps.items()
        for name, value in boxes.values.items()
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--totals", default="100,1000,10000")
    ap.add_argument("--reads", type=int, default=200)
    args = ap.parse_args(argv)
    try:
        totals = sorted(int(x) for x in args.totals.split(",") if x)
    except ValueError:
        print(f"error: --totals must be comma-separated integers, got {args.totals!r}")
        return 2
    if not totals or totals[0] < SMALL_APP_BOXES:
        print(f"error: every total must be at least {SMALL_APP_BOXES} (the small app's boxes)")
        return 2
    with chain_session(env={}) as net:
        chain = net.devnet.chain
        algod = net.algorand.client.algod
        small = make_boxes(net, SMALL_APP_BOXES)
        name = b"box%07d" % 7
        print(
            f"{'boxes':>7}  {'box read':>9}  {'page of 100':>11}  {'all 100':>8}  "
            f"{'block read':>10}  {'before: scan per read':>21}"
        )
        for total in totals:
            have = len(chain.boxes)
            if total > have:
                make_boxes(net, total - have)
            rnd = chain.last_round
            box = median_ms(lambda: algod.application_box_by_name(small, name), args.reads)
            page = median_ms(
                lambda: algod.algod_request(
                    "GET", f"/applications/{small}/boxes", params={"limit": 100}
                ),
                args.reads // 4,
            )
            listing = median_ms(lambda: algod.application_boxes(small), args.reads // 4)
            block = median_ms(lambda rnd=rnd: algod.block_info(rnd), args.reads // 4)
            flat = flat_boxes(chain)
            scan = median_ms(
                lambda flat=flat: {n: v for (app, n), v in flat.items() if app == small}, 20
            )
            print(
                f"{len(chain.boxes):7,}  {box:7.2f}ms  {page:9.2f}ms  {listing:6.2f}ms  "
                f"{block:8.2f}ms  {scan:19.2f}ms",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

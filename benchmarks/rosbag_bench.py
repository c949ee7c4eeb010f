"""What recording a mapping job as a ROS 2 bag costs next to the job itself. Prints figures;
asserts nothing.

    .venv/bin/python benchmarks/rosbag_bench.py            # the paper's 7 rocky hexagons
    .venv/bin/python benchmarks/rosbag_bench.py --reps 1

For each job: the CPU time of mapping it (`map_hexagon`), of the other files (PGM, YAML,
preview PNG, metrics), and of the bag (building the messages, writing the MCAP), best of
`--reps`; the bag's size and message counts. CPU time, because wall time on a shared machine
follows the load. The one-time cost of loading rosbags' type store is shown apart.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sim import rosmsgs as rm  # noqa: E402
from sim.jobs import map_hexagon  # noqa: E402
from sim.outputs import write_outputs  # noqa: E402
from sim.rosbag import job_messages, write_messages  # noqa: E402
from sim.scenario import default_scenario  # noqa: E402
from sim.world import build_world  # noqa: E402


def cpu(fn):  # noqa: ANN001, ANN201
    t0 = time.process_time()
    out = fn()
    return time.process_time() - t0, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--reps", type=int, default=3)
    args = ap.parse_args()
    load_s, _ = cpu(rm.typestore)
    print(f"rosbags type store, once per process: {load_s * 1000:.0f} ms CPU")
    world = build_world(default_scenario(seed=7))
    tmp = Path(tempfile.mkdtemp(prefix="rosbag-bench-"))
    rows = []
    for h in ["h0", "h1", "h2", "h3", "h4", "h5", "h6"]:
        robot = "r1" if h in ("h4", "h0", "h5", "h3") else "r2"
        map_s, result = cpu(lambda h=h, robot=robot: map_hexagon(world, robot, h))
        files_s = min(
            cpu(lambda result=result: write_outputs(result, tmp / "files", bag=False))[0]
            for _ in range(args.reps)
        )
        msgs_s, bag_s = [], []
        for _ in range(args.reps):
            shutil.rmtree(tmp / "bag", ignore_errors=True)
            m_s, messages = cpu(lambda result=result: job_messages(result))
            w_s, path = cpu(lambda messages=messages: write_messages(messages, tmp / "bag"))
            msgs_s.append(m_s)
            bag_s.append(w_s)
        counts = {t: len(v[2]) for t, v in messages.topics.items()}
        rows.append(
            (
                h,
                map_s,
                files_s,
                min(msgs_s),
                min(bag_s),
                path.stat().st_size,
                (tmp / "files" / "map.pgm").stat().st_size,
                counts,
            )
        )
    print(
        f"{'job':4} {'map':>7} {'files':>7} {'bag msgs':>9} {'bag write':>9} {'bag/map':>8} {'bag B':>8} {'pgm B':>7}  messages"
    )
    for h, m, f, bm, bw, size, pgm, counts in rows:
        c = " ".join(f"{k}={v}" for k, v in sorted(counts.items()))
        print(
            f"{h:4} {m:6.3f}s {f:6.3f}s {bm * 1000:7.1f}ms {bw * 1000:7.1f}ms {(bm + bw) / m:7.1%} {size:8d} {pgm:7d}  {c}"
        )
    n = len(rows)
    tot = lambda i: sum(r[i] for r in rows)  # noqa: E731
    print(
        f"mean per job: mapping {tot(1) / n:.3f} s CPU, other files {tot(2) / n * 1000:.0f} ms, "
        f"bag {(tot(3) + tot(4)) / n * 1000:.0f} ms ({(tot(3) + tot(4)) / tot(1):.1%} of mapping), "
        f"{tot(5) / n / 1024:.0f} KiB per bag (PGM {tot(6) / n / 1024:.0f} KiB)"
    )
    shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()

"""A picture of a mapping job drawn from its ROS 2 bag alone: `python -m sim.bag_plot BAG OUT.png`.

It reads nothing but the bag (with rosbags), the way Foxglove or RViz would show it: the `/map`
placed through `/tf_static`, the cell's outline, every recorded scan put into `map` through the
`/tf` at its stamp (coloured by time), the paths on `/plan`, and the body's track from
`map -> odom -> base_link`. It stands in for a screenshot of the Foxglove app, which cannot run
on a headless machine; the layout `docs/foxglove/lunar-mapping.json` shows the same topics.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from rosbags.rosbag2 import Reader  # noqa: E402

from sim import rosmsgs as rm  # noqa: E402


def _compose(
    a: tuple[float, float, float], b: tuple[float, float, float]
) -> tuple[float, float, float]:
    c, s = math.cos(a[2]), math.sin(a[2])
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2])


def _tf(t) -> tuple[float, float, float]:
    tr = t.transform
    return (tr.translation.x, tr.translation.y, rm.yaw_of(tr.rotation))


def read_job_bag(bag: str | Path) -> dict:
    """What the picture needs, from the bag's messages."""
    msgs: dict[str, list] = {}
    with Reader(Path(bag)) as reader:
        for conn, t_ns, data in reader.messages():
            msgs.setdefault(conn.topic, []).append((t_ns, rm.deserialize(data, conn.msgtype)))
    static = {
        (t.header.frame_id, t.child_frame_id): _tf(t)
        for _, m in msgs.get("/tf_static", [])
        for t in m.transforms
    }
    body: dict[int, tuple[float, float, float]] = {}
    for t_ns, m in msgs.get("/tf", []):
        tfs = {(t.header.frame_id, t.child_frame_id): _tf(t) for t in m.transforms}
        body[t_ns] = _compose(tfs[("map", "odom")], tfs[("odom", "base_link")])
    return {"msgs": msgs, "static": static, "body": body}


def draw(bag: str | Path, out: str | Path, title: str | None = None) -> Path:
    data = read_job_bag(bag)
    msgs, static, body = data["msgs"], data["static"], data["body"]
    (_, grid), *_ = msgs["/map"][-1:]
    cell = grid.header.frame_id
    cx, cy, _ = static[("map", cell)]
    info = grid.info
    cells = np.asarray(grid.data).reshape(info.height, info.width)
    x0, y0 = info.origin.position.x + cx, info.origin.position.y + cy
    rgb = np.empty(cells.shape + (3,))
    rgb[:] = (0.33, 0.35, 0.40)  # unknown
    rgb[cells == 0] = (0.93, 0.93, 0.90)
    rgb[cells == 100] = (0.08, 0.08, 0.10)
    fig, ax = plt.subplots(figsize=(8.0, 7.2), dpi=110)
    fig.patch.set_facecolor("#1b1d23")
    ax.set_facecolor("#1b1d23")
    w, h = info.width * info.resolution, info.height * info.resolution
    ax.imshow(rgb, origin="lower", extent=(x0, x0 + w, y0, y0 + h), interpolation="nearest")
    for _, poly in msgs.get("/hexagon", []):
        pts = np.array([[p.x + cx, p.y + cy] for p in poly.polygon.points])
        ax.plot(*np.vstack([pts, pts[:1]]).T, color="#4f8ef7", lw=2.0, label=f"cell {cell[5:]}")
    # Scans into the map frame through the body pose at each scan's stamp.
    scans = msgs.get("/scan", [])
    t0 = min(body) if body else 0
    span = max(1, max(body) - t0) if body else 1
    pts_all, when = [], []
    for t_ns, scan in scans:
        bx, by, bth = body[t_ns]
        r = np.asarray(scan.ranges, float)
        ok = np.isfinite(r)
        a = bth + scan.angle_min + scan.angle_increment * np.arange(len(r))[ok]
        pts_all.append(np.column_stack([bx + r[ok] * np.cos(a), by + r[ok] * np.sin(a)]))
        when.append(np.full(ok.sum(), (t_ns - t0) / span))
    if pts_all:
        p = np.vstack(pts_all)
        ax.scatter(
            p[:, 0],
            p[:, 1],
            s=0.6,
            c=np.concatenate(when),
            cmap="autumn",
            alpha=0.55,
            lw=0,
            label=f"/scan ({len(scans)} scans)",
        )
    for i, (_, path) in enumerate(msgs.get("/plan", [])):
        xy = np.array([[q.pose.position.x, q.pose.position.y] for q in path.poses])
        if len(xy) > 1:
            ax.plot(
                *xy.T, color="#9ecbff", lw=1.3, ls="--", zorder=4, label="/plan" if i == 0 else None
            )
    if body:
        track = np.array([body[k][:2] for k in sorted(body)])
        ax.plot(*track.T, color="#3ddc84", lw=1.6, label="map -> odom -> base_link")
        ax.plot(*track[0], "o", color="#3ddc84", ms=6, mfc="none")
        bx, by, bth = body[max(body)]
        ax.arrow(bx, by, 0.35 * math.cos(bth), 0.35 * math.sin(bth), width=0.05, color="#3ddc84")
    # Frame: the cell with a margin, where most of the job's story is.
    ax.set_xlim(x0 - 1.0, x0 + w + 1.0)
    ax.set_ylim(y0 - 1.0, y0 + h + 1.0)
    ax.set_aspect("equal")
    ax.tick_params(colors="#c8c8c8")
    for s in ax.spines.values():
        s.set_color("#555")
    ax.set_xlabel("x east (m, frame map)", color="#c8c8c8")
    ax.set_ylabel("y north (m)", color="#c8c8c8")
    secs = (max(body) - t0) / 1e9 if body else 0.0
    ax.set_title(
        title or f"{Path(bag).name}: /map in {cell}, {len(scans)} scans, {secs:.0f} s simulated",
        color="#eeeeee",
    )
    leg = ax.legend(
        loc="upper left",
        fontsize=8,
        facecolor="#2a2d35",
        edgecolor="#555",
        labelcolor="#dddddd",
        markerscale=6,
    )
    leg.set_zorder(5)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out, facecolor=fig.get_facecolor())
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m sim.bag_plot", description=__doc__.split("\n\n")[0]
    )
    ap.add_argument("bag", help="a job's bag: its folder (bag/) or the .mcap file")
    ap.add_argument("out", help="the PNG to write")
    ap.add_argument("--title", help="the picture's title")
    args = ap.parse_args(argv)
    try:
        print(draw(args.bag, args.out, args.title))
    except Exception as e:  # rosbags, a bag of another kind: one line, not a traceback
        print(f"error: cannot draw {args.bag}: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())

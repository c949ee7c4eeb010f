"""How well a sampled audit catches dishonest maps, and how often it wrongs an honest one.

Off chain, on the paper's flower of seven 4 m hexagons: for each terrain seed and cell, robot r1
maps the cell (the delivered map) and robot r2, alone in its own world, maps it too (the
auditor's survey). The cheats are made from r1's real maps: a random grid, the cell painted
free (a robot that never came), a 60 % survey claimed as full, that survey with the rest
painted free, and a neighbour's map shifted onto the cell. For k sample spots drawn from many
mixes, the detection rate (the audit fails) is compared with 1 - (1 - f)^k, f being the share
of single spots where the cheat scores below `spot_pass` (the strict rule: every spot must
pass), and given under the market's rule (7 of 8 spots, scaled to k). Honest maps give the
false rejection rate at the threshold.

    .venv/bin/python -m experiments.disputes            # 3 seeds x 2 cells, 200 mixes (~3 min)
    .venv/bin/python -m experiments.disputes --quick    # 1 seed, 1 cell, 50 mixes
    .venv/bin/python -m experiments.disputes --parties  # who gains and loses (dispute_market)
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agents.audit import (
    TOLERANCE_M,
    GridMap,
    SpotScore,
    audit_scores,
    grown_occupied,
    sample_spots,
)
from deploy.market import DEFAULT_DISPUTE_RULES as RULES
from experiments.analysis import markdown_table

KS = (1, 2, 4, 8, 16, 32)
CHEATS = ("honest", "random grid", "painted free", "60 % survey", "60 % + painted", "neighbour")


@dataclass(frozen=True)
class Case:
    seed: int
    cell: str
    auditor: GridMap
    maps: dict[str, GridMap]
    polygon: np.ndarray


def _alone(seed: int, robot: str):
    from sim.scenario import default_scenario
    from sim.world import build_world

    world = build_world(default_scenario(seed=seed))
    for name in [n for n in world.robots if n != robot]:
        other = world.robots.pop(name)
        world.space.remove(other.body, other.shape)
    return world


def _placed(result, cells, centre) -> GridMap:
    return GridMap(cells.astype(np.int16), result.grid.origin, result.grid.resolution, centre)


def make_case(seed: int, cell: str, neighbour: str) -> Case:
    """The delivered map, the auditor's survey and the cheats of one cell."""
    from sim.jobs import map_hexagon

    world = _alone(seed, "r1")
    delivered = map_hexagon(world, "r1", cell, 0.05)
    other = map_hexagon(world, "r1", neighbour, 0.05)
    auditor = map_hexagon(_alone(seed, "r2"), "r2", cell, 0.05)
    centre = tuple(delivered.hexagon.polygon.mean(axis=0))
    cells = delivered.map_trinary()
    inside = delivered.inside
    rng = np.random.default_rng(seed)
    noise = np.where(inside, rng.choice(np.array([-1, 0, 100]), cells.shape), -1)
    x = delivered.grid.cell_centres()[..., 0]
    partial = cells.copy()
    partial[x > np.quantile(x[inside], 0.6)] = -1
    painted = partial.copy()
    painted[inside & (painted == -1)] = 0
    maps = {
        "honest": _placed(delivered, cells, centre),
        "random grid": _placed(delivered, noise, centre),
        "painted free": _placed(delivered, np.where(inside, 0, -1), centre),
        "60 % survey": _placed(delivered, partial, centre),
        "60 % + painted": _placed(delivered, painted, centre),
        "neighbour": _placed(other, other.map_trinary(), tuple(other.hexagon.polygon.mean(axis=0))),
    }
    own = _placed(auditor, auditor.map_trinary(), centre)
    polygon = delivered.hexagon.polygon - np.array(centre)
    return Case(seed, cell, own, maps, polygon)


def spot_scores(case: Case, name: str, mixes: int, k_max: int) -> np.ndarray:
    """(mixes, k_max) scores: the first k columns are the audit with k spots (spots are drawn
    in order from the mix's stream, so the first k of k_max are the k-spot sample)."""
    out = np.zeros((mixes, k_max), dtype=int)
    delivered = case.maps[name]
    grown = grown_occupied(delivered, TOLERANCE_M)
    for m in range(mixes):
        mix = m.to_bytes(4, "big") * 8
        spots = sample_spots(mix, case.polygon, k_max)
        scores: list[SpotScore] = audit_scores(case.auditor, delivered, spots, near_occupied=grown)
        out[m] = [s.score for s in scores]
    return out


def market_needed(k: int) -> int:
    """The market's 7-of-8 rule scaled to k spots."""
    return max(1, math.ceil(k * int(RULES.spots_needed) / int(RULES.spots)))


def table(cases: list[Case], mixes: int) -> list[dict]:
    rows = []
    k_max = max(KS)
    threshold = int(RULES.spot_pass)
    for name in CHEATS:
        scores = np.concatenate([spot_scores(c, name, mixes, k_max) for c in cases])
        good = scores >= threshold
        f = 1.0 - good.mean()
        for k in KS:
            strict = 1.0 - good[:, :k].all(axis=1).mean()
            market = 1.0 - (good[:, :k].sum(axis=1) >= market_needed(k)).mean()
            rows.append(
                {
                    "map": name,
                    "f": f,
                    "k": k,
                    "strict": strict,
                    "expected": 1 - (1 - f) ** k,
                    "market": market,
                    "needed": market_needed(k),
                }
            )
        print(f"scored {name}", file=sys.stderr, flush=True)
    return rows


def markdown(rows: list[dict], cases: list[Case], mixes: int) -> str:
    intro = (
        f"Seeds and cells: {', '.join(f'{c.seed}/{c.cell}' for c in cases)}; {mixes} mixes "
        f"each; spot_pass {RULES.spot_pass} per mille. *Fails*: share of audits that find the "
        "map bad. For honest maps that share is the false rejection rate.\n\n"
    )
    header = ("map", "f (spot fails)", "k", "fails, every spot must pass", "1-(1-f)^k", "needed",
              "fails, market rule")  # fmt: skip
    lines = [
        (r["map"], f"{r['f']:.3f}", r["k"], f"{r['strict']:.3f}", f"{r['expected']:.3f}",
         f"{r['needed']} of {r['k']}", f"{r['market']:.3f}")
        for r in rows
    ]  # fmt: skip
    return intro + markdown_table(header, lines)


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for i, name in enumerate(CHEATS):
        mine = [r for r in rows if r["map"] == name]
        ks = [r["k"] for r in mine]
        colour = f"C{i}"
        ax.plot(ks, [r["market"] for r in mine], "o-", color=colour, label=f"{name} (market)")
        ax.plot(ks, [r["expected"] for r in mine], ":", color=colour)
    ax.set_xscale("log", base=2)
    ax.set_xlabel("sample spots k")
    ax.set_ylabel("audits that find the map bad")
    ax.set_title("Detection vs k (dotted: 1-(1-f)^k)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="experiments.disputes", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--out", default="out/experiments/disputes")
    parser.add_argument("--quick", action="store_true", help="1 seed, 1 cell, 50 mixes")
    parser.add_argument("--mixes", type=int, default=200)
    parser.add_argument(
        "--parties",
        action="store_true",
        help="a greedy orderer, a lazy and a colluding auditor: each party's ALGO and record",
    )
    parser.add_argument("--jobs", type=int, default=400, help="with --parties")
    parser.add_argument("--reject-rate", type=float, default=0.5, help="with --parties")
    parser.add_argument("--seed", type=int, default=14, help="with --parties")
    args = parser.parse_args(argv)
    if args.mixes < 1:
        print("error: --mixes must be at least 1", file=sys.stderr)
        return 2
    if args.parties:
        return parties(args)
    plan = [(7, "h5", "h4")] if args.quick else [
        (seed, cell, near) for seed in (7, 5, 1) for cell, near in (("h5", "h4"), ("h3", "h2"))
    ]  # fmt: skip
    mixes = 50 if args.quick else args.mixes
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    started, cases = time.time(), []
    for i, (seed, cell, near) in enumerate(plan, 1):
        cases.append(make_case(seed, cell, near))
        left = (time.time() - started) / i * (len(plan) - i)
        print(f"mapped seed {seed} cell {cell} ({i}/{len(plan)}, ~{left:.0f} s left)",
              file=sys.stderr, flush=True)  # fmt: skip
    rows = table(cases, mixes)
    text = markdown(rows, cases, mixes)
    (out / "table.md").write_text(text)
    plot(rows, out / "detection.png")
    print(text)
    print(f"wrote {out / 'table.md'} and {out / 'detection.png'}", file=sys.stderr)
    return 0


def parties(args: argparse.Namespace) -> int:
    """The population run of experiments.dispute_market, its table printed and written."""
    from experiments.dispute_market import (
        Population,
        markdown,
        reject_rate_markdown,
        reject_rate_rows,
        scenario_runs,
    )

    try:
        base = Population(jobs=args.jobs, seed=args.seed, reject_rate=args.reject_rate)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    text = markdown(scenario_runs(base)) + "\n" + reject_rate_markdown(reject_rate_rows(base))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "parties.md").write_text(text)
    print(text)
    print(f"wrote {out / 'parties.md'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

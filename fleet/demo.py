"""The main job, `make demo`: the whole market, end to end, on the embedded devnet.

1. start a private embedded devnet (free ports, under out/demo/devnet) and deploy the market;
2. two companies each fund a robot account; a service orderer funds its own; every robot agent
   runs as its own OS process with its own key (`robot-agent run --config ...`);
3. the orderer (`orderer order --seven LAT,LON`) orders the paper's seven adjacent hexagons:
   sequential sealed-bid auctions, escrow, mapping in the pymunk simulation, ARC-19 NFTs,
   validation by CID, acceptance and payment;
4. once idle, a robot surveys a cell nobody ordered, publishes the map as an NFT and lists it;
   a second orderer, needing that cell, buys it instead of having it made;
5. a table per cell, totals, map PNGs and an allocation picture under out/demo/, and
   out/demo/summary.json with the same figures and a check that every microalgo is accounted for;
6. with --dishonest, alpha-1 delivers junk for its first cell (the robot config's [cheat], a
   test and demo option): so-1's validation refuses the map and rejects it with a bond, alpha-1's
   own check concedes, and so-1 is refunded (6 of 7 cells accepted, money conserved);
7. with --keep-running, the market stays live (devnet, block clock, IPFS nodes, robots) for a
   person to attach to with the orderer CLI or the dashboard, until Ctrl-C.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shutil
import sys
import time
from pathlib import Path
from typing import Any

from agents.errors import UserError, run_cli
from agents.orderer.state import JobState
from agents.robot.state import JobEntry, JobPhase, SurveyEntry, SurveyPhase
from fleet.folder import DEMO_LAT_LON, DEMO_ROBOTS, MarketFolder, SiteSpec, demo_cells, prepare
from fleet.live import MarketSession, wait_until
from fleet.processes import AgentProcess, orderer_process, robot_process, start_nodes
from market.client import BID_BOX_MBR, Market, Outcome
from market.events import fetch_block, sender

PROJECT_ROOT = Path(__file__).resolve().parent.parent
LAT, LON = DEMO_LAT_LON
ROBOTS = DEMO_ROBOTS
CLOCK_S = 0.25  # a block every quarter second, as a person watching expects things to move
CHEAT_ROBOT = "alpha-1"  # --dishonest: its first delivery is junk (agents.robot.config [cheat])
# --dishonest: the orderers' review window. The orderer fetches a map it cannot find again for
# the first half of the window, each try waiting up to 20 s for an IPFS peer; at a round every
# 0.25 s, the default 100 rounds (25 s) can run out during a try, and the junk robot then claims
# its payment. 400 rounds (100 s) leave it time to reject.
DISHONEST_REVIEW_ROUNDS = 400
ORDER_DEFAULTS = {
    "resolution_m": 0.05,
    "min_coverage_permille": 900,
    "max_price_algo": 1.0,
    "mode": "sequential",
    "commit_rounds": 8,
    "reveal_rounds": 8,
    "delivery_rounds": 400,
    "accept_rounds": 100,
}


def say(text: str) -> None:
    print(text, flush=True)


def balances(algorand, addresses: list[str]) -> dict[str, int]:
    return {a: int(algorand.client.algod.account_info(a)["amount"]) for a in addresses}


def fees_paid(algorand, addresses: set[str], first: int, last: int) -> int:
    """Fees of every transaction the given accounts sent in rounds [first, last], from blocks."""
    total = 0
    for rnd in range(first, last + 1):
        for stxn in fetch_block(algorand, rnd).get("txns", []) or []:
            if sender(stxn) in addresses:
                total += int(stxn["txn"].get("fee", 0))
    return total


def printer(prefix_width: int = 8):
    keep = ("WON", "delivered", "paid", "claimed", "registered", "lost", "error", "Traceback",
            "surveyed", "published", "rejected", "conceded", "defended")  # fmt: skip

    def on_line(name: str, line: str) -> None:
        text = line.split(": ", 1)[-1] if ": " in line else line
        if name.startswith("so-") or any(k in line for k in keep):
            print(f"  [{name:<{prefix_width}}] {text}", flush=True)

    return on_line


def collect(folder: MarketFolder, market: Market) -> list[dict[str, Any]]:
    """Per cell of the first order: who mapped it, for how much, at what real cost."""
    so = folder.orderer_state("so-1")
    robot_jobs: dict[int, tuple[str, JobEntry]] = {}
    for r in folder.robots:
        for job_id, entry in folder.robot_state(r.name).jobs.items():
            if entry.phase.delivered:
                robot_jobs[int(job_id)] = (r.name, entry)
    rows = []
    order = so.orders[0]
    for cell in order.cells:
        job_id = order.jobs.get(str(cell))
        job = so.jobs.get(str(job_id)) if job_id else None
        robot, entry = robot_jobs.get(job_id, ("-", None)) if job_id else ("-", None)
        result = entry.result if entry is not None else None
        rows.append(
            {
                "cell_id": cell,
                "job_id": job_id,
                "state": str(job.state) if job else "-",
                "winner": robot,
                "price_microalgo": job.price if job else 0,
                "real_cost_microalgo": result.real_cost_microalgo if result else None,
                "distance_m": result.distance_m if result else None,
                "time_s": result.time_s if result else None,
                "energy_j": result.energy_j if result else None,
                "coverage_permille": result.coverage_permille if result else None,
                "nft": job.asset if job else 0,
                "metadata_cid": entry.metadata_cid if entry else "",
                "map_png": str(Path(entry.map_dir) / "preview.png")
                if entry and entry.map_dir
                else "",
                "path": result.path if result else [],
                "bids": job.bids if job else 0,
            }
        )
    return rows


def make_dishonest(folder: MarketFolder, robot: str = CHEAT_ROBOT) -> None:
    """Turn on the robot's [cheat]: its first delivery names random bytes as its map."""
    path = folder.robot(robot).config_path
    path.write_text(path.read_text() + "\n[cheat]\njunk_deliveries = 1\n")


def dishonest_scene(
    folder: MarketFolder, market: Market, rows: list[dict[str, Any]], since: int
) -> dict[str, Any]:
    """What became of the cheat's delivery: the orderer's reasons and the robot's answer (from
    both agents' ledgers), and the dispute's money (from its Resolved event on chain)."""
    so = folder.orderer_state("so-1")
    refunded = [j for j in so.jobs.values() if j.state == JobState.REFUNDED]
    cheat = folder.robot_state(CHEAT_ROBOT)
    conceded = {int(k): e for k, e in cheat.jobs.items() if e.phase is JobPhase.CONCEDED}
    scene: dict[str, Any] = {
        "robot": CHEAT_ROBOT,
        "refunded_jobs": [j.job_id for j in refunded],
        "conceded_jobs": sorted(conceded),
    }
    if refunded:
        job = refunded[0]
        scene.update(
            cell_id=job.cell_id,
            job_id=job.job_id,
            rejection=job.notes[0] if job.notes else "",  # the first problem its check found
            robot_reason=conceded[job.job_id].reason if job.job_id in conceded else "",
        )
        for row in rows:
            if row["job_id"] == job.job_id:
                row["winner"] = f"{CHEAT_ROBOT}!"
        for e in market.events(min_round=since):
            if e.name == "Resolved" and int(e.args["job_id"]) == job.job_id:
                scene["resolved"] = {k: int(v) for k, v in e.args.items()}
        scene["bid_bond"] = market.bond_for(so.orders[0].max_price_microalgo)
    resolved = scene.get("resolved", {})
    scene["ok"] = (
        len(refunded) == 1
        and scene["conceded_jobs"] == scene["refunded_jobs"]
        and resolved.get("outcome") == Outcome.MAP_BAD
        and resolved.get("to_winner") == BID_BOX_MBR  # its bid box's deposit, nothing more
        and resolved.get("burned") == scene.get("bid_bond")
    )
    return scene


def print_table(rows: list[dict[str, Any]]) -> None:
    say(
        f"\n{'cell':>14} {'job':>4} {'winner':<8} {'price':>9} {'real cost':>9} {'ratio':>5} "
        f"{'dist m':>7} {'time s':>7} {'NFT':>6}  CID"
    )
    for r in rows:
        price, real = r["price_microalgo"] / 1e6, (r["real_cost_microalgo"] or 0) / 1e6
        ratio = f"{price / real:.2f}" if real else "-"
        say(
            f"{r['cell_id']:>14} {r['job_id'] or '-':>4} {r['winner']:<8} {price:>9.6f} "
            f"{real:>9.6f} {ratio:>5} {r['distance_m'] or 0:>7.2f} {r['time_s'] or 0:>7.1f} "
            f"{r['nft'] or '-':>6}  {r['metadata_cid'][:24]}..."
        )


def draw_allocation(folder: MarketFolder, rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon

    from agents.site import load_site

    site = load_site(folder.site_path)
    colours = {
        r.name: c for r, c in zip(folder.robots, ("tab:red", "tab:blue", "tab:green"), strict=False)
    }
    by_cell = {str(r["cell_id"]): r for r in rows}
    fig, ax = plt.subplots(figsize=(9, 8))
    for hexagon in site.scenario.hexagons:
        row = by_cell.get(hexagon.id)
        colour = colours.get(row["winner"], "white") if row else "#eeeeee"
        ax.add_patch(
            Polygon(
                hexagon.polygon,
                closed=True,
                facecolor=colour,
                alpha=0.25 if row else 0.6,
                edgecolor="grey",
                lw=0.8,
            )
        )
        cx, cy = hexagon.polygon.mean(axis=0)
        if row:
            ax.text(
                cx,
                cy,
                f"…{hexagon.id[-4:]}\n{row['winner']}\n{row['price_microalgo'] / 1e6:.3f} A",
                ha="center",
                va="center",
                fontsize=7,
            )
    for r in rows:
        if r["path"]:
            xs, ys = zip(*r["path"], strict=True)
            ax.plot(xs, ys, color=colours.get(r["winner"], "black"), lw=1.2)
    for robot in site.scenario.robots:
        ax.plot(robot.pose.x, robot.pose.y, "o", color=colours.get(robot.name, "k"), ms=9)
        ax.annotate(
            robot.name, (robot.pose.x, robot.pose.y), textcoords="offset points", xytext=(6, 6)
        )
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title("Who mapped what: the seven ordered hexagons, winners' paths and prices")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m fleet.demo", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--out", type=Path, default=PROJECT_ROOT / "out" / "demo")
    parser.add_argument("--mode", choices=("sequential", "parallel"), default="sequential")
    parser.add_argument(
        "--content",
        choices=("ipfs", "local"),
        default="ipfs",
        help="ipfs (default): an IPFS node per company, maps fetched from the seller's node; "
        "local: one shared folder",
    )
    parser.add_argument(
        "--hold-rounds",
        type=int,
        default=0,
        help="robots drive only after no auction was open for this many rounds (0: at once)",
    )
    parser.add_argument(
        "--dishonest",
        action="store_true",
        help=f"{CHEAT_ROBOT} delivers junk for its first cell (a test and demo cheat): so-1 "
        "rejects it, the robot concedes, so-1 is refunded",
    )
    parser.add_argument(
        "--keep-running",
        action="store_true",
        help="leave the live market running at the end (robots bidding, a block every 0.25 s) "
        "and print how to attach to it; Ctrl-C stops it",
    )
    args = parser.parse_args(argv)
    if args.hold_rounds < 0:
        parser.error("--hold-rounds must be 0 or more")
    robots = [dataclasses.replace(r, hold_rounds=args.hold_rounds) for r in ROBOTS]
    order_defaults = dict(ORDER_DEFAULTS)
    if args.dishonest:
        order_defaults["accept_rounds"] = DISHONEST_REVIEW_ROUNDS
    started = time.time()
    out: Path = args.out
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)

    session = MarketSession(root=out, label="demo")
    say("1. starting the embedded devnet (go-algorand's ledger and AVM, no Docker)")
    session.open(lambda line: say(f"   {line}"))
    processes: list[AgentProcess] = []
    try:
        algorand, market, env = session.algorand, session.market, session.env
        app_id = session.app_id
        grid = market.goldberg_grid()
        seven, site_cells = demo_cells(grid)
        folder = prepare(
            out, algorand, app_id, SiteSpec(cells=site_cells), robots, ("so-1", "so-2"),
            order_defaults=order_defaults, ipfs=args.content == "ipfs",
        )  # fmt: skip
        if args.dishonest:
            make_dishonest(folder)
        if folder.nodes:
            t_nodes = time.time()
            processes.extend(start_nodes(folder))
            say(
                f"   {len(folder.nodes)} IPFS nodes, one per company, no shared folder "
                f"(started in {time.time() - t_nodes:.1f} s):"
            )
            for plan in folder.nodes:
                say(f"     {plan.name:<16} peer {plan.identity.peer_id}")
        say(
            f"2. site of {len(site_cells)} cells of GP({grid.m}, {grid.n}) near {LAT} N {LON} E; "
            f"robots {', '.join(r.name for r in folder.robots)} and orderers so-1, so-2 funded"
        )
        everyone = [p.account.address for p in folder.robots + folder.orderers] + [market.address]
        start_round = int(algorand.client.algod.status()["last-round"]) + 1
        before = balances(algorand, everyone)

        fetch_lines: list[tuple[str, str]] = []
        show = printer()

        def on_line(name: str, line: str) -> None:
            if "over IPFS from" in line:
                fetch_lines.append((name, line))
            show(name, line)

        with session.clock(CLOCK_S):
            processes.extend(session.start_robots(folder, 60, on_line))
            say(f"3. so-1 orders the paper's seven hexagons ({args.mode} sealed-bid auctions)")
            t_order = time.time()
            so1 = orderer_process(
                folder, "so-1", ["order", "--seven", f"{LAT},{LON}", "--mode", args.mode], env,
                on_line,
            ).start()  # fmt: skip
            so1.proc.wait(timeout=240)
            so1.stop()
            order_s = time.time() - t_order
            if so1.proc.returncode != 0:
                raise UserError(f"so-1's order did not finish (exit {so1.proc.returncode})")
            rows = collect(folder, market)
            scene = dishonest_scene(folder, market, rows, start_round) if args.dishonest else None

            say("4. idle, beta-1 surveys an unmapped cell on its own and lists the map for sale")

            def survey_listed() -> SurveyEntry | None:
                surveys = folder.robot_state("beta-1").surveys.values()
                return next((s for s in surveys if s.phase is SurveyPhase.LISTED), None)

            wait_until(survey_listed, 60, "beta-1's survey to be listed")
            survey = survey_listed()
            resale = {"cell_id": survey.cell_id, "nft": survey.asset}
            say(f"5. so-2 needs cell {survey.cell_id}: make or buy?")
            so2 = orderer_process(
                folder, "so-2", ["order", "--cells", str(survey.cell_id)], env, on_line
            ).start()
            so2.proc.wait(timeout=120)
            so2.stop()
            so2_state = folder.orderer_state("so-2")
            bought = so2_state.orders[0].purchases.get(str(resale["cell_id"]))
        for p in processes:
            p.stop()
        last_round = int(algorand.client.algod.status()["last-round"])
        after = balances(algorand, everyone)
        fees = fees_paid(algorand, set(everyone), start_round, last_round)
        conservation = {
            "accounts": len(everyone),
            "before_microalgo": sum(before.values()),
            "after_microalgo": sum(after.values()),
            "fees_microalgo": fees,
            "difference_microalgo": sum(before.values()) - sum(after.values()) - fees,
        }
        app_info = algorand.client.algod.account_info(market.address)
        conservation["app_balance_microalgo"] = int(app_info["amount"])
        conservation["app_min_balance_microalgo"] = int(app_info["min-balance"])
        # Above its minimum balance the app holds only the stakes of the robots still
        # registered and what the market burned; anything else would be stranded.
        stakes = int(market.rules.provider_stake) * sum(
            1 for r in folder.robots if market.provider(r.account.address) is not None
        )
        conservation["provider_stakes_microalgo"] = stakes
        conservation["burned_microalgo"] = market.burned()
        conservation["stranded_in_app_microalgo"] = (
            int(app_info["amount"]) - int(app_info["min-balance"]) - stakes - market.burned()
        )
        conservation["ok"] = (
            conservation["difference_microalgo"] == 0
            and conservation["stranded_in_app_microalgo"] == 0
        )

        print_table(rows)
        made = [r for r in rows if r["state"] == JobState.ACCEPTED]
        total_price = sum(r["price_microalgo"] for r in made)
        total_real = sum(r["real_cost_microalgo"] or 0 for r in made)
        total_dist = sum(r["distance_m"] or 0 for r in made)
        say(
            f"\n{len(made)} of {len(rows)} cells mapped and accepted; paid {total_price / 1e6:.6f} "
            f"ALGO for a real cost of {total_real / 1e6:.6f} ALGO "
            f"(ratio {total_price / total_real if total_real else 0:.2f}); "
            f"{total_dist:.1f} m driven"
        )
        if scene is not None:
            say_scene(scene, market)
        if bought:
            say(
                f"so-2 bought cell {resale['cell_id']} (NFT {bought['asset']}) for "
                f"{bought['price'] / 1e6:.6f} ALGO instead of having it made"
            )
        say(
            f"escrow conservation: {conservation['before_microalgo']} before = "
            f"{conservation['after_microalgo']} after + {fees} fees: "
            f"{'OK' if conservation['ok'] else 'MISMATCH ' + str(conservation['difference_microalgo'])}"
            f"; the app holds {stakes} of provider stakes, {market.burned()} burned and "
            f"{conservation['stranded_in_app_microalgo']} else above its minimum balance"
        )
        pictures = out / "pictures"
        pictures.mkdir(exist_ok=True)
        for r in made:
            if r["map_png"]:
                shutil.copy(r["map_png"], pictures / f"cell-{r['cell_id']}.png")
        draw_allocation(folder, rows, out / "allocation.png")
        summary = {
            "app_id": app_id,
            "site_cells": site_cells,
            "ordered_cells": seven,
            "mode": args.mode,
            "cells": [{k: v for k, v in r.items() if k != "path"} for r in rows],
            "totals": {
                "cells_accepted": len(made),
                "price_microalgo": total_price,
                "real_cost_microalgo": total_real,
                "contracted_to_real_cost_ratio": total_price / total_real if total_real else None,
                "distance_m": round(total_dist, 3),
                "order_wall_s": round(order_s, 1),
            },
            "survey_sale": {"cell_id": resale["cell_id"], "nft": resale["nft"], "bought": bought},
            "conservation": conservation,
            "dishonest": scene,
            "wall_s": round(time.time() - started, 1),
        }
        own = {p.name: p.identity.peer_id for p in folder.nodes}
        peer_names = {v: k for k, v in own.items()}
        served = [
            (name, peer_names.get(peer, peer))
            for name, line in fetch_lines
            for peer in line.split("over IPFS from peer ", 1)[-1].split(" in ")[0].split(", ")
            if "over IPFS from peer " in line
        ]
        summary["ipfs"] = {
            "nodes": own,
            "accepted_fetches": len(fetch_lines),
            "served_by": [{"orderer": n, "company_node": c} for n, c in served],
            "every_fetch_from_another_node": bool(fetch_lines)
            and len(served) >= len(fetch_lines)
            and all(company != orderer for orderer, company in served),
        }
        if folder.nodes:
            say(
                f"IPFS: {len(fetch_lines)} accepted maps fetched by the orderers from other "
                f"companies' nodes: " + ", ".join(f"{n} <- {c}" for n, c in served)
            )
        (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        say(
            f"wrote {out / 'summary.json'}, {out / 'allocation.png'} and map pictures in {pictures}"
        )
        say(f"demo finished in {time.time() - started:.0f} s")
        expected = len(rows) - 1 if scene is not None else len(rows)  # the junk is refunded
        ok = conservation["ok"] and len(made) == expected and bool(bought)
        if scene is not None:
            ok = ok and scene["ok"]
        if folder.nodes:
            ok = ok and summary["ipfs"]["every_fetch_from_another_node"]
        if args.keep_running:
            keep_running(session, folder, processes)
        return 0 if ok else 1
    finally:
        for p in processes:
            p.stop()
        session.close()


def say_scene(scene: dict[str, Any], market: Market) -> None:
    if "job_id" not in scene:
        say(f"dishonest scene: no job of {CHEAT_ROBOT} was rejected and refunded")
        return
    resolved = scene.get("resolved", {})
    say(
        f"dishonest scene: {CHEAT_ROBOT} delivered junk for cell {scene['cell_id']} (job "
        f"{scene['job_id']}, marked ! above); so-1's validation refused it and rejected it with "
        f"a challenge bond ({scene['rejection'].split(': ')[0]}); {CHEAT_ROBOT} "
        f"{scene['robot_reason'] or 'did not concede'}"
    )
    say(
        f"  the market found the map bad: {resolved.get('to_orderer', 0) / 1e6:.6f} ALGO back to "
        f"so-1 (the job's escrow with the challenge bond), "
        f"{resolved.get('to_winner', 0) / 1e6:.6f} to {CHEAT_ROBOT} (its bid box deposit), "
        f"{resolved.get('burned', 0) / 1e6:.6f} burned (its bid bond); nothing paid for the junk"
    )


def keep_running(
    session: MarketSession, folder: MarketFolder, processes: list[AgentProcess]
) -> None:
    """Start the market's processes again (the accounting above needed them stopped) and serve
    until Ctrl-C or SIGTERM, after saying how to attach."""
    processes.extend(start_nodes(folder))
    for r in folder.robots:  # registered already: nothing to wait for
        processes.append(robot_process(folder, r.name, session.env, printer()).start())
    root, env = folder.root, session.env
    assert session.devnet is not None  # the demo's own devnet
    devnet_dir = session.devnet.data_dir
    say(
        f"\nthe market keeps running: MappingMarket app {folder.app_id} on algod "
        f"{env['ALGOD_SERVER']}:{env['ALGOD_PORT']} (a block every {CLOCK_S} s); robots "
        f"{', '.join(r.name for r in folder.robots)} are bidding (logs in {root / 'logs'})"
    )
    say("attach from another terminal:")
    say(f"  set -a; . {devnet_dir / 'devnet.env'}; set +a")
    for p in folder.orderers:
        say(f"  orderer quote --config {p.config_path} --seven {LAT},{LON}")
    say(
        f"  market-ui --orderer-config {folder.orderers[0].config_path} --robots-dir {root / 'state'}"
    )
    say(f"  devnet fund ADDRESS ALGO --data-dir {devnet_dir}")
    say("stop with Ctrl-C here (robots, IPFS nodes and the devnet stop with it)")
    session.serve_until_stopped(CLOCK_S)
    say("stopping the market")


def entry_point() -> None:
    sys.exit(run_cli(main))


if __name__ == "__main__":
    entry_point()

"""Map hexagons with simulated robots and write the maps: `python -m sim.run --out DIR`.

Without --scenario it runs the paper's setup: two robots and seven adjacent 4 m hexagons on
rocky ground. Robots take the jobs their scenario lists; when no robot lists any, each free robot
takes the open hexagon with the smallest planned distance from where it stands. Writes, under
DIR: <hexagon>/map.pgm + map.yaml (ROS map_server), preview.png, metrics.json, bag/ (the job as a
ROS 2 bag, MCAP); summary.json, overview.png and the scenario as scenario.json (rerun it with
--scenario). With --live the run is also served to Foxglove as it happens (sim.live).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

from sim.jobs import MappingResult, log_progress, nearest_first, run_jobs
from sim.outputs import overview, write_outputs
from sim.scenario import (
    MODES,
    Scenario,
    ScenarioError,
    default_scenario,
    load_scenario,
    scenario_to_dict,
)
from sim.world import World, build_world


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sim.run", description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", help="scenario file (.toml or .json); default: the paper's setup")
    ap.add_argument("--out", required=True, help="directory for the maps and metrics")
    ap.add_argument("--mode", choices=MODES, help="exploration: paper's centroid tour or frontier")
    ap.add_argument("--resolution", type=float, help="map resolution in metres per cell")
    ap.add_argument("--seed", type=int, help="override the scenario's seed (terrain and noise)")
    ap.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    ap.add_argument("--no-bag", action="store_true", help="do not record the jobs as ROS 2 bags")
    live = ap.add_argument_group("live view (Foxglove WebSocket)")
    live.add_argument("--live", action="store_true", help="serve the run to Foxglove as it runs")
    live.add_argument("--live-host", default="127.0.0.1", help="address to serve on")
    live.add_argument("--live-port", type=int, default=8765, help="port (0: any free port)")
    live.add_argument(
        "--live-speed",
        type=float,
        default=4.0,
        help="simulated seconds per wall second (0: no pacing)",
    )
    live.add_argument(
        "--live-wait", action="store_true", help="start driving only once a client subscribed"
    )
    live.add_argument(
        "--live-linger",
        type=float,
        default=None,
        help="after the run, keep serving for this many seconds (default: until Ctrl-C)",
    )
    args = ap.parse_args(argv)
    try:
        scenario = load_scenario(args.scenario) if args.scenario else default_scenario()
        changes = {}
        if args.mode:
            changes["mode"] = args.mode
        if args.resolution is not None:
            changes["resolution_m"] = args.resolution
        if args.seed is not None:
            changes["seed"] = args.seed
        scenario = dataclasses.replace(scenario, **changes) if changes else scenario
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        live_opts = (
            LiveOptions(
                args.live_host, args.live_port, args.live_speed, args.live_wait, args.live_linger
            )
            if args.live
            else None
        )
        summary = run(scenario, out, quiet=args.quiet, bag=not args.no_bag, live=live_opts)
    except (ScenarioError, LiveViewError) as e:
        return _refused(e)
    except OSError as e:
        return _refused(f"cannot write outputs: {e}")
    if not args.quiet:
        t = summary["totals"]
        print(
            f"mapped {t['hexagons']} hexagons in {t['sim_time_s']:.0f} s simulated "
            f"({t['wall_time_s']:.1f} s wall, {t['real_time_factor']:.0f}x real time): "
            f"{t['distance_m']:.1f} m driven, {t['energy_j']:.0f} J; outputs in {out}",
            file=sys.stderr,
        )
    return 0


class LiveViewError(RuntimeError):
    """The live view cannot be served (a port in use, an address that is not this machine's)."""


@dataclasses.dataclass(frozen=True)
class LiveOptions:
    host: str = "127.0.0.1"
    port: int = 8765
    speed: float = 4.0
    wait: bool = False
    linger_s: float | None = None


def _refused(reason: object) -> int:
    """Bad input, a port in use or an unwritable folder: one `error:` line and exit code 2."""
    print(f"error: {reason}", file=sys.stderr)
    return 2


def run(
    scenario: Scenario,
    out: Path,
    quiet: bool = False,
    bag: bool = True,
    live: LiveOptions | None = None,
) -> dict:
    """Build the world, run every job, write every file; returns the summary."""
    wall0 = time.perf_counter()
    world = build_world(scenario)
    view = _start_live(world, live) if live else None
    (out / "scenario.json").write_text(json.dumps(scenario_to_dict(scenario), indent=2) + "\n")
    explicit = {r.name: list(r.jobs) for r in scenario.robots if r.jobs}
    jobs = explicit or nearest_first(world, list(world.hexagons), scenario.mode)
    if not quiet:
        print(
            f"{scenario.name}: {len(world.robots)} robots, {len(world.hexagons)} hexagons, "
            f"{world.terrain.obstacle_count} obstacles, mode {scenario.mode}",
            file=sys.stderr,
        )
    results: list[MappingResult] = []

    def save(r: MappingResult) -> None:
        write_outputs(r, out / r.hexagon.id, bag=bag)
        results.append(r)

    try:
        if view and live and live.wait:
            print("live view: waiting for a client to subscribe ...", file=sys.stderr, flush=True)
            view.wait_for_client()
            wall0 = time.perf_counter()
        run_jobs(
            world,
            jobs,
            scenario.resolution_m,
            scenario.mode,
            progress=None if quiet else log_progress,
            on_result=save,
            on_tick=view,
        )
    except BaseException:
        if view:
            view.close()
        raise
    wall = time.perf_counter() - wall0
    overview(world, results).save(out / "overview.png")
    summary = _summary(world, results, wall)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if view and live:
        if live.linger_s != 0:
            how = "until Ctrl-C" if live.linger_s is None else f"for {live.linger_s:g} s"
            print(f"live view: run finished; still serving {how}", file=sys.stderr, flush=True)
        view.linger(live.linger_s)
        view.close()
    return summary


def _start_live(world: World, live: LiveOptions):  # -> sim.live.LiveView
    """The Foxglove server; its address is printed even with --quiet (it is what to open)."""
    from sim.live import LiveView  # the Foxglove SDK is loaded only when asked for

    try:
        view = LiveView(world, live.host, live.port, live.speed)
    except Exception as e:  # a port in use, an address that is not ours
        raise LiveViewError(f"cannot serve the live view on {live.host}:{live.port}: {e}") from None
    print(
        f"live view: {view.url} (Foxglove: Open connection -> Foxglove WebSocket)",
        file=sys.stderr,
        flush=True,
    )
    return view


def _summary(world: World, results: list[MappingResult], wall: float) -> dict:
    keys = (
        "robot",
        "hexagon",
        "distance_m",
        "time_s",
        "energy_j",
        "coverage_permille",
        "accuracy",
        "distance_vs_planned",
        "complete",
        "stop_reason",
    )
    jobs = []
    for r in results:
        m = r.metrics()
        jobs.append({k: m[k] for k in keys} | {"planned_distance_m": m["planned"]["distance_m"]})
    unmapped = sorted(set(world.hexagons) - {r.hexagon.id for r in results})
    return {
        "scenario": world.scenario.name,
        "seed": world.seed,
        "mode": world.scenario.mode,
        "jobs": jobs,
        "unmapped": unmapped,
        "totals": {
            "hexagons": len(results),
            "distance_m": round(sum(r.distance_m for r in results), 3),
            "energy_j": round(sum(r.energy_j for r in results), 1),
            "sim_time_s": round(world.time_s, 2),
            "wall_time_s": round(wall, 2),
            "real_time_factor": round(world.time_s / wall, 1) if wall else None,
        },
    }


if __name__ == "__main__":
    sys.exit(main())

"""A live view of mapping jobs: a Foxglove WebSocket server fed while the simulation runs.

`LiveView(world)` starts a Foxglove server (foxglove-sdk) and is passed as `on_tick` to
`sim.jobs.run_jobs` / `map_hexagon`: after every physics tick it publishes what the robots see,
in the same ROS 2 types and CDR bytes as the bags (`sim.rosmsgs`), so the Foxglove app (or
anything speaking the Foxglove WebSocket protocol) shows the run like a ROS 2 robot's:

| topic | type | |
|---|---|---|
| `/<robot>/scan` | sensor_msgs/LaserScan | every tick (frame `<robot>/laser`) |
| `/<robot>/odom` | nav_msgs/Odometry | every tick |
| `/<robot>/map` | nav_msgs/OccupancyGrid | the job's map so far, each simulated second (frame `cell_<id>`) |
| `/<robot>/plan` | nav_msgs/Path | on every (re)plan |
| `/map` | nav_msgs/OccupancyGrid | every finished hexagon's map, in `map` |
| `/robots` | geometry_msgs/PoseArray | every robot's true pose, every tick |
| `/hexagons` | visualization_msgs/MarkerArray | the cells with their ids, green once mapped |
| `/tf`, `/tf_static` | tf2_msgs/TFMessage | `map -> <robot>/odom -> <robot>/base_link`; `map -> cell_<id>` |

Robots are namespaced (several drive at once); a bag of one job uses the plain names. The view
paces the simulation to `speed` times real time (it sleeps in the tick callback: the physics is
not touched), and re-sends the latched topics every second for clients that join late. Time on
every message is the simulated clock, also broadcast as the server's time. Open it in Foxglove
with "Open connection" -> `ws://127.0.0.1:8765` and the layout `docs/foxglove/lunar-mapping.json`.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import foxglove
import numpy as np
from foxglove.websocket import Capability, ChannelView, Client

from sim import rosmsgs as rm
from sim.occupancy import OccupancyGrid
from sim.rosbag import message_definition
from sim.world import World

if TYPE_CHECKING:
    from sim.jobs import JobRunner

MAP_EVERY_S = 1.0  # simulated seconds between two /<robot>/map messages
RESEND_EVERY_S = 1.0  # wall seconds between two sends of the latched topics


class _Subscribed:
    """Server listener: notes when any client subscribes to anything."""

    def __init__(self) -> None:
        self.event = threading.Event()

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        self.event.set()


class LiveView:
    """Serve a world's mapping jobs to Foxglove while they run; use it as `on_tick`."""

    def __init__(
        self,
        world: World,
        host: str = "127.0.0.1",
        port: int = 8765,
        speed: float = 1.0,
        name: str = "lunar mapping",
    ) -> None:
        self.world = world
        self.host = host
        self.speed = speed
        self.context = foxglove.Context()
        self._listener = _Subscribed()
        self.server = foxglove.start_server(
            name=name,
            host=host,
            port=port,
            context=self.context,
            server_listener=self._listener,
            capabilities=[Capability.Time],
        )
        self.channels: dict[str, foxglove.Channel] = {}
        for robot in world.robots:
            for topic, msgtype in (
                ("scan", rm.LASER_SCAN),
                ("odom", rm.ODOMETRY),
                ("map", rm.OCCUPANCY_GRID),
                ("plan", rm.PATH),
            ):
                self._channel(f"/{robot}/{topic}", msgtype)
        for topic, msgtype in (
            ("/tf", rm.TF_MESSAGE),
            ("/tf_static", rm.TF_MESSAGE),
            ("/robots", rm.POSE_ARRAY),
            ("/hexagons", rm.MARKER_ARRAY),
            ("/map", rm.OCCUPANCY_GRID),
        ):
            self._channel(topic, msgtype)
        self.mapped: set[str] = set()
        self.mosaic: OccupancyGrid | None = None
        self.mosaic_cells: np.ndarray | None = None
        self._plans: dict[str, int] = {}  # robot -> id of the follower whose path was sent
        self._next_map: dict[str, float] = {}
        self._pace: tuple[float, float] | None = None  # (wall, sim) when pacing started
        self._last_resend = -math.inf
        self._resend()

    # ---------------------------------------------------------------- plumbing

    @property
    def port(self) -> int:
        return self.server.port

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def _channel(self, topic: str, msgtype: str) -> foxglove.Channel:
        msgdef, _ = message_definition(msgtype)
        schema = foxglove.Schema(name=msgtype, encoding="ros2msg", data=msgdef.encode())
        ch = foxglove.Channel(topic, schema=schema, message_encoding="cdr", context=self.context)
        self.channels[topic] = ch
        return ch

    def _send(self, topic: str, msg: Any, msgtype: str, t_s: float) -> None:
        self.channels[topic].log(rm.serialize(msg, msgtype), log_time=rm.to_ns(t_s))

    def wait_for_client(self, timeout_s: float | None = None) -> bool:
        """Block until a client has subscribed to a topic (True) or the timeout passed."""
        return self._listener.event.wait(timeout_s)

    def close(self) -> None:
        self.server.stop()

    def __enter__(self) -> LiveView:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---------------------------------------------------------------- what is sent

    def __call__(self, world: World, runners: Sequence[JobRunner]) -> None:
        """The on_tick hook: publish this tick, then wait until real time has caught up."""
        t = world.time_s
        self.server.broadcast_time(rm.to_ns(t))
        transforms, poses = [], []
        for name, robot in world.robots.items():
            p, o = robot.pose, robot.odom
            (mo,) = rm.map_to_odom(np.array([[p.x, p.y, p.theta]]), np.array([[o.x, o.y, o.theta]]))
            transforms.append(rm.transform(t, rm.MAP_FRAME, f"{name}/odom", *mo))
            transforms.append(
                rm.transform(t, f"{name}/odom", f"{name}/base_link", o.x, o.y, o.theta)
            )
            poses.append((p.x, p.y, p.theta))
        self._send("/tf", rm.tf_message(transforms), rm.TF_MESSAGE, t)
        self._send("/robots", rm.pose_array(poses, rm.MAP_FRAME, t), rm.POSE_ARRAY, t)
        for runner in runners:
            self._runner(runner, t)
        if any(r.done for r in runners):
            for r in runners:
                if r.done:
                    self._finished(r, t)
            self._resend(force=True)
        elif time.monotonic() - self._last_resend > RESEND_EVERY_S:
            self._resend()
        self._wait(t)

    def _runner(self, runner: JobRunner, t: float) -> None:
        name = runner.robot.name
        if runner.scan is not None:
            scan = rm.laser_scan(runner.scan, runner.robot.spec.lidar, f"{name}/laser", t)
            self._send(f"/{name}/scan", scan, rm.LASER_SCAN, t)
        o = runner.robot.odom
        odom = rm.odometry_batch(
            np.array([t]), np.array([[o.x, o.y, o.theta]]), f"{name}/odom", f"{name}/base_link"
        )
        self.channels[f"/{name}/odom"].log(odom[0].tobytes(), log_time=rm.to_ns(t))
        follower = runner.follower
        if follower is not None and self._plans.get(name) != id(follower) and runner.plans:
            self._plans[name] = id(follower)
            self._send(f"/{name}/plan", rm.path(runner.plans[-1][1], rm.MAP_FRAME, t), rm.PATH, t)
        if t >= self._next_map.get(name, -math.inf) or runner.done:
            self._next_map[name] = t + MAP_EVERY_S
            self._send(f"/{name}/map", _job_map(runner, t), rm.OCCUPANCY_GRID, t)

    def _finished(self, runner: JobRunner, t: float) -> None:
        """Paste the finished hexagon's map into the mosaic on /map."""
        self.mapped.add(runner.hexagon.id)
        grid = runner.grid
        if self.mosaic is None or not math.isclose(self.mosaic.resolution, grid.resolution):
            self.mosaic = OccupancyGrid.covering(self.world.bounds, grid.resolution)
            self.mosaic_cells = np.full(self.mosaic.shape, -1, np.int8)
        assert self.mosaic_cells is not None
        c0 = round((grid.origin[0] - self.mosaic.origin[0]) / grid.resolution)
        r0 = round((grid.origin[1] - self.mosaic.origin[1]) / grid.resolution)
        ny, nx = grid.shape
        window = self.mosaic_cells[r0 : r0 + ny, c0 : c0 + nx]
        cells = grid.ros_trinary()[: window.shape[0], : window.shape[1]]
        inside = runner.inside[: window.shape[0], : window.shape[1]]
        window[inside] = cells[inside]

    def _resend(self, force: bool = False) -> None:
        """The latched topics: static frames, the hexagons, the mosaic of finished maps."""
        self._last_resend = time.monotonic()
        t = self.world.time_s
        static = [
            rm.transform(t, rm.MAP_FRAME, rm.cell_frame(h.id), *h.centre)
            for h in self.world.hexagons.values()
        ]
        static += [
            rm.transform(t, f"{n}/base_link", f"{n}/laser", 0.0, 0.0) for n in self.world.robots
        ]
        self._send("/tf_static", rm.tf_message(static), rm.TF_MESSAGE, t)
        cells = [(h.id, h.polygon) for h in self.world.hexagons.values()]
        self._send(
            "/hexagons", rm.hexagon_markers(cells, self.mapped, rm.MAP_FRAME, t), rm.MARKER_ARRAY, t
        )
        if self.mosaic is not None and self.mosaic_cells is not None:
            grid = rm.occupancy_grid(
                self.mosaic_cells, self.mosaic.resolution, self.mosaic.origin, rm.MAP_FRAME, t
            )
            self._send("/map", grid, rm.OCCUPANCY_GRID, t)

    def _wait(self, t: float) -> None:
        """Sleep so that simulated time runs at `speed` times the wall clock."""
        if not self.speed or math.isinf(self.speed):
            return
        now = time.monotonic()
        if self._pace is None:
            self._pace = (now, t)
            return
        ahead = (t - self._pace[1]) / self.speed - (now - self._pace[0])
        if ahead > 0:
            time.sleep(ahead)
        elif ahead < -1.0:  # fell behind (a slow tick): do not race to catch up
            self._pace = (now, t)

    def linger(self, seconds: float | None = None) -> None:
        """Keep serving the last state (latched topics re-sent each second) for `seconds`, or
        until interrupted (Ctrl-C) when None."""
        end = None if seconds is None else time.monotonic() + seconds
        try:
            while end is None or time.monotonic() < end:
                self._resend()
                time.sleep(
                    RESEND_EVERY_S
                    if end is None
                    else min(RESEND_EVERY_S, max(0.0, end - time.monotonic()))
                )
        except KeyboardInterrupt:
            pass


def _job_map(runner: JobRunner, t: float) -> Any:
    """A job's map so far in the cell's frame (cells outside the hexagon unknown)."""
    cells = runner.grid.ros_trinary()
    cells[~runner.inside] = -1
    cx, cy = runner.hexagon.centre
    ox, oy = runner.grid.origin
    return rm.occupancy_grid(
        cells, runner.grid.resolution, (ox - cx, oy - cy), rm.cell_frame(runner.hexagon.id), t
    )

"""The live view: a Foxglove WebSocket client connected to `sim.run --live` receives the maps and
scans as ROS 2 messages it can decode from the schemas the server advertised."""

from __future__ import annotations

import json
import struct
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from small_run import sim_run, write_small
from websockets.sync.client import ClientConnection, connect

from sim import rosmsgs as rm
from sim.jobs import map_hexagon
from sim.live import LiveView
from sim.rosbag import message_definition
from sim.scenario import open_scenario
from sim.world import build_world

pytestmark = pytest.mark.timeout(180)


class FoxgloveClient:
    """The client side of the Foxglove WebSocket protocol, as the Foxglove app speaks it: read
    the advertised channels, subscribe by topic, decode message data frames (op 0x01)."""

    def __init__(self, ws: ClientConnection) -> None:
        self.ws = ws
        self.channels: dict[int, dict] = {}
        self.subscriptions: dict[int, dict] = {}

    def collect(self, topics: set[str], until, timeout_s: float) -> dict[str, list]:
        """Subscribe to `topics` as they are advertised; return {topic: [(log ns, message)]} once
        until(received) is true."""
        got: dict[str, list] = {}
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                frame = self.ws.recv(timeout=max(0.01, deadline - time.monotonic()))
            except TimeoutError:
                break
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg["op"] == "advertise":
                    subs = []
                    for ch in msg["channels"]:
                        self.channels[ch["id"]] = ch
                        if ch["topic"] in topics:
                            sub_id = len(self.subscriptions) + 1
                            self.subscriptions[sub_id] = ch
                            subs.append({"id": sub_id, "channelId": ch["id"]})
                    if subs:
                        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                continue
            if frame[0] != 0x01:  # message data; other binary ops (time) are not ours
                continue
            sub_id, log_ns = struct.unpack_from("<IQ", frame, 1)
            ch = self.subscriptions[sub_id]
            msg = rm.deserialize(frame[13:], ch["schemaName"])
            got.setdefault(ch["topic"], []).append((log_ns, msg))
            if until(got):
                return got
        raise AssertionError(f"timed out; received {sorted((k, len(v)) for k, v in got.items())}")


def _connect(url: str) -> ClientConnection:
    # foxglove-sdk 0.30 serves the protocol under the subprotocol name "foxglove.sdk.v1"
    return connect(url, subprotocols=["foxglove.sdk.v1"], open_timeout=20)


def test_sim_run_live_serves_maps_and_scans_to_a_websocket_client(tmp_path: Path) -> None:
    scenario = write_small(tmp_path, "live test")
    cmd = sim_run("--scenario", str(scenario), "--out", str(tmp_path / "out"), "--quiet", "--live")
    cmd += ["--live-port", "0", "--live-wait", "--live-speed", "10", "--live-linger", "60"]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
    try:
        url = None
        for line in proc.stderr:
            if line.startswith("live view: ws://"):
                url = line.split()[2]
                break
        assert url, "no live view address printed"
        wanted = {"/r1/map", "/r1/scan", "/robots", "/tf"}

        def enough(got: dict[str, list]) -> bool:
            maps = got.get("/r1/map", [])
            return len(got.get("/r1/scan", [])) >= 20 and any(
                (m.data == 0).sum() > 100 for _, m in maps
            )

        with _connect(url) as ws:
            client = FoxgloveClient(ws)
            got = client.collect(wanted, enough, timeout_s=120)
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    by_topic = {ch["topic"]: ch for ch in client.channels.values()}
    for topic, msgtype in (("/r1/map", rm.OCCUPANCY_GRID), ("/r1/scan", rm.LASER_SCAN)):
        ch = by_topic[topic]
        assert (ch["encoding"], ch["schemaEncoding"], ch["schemaName"]) == (
            "cdr",
            "ros2msg",
            msgtype,
        )
        assert ch["schema"] == message_definition(msgtype)[0]  # what the app decodes with
    maps = [m for _, m in got["/r1/map"]]
    last = maps[-1]
    assert last.header.frame_id == "cell_a" and last.info.resolution == pytest.approx(0.05)
    assert last.data.size == last.info.width * last.info.height
    assert set(np.unique(last.data)) <= {-1, 0, 100} and (last.data == 0).sum() > 100
    scans = got["/r1/scan"]
    assert all(m.header.frame_id == "r1/laser" and len(m.ranges) == 360 for _, m in scans)
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in scans]
    assert stamps == [t for t, _ in scans]  # log time = header stamp = simulated time
    assert stamps == sorted(stamps) and stamps[-1] - stamps[0] >= 1.9e9  # 10 Hz, sim time
    (_, robots), *_ = got["/robots"]
    assert robots.header.frame_id == "map" and len(robots.poses) == 1
    frames = {(t.header.frame_id, t.child_frame_id) for _, m in got["/tf"] for t in m.transforms}
    assert frames == {("map", "r1/odom"), ("r1/odom", "r1/base_link")}


def test_finished_hexagons_make_one_map_in_the_map_frame() -> None:
    world = build_world(open_scenario(mode="frontier"))
    view = LiveView(world, port=0, speed=0)
    got: dict[str, list] = {}
    error: list[BaseException] = []

    def listen() -> None:
        try:

            def mapped(g: dict[str, list]) -> bool:
                return any((m.data != -1).any() for _, m in g.get("/map", [])) and any(
                    m.markers[0].color.g > 0.5 for _, m in g.get("/hexagons", [])
                )

            with _connect(view.url) as ws:
                got.update(
                    FoxgloveClient(ws).collect({"/map", "/hexagons", "/tf_static"}, mapped, 60)
                )
        except BaseException as exc:  # reported by the test thread
            error.append(exc)

    thread = threading.Thread(target=listen)
    thread.start()
    try:
        assert view.wait_for_client(30)
        result = map_hexagon(world, "r1", "h0", on_tick=view)
        deadline = time.monotonic() + 60
        while thread.is_alive() and time.monotonic() < deadline:
            view.linger(0.5)
        thread.join(5)
    finally:
        view.close()
    assert not error, error
    _, mosaic = [m for m in got["/map"] if (m[1].data != -1).any()][-1]
    assert mosaic.header.frame_id == "map"
    info = mosaic.info
    cells = mosaic.data.reshape(info.height, info.width)
    grid = result.grid
    c0 = round((grid.origin[0] - info.origin.position.x) / info.resolution)
    r0 = round((grid.origin[1] - info.origin.position.y) / info.resolution)
    ny, nx = grid.shape
    window = cells[r0 : r0 + ny, c0 : c0 + nx]
    np.testing.assert_array_equal(window[result.inside], result.map_trinary()[result.inside])
    outside = np.ones(cells.shape, bool)
    outside[r0 : r0 + ny, c0 : c0 + nx] = ~result.inside
    assert (cells[outside] == -1).all()  # nothing but the mapped hexagon
    frames = {
        (t.header.frame_id, t.child_frame_id) for _, m in got["/tf_static"] for t in m.transforms
    }
    assert ("map", "cell_h0") in frames and ("r1/base_link", "r1/laser") in frames


def test_a_port_in_use_is_one_error_line(tmp_path: Path) -> None:
    import socket

    scenario = write_small(tmp_path, "live test")
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        command = sim_run("--scenario", str(scenario), "--out", str(tmp_path / "o"), "--live")
        done = subprocess.run(
            [*command, "--live-port", str(port)], capture_output=True, text=True, timeout=120
        )
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert lines[-1].startswith(f"error: cannot serve the live view on 127.0.0.1:{port}")
    assert "Traceback" not in done.stderr

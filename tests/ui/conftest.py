"""One live market for the dashboard's tests: the `market-ui --sandbox` market, served in-process.

The sandbox (ui.sandbox) runs a chain (a private devnet unless ALGOD_SERVER is set), the market,
two robots as their own processes, and so-2's listed map; the dashboard for so-1 is served on a
free port of 127.0.0.1 by a thread of the test process. Set up once for the whole folder, because
a market with robots takes ~20 s to get ready; so the folder's tests run on one pytest-xdist
worker (the `xdist_group` below, with `--dist loadgroup`), and each of them stands alone: none
relies on what another did in this market before it, in any order.
"""

from __future__ import annotations

import json
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from deadlines import seconds
from playwright.sync_api import expect

from market.client import Market
from ui.__main__ import build_dashboard
from ui.dashboard import Dashboard
from ui.sandbox import Sandbox, sandbox
from ui.server import DashboardServer, make_server

# Playwright's `expect` waits 5 s by default: give it the clock of every other UI deadline.
expect.set_options(timeout=seconds(30) * 1000)

ORDER_DEFAULTS = {"commit_rounds": 10, "reveal_rounds": 6, "accept_rounds": 1200}


@dataclass
class Live:
    box: Sandbox
    dashboard: Dashboard
    server: DashboardServer
    market: Market
    responses: list[str]  # every API response body seen by `call`, for the key-leak test

    @property
    def url(self) -> str:
        return self.server.url

    def call(
        self,
        method: str,
        path: str,
        body: Any = None,
        headers: dict[str, str] | None = None,
        raw: bytes | None = None,
    ) -> tuple[int, Any]:
        """One HTTP request to the dashboard; (status, parsed JSON or bytes)."""
        data = raw if raw is not None else (None if body is None else json.dumps(body).encode())
        req = urllib.request.Request(self.url.rstrip("/") + path, data=data, method=method)
        if data is not None and not (headers and "Content-Type" in headers):
            req.add_header("Content-Type", "application/json")
        for k, v in (headers or {}).items():
            req.add_header(k, v)
        try:
            with urllib.request.urlopen(req, timeout=60) as resp:
                status, payload, ctype = resp.status, resp.read(), resp.headers["Content-Type"]
        except urllib.error.HTTPError as err:
            status, payload, ctype = err.code, err.read(), err.headers["Content-Type"]
        if ctype == "application/json":
            text = payload.decode()
            self.responses.append(text)
            return status, json.loads(text)
        return status, payload

    def wait_for(self, what: str, predicate, timeout_s: float = 90.0, poll_s: float = 0.3) -> Any:
        """Poll `predicate`; `timeout_s` is for a quiet machine (times TEST_TIME_FACTOR)."""
        limit = seconds(timeout_s)
        deadline = time.monotonic() + limit
        while time.monotonic() < deadline:
            value = predicate()
            if value:
                return value
            time.sleep(poll_s)
        raise AssertionError(f"timed out after {limit:.0f} s waiting for {what}")

    def last_round(self) -> int:
        return int(self.box.algorand.client.algod.status()["last-round"])

    def wait_rounds(self, rounds: int) -> int:
        """Let `rounds` blocks pass (the sandbox's block clock makes them): for "nothing may
        happen meanwhile", counted in the rounds the market's windows count, not in seconds."""
        target = self.last_round() + rounds
        self.wait_for(f"{rounds} more rounds", lambda: self.last_round() >= target, 60, 0.1)
        return self.last_round()


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The sandbox's tests share one worker, and come first in the run (a stable sort: their
    order among themselves stays pytest-randomly's). Their worker runs them one after the
    other, so the sandbox market (its devnet, block clock and robots) is up only while they
    run, not through the rest of the suite."""
    here = Path(__file__).parent
    ours = [
        here in item.path.parents and "live" in getattr(item, "fixturenames", ()) for item in items
    ]
    for item, on_sandbox in zip(items, ours, strict=True):
        if on_sandbox:
            item.add_marker(pytest.mark.xdist_group("ui-sandbox-market"))
    order = {id(item): not on_sandbox for item, on_sandbox in zip(items, ours, strict=True)}
    items.sort(key=lambda item: order[id(item)])


@pytest.fixture(scope="package")
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Live]:
    root: Path = tmp_path_factory.mktemp("ui") / "sandbox"
    name = f"UiTestMarket{time.time_ns()}"  # a market of its own on a long-lived network
    with sandbox(
        root, say=lambda s: None, block_s=0.2, order_defaults=ORDER_DEFAULTS, market_name=name
    ) as box:
        dashboard = build_dashboard(box.orderer_config, box.robots_dir, None, box.algorand)
        server = make_server(dashboard, "127.0.0.1", 0)
        dashboard.start()
        thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.1})
        thread.start()
        deadline = time.monotonic() + seconds(30)
        while not dashboard.caught_up() and time.monotonic() < deadline:
            time.sleep(0.1)  # the market's history so far, read from the blocks
        try:
            yield Live(box, dashboard, server, Market(box.algorand, box.app_id), [])
        finally:
            server.shutdown()
            thread.join(timeout=10)
            server.server_close()
            dashboard.stop()

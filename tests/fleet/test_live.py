"""The live-market harness without a chain: what the demo, the sandbox and the full-stack
experiment rely on from `fleet.live` and `fleet.folder` beyond a running devnet (those runs
are tested where they are used: tests/ui, tests/experiments, `make demo`)."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from deadlines import seconds

from deploy.market import MarketConfig
from fleet.folder import demo_cells
from fleet.live import SessionError, ensure_alive
from fleet.processes import AgentProcess, running_processes
from market.client import goldberg_grid

ROOT = Path(__file__).resolve().parents[2]


def test_the_demo_site_holds_the_seven_hexagons_in_two_rings() -> None:
    grid = goldberg_grid(MarketConfig().grid)
    seven, site = demo_cells(grid)
    assert len(seven) == len(set(seven)) == 7
    assert {int(c) for c in grid.neighbors(seven[0]).ravel()} == set(
        seven[1:]
    )  # the paper's flower
    assert len(site) == len(set(site)) == 19 and set(seven) <= set(site)
    assert seven[0] == int(grid.latlon_to_cell(10.0, 20.0))  # around the demo's site


def test_a_robot_that_exited_is_named_with_its_last_log_line(tmp_path: Path) -> None:
    script = "print('starting'); print('error: the site file names no robot r1'); exit(2)"
    proc = AgentProcess(
        name="r1",
        command=[sys.executable, "-c", script],
        log_path=tmp_path / "logs" / "r1.log",
        env={"PATH": "/usr/bin:/bin"},
    ).start()
    proc.proc.wait(timeout=seconds(20))
    proc.stop()  # the log is complete once its reader is done
    with pytest.raises(SessionError) as caught:
        ensure_alive([proc])
    assert str(caught.value) == (
        f"robot r1 exited (code 2): error: the site file names no robot r1 (log: {proc.log_path})"
    )
    assert proc not in running_processes()


def test_a_running_robot_passes() -> None:
    proc = AgentProcess(
        name="r2",
        command=[sys.executable, "-c", "import time; time.sleep(60)"],
        log_path=Path("/dev/null"),
        env={"PATH": "/usr/bin:/bin"},
    ).start()
    try:
        ensure_alive([proc])
    finally:
        assert proc.stop() == -signal.SIGTERM


KEEP_RUNNING = textwrap.dedent(
    """
    import signal, sys
    from fleet.live import MarketSession
    from fleet.processes import BlockClock

    ticks = []

    class Session(MarketSession):
        def clock(self, interval_s):
            return BlockClock(lambda: ticks.append(1), interval_s=interval_s)

    before = signal.getsignal(signal.SIGTERM)
    print("serving", flush=True)
    Session().serve_until_stopped(0.05)
    restored = signal.getsignal(signal.SIGTERM) is before
    print(f"stopped after {len(ticks)} blocks; handler restored: {restored}", flush=True)
    """
)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_keep_running_makes_blocks_until_sigterm_or_ctrl_c(sig: int) -> None:
    """`make demo DEMO_ARGS=--keep-running` ends on either signal through the program's own
    clean-up (which stops the robots and the devnet), not by being killed mid-way."""
    proc = subprocess.Popen(
        [sys.executable, "-c", KEEP_RUNNING],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # as a shell starts a program in the background: ignoring SIGINT
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
    )
    try:
        assert proc.stdout.readline().strip() == "serving"
        time.sleep(0.5)
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=seconds(20))
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    assert out.startswith("stopped after ") and out.strip().endswith("handler restored: True")
    assert int(out.split()[2]) >= 2  # blocks were made while it served

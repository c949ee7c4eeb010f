"""Trials on a Dask cluster (`--executor dask`): a local cluster of two worker processes, as
`dask worker` would start them on other machines, gives exactly the records of the local
executor; a cluster that cannot be used is refused in one line."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from deadlines import seconds
from distributed import Client, LocalCluster, get_task_stream

from experiments import paper, sweep
from experiments.analysis import read_rows
from experiments.cli import run_cli
from experiments.executors import (
    DaskCluster,
    ExecutorError,
    LocalProcesses,
    _checked,
    check_workers,
    code_fingerprint,
)
from experiments.protocol import _decide_task

ROOT = Path(__file__).resolve().parents[2]
# One cluster for the module, on one xdist worker.
pytestmark = pytest.mark.xdist_group("dask_cluster")
# A seeded run small enough for a test: two draws, three methods, on open ground.
QUICK = ["--k", "1,2", "--draws", "1", "--methods", "random,auction_sequential,optimal"]
WALL_CLOCK = {"decide_wall_s", "sim_wall_s"}  # the only columns that differ between runs


@pytest.fixture(scope="module")
def cluster():
    """The scheduler's address and a client of it (two worker processes, one thread each)."""
    with (
        LocalCluster(
            n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None
        ) as local,
        Client(local, set_as_default=False) as client,
    ):
        client.wait_for_workers(2, timeout=seconds(60))
        yield local.scheduler_address, client


@pytest.fixture(scope="module")
def open_scenario(tmp_path_factory) -> Path:
    """The paper's scenario on open ground (a simulated hexagon in a fraction of a second)."""
    path = tmp_path_factory.mktemp("scenario") / "open_paper.toml"
    text = (ROOT / "sim/scenarios/paper.toml").read_text()
    path.write_text(text + '\n[terrain]\npreset = "open"\n')
    return path


def test_a_two_worker_cluster_gives_the_local_executors_records(tmp_path, cluster, open_scenario):
    address, client = cluster
    args = [*QUICK, "--scenario", str(open_scenario), "--quiet"]
    assert _run(paper.main, [*args, "--out", str(tmp_path / "local"), "--workers", "1"]) == 0
    with get_task_stream(client) as stream:
        code = _run(
            paper.main,
            [*args, "--out", str(tmp_path / "dask"), "--executor", "dask", "--scheduler", address],
        )
    assert code == 0
    local, remote = read_rows(tmp_path / "local/runs.csv"), read_rows(tmp_path / "dask/runs.csv")
    assert len(remote) == len(local) == 6
    for a, b in zip(local, remote, strict=True):
        assert set(a) == set(b)
        for column in set(a) - WALL_CLOCK:
            assert _same(a[column], b[column]), (a["method"], a["k"], column)
    allocations = "allocations.jsonl"
    assert (tmp_path / "local" / allocations).read_text() == (
        tmp_path / "dask" / allocations
    ).read_text()
    # the work was done by the cluster's two workers: every decision and every simulation run
    setup = json.loads((tmp_path / "dask/summary.json").read_text())["setup"]
    assert address in setup["executor"]
    tasks = [t["key"].rsplit("-", 2)[0] for t in stream.data]
    assert sorted(tasks) == ["_decide_task"] * 2 + ["_drive_task"] * setup["sim_runs"]
    assert {t["worker"] for t in stream.data} == set(client.scheduler_info()["workers"])


def test_an_address_where_no_scheduler_answers_is_one_error_line(tmp_path, capsys):
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    argv = ["--quick", "--out", str(tmp_path / "out"), "--executor", "dask"]
    argv += ["--scheduler", f"tcp://127.0.0.1:{port}"]
    done = subprocess.run(
        [sys.executable, "-m", "experiments.paper", *argv],
        cwd=ROOT, capture_output=True, text=True, timeout=seconds(60),
    )  # fmt: skip
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        f"error: no Dask scheduler answers at tcp://127.0.0.1:{port} (Connection refused): "
        "start one with `dask scheduler`, or leave out --scheduler for a local cluster"
    ], done.stderr
    assert not (tmp_path / "out").exists()
    # at once, not after the client's connect timeout (the same call, without the start of
    # a new Python process)
    t0 = time.perf_counter()
    assert _run(paper.main, argv) == 2
    assert time.perf_counter() - t0 < seconds(2)
    assert capsys.readouterr().err == done.stderr


def test_a_workers_address_is_not_a_scheduler(tmp_path, capsys, cluster):
    _, client = cluster
    worker = sorted(client.scheduler_info()["workers"])[0]
    argv = ["--quick", "--out", str(tmp_path / "out"), "--executor", "dask", "--scheduler", worker]
    assert _run(paper.main, argv) == 2
    assert capsys.readouterr().err == f"error: {worker} is a Dask Worker, not a scheduler\n"


@pytest.mark.parametrize(
    "main, argv, message",
    [
        (paper.main, ["--executor", "ray"], "invalid choice: 'ray'"),
        (paper.main, ["--scheduler", "tcp://127.0.0.1:8786"], "--scheduler needs --executor dask"),
        (
            paper.main,
            ["--executor", "dask", "--scheduler", "localhost"],
            "bad --scheduler 'localhost': missing port number",
        ),
        (
            paper.main,
            ["--executor", "dask", "--methods", "random,auction_fullstack"],
            "auction_fullstack runs the market on one devnet from this process: it cannot run "
            "with --executor dask (use --executor local --workers 1)",
        ),
        (
            sweep.main,
            ["--executor", "dask", "--methods", "auction_fullstack_hold"],
            "auction_fullstack_hold runs the market on one devnet",
        ),
    ],
)
def test_bad_executor_options_are_one_error_line(tmp_path, capsys, main, argv, message):
    code = _run(main, [*argv, "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("error: ") and message in err, err
    assert not (tmp_path / "out").exists()


def test_workers_with_other_code_are_refused(cluster):
    address, client = cluster
    here = code_fingerprint()
    check_workers(client, here, address)  # the same checkout: accepted
    other = {**here, "project source": "0" * 16}
    with pytest.raises(ExecutorError) as refused:
        check_workers(client, other, address)
    worker = sorted(client.scheduler_info()["workers"])[0]
    assert str(refused.value) == (
        f"the Dask worker {worker} runs other code than this client (project source "
        f"{here['project source']} there, {'0' * 16} here): install the same checkout on every "
        "worker"
    )
    # and a worker that joins later: every task checks before it runs
    with pytest.raises(ExecutorError, match="a Dask worker runs other code than this client"):
        client.submit(_checked, other, abs, -1, pure=False).result(timeout=seconds(30))
    assert client.submit(_checked, here, abs, -1, pure=False).result(timeout=seconds(30)) == 1


def test_a_failing_job_names_its_trial(cluster, paper_scenario, problem_of):
    address, client = cluster
    problem, _ = problem_of(paper_scenario, ("h0",))
    jobs = [(problem, ("random",), 8), (problem, ("random", "no_such_method"), 8)]
    done: list[int] = []
    for executor in (LocalProcesses(1), DaskCluster(client, code_fingerprint(), address)):
        done.clear()
        with pytest.raises(ValueError, match="unknown method 'no_such_method'") as failed:
            executor.map(
                _decide_task, jobs, lambda i, _: done.append(i), lambda i: f"paper k=1 draw {i}"
            )
        assert failed.value.__notes__ == ["in paper k=1 draw 1"], executor
        assert 1 not in done
    # the failed map left nothing on the cluster (its failed task cancelled with the rest)
    deadline = time.monotonic() + seconds(10)
    while client.run_on_scheduler(_tasks_held, "_decide_task-") and time.monotonic() < deadline:
        time.sleep(0.1)
    assert client.run_on_scheduler(_tasks_held, "_decide_task-") == 0


def test_an_interrupted_map_cancels_the_jobs_left(cluster):
    """Ctrl-C while waiting: the tasks not finished are cancelled, none is left on the
    cluster (the futures are still referenced by the traceback: only the cancel frees them)."""
    address, client = cluster

    def interrupt(i: int, _: object) -> None:
        raise KeyboardInterrupt

    executor = DaskCluster(client, code_fingerprint(), address)
    with pytest.raises(KeyboardInterrupt) as stopped:
        executor.map(time.sleep, [(0.5,)] * 8, interrupt, str)
    deadline = time.monotonic() + seconds(10)
    while client.run_on_scheduler(_tasks_held, "sleep-") and time.monotonic() < deadline:
        time.sleep(0.1)
    assert client.run_on_scheduler(_tasks_held, "sleep-") == 0
    assert stopped.type is KeyboardInterrupt


def _tasks_held(prefix: str, dask_scheduler) -> int:
    """How many tasks of one kind (their keys start with the function's name) the scheduler
    still holds."""
    return sum(1 for key in dask_scheduler.tasks if str(key).startswith(prefix))


def _same(a: object, b: object) -> bool:
    """Equal, NaN included (a ratio to an optimum that was not computed)."""
    return a == b or (a != a and b != b)


def _run(main, argv) -> int:
    try:
        return run_cli(main, argv)
    except SystemExit as exc:  # argparse errors exit from inside parse_args
        return int(exc.code)

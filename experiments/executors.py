"""Where the trials run: worker processes on this machine (the default) or a Dask cluster.

Both executors have one method, `map(fn, jobs, on_done, label)`: fn(*job) for every job, the
results in job order, `on_done(index, result)` as each job finishes (the progress lines), a
failing job's exception raised again with a note naming its trial (`label(index)`), and the jobs
not yet finished cancelled when the map ends early (a failure, Ctrl-C). `fn` must be a
module-level function and the jobs' arguments picklable: a process or a Dask worker imports
`fn` by name and gets its arguments pickled.

A Dask cluster's workers import this project from their own installation, so they must run the
same code as the client, or the records would not be the ones this checkout gives: on connect
the client compares every worker's `code_fingerprint()` with its own, and every task checks it
again on its worker (a worker may join the cluster later).
"""

from __future__ import annotations

import asyncio
import hashlib
import importlib.metadata
import logging
import platform
import signal
import socket
import uuid
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from contextlib import contextmanager
from dataclasses import dataclass
from functools import cache
from multiprocessing import get_all_start_methods, get_context
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:  # distributed is imported only when a Dask executor is asked for
    from distributed import Client

EXECUTORS = ("local", "dask")
CONNECT_TIMEOUT_S = 5.0  # a scheduler address that does not answer fails after this
WORKERS_TIMEOUT_S = 15.0  # a scheduler without workers fails after this
# Everything a trial can import from the project, and the libraries its figures depend on.
PROJECT_PACKAGES = (
    "agents",
    "contracts",
    "deploy",
    "devnet",
    "experiments",
    "fleet",
    "market",
    "sim",
    "ui",
)
LIBRARIES = ("numpy", "scipy", "pymunk", "dask", "distributed")

Job = tuple[Any, ...]


class ExecutorError(Exception):
    """The cluster cannot be used (no scheduler there, no workers, other code on them): a
    setup mistake, reported in one line."""


@dataclass(frozen=True)
class ExecutorChoice:
    """What the command line asked for: `local` processes, or `dask` with a scheduler address
    (None: a local Dask cluster of `workers` processes)."""

    kind: str = "local"
    workers: int = 1
    scheduler: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in EXECUTORS:
            raise ValueError(f"unknown executor {self.kind!r} (known: {', '.join(EXECUTORS)})")
        if self.scheduler is not None and self.kind != "dask":
            raise ValueError("--scheduler needs --executor dask")


class Executor(Protocol):
    def describe(self) -> str: ...

    def map(
        self,
        fn: Callable[..., Any],
        jobs: Sequence[Job],
        on_done: Callable[[int, Any], None],
        label: Callable[[int], str],
    ) -> list[Any]: ...


def _name_trial(exc: BaseException, what: str) -> None:
    """A note on a job's exception naming the trial it came from (shown under a traceback, and
    by `experiments.cli.run_cli` in its one error line)."""
    exc.add_note(f"in {what}")


# -- local processes ------------------------------------------------------------------------


@dataclass(frozen=True)
class LocalProcesses:
    """fn(*job) in `workers` forked processes of this machine (inline when workers == 1)."""

    workers: int = 1

    def describe(self) -> str:
        return f"{self.workers} workers" if self.workers > 1 else "1 worker (inline)"

    def map(
        self,
        fn: Callable[..., Any],
        jobs: Sequence[Job],
        on_done: Callable[[int, Any], None],
        label: Callable[[int], str],
    ) -> list[Any]:
        results: list[Any] = [None] * len(jobs)
        if self.workers <= 1:
            for i, job in enumerate(jobs):
                try:
                    results[i] = fn(*job)
                except Exception as exc:
                    _name_trial(exc, label(i))
                    raise
                on_done(i, results[i])
            return results
        # fork: workers inherit the imported modules (no re-import, no __main__ guard needed)
        method = "fork" if "fork" in get_all_start_methods() else "spawn"
        with ProcessPoolExecutor(self.workers, mp_context=get_context(method)) as pool:
            pending: dict[Future, int] = {pool.submit(fn, *job): i for i, job in enumerate(jobs)}
            try:
                while pending:
                    finished, _ = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in finished:
                        i = pending.pop(fut)
                        try:
                            results[i] = fut.result()
                        except Exception as exc:
                            _name_trial(exc, label(i))
                            raise
                        on_done(i, results[i])
            except BaseException:
                for fut in pending:
                    fut.cancel()
                raise
        return results


# -- a Dask cluster -------------------------------------------------------------------------


@cache
def code_fingerprint() -> dict[str, str]:
    """What this process runs: a digest of the project's source files (every .py and .toml of
    its packages, by path and content), the Python version and the versions of the libraries
    the figures depend on. Two processes with equal fingerprints compute equal records."""
    root = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256()
    for package in PROJECT_PACKAGES:
        for path in sorted((root / package).rglob("*")):
            if path.suffix in (".py", ".toml") and "__pycache__" not in path.parts:
                digest.update(path.relative_to(root).as_posix().encode() + b"\0")
                digest.update(path.read_bytes() + b"\0")
    out = {"project source": digest.hexdigest()[:16], "Python": platform.python_version()}
    for name in LIBRARIES:
        out[name] = importlib.metadata.version(name)
    return out


def code_difference(here: dict[str, str], there: dict[str, str]) -> str | None:
    """The first part of two fingerprints that differs, as 'WHAT X there, Y here', or None."""
    for what in sorted(set(here) | set(there)):
        if here.get(what) != there.get(what):
            return f"{what} {there.get(what, 'missing')} there, {here.get(what, 'missing')} here"
    return None


def _checked(expected: dict[str, str], fn: Callable[..., Any], *job: Any) -> Any:
    """fn(*job) on a Dask worker, after checking that the worker runs the client's code."""
    diff = code_difference(expected, code_fingerprint())
    if diff:
        raise ExecutorError(f"a Dask worker runs other code than this client ({diff})")
    return fn(*job)


@dataclass
class DaskCluster:
    """fn(*job) as Dask tasks on the cluster the client is connected to."""

    client: Client
    fingerprint: dict[str, str]
    where: str

    def describe(self) -> str:
        workers = self.client.scheduler_info(n_workers=-1)["workers"].values()
        threads = sum(w["nthreads"] for w in workers)
        return f"the Dask cluster at {self.where} ({len(workers)} workers, {threads} threads)"

    def map(
        self,
        fn: Callable[..., Any],
        jobs: Sequence[Job],
        on_done: Callable[[int, Any], None],
        label: Callable[[int], str],
    ) -> list[Any]:
        from distributed import as_completed

        batch = uuid.uuid4().hex[:8]
        futures = [
            # the earlier job first, as the local pool takes them (the drives are longest first)
            self.client.submit(
                _checked,
                self.fingerprint,
                fn,
                *job,
                key=f"{fn.__name__}-{batch}-{i}",
                pure=False,
                priority=len(jobs) - i,
            )
            for i, job in enumerate(jobs)
        ]
        waiting = {fut.key: i for i, fut in enumerate(futures)}  # not yet taken
        results: list[Any] = [None] * len(jobs)
        try:
            for fut in as_completed(futures, loop=self.client.loop):
                i = waiting[fut.key]
                try:
                    results[i] = fut.result()
                except Exception as exc:
                    _name_trial(exc, label(i))
                    raise
                del waiting[fut.key]
                fut.release()
                on_done(i, results[i])
        except BaseException:
            # queued, running, failed and finished-but-not-taken tasks: the cluster drops them
            self.client.cancel([fut for fut in futures if fut.key in waiting])
            raise
        return results


def check_workers(client: Client, here: dict[str, str], where: str) -> None:
    """Refuse a cluster without workers, or one whose workers run other code."""
    try:
        client.wait_for_workers(1, timeout=WORKERS_TIMEOUT_S)
    except TimeoutError:
        raise ExecutorError(
            f"the Dask scheduler at {where} has no workers (waited {WORKERS_TIMEOUT_S:.0f} s): "
            f"start some with `dask worker {where} --nthreads 1`"
        ) from None
    try:
        there = client.run(code_fingerprint)
    except Exception as exc:
        raise ExecutorError(
            f"the Dask workers at {where} cannot run this project's code ({type(exc).__name__}: "
            f"{exc}): install the same checkout there with `make install`"
        ) from None
    for worker, fingerprint in sorted(there.items()):
        diff = code_difference(here, fingerprint)
        if diff:
            raise ExecutorError(
                f"the Dask worker {worker} runs other code than this client ({diff}): "
                "install the same checkout on every worker"
            )


def dask_setup(worker: Any) -> None:
    """Run by each worker of a local cluster as it starts (a Dask preload): Ctrl-C in the
    terminal reaches every process of the group, and the client answers it by closing the
    cluster; a worker that also stopped on it would print a traceback of its own."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


START_ONE = "start one with `dask scheduler`, or leave out --scheduler for a local cluster"


def _probe(address: str) -> None:
    """Refuse an address where no scheduler answers, in CONNECT_TIMEOUT_S at most: at once
    where nothing listens (no scheduler started, a wrong host or port), and where something
    else listens, when the scheduler's handshake does not come (the client would wait for
    ever) or another Dask server answers."""
    from distributed.comm.addressing import parse_address, parse_host_port

    scheme, location = parse_address(address)
    if scheme in ("tcp", "tls"):
        try:
            socket.create_connection(parse_host_port(location), CONNECT_TIMEOUT_S).close()
        except OSError as exc:
            raise ExecutorError(
                f"no Dask scheduler answers at {address} ({exc.strerror or exc}): {START_ONE}"
            ) from None
    try:
        kind = asyncio.run(asyncio.wait_for(_server_type(address), CONNECT_TIMEOUT_S))
    except (OSError, TimeoutError):
        raise ExecutorError(
            f"no Dask scheduler answered at {address} within {CONNECT_TIMEOUT_S:.0f} s "
            f"({START_ONE})"
        ) from None
    if kind != "Scheduler":
        raise ExecutorError(f"{address} is a Dask {kind}, not a scheduler")


async def _server_type(address: str) -> str:
    """What the Dask server at the address says it is ("Scheduler", "Worker", "Nanny")."""
    from distributed.core import rpc
    from distributed.security import Security

    args = Security().get_connection_args("client")
    async with rpc(address, timeout=CONNECT_TIMEOUT_S, connection_args=args) as server:
        return (await server.identity())["type"]


@contextmanager
def _dask_client(choice: ExecutorChoice) -> Iterator[tuple[Client, str]]:
    """A client of the scheduler named, or of a local cluster of `choice.workers` processes
    (one thread each: the simulation is pure Python) that stops with it."""
    from distributed import Client, LocalCluster

    if choice.scheduler is None:
        with (
            LocalCluster(
                n_workers=choice.workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.ERROR,  # not a warning per task cancelled on a failure
                preload=[__name__],  # dask_setup: the workers leave Ctrl-C to the client
            ) as cluster,
            Client(cluster, set_as_default=False) as client,
        ):
            yield client, cluster.scheduler_address
        return
    try:
        _probe(choice.scheduler)
    except ValueError as exc:  # a malformed address
        raise ExecutorError(f"bad --scheduler {choice.scheduler!r}: {exc}") from None
    try:
        client = Client(choice.scheduler, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
    except OSError:  # it answered the probe, then went away
        raise ExecutorError(f"the Dask scheduler at {choice.scheduler} went away") from None
    with client:
        yield client, choice.scheduler


@contextmanager
def open_executor(choice: ExecutorChoice) -> Iterator[Executor]:
    """The executor the choice names, ready to map; a Dask client (and a local cluster it
    started) is closed on the way out."""
    if choice.kind == "local":
        yield LocalProcesses(choice.workers)
        return
    with _dask_client(choice) as (client, where):
        here = code_fingerprint()
        check_workers(client, here, where)
        yield DaskCluster(client, here, where)

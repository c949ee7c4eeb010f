"""Shared pytest configuration."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from deadlines import time_factor
from hypothesis import settings

from fleet.chain import ChainSession, chain_session

# Hypothesis' per-example deadline is wall-clock time: on a shared 2-core machine running two
# pytest workers and other people's devnets, a 200 ms example takes 250 ms now and then, and the
# test fails as "flaky" for a reason that has nothing to do with the code. The number of
# examples, not their speed, is what these property tests are about.
settings.register_profile("shared-machine", deadline=None)
settings.load_profile("shared-machine")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    # pytest-timeout's limits are deadlines like any other: scaled by TEST_TIME_FACTOR.
    factor = time_factor()
    if factor == 1:
        return
    for item in items:
        marker = item.get_closest_marker("timeout")
        if marker is not None and marker.args:
            item.add_marker(pytest.mark.timeout(marker.args[0] * factor), append=False)


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    # pytest exits 5 when nothing was collected; make that impossible to miss.
    if exitstatus == pytest.ExitCode.NO_TESTS_COLLECTED:
        session.config.get_terminal_writer().line(
            "error: no tests were collected: an empty run is a failure, not a pass", red=True
        )


@pytest.fixture(scope="session")
def chain() -> Iterator[ChainSession]:
    """The chain on-chain tests run against (mark them ``@pytest.mark.devnet``).

    With ``ALGOD_SERVER`` set (e.g. ``make test-localnet``) it is that network; otherwise a
    private embedded devnet on free ports, one per pytest-xdist worker, removed at the end.
    ``chain.algorand``, ``chain.dispenser``, ``chain.is_devnet``, ``chain.new_account(algos)``,
    ``chain.advance_rounds(n)``, ``chain.last_round()``."""
    with chain_session() as session:
        yield session


@pytest.fixture(autouse=True)
def _processes_end_with_their_test() -> Iterator[None]:
    """Every robot, orderer or devnet process a test starts is stopped when that test ends,
    passed or failed (a failing assertion skips the test's own clean-up). Processes of wider
    fixtures (a package's sandbox market) were started before and are theirs to stop."""
    from fleet.processes import running_processes

    before = {id(p) for p in running_processes()}
    yield
    for process in running_processes():
        if id(process) not in before:
            process.stop()

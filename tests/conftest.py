"""Shared pytest configuration."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from deploy.devnet.session import ChainSession, chain_session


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

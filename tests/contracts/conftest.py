"""Fixtures for the MappingMarket tests: the offline emulator harness."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from algopy_testing import algopy_testing_context
from offline_market import OfflineMarket


@pytest.fixture
def market() -> Iterator[OfflineMarket]:
    with algopy_testing_context() as ctx:
        yield OfflineMarket(ctx)

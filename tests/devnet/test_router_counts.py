"""The devnet's router counts the requests each route answered (what a load benchmark reads as
requests per agent per round), and nothing it refused as unknown."""

from __future__ import annotations

import pytest

from devnet.web import ApiError, Router
from fleet.chain import chain_session


def test_each_answered_request_counts_once_under_its_route() -> None:
    r = Router()
    r.add("GET", "/v2/status", lambda _: {})
    r.add("GET", "/v2/blocks/{round}", lambda _: {})
    for path in ("/v2/status", "/v2/blocks/5", "/v2/blocks/6", "/v2/blocks/7/"):
        r.find("GET", path)
    with pytest.raises(ApiError):
        r.find("GET", "/v2/nothing")
    with pytest.raises(ApiError):
        r.find("POST", "/v2/status")  # a known path, a wrong method: refused, not counted
    assert r.counts() == {"GET /v2/status": 1, "GET /v2/blocks/{round}": 3}


@pytest.mark.devnet
def test_the_stats_time_the_evaluators_blocks() -> None:
    """`evaluator_s` adds up the wall time of every run of the binary on the ledger, so that a
    load run can print what a block costs as the ledger grows (on a devnet of its own: the
    statistics are the embedded devnet's, whatever network the suite runs against)."""
    with chain_session(env={}) as chain:
        algod = chain.algorand.client.algod
        before = algod.algod_request("GET", "/devnet/stats")
        chain.advance_rounds(3)
        after = algod.algod_request("GET", "/devnet/stats")
    assert after["evaluator_runs"] - before["evaluator_runs"] >= 3
    spent = after["evaluator_s"] - before["evaluator_s"]
    assert 0 < spent < 60  # three small blocks: each a run of the binary, none free

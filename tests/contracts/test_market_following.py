"""Following the market at a cost that does not grow with its history.

AlgoKit's block follower (algokit-subscriber) reads the market's ARC-28 events from the devnet's
blocks and finds exactly what the project's own `market.events.EventFollower` finds (the same
events, rounds, order and arguments); a follower at the tip costs one long poll and one block
read per round; a job's bids are one paged read of its own boxes, not a list of the app's."""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest
from algokit_subscriber import AlgorandSubscriber
from chain_market import NAMES, Books, moon_cell, new_market, run_auction, settle_losers

from market import client as mk
from market.events import EventFollower

pytestmark = pytest.mark.devnet


def market_events_group() -> dict[str, Any]:
    """The market's events, from its ARC-56 spec, as an ARC-28 event group."""
    events = [
        {"name": e.name, "args": [{"type": a.type, "name": a.name} for a in e.args]}
        for e in mk.APP_SPEC.events or []
    ]
    return {"group_name": "market", "events": events, "continue_on_error": False}


def plain(value: Any) -> Any:
    """ABI values as both decoders agree on them: structs and sequences as lists, byte strings
    as ints."""
    if dataclasses.is_dataclass(value):
        return [plain(getattr(value, f.name)) for f in dataclasses.fields(value)]
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    return value


def subscribed_events(
    chain, app_id: int, *, after_round: int, last_round: int
) -> list[tuple[int, str, Any]]:
    watermark = {"round": after_round}
    subscriber = AlgorandSubscriber(
        {
            "filters": [{"name": "market", "filter": {"app_id": app_id}}],
            "arc28_events": [market_events_group()],
            "sync_behaviour": "sync-oldest",
            "max_rounds_to_sync": 1000,
            "watermark_persistence": {
                "get": lambda: watermark["round"],
                "set": lambda r: watermark.update(round=r),
            },
        },
        chain.algorand.client.algod,
    )
    found = []
    while watermark["round"] < last_round:
        result = subscriber.poll_once()
        for block in result.get("block_metadata") or []:
            assert len(block["seed"]) == 44 and "rewards_calculation_round" in block["rewards"]
        for txn in result["subscribed_transactions"]:
            for event in txn.get("arc28_events") or []:
                found.append(
                    (txn["confirmed-round"], event["event_name"], plain(event["args_by_name"]))
                )
    return [f for f in found if f[0] <= last_round]


@pytest.fixture(scope="module")
def story(chain, tmp_path_factory) -> tuple[mk.Market, int, int]:
    """A market and its first story: two providers, one auction, the loser's bond settled;
    with the rounds just before and at its end (other tests add to the market later)."""
    market = new_market(chain, tmp_path_factory.mktemp("deploy"), name="SubscribedMarket")
    start = chain.last_round()
    orderer = chain.new_account(30)
    robots = [chain.new_account(20) for _ in NAMES[:2]]
    for robot, name in zip(robots, NAMES, strict=False):
        market.register_provider(robot.address, name)
    books = Books(chain, market, [orderer.address, *(r.address for r in robots)])
    bids = [(robots[0], 900_000, True), (robots[1], 700_000, True)]
    auction = run_auction(market, chain, books, orderer, bids, moon_cell(77, 7))
    settle_losers(market, books, auction, robots)
    return market, start, chain.last_round()


def test_the_subscriber_finds_the_events_the_event_follower_finds(chain, story) -> None:
    market, start, end = story
    follower = EventFollower(chain.algorand, market.app_id, next_round=start + 1)
    followed = [(e.round, e.event.name, plain(e.event.args)) for e in follower.poll(last_round=end)]
    names = [name for _, name, _ in followed]
    assert names == [
        "ProviderRegistered",
        "ProviderRegistered",
        "JobCreated",
        "BidCommitted",
        "BidCommitted",
        "BidRevealed",
        "BidRevealed",
        "Awarded",
        "BidSettled",
    ]
    assert subscribed_events(chain, market.app_id, after_round=start, last_round=end) == followed


def request_counts(chain) -> dict[str, int]:
    stats = chain.algorand.client.algod.algod_request("GET", "/devnet/stats")
    return {k: v for k, v in stats["requests"].items() if k != "GET /v2/devnet/stats"}


def test_a_follower_at_the_tip_costs_one_long_poll_and_one_block_per_round(chain, story) -> None:
    market, _, _ = story
    follower = EventFollower(chain.algorand, market.app_id, next_round=chain.last_round() + 1)
    late = chain.new_account(20)
    market.register_provider(late.address, "Late Robotics")
    rounds = chain.last_round() - follower.next_round + 1
    before = request_counts(chain) if chain.devnet is not None else {}
    events = follower.wait()
    after = request_counts(chain) if chain.devnet is not None else {}
    assert [(e.name, e.event.args["provider"]) for e in events] == [
        ("ProviderRegistered", late.address)
    ]
    assert follower.next_round == chain.last_round() + 1
    if chain.devnet is None:
        return  # only the devnet counts its requests
    spent = {k: n - before.get(k, 0) for k, n in after.items() if n != before.get(k, 0)}
    assert spent == {
        "GET /v2/status/wait-for-block-after/{round}": 1,
        "GET /v2/blocks/{round}": rounds,
    }


def test_a_jobs_bids_are_one_paged_read_of_its_own_boxes(chain, story) -> None:
    market, _, _ = story
    job_id = market.job_count()
    job = market.job(job_id)
    assert job is not None and job.status == mk.Status.AWARDED
    one_by_one = {
        address: bid
        for address in (job.winner, *(e.event.args["bidder"] for e in committed(chain, market)))
        if (bid := market.bid(job_id, address)) is not None
    }
    assert one_by_one, "the winner's bid lives on with the job"
    before = request_counts(chain) if chain.devnet is not None else {}
    assert market.bids_of_job(job_id) == one_by_one
    assert market.bids_of_job(job_id + 1000) == {}
    assert market.listed_cells() == set()
    if chain.devnet is None:
        return
    after = request_counts(chain)
    spent = {k: n - before.get(k, 0) for k, n in after.items() if n != before.get(k, 0)}
    assert spent == {"GET /v2/applications/{app_id}/boxes": 3}  # no box read one by one


def committed(chain, market) -> list:
    follower = EventFollower(chain.algorand, market.app_id, next_round=1)
    return [e for e in follower.poll() if e.name == "BidCommitted"]

"""What one agent tick costs in algod requests: inside `Market.tick` the round, the app's global
state and each box are read once, a send of ours makes the next read fresh (it sees our own
write), and the sends of a round share one suggested-params read. Counted by the devnet's
router (its stats endpoint), on the agents' shared market."""

from __future__ import annotations

import pytest

from market.client import Market

STATUS = "GET /v2/status"
APP = "GET /v2/applications/{app_id}"
BOX = "GET /v2/applications/{app_id}/box"
PARAMS = "GET /v2/transactions/params"


def request_counts(chain) -> dict[str, int]:
    stats = chain.algorand.client.algod.algod_request("GET", "/devnet/stats")
    return {k: v for k, v in stats["requests"].items() if k != "GET /v2/devnet/stats"}


def spent_by(chain, work) -> dict[str, int]:
    before = request_counts(chain)
    work()
    after = request_counts(chain)
    return {k: n - before.get(k, 0) for k, n in after.items() if n != before.get(k, 0)}


def test_a_tick_reads_the_round_the_globals_and_each_box_once(chain, market: Market) -> None:
    chain.advance_rounds(1)  # a round of its own: nothing carried from another test's tick
    stranger = chain.algorand.account.random().address
    seen = {}

    def questions() -> None:  # what a robot tick asks, some of it twice
        seen["round"] = [market.last_round(), market.last_round()]
        seen["jobs"] = [market.job_count(), market.job_count(), market.burned()]
        seen["provider"] = [market.provider(stranger), market.provider(stranger)]
        seen["job"] = [market.job(10_000), market.job(10_000)]

    def one_tick() -> None:
        with market.tick():
            questions()

    assert spent_by(chain, one_tick) == {STATUS: 1, APP: 1, BOX: 2}
    assert seen["provider"] == [None, None] and seen["job"] == [None, None]
    assert seen["round"][0] == seen["round"][1] == chain.last_round()
    # Outside a tick nothing is kept: every question is a request, as before.
    assert spent_by(chain, questions) == {STATUS: 2, APP: 3, BOX: 4}
    # The next tick in a later round reads again (nothing carried over from the last one).
    chain.advance_rounds(1)
    assert spent_by(chain, one_tick) == {STATUS: 1, APP: 1, BOX: 2}


def test_a_send_in_a_tick_makes_the_next_reads_fresh_and_params_are_read_once(
    chain, market: Market
) -> None:
    first, second = chain.new_account(20), chain.new_account(20)
    seen = {}

    def tick_with_sends() -> None:
        with market.tick():
            seen["before"] = (market.provider(first.address), market.last_round())
            market.register_provider(first.address, "Tick Robotics 1")
            seen["after"] = (market.provider(first.address), market.last_round())
            market.register_provider(second.address, "Tick Robotics 2")

    spent = spent_by(chain, tick_with_sends)
    assert seen["before"][0] is None
    registered, round_after = seen["after"]
    assert registered is not None and registered.name == "Tick Robotics 1"  # our own write, seen
    assert round_after > seen["before"][1]
    assert spent.get(PARAMS, 0) == 1, spent  # two sends, one params read
    # Outside a tick each send asks for params itself, as algokit-utils does.
    third = chain.new_account(20)
    plain = spent_by(chain, lambda: market.register_provider(third.address, "Tick Robotics 3"))
    assert plain.get(PARAMS, 0) >= 2, plain


def test_ticks_in_the_same_round_read_only_the_round(chain, market: Market) -> None:
    chain.advance_rounds(1)  # a round of its own: nothing carried from another test's tick
    stranger = chain.algorand.account.random().address
    seen = []

    def one_tick(fail: bool = False) -> None:
        with market.tick():
            seen.append((market.last_round(), market.job_count(), market.provider(stranger)))
            if fail:
                raise ConnectionError("the node went away mid-tick")

    full = {STATUS: 1, APP: 1, BOX: 1}
    assert spent_by(chain, one_tick) == full
    assert spent_by(chain, one_tick) == {STATUS: 1}  # same round: the chain cannot have changed
    assert seen[1] == seen[0]
    chain.advance_rounds(1)
    assert spent_by(chain, one_tick) == full  # a new round: everything read again
    assert seen[2][0] == seen[0][0] + 1
    with pytest.raises(ConnectionError):
        one_tick(fail=True)
    assert spent_by(chain, one_tick) == full  # after a failed tick nothing is carried over
    # A send of ours in a tick: the next tick reads again, and sees the write.
    robot = chain.new_account(20)
    with market.tick():
        assert market.provider(robot.address) is None
        market.register_provider(robot.address, "Same Round Robotics")
    with market.tick():
        assert market.provider(robot.address) is not None

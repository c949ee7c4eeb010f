"""Property-based: for random bids, reveals, pricing and endings, the contract (in the emulator)
awards, pays and refunds exactly what the plain-Python model of the rules says."""

from __future__ import annotations

import pytest
from algopy import UInt64
from algopy_testing import algopy_testing_context
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from market_model import Ending, Plan, Reveal, award, outcome
from offline_market import BOND, OfflineMarket

from agents import market as client

MAX_PRICE = 1_000
W = client.Windows(5, 5, 10, 10)

plans_st = st.lists(
    st.builds(
        Plan,
        price=st.integers(0, MAX_PRICE + 50),  # some above max_price: never valid
        reveal=st.sampled_from(list(Reveal)),
    ),
    max_size=6,
)


def test_model_examples() -> None:
    """The model itself on cases worked by hand."""
    plans = [Plan(700, Reveal.VALID), Plan(500, Reveal.VALID), Plan(500, Reveal.VALID)]
    assert award(plans, 1_000, second_price=False) == (1, 500)
    assert award(plans, 1_000, second_price=True) == (1, 500)
    assert award(plans[:2], 1_000, second_price=True) == (1, 700)
    assert award(plans[:1], 1_000, second_price=True) == (0, 1_000)
    assert award([Plan(1_001, Reveal.VALID), Plan(5, Reveal.NEVER)], 1_000, False) == (None, 0)
    result = outcome(
        [Plan(300, Reveal.VALID), Plan(100, Reveal.NEVER)], 1_000, False, Ending.ACCEPT, 50, True
    )
    assert result.net == {"orderer": 50 - 300 - result.app_keeps, "bidder0": 300, "bidder1": -50}


@pytest.mark.slow
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    plans=plans_st,
    second_price=st.booleans(),
    ending=st.sampled_from(list(Ending)),
    reveal_order=st.randoms(use_true_random=False),
    settle_early=st.lists(st.booleans(), min_size=6, max_size=6),
    mapped_before=st.booleans(),
)
def test_contract_follows_the_rules(
    plans, second_price, ending, reveal_order, settle_early, mapped_before
) -> None:
    with algopy_testing_context() as ctx:
        m = OfflineMarket(ctx)
        so = m.account()
        robots = [m.account() for _ in plans]
        for robot in robots:
            m.register(robot)
        cell = 555
        if mapped_before:  # a first map of the cell exists, so the registry entry is reused
            m.register(helper := m.account())
            prior = m.awarded_job(so, [(helper, 1)], cell_id=cell)
            m.deliver(helper, prior)
        m.net.clear()

        start = m.round
        job_id = m.create_job(
            so, cell_id=cell, max_price=MAX_PRICE, pricing=int(second_price), windows=W
        )
        salts = [bytes([i + 1]) * 32 for i in range(len(plans))]
        for robot, plan, salt in zip(robots, plans, salts, strict=True):
            m.commit(robot, job_id, plan.price, salt)

        m.at(start + W.commit + 1)
        order = list(range(len(plans)))
        reveal_order.shuffle(order)  # the reveal order must not matter
        for i in order:
            plan = plans[i]
            if plan.reveal is Reveal.VALID and plan.price <= MAX_PRICE:
                m.reveal(robots[i], job_id, plan.price, salts[i])
            elif plan.reveal is Reveal.VALID:
                with pytest.raises(AssertionError, match="price above max_price"):
                    m.reveal(robots[i], job_id, plan.price, salts[i])
            elif plan.reveal is Reveal.WRONG_SALT:
                with pytest.raises(AssertionError, match="does not match"):
                    m.reveal(robots[i], job_id, plan.price, bytes(32))
        m.at(start + W.commit + W.reveal + 1)
        for i, plan in enumerate(plans):
            if plan.reveal is Reveal.LATE:
                with pytest.raises(AssertionError, match="reveal window closed"):
                    m.reveal(robots[i], job_id, plan.price, salts[i])

        closed = m.close(so, job_id).events[0]
        expected = outcome(plans, MAX_PRICE, second_price, ending, BOND, not mapped_before)
        if expected.winner is None:
            assert closed.name == "Expired"
        else:
            assert closed.args == {
                "job_id": job_id,
                "winner": str(robots[expected.winner]),
                "price": expected.price,
            }
        losers = [i for i in range(len(plans)) if i != expected.winner]
        for i in losers:
            if settle_early[i]:
                m.settle(so, job_id, robots[i])

        if expected.winner is None:
            m.call(so, "reclaim", UInt64(job_id))
        elif ending is Ending.MISS:
            m.at(m.job(job_id).delivery_end + 1)
            m.call(so, "reclaim", UInt64(job_id))
        else:
            winner = robots[expected.winner]
            m.deliver(winner, job_id)
            if ending is Ending.CLAIM:
                m.at(m.job(job_id).accept_end + 1)
                m.call(winner, "claim_payment", UInt64(job_id))
            m.call(so, "accept", UInt64(job_id))
        for i in losers:
            if not settle_early[i]:
                m.settle(robots[i], job_id, robots[i])

        assert not m.has_job(job_id), "the job box outlived the job"
        names = {str(so): "orderer"} | {str(r): f"bidder{i}" for i, r in enumerate(robots)}
        assert {name: m.net.get(addr, 0) for addr, name in names.items()} == expected.net
        assert sum(m.net.values()) == -expected.app_keeps  # nothing else stays in the app

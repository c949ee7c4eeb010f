"""Property-based: for random bids, reveals, reveal orders, endings and registry entries, the
contract (in the emulator) awards, pays, refunds, burns and records exactly what the plain-Python
model of the rules says.

Derandomized, so every run checks the same examples, and biased toward ties (prices drawn from a
small set most of the time), toward three or four bids, and toward auctions where every bid is
opened, the only ones that award: the tie-break and the void rule are what a wrong contract would
get wrong. The job's lowest bid so far is checked after every reveal, so a rule that depends on
the reveal order fails on the first example that reveals out of order, not only on the rare
orders that change the final award.
"""

from __future__ import annotations

import pytest
from algopy_testing import algopy_testing_context
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from market_model import (
    ASSET_MBR,
    REGISTRY_BOX_MBR,
    Ending,
    Figures,
    Plan,
    Reveal,
    award,
    leader,
    no_worse,
    outcome,
)
from offline_market import CELL, OfflineMarket, W, bond_of

from market import client as client

MAX_PRICE = 1_000
BOND = bond_of(MAX_PRICE)
TIE_PRICES = [0, 300, 500, 500, 700, MAX_PRICE]
FIGURES = st.builds(
    Figures,
    coverage=st.sampled_from([900, 950, 1_000]),
    resolution_mm=st.sampled_from([25, 40, 50]),
)


@st.composite
def plans_st(draw) -> list[Plan]:
    n = draw(st.sampled_from([0, 1, 2, 3, 3, 4, 4, 4]))  # mostly enough bids to tie and displace
    few = draw(st.integers(0, 4)) > 0  # mostly a few prices, so that bids tie
    price = st.sampled_from(TIE_PRICES) if few else st.integers(0, MAX_PRICE + 50)
    if draw(st.integers(0, 2)) > 0:  # mostly every bid opened: an award (if there is a bid)
        return [Plan(min(draw(price), MAX_PRICE), Reveal.VALID) for _ in range(n)]
    reveal = st.sampled_from([Reveal.VALID, Reveal.VALID, *Reveal])
    return [Plan(draw(price), draw(reveal)) for _ in range(n)]


def test_model_examples() -> None:
    """The model itself on cases worked by hand."""
    valid = Reveal.VALID
    plans = [Plan(700, valid), Plan(500, valid), Plan(500, valid)]
    assert award(plans, 1_000) == (1, 500)
    assert (leader(plans, [0]), leader(plans, [0, 2]), leader(plans, [0, 2, 1])) == (0, 2, 1)
    assert leader(plans, []) is None
    assert award(plans[::-1], 1_000) == (0, 500)
    assert award([Plan(0, valid)], 1_000) == (0, 0)
    assert award([], 1_000) == (None, 0)
    assert award([Plan(1_001, valid), Plan(5, valid)], 1_000) == (None, 0)  # one unopenable
    assert award([Plan(300, valid), Plan(100, Reveal.NEVER)], 1_000) == (None, 0)
    good, bad = Figures(950, 40), Figures(940, 25)
    assert no_worse(good, good) and not no_worse(bad, good) and not no_worse(good, bad)
    result = outcome(plans, 1_000, Ending.ACCEPT, 50, None, good)
    assert result.net == {
        "orderer": -500 - ASSET_MBR - REGISTRY_BOX_MBR,
        "bidder0": 0,
        "bidder1": 500,
        "bidder2": 0,
    }
    assert (result.burned, result.recorded) == (0, True)
    void = outcome([Plan(300, valid), Plan(100, Reveal.LATE)], 1_000, Ending.ACCEPT, 50, None, good)
    assert void.net == {"orderer": 0, "bidder0": 0, "bidder1": -50}
    assert (void.winner, void.burned, void.app_keeps, void.recorded) == (None, 50, 0, False)
    missed = outcome(plans, 1_000, Ending.MISS, 50, good, good)
    assert missed.net["bidder1"] == -50 and missed.net["orderer"] == 0 and missed.burned == 50
    worse = outcome(plans, 1_000, Ending.CLAIM, 50, good, bad)
    assert not worse.recorded and worse.app_keeps == ASSET_MBR


@pytest.mark.slow
@settings(
    max_examples=40, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
@given(
    plans=plans_st(),
    ending=st.sampled_from(list(Ending)),
    data=st.data(),
    current=st.one_of(st.none(), FIGURES),
    delivered=FIGURES,
)
def test_contract_follows_the_rules(plans, ending, data, current, delivered) -> None:
    n = len(plans)
    reveal_order = data.draw(st.permutations(range(n)), label="reveal order")
    settle_early = data.draw(st.lists(st.booleans(), min_size=n, max_size=n), label="settle early")
    with algopy_testing_context() as ctx:
        m = OfflineMarket(ctx)
        so = m.account()
        robots = [m.account() for _ in plans]
        for robot in robots:
            m.register(robot)
        before = None
        if current is not None:  # the cell already has a map, paid through an earlier job
            m.register(helper := m.account())
            prior = m.awarded_job(so, [(helper, 1)])
            asset = m.deliver(
                helper, prior, coverage=current.coverage, resolution_mm=current.resolution_mm
            )
            m.accept(so, prior)
            before = m.registry(CELL)
            assert before == client.MapRecord(
                asset.value, prior, current.coverage, current.resolution_mm
            )
        m.net.clear()

        job_id = m.create_job(so, max_price=MAX_PRICE)
        start = m.round
        for i, (robot, plan) in enumerate(zip(robots, plans, strict=True)):
            m.commit(robot, job_id, plan.price, m.salt(i))
        m.at(start + W.commit + 1)
        revealed = []
        for i in reveal_order:  # the reveal order must not matter
            plan = plans[i]
            if plan.reveal is Reveal.VALID and plan.price <= MAX_PRICE:
                m.reveal(robots[i], job_id, plan.price, m.salt(i))
                revealed.append(i)
                lead = leader(plans, revealed)  # after every reveal, not only at the close
                job = m.job(job_id)
                assert (job.winner, job.best_price, job.best_seq, job.reveals) == (
                    str(robots[lead]),
                    plans[lead].price,
                    lead,
                    len(revealed),
                )
            elif plan.reveal is Reveal.VALID:
                with pytest.raises(AssertionError, match="price above max_price"):
                    m.reveal(robots[i], job_id, plan.price, m.salt(i))
            elif plan.reveal is Reveal.WRONG_SALT:
                with pytest.raises(AssertionError, match="does not match"):
                    m.reveal(robots[i], job_id, plan.price, bytes(32))
        m.at(start + W.commit + W.reveal + 1)
        for i, plan in enumerate(plans):
            if plan.reveal is Reveal.LATE:
                with pytest.raises(AssertionError, match="reveal window closed"):
                    m.reveal(robots[i], job_id, plan.price, m.salt(i))

        expected = outcome(plans, MAX_PRICE, ending, BOND, current, delivered)
        lowest = min((p.price for p in plans), default=None)
        ties = sum(p.price == lowest for p in plans)
        event("void" if expected.winner is None else f"award, {ties} tied at the lowest")
        (closed,) = m.close(so, job_id).events
        if expected.winner is None:
            opened = sum(p.reveal is Reveal.VALID and p.price <= MAX_PRICE for p in plans)
            assert closed == client.Event(
                "Expired", {"job_id": job_id, "orderer": str(so), "bids": n, "reveals": opened}
            )
        else:
            assert closed == client.Event(
                "Awarded",
                {
                    "job_id": job_id,
                    "winner": str(robots[expected.winner]),
                    "price": expected.price,
                    "delivery_end": m.round + W.delivery,
                },
            )
        losers = [i for i in range(n) if i != expected.winner]  # every bid of a void auction
        for i in losers:
            if settle_early[i]:
                m.settle(so, job_id, robots[i])

        asset_id = None
        if expected.winner is None:
            m.reclaim(m.account(), job_id)
        elif ending is Ending.MISS:
            m.at(m.job(job_id).delivery_end + 1)
            m.reclaim(m.account(), job_id)
        else:
            winner = robots[expected.winner]
            figures = (delivered.coverage, delivered.resolution_mm)
            asset_id = m.deliver(
                winner, job_id, coverage=figures[0], resolution_mm=figures[1]
            ).value
            if ending is Ending.CLAIM:
                m.at(m.job(job_id).accept_end + 1)
                m.claim(winner, job_id)
            m.accept(so, job_id)
        for i in losers:
            if not settle_early[i]:
                m.settle(robots[i], job_id, robots[i])

        assert not m.has_job(job_id), "the job box outlived the job"
        assert all(m.provider(r).open_bids == 0 for r in robots)
        names = {str(so): "orderer"} | {str(r): f"bidder{i}" for i, r in enumerate(robots)}
        assert {name: m.net.get(addr, 0) for addr, name in names.items()} == expected.net
        assert m.burned == expected.burned
        assert sum(m.net.values()) == -(expected.app_keeps + expected.burned)  # nothing else stays
        if expected.recorded:
            assert m.registry(CELL) == client.MapRecord(
                asset_id, job_id, delivered.coverage, delivered.resolution_mm
            )
        else:
            assert m.registry(CELL) == before

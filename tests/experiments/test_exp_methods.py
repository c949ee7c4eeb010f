"""The methods decide as specified: the auctions exactly as the market's award rule and the
robots' own pricing; the baselines as described; every random choice reproducible."""

from __future__ import annotations

import pytest

from agents.pricing import JobPricer
from experiments.allocation import Allocation
from experiments.methods import (
    AllAtOnceAuction,
    GreedyNearest,
    RandomAllocation,
    SequentialAuction,
    SsiAuction,
    make_methods,
)
from market.award import PricingRule, award

T7 = ("h5", "h0", "h2", "h6", "h3", "h1", "h4")


def test_sequential_auction_reproduces_award_and_marginal_quotes(problem_of, paper_scenario):
    problem, planning = problem_of(paper_scenario, T7, seed=11)
    alloc = SequentialAuction().allocate(problem, planning)
    assert [a.hexagon for a in alloc.auctions] == list(T7)  # auctioned in the SO's order
    # replay: each robot's own planner, told what it won, quotes the next job
    planners = {r: JobPricer(planning.world, r, problem.costs[r]) for r in problem.robots}
    for auction in alloc.auctions:
        quotes = {r: p.quote(auction.hexagon) for r, p in planners.items()}
        assert {b.bidder: b.price_microalgo for b in auction.bids} == {
            r: q.price_microalgo for r, q in quotes.items()
        }
        assert sorted(b.commit_order for b in auction.bids) == list(range(len(problem.robots)))
        expected = award(auction.bids, problem.max_price_microalgo, PricingRule.FIRST_PRICE)
        assert auction.award == expected
        contract = alloc.contract(auction.hexagon)
        assert (contract.robot, contract.paid_microalgo) == (
            expected.winner,
            expected.paid_microalgo,
        )
        planners[expected.winner].won(quotes[expected.winner])
    assert {r: tuple(p.queue) for r, p in planners.items()} == dict(alloc.routes)


def test_ssi_awards_the_cheapest_open_job_each_round(problem_of, paper_scenario):
    problem, planning = problem_of(paper_scenario, T7, seed=4)
    alloc = SsiAuction().allocate(problem, planning)
    assert sorted(a.hexagon for a in alloc.auctions) == sorted(T7) and not alloc.unallocated
    planners = {r: JobPricer(planning.world, r, problem.costs[r]) for r in problem.robots}
    left = list(T7)
    for a in alloc.auctions:  # in award order
        # every open job's cheapest bid this round; the awarded one is the cheapest of all
        cheapest = {h: min(p.quote(h).price_microalgo for p in planners.values()) for h in left}
        assert a.award.winning_bid_microalgo == min(cheapest.values())
        assert a.award == award(a.bids, problem.max_price_microalgo)
        assert {b.bidder: b.price_microalgo for b in a.bids} == {
            r: p.quote(a.hexagon).price_microalgo for r, p in planners.items()
        }
        planners[a.award.winner].won(a.hexagon)
        left.remove(a.hexagon)
    assert {r: tuple(p.queue) for r, p in planners.items()} == dict(alloc.routes)


def test_sequential_auction_bids_the_cheapest_insertion(problem_of, paper_scenario):
    """The market default (the agents' JobPricer) prices the cheapest insertion into the
    queue and re-sequences it, checked here against a brute force over insertion places."""
    problem, planning = problem_of(paper_scenario, T7, seed=6)
    alloc = SequentialAuction().allocate(problem, planning)
    queues: dict[str, list[str]] = {r: [] for r in problem.robots}
    for a in alloc.auctions:
        assert a.award == award(a.bids, problem.max_price_microalgo)
        for b in a.bids:
            q = queues[b.bidder]
            extra = min(
                planning.route_distance(b.bidder, [*q[:i], a.hexagon, *q[i:]])
                for i in range(len(q) + 1)
            ) - planning.route_distance(b.bidder, q)
            assert b.price_microalgo == problem.costs[b.bidder].price(extra).price_microalgo
        w = a.award.winner
        q = queues[w]
        queues[w] = min(
            ([*q[:i], a.hexagon, *q[i:]] for i in range(len(q) + 1)),
            key=lambda route: planning.route_distance(w, route),
        )
    assert {r: tuple(q) for r, q in queues.items()} == dict(alloc.routes)


def test_second_price_pays_the_second_lowest_bid(problem_of, paper_scenario):
    problem, planning = problem_of(paper_scenario, ("h1", "h3", "h0"), seed=2)
    first = SequentialAuction(PricingRule.FIRST_PRICE).allocate(problem, planning)
    second = SequentialAuction(PricingRule.SECOND_PRICE).allocate(problem, planning)
    assert dict(first.routes) == dict(second.routes)  # the same winners
    for a in second.auctions:
        prices = sorted(b.price_microalgo for b in a.bids)
        assert a.award.paid_microalgo == prices[1]
        assert second.contract(a.hexagon).paid_microalgo == prices[1]


def test_all_at_once_prices_every_job_from_the_start(problem_of, paper_scenario):
    problem, planning = problem_of(paper_scenario, T7, seed=3)
    alloc = AllAtOnceAuction().allocate(problem, planning)
    fresh = {r: JobPricer(planning.world, r, problem.costs[r]) for r in problem.robots}
    for a in alloc.auctions:
        assert {b.bidder: b.price_microalgo for b in a.bids} == {
            r: p.quote(a.hexagon).price_microalgo for r, p in fresh.items()
        }
        assert a.award == award(a.bids, problem.max_price_microalgo)
        assert a.hexagon in alloc.routes[a.award.winner]
    for r, route in alloc.routes.items():
        assert route == planning.nearest_first(r, sorted(route, key=T7.index))
    in_award_order = AllAtOnceAuction(order="award").allocate(problem, planning)
    for r, route in in_award_order.routes.items():
        assert route == tuple(sorted(alloc.routes[r], key=T7.index))


def test_random_allocation_is_seeded_and_orders_share_the_assignment(problem_of, paper_scenario):
    p1, pl1 = problem_of(paper_scenario, T7, seed=21)
    nearest = RandomAllocation("nearest").allocate(p1, pl1)
    given = RandomAllocation("given", "random_given_order").allocate(p1, pl1)
    again = RandomAllocation("nearest").allocate(*problem_of(paper_scenario, T7, seed=21))
    assert dict(nearest.routes) == dict(again.routes)
    assert {r: set(q) for r, q in nearest.routes.items()} == {
        r: set(q) for r, q in given.routes.items()
    }
    for q in given.routes.values():
        assert list(q) == sorted(q, key=T7.index)
    # over many seeds, both robots get work and the assignment changes
    splits = {
        tuple(
            RandomAllocation("given").allocate(*problem_of(paper_scenario, T7, seed=s)).routes["r1"]
        )
        for s in range(8)
    }
    assert len(splits) > 4


def test_greedy_gives_the_first_free_robot_its_nearest_hexagon(problem_of, paper_scenario):
    problem, planning = problem_of(paper_scenario, ("h1", "h4", "h0"))
    alloc = GreedyNearest().allocate(problem, planning)
    # r1 (west) is free first and takes h4 (west); r2 (east) then takes h1 (east)
    assert alloc.routes["r1"][0] == "h4"
    assert alloc.routes["r2"][0] == "h1"


def test_contracts_pay_the_robot_its_own_quote_in_route_order(problem_of, paper_scenario):
    problem, planning = problem_of(paper_scenario, ("h2", "h5", "h6"))
    alloc = GreedyNearest().allocate(problem, planning)
    for robot, route in alloc.routes.items():
        planner = JobPricer(planning.world, robot, problem.costs[robot])
        for h in route:
            q = planner.quote(h)
            planner.won(q)
            assert alloc.contract(h).paid_microalgo == q.price_microalgo


def test_a_job_without_a_valid_bid_is_unallocated(problem_of, paper_scenario):
    problem, planning = problem_of(paper_scenario, ("h0", "h1"), max_price_microalgo=1000)
    alloc = SequentialAuction().allocate(problem, planning)
    assert alloc.unallocated == ("h0", "h1")
    assert alloc.contracts == () and all(not q for q in alloc.routes.values())
    assert all(a.award is None for a in alloc.auctions)


def test_unknown_method_and_inconsistent_allocation_are_refused():
    with pytest.raises(ValueError, match="unknown method 'best'"):
        make_methods(["random", "best"])
    with pytest.raises(ValueError, match="routes"):
        Allocation("x", {"r1": ("h0",)}, ())

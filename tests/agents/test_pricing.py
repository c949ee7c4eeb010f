"""A robot's marginal price and its queue (agents.pricing.JobPricer), against plans made here.

What a robot bids for a hexagon is the cost function of what the hexagon adds to the route
through everything it has won: the cheapest place to insert it (or the end, when appending), a
job under way keeps its place. Every expected route and distance below is computed in the test
from `sim.estimate.plan_job` chained by hand.
"""

from __future__ import annotations

import itertools
import math
import random
from dataclasses import replace

import pytest

from agents.cost import CostModel
from agents.pricing import JobPricer, Quote
from sim.estimate import plan_job
from sim.geometry import Pose
from sim.scenario import default_scenario
from sim.world import build_world


@pytest.fixture(scope="module")
def world():
    return build_world(default_scenario(seed=7))


def planner(world, **kw) -> JobPricer:
    return JobPricer(world, "r1", CostModel.from_config({}), **kw)


def chained(world, start, route) -> tuple[float, object]:
    """(planned distance of the route from `start`, the pose it ends in), by hand."""
    total, pose = 0.0, start
    for h in route:
        job = plan_job(world, pose, h, "centroids", robot="r1")
        total, pose = total + job.distance_m, job.end_pose
    return total, pose


def test_a_new_job_goes_where_it_adds_least(world):
    p = planner(world)
    for h in ("h4", "h0", "h6"):
        p.won(h)
    depot = world.robot("r1").estimate()
    base, _ = chained(world, depot, p.queue)
    options = {}
    for i in range(len(p.queue) + 1):
        route = (*p.queue[:i], "h2", *p.queue[i:])
        options[route] = chained(world, depot, route)
    best = min(options, key=lambda r: options[r][0])
    quote = p.quote("h2")
    assert quote.route == best
    assert quote.breakdown.distance_m == pytest.approx(options[best][0] - base)
    assert (
        quote.price_microalgo
        == CostModel.from_config({}).price(quote.breakdown.distance_m).price_microalgo
    )
    assert quote.end_pose == options[best][1]
    assert quote.planned.hexagon_id == "h2" and quote.reachable


def test_appending_prices_the_job_after_the_whole_queue(world):
    p = planner(world, insertion=False)
    p.won("h4")
    p.won("h0")
    assert p.queue == ["h4", "h0"]  # in the order won, never re-sequenced
    end = chained(world, world.robot("r1").estimate(), ["h4", "h0"])[1]
    assert p.future_pose == end
    quote = p.quote("h1")
    alone = plan_job(world, end, "h1", "centroids", robot="r1")
    assert quote.route == ("h4", "h0", "h1")
    assert quote.breakdown.distance_m == pytest.approx(alone.distance_m)
    assert quote.end_pose == alone.end_pose


def test_winning_by_name_is_winning_the_quote(world):
    by_name, by_quote = planner(world), planner(world)
    for h in ("h3", "h5", "h1"):
        by_name.won(h)
        by_quote.won(by_quote.quote(h))
    assert by_name.queue == by_quote.queue
    assert by_name.future_pose == by_quote.future_pose
    total, end = chained(world, world.robot("r1").estimate(), by_name.queue)
    assert by_name.future_pose == end
    # the queue is the best of all orders insertion could reach: never worse than the won order
    assert total <= chained(world, world.robot("r1").estimate(), ["h3", "h5", "h1"])[0] + 1e-9


def test_the_job_under_way_keeps_its_place(world):
    p = planner(world)
    p.won("h6")
    p.won("h0")
    head = p.queue[0]
    p.start(head)
    assert p.pinned == 1
    p.start(head)  # starting twice changes nothing
    p.start(p.queue[1])  # only the head can start
    assert p.pinned == 1
    for h in ("h1", "h2", "h3"):
        assert p.quote(h).route[0] == head
    # priced from where the job under way is planned to end, not from the depot
    end_of_head = plan_job(world, world.robot("r1").estimate(), head, "centroids", robot="r1")
    rest = p.queue[1:]
    base, _ = chained(world, end_of_head.end_pose, rest)
    options = [
        chained(world, end_of_head.end_pose, (*rest[:i], "h3", *rest[i:]))[0]
        for i in range(len(rest) + 1)
    ]
    assert p.quote("h3").breakdown.distance_m == pytest.approx(min(options) - base)


def test_a_win_on_an_old_quote_keeps_the_job_under_way(world):
    p = planner(world)
    old = p.quote("h3")  # quoted while the queue was empty
    p.won("h4")
    p.start("h4")
    p.won(old)
    assert p.queue[0] == "h4" and sorted(p.queue) == ["h3", "h4"]


def test_a_restarted_robot_rebuilds_its_queue(world):
    p = planner(world)
    p.restore(["h4", "h3", "h0"], pinned=2)
    assert (p.queue, p.pinned) == (["h4", "h3", "h0"], 2)
    depot = world.robot("r1").estimate()
    assert p.future_pose == chained(world, depot, ["h4", "h3", "h0"])[1]
    quote = p.quote("h1")
    assert quote.route[:2] == ("h4", "h3")  # the two pinned jobs stay first, in order
    assert set(quote.route[2:]) == {"h0", "h1"}
    after_pinned = chained(world, depot, ["h4", "h3"])[1]
    base = chained(world, after_pinned, ["h0"])[0]
    best = min(chained(world, after_pinned, order)[0] for order in (("h1", "h0"), ("h0", "h1")))
    assert quote.breakdown.distance_m == pytest.approx(best - base)
    empty = planner(world)
    empty.restore([])
    assert empty.queue == [] and empty.future_pose == depot


def test_a_mapped_job_leaves_the_queue_and_the_rest_is_replanned(world):
    p = planner(world)
    p.restore(["h4", "h3", "h0"], pinned=1)
    p.mapped("h3")  # behind the pinned head
    assert (p.queue, p.pinned) == (["h4", "h0"], 1)
    p.mapped("h4")  # the job under way is done
    assert (p.queue, p.pinned) == (["h0"], 0)
    here = world.robot("r1").estimate()
    assert p.future_pose == chained(world, here, ["h0"])[1]
    p.mapped("h6")  # not queued: nothing changes
    assert p.queue == ["h0"]
    p.mapped("h0")
    assert p.queue == [] and p.future_pose == here


def test_a_pinned_job_that_is_dropped_unpins(world):
    p = planner(world)
    p.restore(["h4", "h3"], pinned=2)
    p.mapped("h4")
    assert (p.queue, p.pinned) == (["h3"], 1)
    quote = p.quote("h0")
    assert quote.route[0] == "h3"


def test_a_quote_as_a_report_shows_its_figures_rounded(world):
    p = planner(world)
    p.won("h4")
    quote = p.quote("h3")
    shown = quote.as_dict()
    b = quote.breakdown
    assert shown == {
        "hexagon": "h3",
        "price_microalgo": quote.price_microalgo,
        "distance_m": round(b.distance_m, 3),
        "job_distance_m": round(quote.planned.distance_m, 3),
        "energy_j": round(b.energy_j, 2),
        "time_s": round(b.time_s, 2),
        "lifespan_use": b.lifespan_use,
        "uncertainty": b.uncertainty,
        "margin": b.margin,
        "reachable": True,
        "route": list(quote.route),
    }
    assert isinstance(quote, Quote) and sorted(shown["route"]) == ["h3", "h4"]


def test_every_order_of_wins_gives_a_valid_queue(world):
    for order in itertools.permutations(("h0", "h2", "h5")):
        p = planner(world)
        for h in order:
            p.won(h)
        assert sorted(p.queue) == ["h0", "h2", "h5"]
        assert p.future_pose == chained(world, world.robot("r1").estimate(), p.queue)[1]


def exhaustive_quote(world, start, queue, hexagon):
    """The quote as pricing computed it before plans were shared: every place tried, every
    route planned afresh from `start` with `plan_job` alone. (distance added, route, end pose)."""
    base, _ = chained(world, start, queue)
    best = None
    for i in range(len(queue) + 1):
        route = (*queue[:i], hexagon, *queue[i:])
        jobs, pose = [], start
        for h in route:
            job = plan_job(world, pose, h, "centroids", robot="r1")
            jobs.append(job)
            pose = job.end_pose
        total = sum(j.distance_m for j in jobs)
        if best is None or total < best[0] - 1e-9:
            best = (total, route, pose)
    total, route, pose = best
    return max(0.0, total - base), route, pose


@pytest.mark.parametrize("seed", range(6))
def test_shared_plans_price_exactly_as_planning_every_route_afresh(world, seed):
    """Random queues (hexagons may repeat, as re-ordered maps of one cell do): the price, the
    route and the end pose are the very ones the exhaustive computation gives, to the bit."""
    rng = random.Random(seed)
    hexagons = sorted(world.hexagons)
    queue = [rng.choice(hexagons) for _ in range(rng.randint(0, 5))]
    target = rng.choice(hexagons)
    p = planner(world)
    p.restore(queue)
    depot = world.robot("r1").estimate()
    marginal, route, end = exhaustive_quote(world, depot, queue, target)
    quote = p.quote(target)
    cost = CostModel.from_config({})
    assert quote.breakdown.distance_m == marginal
    assert quote.price_microalgo == cost.price(marginal).price_microalgo
    assert quote.route == route
    assert quote.end_pose == end


# -- the rules a table of plans pins down (each found by the mutation run: scripts/mutation.py)


class TablePricer(JobPricer):
    """JobPricer whose plans are read from a table: hexagon -> (distance, end point), plus the
    straight line from the pose to the end point with `by_pose`, so that ties and marginal
    distances can be set exactly; it counts its plans."""

    def __init__(
        self, world, table: dict[str, tuple[float, tuple[float, float]]], by_pose=False, **kw
    ):
        super().__init__(world, "r1", CostModel.from_config({}), **kw)
        self.table, self.plans, self.by_pose = table, 0, by_pose
        self.template = plan_job(world, world.robot("r1").estimate(), "h0", robot="r1")

    def plan_from(self, pose, hexagon_id):
        self.plans += 1
        distance, (x, y) = self.table[hexagon_id]
        if self.by_pose:
            distance += math.hypot(x - pose.x, y - pose.y)
        return replace(
            self.template,
            hexagon_id=hexagon_id,
            start=pose,
            travel_m=0.0,
            tour_m=distance,
            end_pose=Pose(x, y, 0.0),
            unreachable=0,
        )


def test_on_a_tie_the_new_job_goes_at_the_earliest_place(world):
    # Every place adds the same distance (plans do not depend on the pose): the first one wins,
    # so the same wins always give the same route.
    p = TablePricer(world, {h: (5.0, (i, 0.0)) for i, h in enumerate(("h1", "h2", "h3", "h4"))})
    for h in ("h1", "h2", "h3"):
        p.won(h)
    assert p.queue == ["h3", "h2", "h1"]
    quote = p.quote("h4")
    assert quote.route == ("h4", "h3", "h2", "h1")
    assert quote.breakdown.distance_m == pytest.approx(5.0)


def test_the_price_is_of_the_marginal_distance_however_small_and_never_below_zero(world):
    p = TablePricer(world, {"h1": (10.0, (1.0, 0.0)), "h2": (0.5, (2.0, 0.0))})
    p.won("h1")
    assert p.quote("h2").breakdown.distance_m == pytest.approx(0.5)
    free = TablePricer(world, {"h1": (10.0, (1.0, 0.0)), "h2": (0.0, (2.0, 0.0))})
    free.won("h1")
    assert free.quote("h2").breakdown.distance_m == 0.0


def test_a_quote_plans_each_hexagon_from_each_pose_once(world):
    # Plans depend only on the hexagon here, so a route's poses are the hexagons' ends: a
    # quote over a queue of k needs k + 1 plans from the origin's chain and the insertions
    # share them (O(queue) plans, not the O(queue^2) of planning every route afresh).
    names = [f"h{i}" for i in range(7)]
    table = {h: (3.0 + i, (float(i), 1.0)) for i, h in enumerate(names)}
    p = TablePricer(world, table)
    for h in names[:6]:
        p.won(h)
    p.plans = 0
    p.quote("h6")
    shared = p.plans
    afresh = TablePricer(world, table, reuse_plans=False)
    for h in names[:6]:
        afresh.won(h)
    afresh.plans = 0
    afresh.quote("h6")
    assert shared <= 3 * 7 < afresh.plans, (shared, afresh.plans)


def test_starting_a_job_that_is_not_the_head_of_the_queue_pins_nothing(world):
    p = planner(world)
    p.start("h4")  # nothing won
    assert (p.queue, p.pinned) == ([], 0)
    p.won("h4")
    p.won("h0")
    p.start(p.queue[1])  # not the head
    assert p.pinned == 0
    p.start(p.queue[0])
    assert p.pinned == 1


def test_dropping_a_queued_job_keeps_planning_from_where_the_job_under_way_ends(world):
    # Plans that cost the straight line from the pose to the hexagon's end point: where the
    # movable part of the queue starts shows in every price.
    spots = {"h1": (30.0, 0.0), "h2": (0.0, 40.0), "h3": (-50.0, 0.0), "h4": (29.0, 1.0)}
    table = {h: (1.0, xy) for h, xy in spots.items()}
    p = TablePricer(world, table, by_pose=True)
    p.restore(["h1", "h2", "h3"])
    p.start("h1")  # under way: it will end at h1's point, far from the depot
    p.mapped("h3")  # dropped, not mapped: h1 is still under way
    assert (p.queue, p.pinned) == (["h1", "h2"], 1)
    quote = p.quote("h4")  # h4 lies next to h1's end: it goes right after the job under way
    assert quote.route == ("h1", "h4", "h2")
    via = math.dist(spots["h1"], spots["h4"]) + math.dist(spots["h4"], spots["h2"]) + 1.0
    assert quote.breakdown.distance_m == pytest.approx(via - math.dist(spots["h1"], spots["h2"]))


def test_a_quote_plans_on_the_robots_own_map_in_the_pricers_mode(world):
    frontier = JobPricer(world, "r1", CostModel.from_config({}), mode="frontier")
    assert frontier.quote("h2").planned.mode == "frontier"
    blind = build_world(default_scenario(seed=7))
    blind.robot("r1").known.logodds[:] = 10.0  # the robot believes everything is rock
    walled = JobPricer(blind, "r1", CostModel.from_config({}))
    assert not walled.quote("h2").reachable  # a plan on no robot's map would go straight
    assert planner(world).quote("h2").reachable

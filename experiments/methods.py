"""The allocation methods compared: the market's auctions and the baselines.

- `random`: the paper's baseline, each requested hexagon to a uniformly random robot; each robot
  then maps its hexagons nearest first (`random_given_order`: in the SO's order instead; the
  paper does not say which, so both are reported).
- `greedy_nearest`: no market; whenever a robot is free (by planned time) it takes the open
  hexagon with the shortest planned job from where it stands (`sim.jobs.nearest_first`, decided
  up front on the plan so that it can be executed like every other allocation).
- `auction_sequential`: the market's default: one sealed-bid auction per hexagon in the SO's
  order; every robot bids its marginal price, the cheapest insertion of the hexagon into the
  queue of jobs it already won (`agents.pricing.JobPricer`), the market awards with
  `market.award.award` (the rule the MappingMarket contract applies), and each winner
  re-sequences its queue. `auction_sequential_append`: the same with the simpler pricing that
  appends every won job at the end of the queue (what the agents did before insertion).
- `auction_all_at_once`: every hexagon auctioned at the same time; each robot prices each job
  from its start, not knowing what else it will win; each maps what it won nearest first.
- `auction_all_at_once_award_order`: the same, each robot mapping its wins in the order they
  were awarded (an ablation: the agents insert each win at its cheapest place).
- `auction_ssi`: the literature's sequential single-item auction (every round, every open
  hexagon is bid on and only the cheapest is awarded): a market variant, for comparison.
- `optimal`, `optimal_makespan`: the exact optimum of the plan (`experiments.optimal`).

Methods other than the auctions pay each robot its own marginal quote in its mapping order
(what it would have bid for exactly that route), so contracted totals are comparable.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from agents.pricing import JobPricer, Quote
from experiments.allocation import Allocation, AuctionRecord, Contract, Method
from experiments.optimal import optimal_routes
from experiments.problem import STREAM_COMMIT_ORDER, STREAM_RANDOM_ALLOCATION, Planning, Problem
from market.award import Award, PricingRule, SealedBid, award
from sim.estimate import PlannedJob


@dataclass
class SharedPlanPricer(JobPricer):
    """`agents.pricing.JobPricer` (the robot agent's pricing, unchanged) whose planned jobs
    come from the shared time-zero cache: the same `plan_job` call with the same arguments, made
    once (the SSI auction asks for the same job many times)."""

    planning: Planning | None = None

    def plan_from(self, pose, hexagon_id: str) -> PlannedJob:
        assert self.planning is not None
        return self.planning.job(self.robot_name, pose, hexagon_id)


def robot_planners(
    problem: Problem, planning: Planning, insertion: bool = True
) -> dict[str, JobPricer]:
    """Each robot's own pricing view (the one its agent bids with), at time zero; `insertion`
    False prices appending at the end of the queue only (and keeps the queue in won order)."""
    return {
        r: SharedPlanPricer(
            planning.world,
            r,
            problem.costs[r],
            problem.mode,
            insertion=insertion,
            planning=planning,
        )  # fmt: skip
        for r in problem.robots
    }


def priced_routes(
    problem: Problem, planning: Planning, routes: Mapping[str, Sequence[str]]
) -> tuple[Contract, ...]:
    """Contracts for fixed routes: each robot paid its marginal quote in its mapping order."""
    planners = robot_planners(problem, planning, insertion=False)
    contracts = []
    for robot in problem.robots:
        planner = planners[robot]
        for h in routes.get(robot, ()):
            q = planner.quote(h)
            planner.won(q)
            contracts.append(Contract(h, robot, q.price_microalgo, q.breakdown))
    order = {h: i for i, h in enumerate(problem.hexagons)}
    return tuple(sorted(contracts, key=lambda c: order[c.hexagon]))


def _paid_as_quoted(
    name: str,
    problem: Problem,
    planning: Planning,
    routes: Mapping[str, Sequence[str]],
    t0: float,
    notes: Mapping[str, str] | None = None,
) -> Allocation:
    """The allocation of a method that fixes routes without an auction: every robot listed,
    each paid its own marginal quotes along its route (`priced_routes`)."""
    return Allocation(
        name,
        {r: tuple(routes.get(r, ())) for r in problem.robots},
        priced_routes(problem, planning, routes),
        wall_s=time.perf_counter() - t0,
        notes=dict(notes or {}),
    )


def _in_order(
    planning: Planning, sets: Mapping[str, Sequence[str]], order: str, *, kept: str, what: str
) -> dict[str, tuple[str, ...]]:
    """Each robot's hexagons in its mapping order: nearest first ("nearest"), or as they came
    (`kept`: the SO's order, or the order of the awards)."""
    if order == "nearest":
        return {r: planning.nearest_first(r, s) for r, s in sets.items()}
    if order == kept:
        return {r: tuple(s) for r, s in sets.items()}
    raise ValueError(f"{what} order must be 'nearest' or '{kept}': {order}")


@dataclass(frozen=True)
class RandomAllocation:
    """Each hexagon to a uniformly random robot (the paper's baseline)."""

    order: str = "nearest"  # "nearest": nearest first per robot; "given": the SO's order
    name: str = "random"

    def allocate(self, problem: Problem, planning: Planning) -> Allocation:
        t0 = time.perf_counter()
        rng = problem.rng(STREAM_RANDOM_ALLOCATION)
        picks = rng.integers(0, len(problem.robots), size=len(problem.hexagons))
        sets: dict[str, list[str]] = {r: [] for r in problem.robots}
        for h, i in zip(problem.hexagons, picks, strict=True):
            sets[problem.robots[int(i)]].append(h)
        routes = _in_order(planning, sets, self.order, kept="given", what="random allocation")
        return _paid_as_quoted(self.name, problem, planning, routes, t0, {"order": self.order})


@dataclass(frozen=True)
class GreedyNearest:
    """The free robot (earliest by planned time) takes the open hexagon nearest to it."""

    name: str = "greedy_nearest"

    def allocate(self, problem: Problem, planning: Planning) -> Allocation:
        t0 = time.perf_counter()
        free_at = {r: 0.0 for r in problem.robots}
        pose = {r: planning.start(r) for r in problem.robots}
        routes: dict[str, list[str]] = {r: [] for r in problem.robots}
        left = list(problem.hexagons)
        while left:
            robot = min(problem.robots, key=lambda r: free_at[r])  # ties: the first robot
            jobs = [planning.job(robot, pose[robot], h) for h in left]
            best = min(range(len(left)), key=lambda i: jobs[i].distance_m)
            routes[robot].append(left.pop(best))
            free_at[robot] += jobs[best].time_s
            pose[robot] = jobs[best].end_pose
        return _paid_as_quoted(self.name, problem, planning, routes, t0)


def _sealed_bids(quotes: Mapping[str, Quote], commit_order: Sequence[str]) -> tuple[SealedBid, ...]:
    """The bids as the market sees them: reachable jobs only, in commitment order."""
    return tuple(
        SealedBid(r, quotes[r].price_microalgo, i)
        for i, r in enumerate(commit_order)
        if quotes[r].reachable
    )


def _sealed_auction(
    problem: Problem,
    planners: Mapping[str, JobPricer],
    hexagon: str,
    rng: np.random.Generator,
    rule: PricingRule,
) -> tuple[dict[str, Quote], tuple[SealedBid, ...], Award | None]:
    """One sealed-bid auction of `hexagon`: every robot's quote, the bids in a shuffled
    commitment order (the tie-break), and the contract's award rule applied to them."""
    quotes = {r: p.quote(hexagon) for r, p in planners.items()}
    commit_order = [problem.robots[i] for i in rng.permutation(len(problem.robots))]
    bids = _sealed_bids(quotes, commit_order)
    return quotes, bids, award(bids, problem.max_price_microalgo, rule)


@dataclass
class _AuctionBook:
    """What an auction method has decided so far, kept the same way by every auction method
    so that their allocations compare: the contracts, each auction's record, the unsold."""

    name: str
    rule: PricingRule
    t0: float = field(default_factory=time.perf_counter)
    contracts: list[Contract] = field(default_factory=list)
    auctions: list[AuctionRecord] = field(default_factory=list)
    unallocated: list[str] = field(default_factory=list)

    def record(
        self,
        hexagon: str,
        quotes: Mapping[str, Quote],
        bids: tuple[SealedBid, ...],
        won: Award | None,
    ) -> None:
        self.auctions.append(AuctionRecord(hexagon, bids, won))
        if won is None:
            self.unallocated.append(hexagon)
            return
        breakdown = quotes[won.winner].breakdown
        self.contracts.append(Contract(hexagon, won.winner, won.paid_microalgo, breakdown))

    def allocation(self, routes: Mapping[str, tuple[str, ...]]) -> Allocation:
        return Allocation(
            self.name,
            dict(routes),
            tuple(self.contracts),
            tuple(self.auctions),
            tuple(self.unallocated),
            wall_s=time.perf_counter() - self.t0,
            notes={"rule": self.rule.name.lower()},
        )


def _auction_start(
    method, problem: Problem, planning: Planning, insertion: bool = True
) -> tuple[_AuctionBook, np.random.Generator, dict[str, JobPricer]]:
    """An auction method's book (its clock started), commitment-order stream and planners."""
    rule = problem.rule if method.rule is None else method.rule
    book = _AuctionBook(method.name, rule)
    return book, problem.rng(STREAM_COMMIT_ORDER), robot_planners(problem, planning, insertion)


@dataclass(frozen=True)
class SequentialAuction:
    """One auction per hexagon in the SO's order, priced by marginal cost (the market default:
    the cheapest insertion into the robot's queue; `insertion=False`: appended at its end)."""

    rule: PricingRule | None = None  # None: the problem's rule
    name: str = "auction_sequential"
    insertion: bool = True

    def allocate(self, problem: Problem, planning: Planning) -> Allocation:
        book, rng, planners = _auction_start(self, problem, planning, self.insertion)
        for h in problem.hexagons:
            quotes, bids, won = _sealed_auction(problem, planners, h, rng, book.rule)
            book.record(h, quotes, bids, won)
            if won is not None:
                planners[won.winner].won(quotes[won.winner])
        return book.allocation({r: tuple(p.queue) for r, p in planners.items()})


@dataclass(frozen=True)
class AllAtOnceAuction:
    """Every hexagon auctioned at once; each robot prices each job from its start pose.

    order "nearest": each robot maps what it won nearest first; "award": in the order the jobs
    were awarded (the SO's order), an ablation: a robot that neither knows what else it will
    win nor re-sequences its queue."""

    rule: PricingRule | None = None
    name: str = "auction_all_at_once"
    order: str = "nearest"

    def allocate(self, problem: Problem, planning: Planning) -> Allocation:
        book, rng, planners = _auction_start(self, problem, planning)
        won_sets: dict[str, list[str]] = {r: [] for r in problem.robots}
        for h in problem.hexagons:
            # nobody has won anything yet: every robot prices from its start
            quotes, bids, won = _sealed_auction(problem, planners, h, rng, book.rule)
            book.record(h, quotes, bids, won)
            if won is not None:
                won_sets[won.winner].append(h)
        return book.allocation(
            _in_order(planning, won_sets, self.order, kept="award", what="all-at-once")
        )


@dataclass(frozen=True)
class SsiAuction:
    """Sequential single-item auctions as in the multi-robot routing literature: in each round
    every robot bids its marginal price on every open hexagon, and only the hexagon with the
    cheapest winning bid is awarded (with `award` on that hexagon's bids); the others are bid
    on again next round, from the winners' new future poses. Not what MappingMarket does (one
    auction per job, in the SO's order): it shows what a market that let the cheapest job close
    first would gain. Each robot maps in the order it won."""

    rule: PricingRule | None = None
    name: str = "auction_ssi"

    def allocate(self, problem: Problem, planning: Planning) -> Allocation:
        book, rng, planners = _auction_start(self, problem, planning)
        left = list(problem.hexagons)
        while left:
            best = None
            for h in left:  # in the SO's order: ties go to the job listed first
                quotes, bids, won = _sealed_auction(problem, planners, h, rng, book.rule)
                if won is not None and (best is None or won.winning_bid_microalgo < best[0]):
                    best = (won.winning_bid_microalgo, h, won, bids, quotes)
            if best is None:
                break
            _, h, won, bids, quotes = best
            book.record(h, quotes, bids, won)
            planners[won.winner].won(quotes[won.winner])
            left.remove(h)
        for h in left:
            book.record(h, {}, (), None)
        return book.allocation({r: tuple(p.queue) for r, p in planners.items()})


@dataclass(frozen=True)
class Optimal:
    """The exact optimum of the plan: minimum total distance, or minimum makespan."""

    objective: str = "distance"  # or "makespan"
    max_k: int = 10  # above this the DP over subsets is too slow: the method is skipped
    name: str = "optimal"

    def allocate(self, problem: Problem, planning: Planning) -> Allocation:
        t0 = time.perf_counter()
        routes = optimal_routes(planning, problem.robots, problem.hexagons, self.objective)
        notes = {"objective": self.objective}
        return _paid_as_quoted(self.name, problem, planning, routes, t0, notes)

    def applies(self, problem: Problem) -> bool:
        return len(problem.hexagons) <= self.max_k


METHODS: dict[str, Callable[[], Method]] = {
    "random": lambda: RandomAllocation("nearest", "random"),
    "random_given_order": lambda: RandomAllocation("given", "random_given_order"),
    "greedy_nearest": GreedyNearest,
    "auction_sequential": SequentialAuction,
    "auction_sequential_2nd_price": lambda: SequentialAuction(
        PricingRule.SECOND_PRICE, "auction_sequential_2nd_price"
    ),
    "auction_all_at_once": AllAtOnceAuction,
    "auction_all_at_once_award_order": lambda: AllAtOnceAuction(
        name="auction_all_at_once_award_order", order="award"
    ),
    "auction_sequential_append": lambda: SequentialAuction(
        name="auction_sequential_append", insertion=False
    ),
    "auction_ssi": SsiAuction,
    "optimal": lambda: Optimal("distance", name="optimal"),
    "optimal_makespan": lambda: Optimal("makespan", name="optimal_makespan"),
}


def _fullstack(mode: str, name: str, hold_rounds: int = 0) -> Method:
    """The full-stack mode (`experiments.fullstack`), imported only when asked for."""
    from experiments.fullstack import FullStackAuction, MarketOptions

    return FullStackAuction(MarketOptions(mode=mode, hold_rounds=hold_rounds), name=name)


HOLD_ROUNDS = 12  # 3 s of the block clock: longer than the orderer's pause between two jobs

# The real market (MappingMarket on a devnet, robot agents as processes; `--workers 1`, a grid
# scenario). Kept out of METHODS so that the default method list stays off chain.
FULLSTACK_METHODS: dict[str, Callable[[], Method]] = {
    "auction_fullstack": lambda: _fullstack("sequential", "auction_fullstack"),
    "auction_fullstack_parallel": lambda: _fullstack("parallel", "auction_fullstack_parallel"),
    # the robots gather the order's wins before driving (agents.robot.hold), as the off-chain
    # auctions assume: every auction is decided before anyone moves
    "auction_fullstack_hold": lambda: _fullstack(
        "sequential", "auction_fullstack_hold", HOLD_ROUNDS
    ),
}


def make_methods(names: Sequence[str], optimal_max_k: int = 10) -> list[Method]:
    """Methods by name (`METHODS`, `FULLSTACK_METHODS`); one ValueError naming the first
    unknown name."""
    known = {**METHODS, **FULLSTACK_METHODS}
    out: list[Method] = []
    for n in names:
        if n not in known:
            raise ValueError(f"unknown method {n!r} (known: {', '.join(known)})")
        m = known[n]()
        if isinstance(m, Optimal):
            m = Optimal(m.objective, optimal_max_k, m.name)
        out.append(m)
    return out

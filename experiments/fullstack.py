"""The full-stack mode: allocate by running the real market, not a model of it.

`FullStackAuction` ("auction_fullstack") hands a problem to the market itself: the
MappingMarket contract on a devnet, every robot of the scenario as its own `robot-agent run`
process (its own key and ledger, the problem's depot, motors and cost parameters, bidding and
mapping in its own simulation of the site), and the service orderer in this process
(`agents.orderer.agent.OrdererAgent`), which opens one job per requested hexagon in the
problem's order (sequential single-item auctions by default; `MarketOptions(mode="parallel")`
opens them all at once). A `BlockClock` makes the chain advance with time, as in the demo, so
the round-counted windows pass.

When the order is finished the allocation is read back from what the market left behind:

- the robots' ledgers: which jobs each delivered, the quote it bid with (`JobEntry.quote`), and
  the measured mapping (`metrics.json` in the job's map folder);
- the chain's events: every commitment (its position), revealed price, award and delivery (the
  order of a robot's deliveries is the order it mapped in);
- the chain's blocks: the transactions the run's accounts sent, and their fees.

The runner records it like every other method; because the robots drove, it does not drive
again. One chain and one market app serve all runs of an experiment (`MarketSession`: started
at the first run, stopped at exit, on Ctrl-C and on SIGTERM); each run gets fresh accounts and
folders, so the robots start at their depots with empty ledgers. The mode needs `--workers 1`
and a grid scenario (hexagon ids = the market's cell ids), e.g. sim/scenarios/paper_grid.toml.
"""

from __future__ import annotations

import atexit
import dataclasses
import json
import math
import multiprocessing
import time
import tomllib
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.cost import DEFAULT_COST_FUNCTION, CostBreakdown, CostModel
from agents.make_or_buy import Decision, Order
from agents.orderer.agent import OrdererAgent
from agents.orderer.config import load_orderer_config
from agents.robot.state import JobEntry, RobotState
from deploy.market import MarketConfig
from deploy.network import last_round
from experiments.allocation import (
    Allocation,
    AuctionRecord,
    ChainStats,
    Contract,
    ExperimentError,
    JobOutcome,
)
from experiments.problem import Planning, Problem
from fleet.folder import MarketFolder, RobotSpecEntry, SiteSpec, prepare, toml_text
from fleet.live import MarketSession, SessionError, ensure_alive, say_stderr
from fleet.processes import AgentProcess
from market.award import Award, PricingRule, SealedBid
from market.client import Event, Market, Windows, goldberg_grid
from market.content import LocalContentStore
from market.events import events_in_block, fetch_block, sender
from sim.grid import GoldbergGrid, GridError, frame_for_cells
from sim.robot import RobotSpec
from sim.scenario import Scenario, ScenarioError, scenario_from_dict
from sim.terrain import TerrainParams

NAME = "auction_fullstack"
MARKET_NAME = "ExperimentsMarket"  # the app's name (its own, so it is never another's app)
POLYGON_TOLERANCE_M = 1e-3  # the site the robots load must draw the scenario's cells this well


class FullStackError(ExperimentError):
    """A market run that could not finish (timeout, an agent died, the chain refused)."""


@dataclass(frozen=True)
class MarketOptions:
    """How the market runs. Windows are in rounds; the block clock makes one round per
    `clock_s` (transactions add more)."""

    mode: str = "sequential"  # the orderer's: each job opens when the previous one is awarded
    commit_rounds: int = 8  # the demo's windows
    reveal_rounds: int = 8
    delivery_rounds: int = 4000  # a robot maps its wins one after another: room for a queue
    accept_rounds: int = 200
    min_coverage_permille: int = 900  # what the orderer requires of a delivered map
    clock_s: float = 0.25
    poll_s: float = 0.15  # the agents' tick
    hold_rounds: int = 0  # the robots': 0 = drive at once after a win (agents.robot.hold)
    job_timeout_s: float = 120.0  # budget per requested hexagon (the run's is k times this)
    register_timeout_s: float = 60.0  # robot processes starting and registering

    def __post_init__(self) -> None:
        if self.mode not in ("sequential", "parallel"):
            raise ValueError(f"market mode must be 'sequential' or 'parallel': {self.mode!r}")


# ---------------------------------------------------------------------- the site


def _changed(value: Any, default: Any) -> dict[str, Any]:
    """The fields of a (nested) dataclass that differ from its defaults, as TOML-able data."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(value):
        v, d = getattr(value, f.name), getattr(default, f.name)
        if dataclasses.is_dataclass(v):
            sub = _changed(v, d)
            if sub:
                out[f.name] = sub
        elif v != d:
            out[f.name] = list(v) if isinstance(v, tuple) else v
    return out


def market_grid(config: MarketConfig | None = None) -> GoldbergGrid:
    return goldberg_grid((config or MarketConfig()).grid)


def grid_cells(scenario: Scenario, grid: GoldbergGrid) -> list[int]:
    """The scenario's hexagons as cells of the market's grid, or one clear ScenarioError."""
    ids = [h.id for h in scenario.hexagons]
    hint = (
        f"{NAME} runs the real market, whose jobs are cells of the Moon's Goldberg grid: "
        f"scenario {scenario.name!r} has hexagons {', '.join(ids[:4])}"
        f'{" ..." if len(ids) > 4 else ""}; use a grid scenario ([hexagons] layout = "grid"), '
        "e.g. sim/scenarios/paper_grid.toml"
    )
    if not all(i.isdigit() for i in ids):
        raise ScenarioError(hint)
    cells = [int(i) for i in ids]
    try:
        valid = bool(np.all(grid.is_valid(cells)))
        polygons = frame_for_cells(grid, cells).polygons(cells) if valid else []
    except GridError:
        valid = False
    if not valid or not all(
        p.shape == h.polygon.shape and np.allclose(p, h.polygon, atol=POLYGON_TOLERANCE_M)
        for p, h in zip(polygons, scenario.hexagons, strict=True)
    ):
        raise ScenarioError(hint + f" (these are not cells of GP({grid.m}, {grid.n}) as drawn)")
    return cells


def site_data(scenario: Scenario, grid: GoldbergGrid) -> dict[str, Any]:
    """The scenario as a market site file (agents.site): the same cells, terrain, depots and
    motors, so that every robot process simulates exactly the problem's world."""
    data: dict[str, Any] = {
        "name": scenario.name,
        "seed": scenario.seed,
        "mode": scenario.mode,
        "resolution_m": scenario.resolution_m,
        "margin_m": scenario.margin_m,
        "nav_resolution_m": scenario.nav_resolution_m,
        "physics_dt": scenario.physics_dt,
        "terrain": _changed(scenario.terrain, TerrainParams()),
        "hexagons": {
            "layout": "grid",
            "radius_m": float(grid.radius_m),
            "edge_m": float(grid.nominal_edge_m),
            "cells": grid_cells(scenario, grid),
        },
        "robots": [
            {
                "name": r.name,
                "start": [r.pose.x, r.pose.y, math.degrees(r.pose.theta)],
                **({"spec": spec} if (spec := _changed(r.spec, RobotSpec())) else {}),
            }
            for r in scenario.robots
        ],
    }
    if not data["terrain"]:
        del data["terrain"]
    check_site(scenario, scenario_from_dict(tomllib.loads(toml_text(data)), "the site"))
    return data


def check_site(want: Scenario, got: Scenario) -> None:
    """The site file must rebuild the scenario (else the robots would map another world)."""
    same = (
        [h.id for h in got.hexagons] == [h.id for h in want.hexagons]
        and all(
            np.allclose(a.polygon, b.polygon, atol=POLYGON_TOLERANCE_M)
            for a, b in zip(got.hexagons, want.hexagons, strict=True)
        )
        and got.terrain == want.terrain
        and (got.seed, got.mode, got.resolution_m, got.margin_m, got.nav_resolution_m)
        == (want.seed, want.mode, want.resolution_m, want.margin_m, want.nav_resolution_m)
        and got.physics_dt == want.physics_dt
        and [(r.name, r.spec) for r in got.robots] == [(r.name, r.spec) for r in want.robots]
        and all(
            np.allclose(a.pose.as_list(), b.pose.as_list(), atol=1e-9)
            for a, b in zip(got.robots, want.robots, strict=True)
        )
    )
    if not same:
        raise ScenarioError(f"{NAME}: a site file cannot reproduce scenario {want.name!r}")


def cost_table(model: CostModel) -> dict[str, Any]:
    """A robot's `[cost]` config table for a cost model (agents.robot.config)."""
    p = model.params
    table: dict[str, Any] = {
        f.name: getattr(p, f.name) for f in dataclasses.fields(p) if f.name != "extra"
    }
    if p.extra:
        table["extra"] = dict(p.extra)
    if model.function_path != DEFAULT_COST_FUNCTION:
        table["function"] = model.function_path
    return table


def robot_entries(
    problem: Problem, hold_rounds: int = 0, *, max_bond_microalgo: int | None = None
) -> list[RobotSpecEntry]:
    """Each robot of the problem as one company's robot: depot = its start pose. The model's
    robots bid on every job, so each accepts to risk the market's bond (`max_bond_microalgo`)."""
    bidding = {} if max_bond_microalgo is None else {"max_bond_algo": max_bond_microalgo / 1e6}
    out = []
    for r in problem.scenario.robots:
        out.append(
            RobotSpecEntry(
                name=r.name,
                company=f"{r.name} company",
                depot=(r.pose.x, r.pose.y, math.degrees(r.pose.theta)),
                spec=_changed(r.spec, RobotSpec()),
                cost=cost_table(problem.costs[r.name]),
                mode=problem.scenario.mode,
                hold_rounds=hold_rounds,
                bidding=bidding,
            )
        )
    return out


# ---------------------------------------------------------------------- one chain for all runs


class ExperimentSession(MarketSession):
    """The experiments' market: its own app name and scratch folder, errors as FullStackError."""

    scratch_prefix = "experiments-fullstack-"
    market_name = MARKET_NAME
    label = "fullstack"

    def open(self, say: Callable[[str], None] = say_stderr) -> ExperimentSession:
        try:
            super().open(say)
        except SessionError as exc:
            raise FullStackError(f"{NAME}: {exc}") from None
        return self


_SHARED: ExperimentSession | None = None


def shared_session(say: Callable[[str], None] = say_stderr) -> ExperimentSession:
    """The process's session (a private devnet), started on first use and closed at exit."""
    global _SHARED
    if _SHARED is None:
        _SHARED = ExperimentSession()
        atexit.register(_close_shared)
    return _SHARED.open(say)


def _close_shared() -> None:
    global _SHARED
    if _SHARED is not None:
        _SHARED.close()
        _SHARED = None


# ---------------------------------------------------------------------- one market run


@dataclass
class MarketRun:
    """What one run left behind, as read from the chain and the robots' folders."""

    problem: Problem
    folder: MarketFolder
    jobs: dict[str, int]  # hexagon -> job id
    robot_of: dict[str, str]  # address -> robot name
    ledgers: dict[str, RobotState]  # robot -> its ledger at the end
    events: list[tuple[int, Event]]  # (round, event) of this run's jobs, in chain order
    chain: ChainStats
    registration_transactions: int
    wall_s: float
    notes: dict[str, str] = field(default_factory=dict)


def run_market(
    session: MarketSession,
    problem: Problem,
    site: Mapping[str, Any],
    options: MarketOptions,
) -> MarketRun:
    """Fund fresh accounts, start the robot processes, order the problem's hexagons, follow the
    order to its end, stop the robots, read the chain."""
    algorand, market = session.algorand, session.market
    assert market is not None
    k = len(problem.hexagons)
    bond = market.bond_for(problem.max_price_microalgo)
    folder = prepare(
        session.new_run_dir(),
        algorand,
        session.app_id,
        SiteSpec(cells=list(site["hexagons"]["cells"]), seed=problem.scenario.seed),
        robot_entries(problem, options.hold_rounds, max_bond_microalgo=bond),
        ("so",),
        # a robot may hold every job's bond at once (it wins them all), plus its stake and fees
        robot_funds_microalgo=k * bond + 20_000_000,
        # per job: the budget, plus the job box, mint reserve and fees
        orderer_funds_microalgo=k * (problem.max_price_microalgo + 2_000_000) + 10_000_000,
        poll_s=options.poll_s,
    )
    folder.site_path.write_text(toml_text(site))  # the whole scenario, not only its cells
    robot_of = {p.account.address: p.name for p in folder.robots}
    so = folder.orderer("so")
    accounts = [*robot_of, so.account.address]
    processes: list[AgentProcess] = []

    def check_alive() -> None:
        try:
            ensure_alive(processes)
        except SessionError as exc:
            raise FullStackError(str(exc)) from None

    t0 = time.time()
    try:
        with session.clock(options.clock_s):
            start = last_round(algorand) + 1
            try:
                processes.extend(session.start_robots(folder, options.register_timeout_s))
            except SessionError as exc:
                raise FullStackError(str(exc)) from None
            first = last_round(algorand) + 1
            deposits = -_min_balances(algorand, [*accounts, market.address])
            agent = _orderer(folder, market)
            _place_order(agent, problem, options)
            budget = options.job_timeout_s * k

            def order_done() -> bool:
                agent.step()
                return agent.state.orders[-1].done

            if not _wait(order_done, budget, check_alive):
                jobs = agent.state.jobs.values()
                raise FullStackError(
                    f"the market run did not finish within {options.job_timeout_s:.0f} s per "
                    f"hexagon ({budget:.0f} s for k = {k}): {sum(1 for j in jobs if j.winner)} "
                    f"of {k} jobs awarded, {sum(1 for j in jobs if j.asset)} delivered"
                )
            # the robots note the end of their jobs on their next tick (no more transactions)
            _wait(lambda: _all_settled(_ledgers(folder)), 30.0, check_alive)
            last = last_round(algorand)
            deposits += _min_balances(algorand, [*accounts, market.address])
    finally:
        for p in processes:
            p.stop()
    wall = time.time() - t0
    jobs = {str(cell): job_id for cell, job_id in agent.state.orders[-1].jobs.items()}
    events, transactions, fees, registration = _read_chain(
        algorand, session.app_id, (start, first, last), set(accounts), set(jobs.values())
    )
    return MarketRun(
        problem=problem,
        folder=folder,
        jobs=jobs,
        robot_of=robot_of,
        ledgers=_ledgers(folder),
        events=events,
        chain=ChainStats(transactions, fees, last - first + 1, deposits),
        registration_transactions=registration,
        wall_s=wall,
        notes={"mode": options.mode, "app_id": str(session.app_id)},
    )


def _wait(predicate: Callable[[], Any], timeout_s: float, check: Callable[[], None]) -> bool:
    """Poll `predicate` until it holds (True) or `timeout_s` passes (False); `check` raises
    when waiting is pointless (an agent died)."""
    until = time.time() + timeout_s
    while time.time() < until:
        check()
        if predicate():
            return True
        time.sleep(0.1)
    return False


def _min_balances(algorand: Any, addresses: Sequence[str]) -> int:
    algod = algorand.client.algod
    return sum(int(algod.account_info(a)["min-balance"]) for a in addresses)


def _orderer(folder: MarketFolder, market: Market) -> OrdererAgent:
    """The service orderer, in this process, with its own key and ledger."""
    so = folder.orderer("so")
    market.algorand.account.set_signer_from_account(so.account)
    return OrdererAgent(
        load_orderer_config(so.config_path),
        market.algorand,
        so.account,
        market,
        LocalContentStore(folder.content_dir),
    )


def _place_order(agent: OrdererAgent, problem: Problem, options: MarketOptions) -> None:
    """One job per requested hexagon, in the problem's order, with its budget (the market pays
    first price only: the second-price ablation runs off chain)."""
    if problem.rule is not PricingRule.FIRST_PRICE:
        raise FullStackError("the market pays first price only (second price runs off chain)")
    _, decisions = agent.place_order(
        Order(
            tuple(int(h) for h in problem.hexagons),
            resolution_m=problem.scenario.resolution_m,
            min_coverage_permille=options.min_coverage_permille,
            max_price_microalgo=problem.max_price_microalgo,
        ),
        options.mode,
        Windows(
            commit=options.commit_rounds,
            reveal=options.reveal_rounds,
            delivery=options.delivery_rounds,
            accept=options.accept_rounds,
        ),
    )
    other = [f"{d.cell_id} ({d.decision})" for d in decisions if d.decision is not Decision.MAKE]
    if other:
        raise FullStackError(f"the orderer would not have every cell made: {', '.join(other)}")


def _all_settled(ledgers: Mapping[str, Mapping[str, Any]]) -> bool:
    return all(e.phase.terminal for ledger in ledgers.values() for e in ledger.jobs.values())


def _ledgers(folder: MarketFolder) -> dict[str, RobotState]:
    return {p.name: folder.robot_state(p.name) for p in folder.robots}


def _read_chain(
    algorand: Any,
    app_id: int,
    rounds: tuple[int, int, int],
    accounts: set[str],
    jobs: set[int],
) -> tuple[list[tuple[int, Event]], int, int, int]:
    """The run's market events, and the transactions and fees its accounts sent in rounds
    [first, last]; registration (rounds [start, first)) is counted apart: a one-off per robot,
    not a cost of the jobs. `rounds` = (start, first, last)."""
    start, first, last = rounds
    events: list[tuple[int, Event]] = []
    transactions = fees = registration = 0
    for rnd in range(start, last + 1):
        block = fetch_block(algorand, rnd)
        mine = [s for s in block.get("txns", []) or [] if sender(s) in accounts]
        if rnd < first:
            registration += len(mine)
            continue
        transactions += len(mine)
        fees += sum(int(s["txn"].get("fee", 0)) for s in mine)
        events.extend(
            (rnd, e) for e in events_in_block(block, app_id) if int(e.args.get("job_id", 0)) in jobs
        )
    return events, transactions, fees, registration


# ---------------------------------------------------------------------- the allocation


def bid_breakdown(model: CostModel, entry: JobEntry) -> tuple[CostBreakdown, bool]:
    """The `CostBreakdown` a robot bid with, rebuilt from its ledger entry: its cost model's
    price of the quote's distance, carrying the committed price (the ledger keeps the distance
    to the millimetre, a few microalgo). Also whether the two agree to 0.1 % (if not, the
    robot priced something other than that distance)."""
    rebuilt = model.price(float(entry.quote.get("distance_m", 0.0)))
    price = entry.price or rebuilt.price_microalgo
    agrees = abs(rebuilt.price_microalgo - price) <= max(2, price // 1000)
    return dataclasses.replace(rebuilt, price_microalgo=price), agrees


def _outcome(robot: str, hexagon: str, entry: JobEntry) -> JobOutcome:
    """The measured job: the map folder's metrics.json (as sim.outputs writes it), or the
    figures the robot kept in its ledger."""
    metrics: dict[str, Any] = {}
    if entry.map_dir:
        path = Path(entry.map_dir) / "metrics.json"
        if path.is_file():
            metrics = json.loads(path.read_text())
    figures = metrics or (dataclasses.asdict(entry.result) if entry.result else {})
    return JobOutcome(
        robot=robot,
        hexagon=hexagon,
        distance_m=float(figures["distance_m"]),
        time_s=float(figures["time_s"]),
        energy_j=float(figures["energy_j"]),
        coverage_permille=float(figures["coverage_permille"]),
        complete=bool(metrics.get("complete", True)),
    )


def allocation_of(run: MarketRun, name: str = NAME) -> Allocation:
    """The run as an `Allocation`: auctions from the events, contracts and outcomes from the
    winners' ledgers, routes in the order each robot delivered."""
    problem = run.problem
    by_job: dict[int, list[Event]] = {}
    for _, e in run.events:
        by_job.setdefault(int(e.args["job_id"]), []).append(e)
    entries = {
        (robot, int(job_id)): entry
        for robot, ledger in run.ledgers.items()
        for job_id, entry in ledger.jobs.items()
    }
    auctions, contracts, outcomes, unallocated = [], [], [], []
    delivered_order: list[tuple[int, str, str]] = []  # (position, robot, hexagon)
    position = {
        int(e.args["job_id"]): i for i, (_, e) in enumerate(run.events) if e.name == "Delivered"
    }
    unexplained, failed = [], []
    for h in problem.hexagons:
        job_id = run.jobs.get(h)
        evs = by_job.get(job_id, []) if job_id else []
        seq = {run.robot_of[e.args["bidder"]]: int(e.args["seq"]) for e in evs
               if e.name == "BidCommitted"}  # fmt: skip
        price = {run.robot_of[e.args["bidder"]]: int(e.args["price"]) for e in evs
                 if e.name == "BidRevealed"}  # fmt: skip
        bids = tuple(sorted((SealedBid(r, p, seq[r]) for r, p in price.items()),
                            key=lambda b: b.commit_order))  # fmt: skip
        awarded = next((e for e in evs if e.name == "Awarded"), None)
        award = None
        if awarded is not None:
            winner = run.robot_of[awarded.args["winner"]]
            award = Award(winner, price[winner], int(awarded.args["price"]))
        auctions.append(AuctionRecord(h, bids, award))
        entry = entries.get((award.winner, job_id)) if award else None
        if award is None or entry is None or not entry.phase.delivered:
            unallocated.append(h)
            if award is not None:
                why = entry.reason if entry is not None else "no ledger entry"
                failed.append(f"{h} ({award.winner}: {why})")
            continue
        bid, agrees = bid_breakdown(problem.costs[award.winner], entry)
        if not agrees:
            unexplained.append(h)
        contracts.append(Contract(h, award.winner, award.paid_microalgo, bid))
        outcomes.append(_outcome(award.winner, h, entry))
        delivered_order.append((position.get(job_id, len(position)), award.winner, h))
    routes = {r: [] for r in problem.robots}
    for _, robot, h in sorted(delivered_order):
        routes[robot].append(h)
    notes = dict(run.notes)
    notes["registration_transactions"] = str(run.registration_transactions)
    if failed:
        notes["awarded_not_delivered"] = "; ".join(failed)
    if unexplained:
        notes["bid_not_reproduced"] = " ".join(unexplained)
    return Allocation(
        name,
        {r: tuple(q) for r, q in routes.items()},
        tuple(contracts),
        tuple(auctions),
        tuple(unallocated),
        chain=run.chain,
        outcomes=tuple(outcomes),
        wall_s=run.wall_s,
        notes=notes,
    )


# ---------------------------------------------------------------------- the method


@dataclass
class FullStackAuction:
    """The market's auctions as the deployed system runs them (see the module docstring)."""

    options: MarketOptions = field(default_factory=MarketOptions)
    session: MarketSession | None = None  # None: the process's own devnet, started on first use
    name: str = NAME
    say: Callable[[str], None] = say_stderr

    def allocate(self, problem: Problem, planning: Planning) -> Allocation:
        site = site_data(problem.scenario, market_grid())  # a grid scenario, or one clear error
        if multiprocessing.parent_process() is not None:
            raise FullStackError(
                f"{NAME} runs one devnet for the whole experiment: use --workers 1"
            )
        session = self.session.open(self.say) if self.session else shared_session(self.say)
        k = len(problem.hexagons)
        label = f"[fullstack] run {session.runs + 1} (k = {k}, seed {problem.seed})"
        self.say(f"{label}: {self.options.mode} auctions for {' '.join(problem.hexagons)}")
        try:
            run = run_market(session, problem, site, self.options)
        except Exception as exc:  # (not KeyboardInterrupt: Ctrl-C stops everything quietly)
            raise _failed(session, label, exc) from exc
        allocation = allocation_of(run, self.name)
        c = allocation.chain
        assert c is not None
        self.say(
            f"{label}: {sum(1 for a in allocation.auctions if a.award)}/{k} awarded, "
            f"{len(allocation.contracts)}/{k} delivered, {c.transactions} transactions, "
            f"{c.fees_microalgo / 1e6:.3f} ALGO fees, {c.rounds} rounds, {run.wall_s:.0f} s"
        )
        return allocation


def _failed(session: MarketSession, label: str, exc: Exception) -> FullStackError:
    """One line for the user; the run's folder (agent logs, ledgers, the traceback) is kept."""
    session.keep = True
    run_dir = session.root / f"run-{session.runs:03d}" if session.root else None
    if run_dir is not None and run_dir.is_dir():
        (run_dir / "error.txt").write_text("".join(traceback.format_exception(exc)))
    first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:300]
    if not isinstance(exc, FullStackError):
        first = f"{type(exc).__name__}: {first}"
    return FullStackError(f"{NAME} {label.split('] ', 1)[-1]} failed: {first} (see {run_dir})")

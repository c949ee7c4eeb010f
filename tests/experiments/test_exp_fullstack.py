"""The full-stack mode: the real market (MappingMarket on a private devnet, robot agents as
processes, the orderer agent) allocates a problem, and the runner records what it did."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest

from agents.cost import CostModel, CostParams
from agents.robot.state import JobEntry, JobPhase
from agents.site import load_site
from experiments import fullstack
from experiments.fullstack import (
    NAME,
    ExperimentSession,
    FullStackAuction,
    MarketOptions,
    bid_breakdown,
    cost_table,
    market_grid,
    site_data,
)
from experiments.methods import HOLD_ROUNDS, SequentialAuction
from experiments.problem import Planning, Problem, default_costs
from experiments.runner import run_problem
from fleet.folder import toml_text as site_toml
from market.award import award
from sim.scenario import ScenarioError, default_scenario, load_scenario

ROOT = Path(__file__).resolve().parents[2]
PAPER_GRID = ROOT / "sim" / "scenarios" / "paper_grid.toml"


@pytest.fixture(scope="module")
def grid_scenario():
    return load_scenario(PAPER_GRID)


# ---------------------------------------------------------------------- without a chain


def test_the_site_file_rebuilds_the_scenario(grid_scenario, tmp_path):
    for scenario in (grid_scenario, load_scenario(ROOT / "sim" / "scenarios" / "moon_grid.toml")):
        path = tmp_path / "site.toml"
        path.write_text(site_toml(site_data(scenario, market_grid())))
        site = load_site(path)  # what every robot process loads
        got = site.scenario
        assert [h.id for h in got.hexagons] == [h.id for h in scenario.hexagons]
        assert site.cell_ids == sorted(int(h.id) for h in scenario.hexagons)
        assert got.terrain == scenario.terrain and got.seed == scenario.seed
        assert got.mode == scenario.mode
        for a, b in zip(got.robots, scenario.robots, strict=True):
            assert a.name == b.name and a.spec == b.spec  # moon_grid's r2 has its own motors
            assert a.pose.as_list() == pytest.approx(b.pose.as_list(), abs=1e-9)
    r2 = next(r for r in got.robots if r.name == "r2")
    assert r2.spec.max_speed_mps == 0.18


def test_robot_cost_tables_carry_the_problems_cost_model():
    model = CostModel(CostParams(energy_j_per_m=32.0, margin=0.5, speed_m_per_s=0.18))
    assert CostModel.from_config(cost_table(model)).params == model.params
    assert CostModel.from_config(cost_table(CostModel())).params == CostParams()


def test_the_bid_is_rebuilt_from_the_ledgers_quote():
    model = CostModel()
    exact = model.price(17.5)
    entry = JobEntry(7, JobPhase.REVEALED, price=exact.price_microalgo, quote={"distance_m": 17.5})
    bid, agrees = bid_breakdown(model, entry)
    assert bid == exact and agrees
    far = dataclasses.replace(entry, price=exact.price_microalgo * 2)
    bid, agrees = bid_breakdown(model, far)
    assert bid.price_microalgo == exact.price_microalgo * 2 and not agrees


def test_a_scenario_off_the_grid_is_refused_before_any_chain_starts():
    problem = Problem(default_scenario(), default_costs(["r1", "r2"]), ("h0",), seed=1)
    with pytest.raises(ScenarioError, match="cells of the Moon's Goldberg grid") as err:
        FullStackAuction().allocate(problem, Planning(problem))
    assert "paper_grid.toml" in str(err.value) and "\n" not in str(err.value)
    assert fullstack._SHARED is None  # no devnet was started


def _paper(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "experiments.paper", "--k", "1", "--draws", "1", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )


def test_cli_refuses_the_flower_scenario_in_one_line(tmp_path):
    done = _paper("--methods", NAME, "--workers", "1", "--out", str(tmp_path))
    assert done.returncode == 2
    errors = [line for line in done.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "grid scenario" in errors[0], done.stderr
    assert "Traceback" not in done.stderr


def test_cli_refuses_several_workers_in_one_line(tmp_path):
    done = _paper(
        "--scenario", str(PAPER_GRID), "--methods", f"random,{NAME}", "--workers", "2",
        "--out", str(tmp_path),
    )  # fmt: skip
    assert done.returncode == 1
    assert done.stderr.strip().splitlines()[-1] == f"error: {NAME} runs one devnet for the whole experiment: use --workers 1"  # fmt: skip
    assert "Traceback" not in done.stderr


# ---------------------------------------------------------------------- on a private devnet


@pytest.fixture(scope="module")
def market_run(grid_scenario):
    """Two hexagons, one near each robot, through the whole market; and the off-chain auction
    of the same problem for comparison."""
    ids = [h.id for h in grid_scenario.hexagons]
    problem = Problem(grid_scenario, default_costs(["r1", "r2"]), (ids[4], ids[1]), seed=3)
    lines: list[str] = []
    with ExperimentSession() as session:
        method = FullStackAuction(session=session, say=lines.append)
        records, decisions = run_problem(problem, [method, SequentialAuction()])
        root = session.root
    assert root is not None and not root.exists()  # the devnet is stopped, its folder gone
    return (
        problem,
        {r.method: r for r in records},
        {d.allocation.method: d for d in decisions},
        lines,
    )


@pytest.mark.devnet
@pytest.mark.slow
@pytest.mark.timeout(150)
def test_the_market_allocates_maps_and_is_recorded(market_run):
    problem, records, decisions, lines = market_run
    a = decisions[NAME].allocation
    assert a.unallocated == () and sorted(c.hexagon for c in a.contracts) == sorted(
        problem.hexagons
    )
    # routes and contracts agree: each robot maps exactly the hexagons it was awarded
    for robot, route in a.routes.items():
        assert sorted(route) == sorted(c.hexagon for c in a.contracts if c.robot == robot)
    # the on-chain award is the rule applied to the revealed bids, in commitment order
    assert [x.hexagon for x in a.auctions] == list(problem.hexagons)
    for x in a.auctions:
        assert x.award == award(x.bids, problem.max_price_microalgo, problem.rule)
        assert len({b.commit_order for b in x.bids}) == len(x.bids)
        c = a.contract(x.hexagon)
        assert (c.robot, c.paid_microalgo, c.bid.price_microalgo) == (
            x.award.winner, x.award.paid_microalgo, x.award.winning_bid_microalgo,
        )  # fmt: skip
    # at the first job both robots stand at their depots: they bid what the off-chain planner
    # prices for them (the processes got the problem's depots and cost models)
    off = decisions["auction_sequential"].allocation
    first = {b.bidder: b.price_microalgo for b in a.auctions[0].bids}
    assert first == {b.bidder: b.price_microalgo for b in off.auctions[0].bids}
    # the robots' own measurements, as ordered
    assert sorted((o.robot, o.hexagon) for o in a.outcomes) == sorted(
        (c.robot, c.hexagon) for c in a.contracts
    )
    for o in a.outcomes:
        assert o.complete and o.coverage_permille >= MarketOptions().min_coverage_permille
        assert o.distance_m > 10 and o.energy_j > 0 and o.time_s > 0
    chain = a.chain
    assert chain.transactions > 0 and chain.fees_microalgo >= 1000 * chain.transactions
    assert chain.rounds > 0 and chain.deposits_microalgo > 0
    # recorded without driving again
    rec = records[NAME]
    assert rec.mode == "fullstack" and rec.sim_run == -1 and rec.jobs_incomplete == 0
    assert rec.distance_m == pytest.approx(sum(o.distance_m for o in a.outcomes))
    assert rec.chain_transactions == chain.transactions
    assert rec.contracted_microalgo == sum(c.paid_microalgo for c in a.contracts)
    assert rec.contracted_to_real > 1.5  # the margin: the robots bid twice their cost
    assert any("run 1 (k = 2" in line and "2/2 awarded, 2/2 delivered" in line for line in lines)


@pytest.fixture(scope="module")
def held_run(grid_scenario):
    """Three hexagons that the second robot wins in full, listed so that its cheapest route is
    not the listing's order; robots that hold until the auctions are over, and robots that
    drive at once."""
    problem = Problem(
        grid_scenario,
        default_costs(["r1", "r2"]),
        ("1149015580917", "1149015056629", "1149015056628"),
        seed=5,
    )
    with ExperimentSession() as session:
        held = FullStackAuction(
            MarketOptions(hold_rounds=HOLD_ROUNDS), session=session, name="held"
        )
        at_once = FullStackAuction(session=session, name="at_once")
        _, decisions = run_problem(
            problem,
            [held, at_once, SequentialAuction(), SequentialAuction(insertion=False, name="append")],
        )
    return {d.allocation.method: d.allocation for d in decisions}


@pytest.mark.devnet
@pytest.mark.slow
@pytest.mark.timeout(200)
def test_robots_that_hold_drive_the_routes_the_off_chain_auction_plans(held_run):
    insertion, append = held_run["auction_sequential"].routes, held_run["append"].routes
    assert insertion != append  # the problem re-sequences: otherwise this test shows nothing
    for x in held_run["auction_sequential"].auctions:  # no ties: the winners do not hang on
        assert len({b.price_microalgo for b in x.bids}) == 2  # which process commits first
    # holding until the auctions are over, the live market re-sequences like the model
    assert held_run["held"].routes == insertion
    # driving at once, a robot has mapped its last win before the next auction: it appends
    assert held_run["at_once"].routes == append

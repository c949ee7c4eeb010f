"""The agents' pure parts: marginal-cost pricing, the award rule, when a robot drives, the site,
the robot's ledger."""

from __future__ import annotations

import json
import re
from itertools import permutations
from pathlib import Path

import pytest

from agents.cost import CostModel
from agents.durable import StateFileError, read_json, write_json_atomic
from agents.errors import ConfigError
from agents.pricing import JobPricer
from agents.robot.hold import QuietClock
from agents.robot.state import JobEntry, JobPhase, RobotState, StateStore
from agents.site import load_site, robot_world
from market.award import PricingRule, SealedBid, award
from sim.estimate import plan_job
from sim.scenario import default_scenario
from sim.world import build_world

# ---------------------------------------------------------------- pricing


@pytest.fixture(scope="module")
def world():
    return build_world(default_scenario(seed=7))


def test_a_quote_is_the_cost_function_of_the_planned_distance(world) -> None:
    cost = CostModel.from_config({})
    planner = JobPricer(world, "r1", cost)
    quote = planner.quote("h4")
    planned = plan_job(world, "r1", "h4", "centroids")
    assert quote.breakdown.distance_m == pytest.approx(planned.distance_m)
    assert quote.price_microalgo == cost.price(planned.distance_m).price_microalgo
    assert quote.reachable


def test_pricing_is_marginal_from_where_the_won_jobs_leave_the_robot(world) -> None:
    planner = JobPricer(world, "r1", CostModel.from_config({}))
    from_depot = planner.quote("h3")
    won = planner.quote("h4")
    planner.won(won)
    assert planner.future_pose == won.planned.end_pose
    after = planner.quote("h3")
    # h3 is next to h4: adding it after h4 costs less than going there from the depot ...
    assert after.price_microalgo < from_depot.price_microalgo
    # ... and the quote is exactly the plan from h4's end pose.
    expected = plan_job(world, won.planned.end_pose, "h3", "centroids", robot="r1")
    assert after.breakdown.distance_m == pytest.approx(expected.distance_m)
    planner.mapped("h4")
    assert planner.queue == [] and planner.future_pose == world.robot("r1").estimate()


# ---------------------------------------------------------------- the award rule


def bids(*prices: int) -> list[SealedBid]:
    return [SealedBid(f"b{i}", p, i) for i, p in enumerate(prices)]


def every_order(prices: tuple[int, ...]):
    """The bids in every reveal order (list order) under every commit order: which bidder
    commits first, and which is revealed first."""
    for commits in permutations(range(len(prices))):
        placed = [SealedBid(f"b{i}", p, commits[i]) for i, p in enumerate(prices)]
        for reveals in permutations(placed):
            yield commits, list(reveals)


def test_lowest_price_wins_at_its_own_price() -> None:
    result = award(bids(300, 200, 500), 1_000)
    assert (result.winner, result.winning_bid_microalgo, result.paid_microalgo) == ("b1", 200, 200)
    assert award(bids(0), 1_000).paid_microalgo == 0  # a free offer is an offer
    assert award([], 1_000) is None


@pytest.mark.parametrize(
    "prices", [(500, 500, 500), (600, 500, 500), (500, 600, 500), (500, 500), (400, 500, 400)]
)
def test_ties_go_to_the_earliest_commitment_in_every_order(prices: tuple[int, ...]) -> None:
    """Issue 21: a rule favouring the later reveal (or the later commitment) passed tests that
    tried one order; three equal bids in all 36 commit and reveal orders leave it no room."""
    lowest = min(prices)
    for commits, revealed in every_order(prices):
        tied = [i for i, p in enumerate(prices) if p == lowest]
        earliest = min(tied, key=lambda i: commits[i])
        result = award(revealed, 1_000)
        assert (result.winner, result.paid_microalgo) == (f"b{earliest}", lowest), (
            commits,
            revealed,
        )


@pytest.mark.parametrize("prices", [(700, 500), (500, 700), (700, 500, 600), (600, 700, 500)])
def test_a_new_lowest_bid_displaces_the_old_one_in_either_order(prices: tuple[int, ...]) -> None:
    for _, revealed in every_order(prices):
        result = award(revealed, 1_000)
        assert (result.winner, result.paid_microalgo) == (f"b{prices.index(500)}", 500)


def test_an_unopened_commitment_voids_the_auction() -> None:
    assert award(bids(300, 200), 1_000, unopened=1) is None
    assert award(bids(300, 200), 1_000, unopened=3) is None
    assert award(bids(300, 200), 1_000, unopened=0).winner == "b1"
    assert award([], 1_000, unopened=1) is None


def test_bids_above_max_price_do_not_count() -> None:
    assert award(bids(1_200, 900), 1_000).winner == "b1"
    assert award(bids(1_000), 1_000).winner == "b0"  # max_price itself is a valid price
    assert award(bids(1_200), 1_000) is None


def test_second_price_pays_the_runner_up_or_max_price_alone() -> None:
    """The ablation the off-chain experiments still run (the market itself is first price)."""
    second = PricingRule.SECOND_PRICE
    for _, revealed in every_order((300, 200, 500)):
        result = award(revealed, 1_000, second)
        assert (result.winner, result.winning_bid_microalgo, result.paid_microalgo) == (
            "b1",
            200,
            300,
        )
    for commits, revealed in every_order((200, 200)):
        result = award(revealed, 1_000, second)
        assert (result.winner, result.paid_microalgo) == (f"b{commits.index(0)}", 200)
    assert award(bids(400), 1_000, second).paid_microalgo == 1_000
    assert award(bids(400, 1_200), 1_000, second).paid_microalgo == 1_000  # over budget: no bid
    assert award(bids(300, 200), 1_000, second, unopened=1) is None


# ---------------------------------------------------------------- when a robot drives


def test_without_a_hold_a_robot_drives_as_soon_as_it_wins() -> None:
    clock = QuietClock(hold_rounds=0)
    clock.observe(100, auction_open=True)
    assert clock.may_drive(100, reveal_end=90, delivery_end=4090)


def test_a_holding_robot_waits_for_quiet_rounds_after_the_last_auction() -> None:
    clock = QuietClock(hold_rounds=6)
    for r in range(100, 110):
        clock.observe(r, auction_open=True)  # the order's next job is being auctioned
        assert not clock.may_drive(r, reveal_end=90, delivery_end=4090)
    clock.observe(110, auction_open=False)  # the last award; no new job follows
    assert [clock.may_drive(r, 90, 4090) for r in range(110, 118)] == [False] * 6 + [True] * 2
    clock.observe(118, auction_open=True)  # a new order: quiet again from its end
    assert not clock.may_drive(119, 90, 4090)


def test_a_holding_robot_drives_anyway_at_half_its_delivery_window() -> None:
    clock = QuietClock(hold_rounds=6)
    clock.observe(2000, auction_open=True)  # an auction that never ends
    assert not clock.may_drive(2089, reveal_end=90, delivery_end=4090)
    assert clock.may_drive(2090, reveal_end=90, delivery_end=4090)


# ---------------------------------------------------------------- the site


def write_site(path: Path, layout: str = "grid") -> Path:
    hexagons = (
        '[hexagons]\nlayout = "grid"\nbody = "moon"\nedge_m = 4.0\nnear = [10.0, 20.0]\n'
        if layout == "grid"
        else '[hexagons]\nlayout = "flower"\n'
    )
    path.write_text(
        f'name = "t"\nseed = 3\n{hexagons}'
        '[[robots]]\nname = "a"\nstart = [-11.0, 0.0, 0.0]\n'
        '[[robots]]\nname = "b"\nstart = [11.0, 0.0, 180.0]\n'
    )
    return path


def test_every_robot_process_simulates_the_same_moon(tmp_path: Path) -> None:
    site = load_site(write_site(tmp_path / "site.toml"))
    assert len(site.cell_ids) == 7 and site.hexagon_of(site.cell_ids[0]) == str(site.cell_ids[0])
    assert site.hexagon_of(12345) is None
    world_a, world_b = robot_world(site, "a"), robot_world(site, "b")
    assert list(world_a.robots) == ["a"] and list(world_b.robots) == ["b"]
    terrain_a = [p.tolist() for p in world_a.terrain.polygons]
    assert terrain_a == [p.tolist() for p in world_b.terrain.polygons]
    assert len(world_a.space.shapes) == len(world_b.space.shapes)


def test_a_restarted_robot_starts_where_its_last_job_left_it(tmp_path: Path) -> None:
    from sim.geometry import Pose

    site = load_site(write_site(tmp_path / "site.toml"))
    world = robot_world(site, "a", Pose(1.5, -2.0, 0.5))
    assert world.robot("a").pose == Pose(1.5, -2.0, 0.5)


def test_a_site_must_be_grid_cells(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="layout = 'grid'"):
        load_site(write_site(tmp_path / "site.toml", layout="flower"))
    with pytest.raises(ConfigError, match="no robot named 'c'"):
        load_site(write_site(tmp_path / "s2.toml")).depot("c")


# ---------------------------------------------------------------- the robot's ledger


def test_the_ledger_round_trips_and_belongs_to_one_account(tmp_path: Path) -> None:
    store = StateStore(tmp_path / "state.json")
    state = store.load("r1", "ADDR1", 1001)
    state.set(7, JobEntry(cell_id=42, phase=JobPhase.COMMITTED, price=1234, salt="ab" * 32))
    state.queue.append(7)
    store.save(state)
    again = store.load("r1", "ADDR1", 1001)
    assert again == state
    other = store.load("r1", "ADDR2", 1001)  # another key: a fresh ledger, the old one kept aside
    assert other.jobs == {} and list(tmp_path.glob("state.1001.ADDR1*.json"))


def test_state_files_are_replaced_whole(tmp_path: Path) -> None:
    path = tmp_path / "s.json"
    write_json_atomic(path, {"a": 1})
    write_json_atomic(path, {"a": 2})
    assert read_json(path) == {"a": 2}
    assert [p.name for p in tmp_path.iterdir()] == ["s.json"]  # no temporary left behind
    path.write_text('{"a": ')
    with pytest.raises(StateFileError, match="corrupt"):
        read_json(path)


def test_robot_state_json_is_plain(tmp_path: Path) -> None:
    state = RobotState("r1", "ADDR", 5)
    state.set(1, JobEntry(cell_id=9, phase="won"))
    data = json.loads(json.dumps(state.to_json()))
    assert RobotState.from_json(data) == state


def test_a_version_2_ledger_looks_again_at_the_jobs_its_scan_had_not_passed() -> None:
    """Version 2 kept one `scan_from` (every job below it finished for this robot); version 3
    keeps the jobs looked at (`seen_to`) and those still watched. An old ledger loads with every
    job from its scan_from on to be looked at again once, so nothing it still owes is missed."""
    old = {"robot": "r1", "address": "ADDR", "app_id": 5, "scan_from": 12, "version": 2}
    old["jobs"] = {"14": {"cell_id": 9, "phase": "won"}}
    state = RobotState.from_json(old)
    assert (state.seen_to, state.watching) == (11, [])
    assert state.entry(14).phase == JobPhase.WON
    again = RobotState.from_json(json.loads(json.dumps(state.to_json())))
    assert again == state and "scan_from" not in state.to_json()


def test_the_quiet_spell_line_reads_nothing_from_the_chain() -> None:
    """`run` logs it outside its outage handling: a chain read there made robots exit during a
    devnet outage (found by scripts/soak.py), instead of riding the outage out."""
    from agents.robot.agent import RobotAgent
    from agents.robot.state import RobotState

    class NodeDown:
        def __getattr__(self, name: str):
            raise ConnectionRefusedError("the node is down")

    robot = object.__new__(RobotAgent)
    robot.market = robot.algorand = NodeDown()
    robot.state = RobotState(robot="r", address="A", app_id=1, queue=[4])
    robot._jobs_seen = 7
    line = robot.watching()
    assert (
        line
        == "watching the market: 7 job(s) so far, 0 bid(s) of ours open, 1 won job(s) to map, mapping job 4"
    )


def test_a_defending_robot_appeals_a_failing_report_inside_the_window() -> None:
    """It defended because its own check passed: a report that fails the map goes to the
    arbiter (the orderer's side of the same rule: tests/agents/test_orderer_disputes.py)."""
    from types import SimpleNamespace

    from agents.robot.agent import RobotAgent
    from agents.robot.readiness import Smoothed
    from market.client import DisputeStage, Status

    appeals: list[int] = []
    report = SimpleNamespace(stage=DisputeStage.REPORTED, deadline=100, passed=False)
    robot = object.__new__(RobotAgent)
    robot.address, robot.send_time = "WEST", Smoothed(0.5)
    robot.market = SimpleNamespace(
        dispute=lambda job_id: report, appeal=lambda sender, job_id: appeals.append(job_id)
    )
    entry = JobEntry(cell_id=3, phase=JobPhase.DEFENDED)
    job = SimpleNamespace(status=Status.DISPUTED)
    said = robot._follow_defence(7, job, entry, current=50)
    assert said == "job 7: the audit failed a map our check passes: appealed" and appeals == [7]
    report.passed = True  # a passing report is ours: nothing to appeal
    assert robot._follow_defence(7, job, entry, current=50) is None and appeals == [7]
    report.passed = False  # the window closed: the report decides
    assert robot._follow_defence(7, job, entry, current=150) is None and appeals == [7]


def test_a_fetch_is_tried_again_only_if_another_as_long_ends_before_the_patience_round():
    from agents.orderer.agent import may_fetch_again

    # review window of 100 rounds from a delivery at 1000: patience until 1050
    assert may_fetch_again(began=1000, now=1002, patience_end=1050)  # a quick "no peer"
    assert not may_fetch_again(began=1000, now=1080, patience_end=1050)  # an IPFS timeout
    assert not may_fetch_again(began=1040, now=1046, patience_end=1050)  # would end at 1052
    assert may_fetch_again(began=1040, now=1040, patience_end=1050)
    assert not may_fetch_again(began=1050, now=1050, patience_end=1050)


def test_a_published_status_reads_back_as_written_and_a_torn_one_is_refused(tmp_path):
    from agents.robot.status import RobotStatus, read_status, write_status

    status = RobotStatus(
        name="alpha-1", company="Alpha", address="AL" * 29, app_id=7, round=12, updated=1.5,
        x=1.0, y=-2.0, heading_rad=0.25, last_path=[[0.0, 0.0], [1.0, -2.0]], queue=[3],
        jobs={"3": {"cell_id": 42, "phase": "won", "price": 9, "asset": 0}},
    )  # fmt: skip
    write_status(tmp_path, status)
    assert read_status(tmp_path) == status
    (tmp_path / "status.json").write_text('{"robot": "alpha-1", "pose": [1.0')
    with pytest.raises(ValueError):
        read_status(tmp_path)


# ---------------------------------------------------------------- the jobs' gate (issue 14)


def test_the_orderers_gate_comes_from_its_config(tmp_path: Path) -> None:
    from agents.orderer.agent import OrdererAgent
    from agents.orderer.config import load_orderer_config

    cfg = tmp_path / "so.toml"
    head = 'name = "so"\n[account]\nmnemonic_env = "X"\n[order]\n'
    cfg.with_name("plain.toml").write_text(head)
    plain = load_orderer_config(cfg.with_name("plain.toml")).order
    assert (plain.min_provider_jobs, plain.min_provider_score_bps) == (0, 0)  # no gate
    cfg.write_text(head + "min_provider_jobs = 3\nmin_provider_score = 0.6\n")
    gated = load_orderer_config(cfg)
    assert (gated.order.min_provider_jobs, gated.order.min_provider_score_bps) == (3, 6_000)
    orderer = object.__new__(OrdererAgent)  # its job lines say what the bidders need
    orderer.config = gated
    assert orderer._gate_text() == "; bidders need 3 paid job(s) and a score of 0.6"
    orderer.config = load_orderer_config(cfg.with_name("plain.toml"))
    assert orderer._gate_text() == ""
    for line, words in (
        ("min_provider_score = 1.5", "'min_provider_score' is a score from 0 to 1, got 1.5"),
        ("min_provider_jobs = -1", "'min_provider_jobs' must be >= 0, got -1"),
    ):
        cfg.write_text(head + line + "\n")
        with pytest.raises(ConfigError, match=re.escape(words)):
            load_orderer_config(cfg)


def test_a_robot_passes_a_job_whose_gate_its_record_misses_without_a_commit() -> None:
    """The robot checks its own record against the job's gate before anything is priced or
    paid: one read of its record a round, none for a job without a gate."""
    from types import SimpleNamespace

    from agents.robot.agent import RobotAgent
    from market import client as mk

    fields = [f.name for f in mk.APP_SPEC.structs["Reputation"]]

    class Chain:
        reads = 0
        record = mk.Reputation(**dict.fromkeys(fields, 0))

        def reputation(self, address: str) -> mk.Reputation:
            self.reads += 1
            return self.record

        def __getattr__(self, name: str):  # a commit, or any other call, would be a failure
            raise AssertionError(f"the robot called market.{name}")

    class NoPlanner:
        def quote(self, hexagon):
            raise AssertionError("a gated-out job is not priced")

    chain = Chain()
    robot = object.__new__(RobotAgent)
    robot.market, robot.address, robot._own_record = chain, "ROBOT", None
    robot.state = RobotState(robot="r", address="ROBOT", app_id=1)
    robot.config = SimpleNamespace(max_queue=4, min_orderer_score=0.0, reach_m=0.0)
    robot.site = SimpleNamespace(hexagon_of=lambda cell: "hexagon")
    robot.planner = NoPlanner()
    robot.save = lambda: None

    def job(**gate: int) -> SimpleNamespace:
        detail = mk.Detail(resolution_mm=50, min_coverage=900, **gate)
        return SimpleNamespace(
            status=mk.Status.OPEN, commit_end=20, cell_id=7, orderer="SO", detail=detail
        )

    line = robot._consider(1, job(min_jobs=1), current=10)
    assert line == "job 1: pass (the job asks for 1 paid jobs, our record has 0)"
    assert robot.state.entry(1).phase == JobPhase.PASSED
    line = robot._consider(2, job(min_score_bps=5_001), current=10)
    assert line == "job 2: pass (the job asks for a score of 5001 bps, our record scores 5000)"
    assert chain.reads == 1  # one read in the round
    assert robot._gate_problem(job(), current=11) is None and chain.reads == 1  # no gate
    assert robot._gate_problem(job(min_score_bps=5_000), current=11) is None  # the new prior
    chain.record = mk.Reputation(**{**dict.fromkeys(fields, 0), "accepted": 1})
    assert robot._gate_problem(job(min_jobs=1, min_score_bps=6_666), current=12) is None
    assert chain.reads == 3  # read again in each new round


def test_a_robot_passes_a_hexagon_beyond_its_reach_without_pricing_it() -> None:
    """`[bidding] reach_m`: on a large site each robot serves the part round its depot; a
    hexagon farther off is passed for good, before any quote, fee or bond."""
    from types import SimpleNamespace

    from agents.robot.agent import RobotAgent
    from market import client as mk
    from sim.geometry import Pose

    class NoPlanner:
        def quote(self, hexagon):
            raise AssertionError("a hexagon beyond reach is not priced")

    centres = {"near": (6.0, 8.0), "far": (30.0, 40.0)}  # 10 m and 50 m from the depot
    robot = object.__new__(RobotAgent)
    robot.address = "ROBOT"
    robot.state = RobotState(robot="r", address="ROBOT", app_id=1)
    robot.config = SimpleNamespace(name="r", max_queue=4, min_orderer_score=0.0, reach_m=10.0)
    robot.site = SimpleNamespace(
        hexagon_of=lambda cell: "near" if cell == 1 else "far",
        depot=lambda name: Pose(0.0, 0.0, 0.0),
    )
    robot.world = SimpleNamespace(hexagon=lambda h: SimpleNamespace(centre=centres[h]))
    robot.planner = NoPlanner()
    robot.save = lambda: None
    job = SimpleNamespace(status=mk.Status.OPEN, commit_end=20, cell_id=2, orderer="SO")
    line = robot._consider(5, job, current=10)
    assert line == "job 5: pass (cell 2 is 50 m from our depot, beyond our 10 m reach)"
    assert robot.state.entry(5).phase == JobPhase.PASSED
    assert robot._beyond_reach("near") is None  # 10 m: on the edge, inside
    robot.config.reach_m = 0.0  # the default: the whole site
    assert robot._beyond_reach("far") is None

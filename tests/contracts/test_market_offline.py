"""Every MappingMarket method and each of its rejections, in the algorand-python-testing emulator.

These run the contract's Python source, not its TEAL: fast, and precise about which rule refused a
call. The same lifecycles run the compiled TEAL on a chain in test_market_onchain.py. Each attack
of issue 13 that a rule stops has a test here that shows the attacker gains nothing and the
victim loses nothing (the attack's number is in the docstring).
"""

from __future__ import annotations

import re
from dataclasses import replace
from itertools import permutations

import pytest
from algopy import Account, Bytes, UInt64, arc4
from algopy_testing import algopy_testing_context
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from offline_market import (
    ACCOUNT_MIN_BALANCE,
    BOND_FLOOR,
    CELL,
    CELLS,
    CLIENT_RULES,
    DETAIL,
    GRID,
    RULES,
    STAKE,
    START_ROUND,
    OfflineMarket,
    W,
    arc4_windows,
    bond_of,
    bounds,
    create,
    detail,
    make_rules,
)

from contracts.mapping_market import contract as market_contract
from contracts.mapping_market.contract import MappingMarket
from contracts.mapping_market.types import Grid
from market import client as client

SALT = b"\x5a" * 32
NAME = "Selene Robotics"  # the harness's default robot name
REGISTRATION = client.registration_payment(CLIENT_RULES, NAME)
MAX_PRICE = 5_000_000  # the harness's default job
BOND = bond_of(MAX_PRICE)  # 250,000: the floor (5 % of 5 ALGO is the floor too)
ESCROW = MAX_PRICE + client.MINT_RESERVE
ZERO_ADDRESS = client.encoding.encode_address(bytes(32))
WINDOWS = ("commit", "reveal", "delivery", "accept")
NON_CELLS = [i for i in range(13 << 6) if i not in set(CELLS)]  # GP(3, 1): 3 bits a coordinate


def reject(message: str):
    return pytest.raises(AssertionError, match=re.escape(message))


def registered(market: OfflineMarket, n: int) -> list[Account]:
    robots = [market.account() for _ in range(n)]
    for robot in robots:
        market.register(robot)
    return robots


# ------------------------------------------------------------------ market and providers


def test_create_stores_the_rules_and_the_grid(market: OfflineMarket) -> None:
    assert market.contract.rules.value.bytes == RULES.bytes
    stored = client.decode_struct("Rules", market.contract.rules.value.bytes.value)
    assert stored == CLIENT_RULES
    assert (stored.bond_floor, stored.bond_bps, stored.provider_stake) == (BOND_FLOOR, 500, STAKE)
    assert market.contract.grid.value == GRID
    assert int(market.contract.job_count.value) == 0
    assert market.burned == 0


def test_create_accepts_the_widest_rules(market: OfflineMarket) -> None:
    """The limits themselves are allowed: windows of 1 to 2^32 rounds, a bond of the whole price,
    any coverage, 1 mm cells, and the finest grid whose id check cannot overflow."""
    widest = bounds(1, 2**32)
    rules = make_rules(
        commit=widest,
        reveal=widest,
        delivery=widest,
        accept=widest,
        bond_floor=arc4.UInt64(1),
        bond_bps=arc4.UInt64(10_000),
        provider_stake=arc4.UInt64(0),
        min_coverage=arc4.UInt64(1_000),
        max_resolution_mm=arc4.UInt64(1),
        listing_rounds=arc4.UInt64(2**32),
    )
    fine = Grid(m=arc4.UInt64(2**28 - 3), n=arc4.UInt64(1), radius_m=arc4.UInt64(1))
    app = MappingMarket()
    create(app, fine, rules.copy())
    assert app.rules.value.bytes == rules.bytes and app.grid.value == fine


def _bad_rules() -> list:
    cases = []
    for name in WINDOWS:
        for low, high in ((0, 10), (11, 10), (1, 2**32 + 1)):
            cases.append(
                pytest.param(
                    {name: bounds(low, high)}, "bad window bounds", id=f"{name}-{low}-{high}"
                )
            )
    cases += [
        pytest.param({"bond_floor": arc4.UInt64(0)}, "bonds need a floor", id="floor-0"),
        pytest.param({"bond_bps": arc4.UInt64(10_001)}, "at most 10,000", id="bps-10001"),
        pytest.param({"min_coverage": arc4.UInt64(1_001)}, "per mille", id="coverage-1001"),
        pytest.param({"max_resolution_mm": arc4.UInt64(0)}, "must be positive", id="resolution-0"),
        pytest.param({"listing_rounds": arc4.UInt64(0)}, "bad listing rounds", id="listing-0"),
        pytest.param(
            {"listing_rounds": arc4.UInt64(2**32 + 1)}, "bad listing rounds", id="listing-2^32+1"
        ),
    ]
    return cases


@pytest.mark.parametrize(("change", "message"), _bad_rules())
def test_create_refuses_bad_rules(market: OfflineMarket, change: dict, message: str) -> None:
    """Bounds that would let an orderer choose a zero or an overflowing window (attacks 1-4),
    a free bond, or a quality floor that means nothing, never become a market's rules."""
    with reject(message):
        create(MappingMarket(), GRID.copy(), make_rules(**change))


@pytest.mark.parametrize(
    ("grid", "message"),
    [
        (Grid(m=arc4.UInt64(0), n=arc4.UInt64(1), radius_m=arc4.UInt64(10)), "m >= 1"),
        (Grid(m=arc4.UInt64(2), n=arc4.UInt64(0), radius_m=arc4.UInt64(0)), "radius"),
        (Grid(m=arc4.UInt64(2**28 - 2), n=arc4.UInt64(1), radius_m=arc4.UInt64(1)), "too fine"),
    ],
)
def test_create_refuses_a_degenerate_grid(market: OfflineMarket, grid: Grid, message: str) -> None:
    with reject(message):
        create(MappingMarket(), grid, RULES.copy())


def test_register_provider_takes_the_deposit_and_the_stake(market: OfflineMarket) -> None:
    robot = market.account()
    call = market.register(robot, NAME)
    assert market.provider(robot) == client.Provider(
        registered_round=market.round, open_bids=0, name=NAME
    )
    assert client.provider_deposit(NAME) + STAKE + client.REPUTATION_BOX_MBR == REGISTRATION
    assert market.net[str(robot)] == -REGISTRATION
    assert call.events == [
        client.Event("ProviderRegistered", {"provider": str(robot), "name": NAME, "stake": STAKE})
    ]


def test_register_provider_rejections(market: OfflineMarket) -> None:
    robot = market.account()
    deposit = client.provider_deposit("acme")
    for amount in (deposit, deposit + STAKE - 1, deposit + STAKE + 1):  # the stake is not optional
        with reject("wrong payment amount"):
            pay = market.pay(robot, amount)
            market.call(robot, "register_provider", pay, arc4.String("acme"))
    with reject("name must be 1 to 64 bytes"):
        market.call(robot, "register_provider", market.pay(robot, STAKE), arc4.String(""))
    long_name = "x" * 65
    with reject("name must be 1 to 64 bytes"):
        pay = market.pay(robot, client.registration_payment(CLIENT_RULES, long_name))
        market.call(robot, "register_provider", pay, arc4.String(long_name))
    robot = market.account()  # (the emulator keeps what a failed call wrote: a fresh account)
    market.register(robot, "x" * 64)
    with reject("already registered"):
        market.register(robot, "acme")


def test_unregister_provider_returns_the_stake_and_the_deposit(market: OfflineMarket) -> None:
    robot = market.account()
    market.register(robot, "acme")
    call = market.call(robot, "unregister_provider")
    refund = client.registration_payment(CLIENT_RULES, "acme", new_identity=False)
    assert call.flow.payments == [(str(robot), refund)]
    assert call.events == [
        client.Event("ProviderLeft", {"provider": str(robot), "refunded": refund})
    ]
    # the reputation box stays for good: leaving does not wash a record
    assert market.net[str(robot)] == -client.REPUTATION_BOX_MBR
    assert market.provider(robot) is None
    with reject("not registered"):
        market.call(robot, "unregister_provider")


@pytest.mark.parametrize("ending", ["loser", "unrevealed", "accept", "claim", "reclaim"])
def test_a_provider_leaves_only_once_its_bid_is_settled(market: OfflineMarket, ending: str) -> None:
    """Attack 11: the stake is locked while the robot has a bid open, and each way of settling
    a bid (a loser's or an unrevealed bid's settle_bid, the winner's accept, claim_payment or
    reclaim) releases it, with exactly the bid's own result."""
    so, robot, other = market.account(), *registered(market, 2)
    prices = {"loser": [(robot, 700), (other, 500)], "unrevealed": [(robot, 700), (other, 500)]}
    bids = prices.get(ending, [(robot, 600)])
    reveal = [1] if ending == "unrevealed" else None
    job_id, _ = market.auction(so, bids, reveal)
    assert market.provider(robot).open_bids == 1
    with reject("bids still open"):
        market.call(robot, "unregister_provider")
    if ending in ("loser", "unrevealed"):
        market.settle(so, job_id, robot)
        expected = -BOND if ending == "unrevealed" else 0
    elif ending == "reclaim":
        market.at(market.job(job_id).delivery_end + 1)
        market.reclaim(so, job_id)
        expected = -BOND
    else:
        market.deliver(robot, job_id)
        if ending == "claim":
            market.at(market.job(job_id).accept_end + 1)
            market.claim(robot, job_id)
        else:
            market.accept(so, job_id)
        expected = 600
    assert market.provider(robot).open_bids == 0
    call = market.call(robot, "unregister_provider")
    assert call.flow.payments == [(str(robot), REGISTRATION - client.REPUTATION_BOX_MBR)]
    assert market.net[str(robot)] == expected - client.REPUTATION_BOX_MBR


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("receiver", "other", "payment not to the app"),
        ("sender", "other", "payment not from the caller"),
        ("rekey_to", "other", "rekey-to not allowed"),
        ("close_remainder_to", "other", "close-to not allowed"),
    ],
)
def test_every_received_payment_is_checked(
    market: OfflineMarket, field: str, value: str, message: str
) -> None:
    robot, other = market.account(), market.account()
    pay = market.pay(robot, client.registration_payment(CLIENT_RULES, "acme"), **{field: other})
    with reject(message):
        market.call(robot, "register_provider", pay, arc4.String("acme"))


# ------------------------------------------------------------------ jobs


def test_create_job_records_the_request(market: OfflineMarket) -> None:
    so = market.account()
    windows = client.Windows(commit=3, reveal=4, delivery=5, accept=6)
    job_id = market.create_job(so, cell_id=CELLS[7], max_price=10_000_000, windows=windows)
    assert job_id == 1
    job = market.job(job_id)
    r = market.round
    assert (job.orderer, job.cell_id, job.max_price) == (str(so), CELLS[7], 10_000_000)
    assert job.bond == 500_000  # 5 % of 10 ALGO, above the floor
    assert job.windows == windows
    assert job.status == client.Status.OPEN
    assert (job.grid.m, job.grid.n, job.grid.radius_m) == (3, 1, 1_737_400)
    assert (job.detail.resolution_mm, job.detail.min_coverage) == (50, 900)
    assert (job.created_round, job.commit_end, job.reveal_end) == (r, r + 3, r + 7)
    assert (job.delivery_end, job.accept_end) == (0, 0)  # counted from the award and delivery
    assert job.escrow == 10_000_000 + client.MINT_RESERVE
    assert (job.bids, job.open_bids, job.reveals, job.price, job.asset) == (0, 0, 0, 0, 0)
    assert job.winner == ZERO_ADDRESS
    assert market.net[str(so)] == -client.job_payment(10_000_000)
    assert market.create_job(so) == 2
    assert int(market.contract.job_count.value) == 2


def test_create_job_emits_job_created(market: OfflineMarket) -> None:
    """Windows above 255 rounds: the event's struct argument must decode as numbers."""
    so = market.account()
    windows = client.Windows(commit=300, reveal=400, delivery=500, accept=600)
    pay = market.pay(so, client.job_payment(1_000))
    args = (UInt64(CELL), GRID.copy(), DETAIL.copy(), UInt64(1_000))
    call = market.call(so, "create_job", pay, *args, arc4_windows(windows))
    r = market.round
    assert call.events == [
        client.Event(
            "JobCreated",
            {
                "job_id": 1,
                "orderer": str(so),
                "cell_id": CELL,
                "max_price": 1_000,
                "bond": BOND_FLOOR,
                "commit_end": r + 300,
                "reveal_end": r + 300 + 400,
                "windows": windows,
            },
        )
    ]


@pytest.mark.parametrize(
    ("max_price", "bond"),
    [
        (1, BOND_FLOOR),
        (MAX_PRICE, 250_000),  # 5 % is the floor exactly
        (5_000_199, 250_009),  # 250,009.95 rounded down
        (10_000_000, 500_000),
        (2**64 - 1 - client.MINT_RESERVE - client.JOB_BOX_MBR, None),  # the largest escrow
    ],
)
def test_the_bond_is_the_floor_or_a_share_of_the_price(
    market: OfflineMarket, max_price: int, bond: int | None
) -> None:
    so = market.account()
    job_id = market.create_job(so, max_price=max_price)
    expected = bond if bond is not None else max_price * 500 // 10_000
    assert market.bond(job_id) == expected == bond_of(max_price)


def test_create_job_refuses_an_escrow_that_overflows(market: OfflineMarket) -> None:
    so = market.account()
    too_much = 2**64 - client.MINT_RESERVE - client.JOB_BOX_MBR
    with pytest.raises(OverflowError):
        market.create_job(so, max_price=too_much, payment=market.pay(so, 2**64 - 1))


@pytest.mark.parametrize("name", WINDOWS)
@pytest.mark.parametrize("rounds", [0, 1, 1_001, 2**63, 2**64 - 1])
def test_create_job_refuses_windows_out_of_bounds(
    market: OfflineMarket, name: str, rounds: int
) -> None:
    """Attacks 1-4: an orderer cannot pick a window of one round (its own transaction fills it),
    nor one so long that a deadline overflows or the winner is locked in for good."""
    windows = replace(W, **{name: rounds})
    assert client.windows_problem(CLIENT_RULES, windows) is not None
    with reject(f"{name} window out of bounds"):
        market.create_job(market.account(), windows=windows)


def test_create_job_accepts_windows_at_the_bounds(market: OfflineMarket) -> None:
    so = market.account()
    for rounds in (2, 1_000):
        job_id = market.create_job(so, windows=client.Windows(rounds, rounds, rounds, rounds))
        assert market.job(job_id).windows == client.Windows(rounds, rounds, rounds, rounds)


@pytest.mark.parametrize("cell_id", [*NON_CELLS[:3], NON_CELLS[60], NON_CELLS[-1], 2**64 - 1])
def test_create_job_refuses_ids_that_are_no_cell(market: OfflineMarket, cell_id: int) -> None:
    """Attack 9: a job (and later an NFT and a registry entry) for a cell that does not exist."""
    with reject("not a cell of the grid"):
        market.create_job(market.account(), cell_id=cell_id)


def test_create_job_accepts_cells_of_every_kind(market: OfflineMarket) -> None:
    so = market.account()
    for cell_id in (CELLS[0], CELLS[1], CELLS[len(CELLS) // 2], CELLS[-1]):  # poles and diamonds
        assert market.job(market.create_job(so, cell_id=cell_id)).cell_id == cell_id


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"max_price": 0}, "max_price must be positive"),
        (
            {"detail": detail(0, 900)},
            "positive",
        ),
        (
            {"detail": detail(101, 900)},
            "resolution below the market's",
        ),
        (
            {"detail": detail(50, 499)},
            "coverage below the market's",
        ),
        (
            {"detail": detail(50, 1_001)},
            "per mille",
        ),
        ({"detail": detail(50, 900, min_score_bps=10_001)}, "min_score_bps is at most 10,000"),
        (
            {"grid": Grid(m=arc4.UInt64(3), n=arc4.UInt64(2), radius_m=arc4.UInt64(1_737_400))},
            "not this market's grid",
        ),
    ],
)
def test_create_job_rejections(market: OfflineMarket, change: dict, message: str) -> None:
    with reject(message):
        market.create_job(market.account(), **change)


def test_create_job_accepts_detail_at_the_market_floor(market: OfflineMarket) -> None:
    so = market.account()
    for resolution, coverage in ((100, 500), (1, 1_000)):
        wanted = detail(resolution, coverage)
        job = market.job(market.create_job(so, detail=wanted))
        assert (job.detail.resolution_mm, job.detail.min_coverage) == (resolution, coverage)


def test_create_job_wants_the_exact_escrow(market: OfflineMarket) -> None:
    so = market.account()
    for amount in (client.job_payment(1_000) - 1, client.job_payment(1_000) + 1):
        with reject("wrong payment amount"):
            market.create_job(so, max_price=1_000, payment=market.pay(so, amount))


# ------------------------------------------------------------------ sealed bids


def test_commit_bid_stores_the_commitment_and_takes_the_jobs_bond(market: OfflineMarket) -> None:
    so, (robot,) = market.account(), registered(market, 1)
    job_id = market.create_job(so, max_price=10_000_000)
    call = market.commit(robot, job_id, 900, SALT)
    assert call.value == 0
    bid = market.bid(job_id, robot)
    assert bid.commitment == client.commitment(job_id, str(robot), 900, SALT)
    assert (bid.seq, bid.revealed, bid.price) == (0, False, 0)
    job = market.job(job_id)
    assert (job.bids, job.open_bids) == (1, 1)
    assert market.provider(robot).open_bids == 1
    assert market.net[str(robot)] == -REGISTRATION - 500_000 - client.BID_BOX_MBR
    assert call.events == [
        client.Event("BidCommitted", {"job_id": job_id, "bidder": str(robot), "seq": 0})
    ]
    market.commit(robot, market.create_job(so), 900, SALT)  # a second job's bid counts too
    assert market.provider(robot).open_bids == 2


def test_commit_bid_rejections(market: OfflineMarket) -> None:
    so, stranger = market.account(), market.account()
    robot, late, too_late = registered(market, 3)
    job_id = market.create_job(so, max_price=10_000_000)
    with reject("not a registered provider"):
        market.commit(stranger, job_id, 1, SALT)
    with reject("no such job"):
        market.commit(robot, job_id + 1, 1, SALT, bond=500_000)
    for bond in (BOND_FLOOR, 500_000 - 1, 500_000 + 1):  # the job's bond, not the floor
        with reject("wrong payment amount"):
            market.commit(robot, job_id, 1, SALT, bond=bond)
    market.commit(robot, job_id, 1, SALT)
    with reject("one bid per bidder per job"):
        market.commit(robot, job_id, 2, SALT)
    market.at(market.job(job_id).commit_end)
    market.commit(late, job_id, 1, SALT)  # the last round of the window
    market.at(market.job(job_id).commit_end + 1)
    with reject("commit window closed"):
        market.commit(too_late, job_id, 1, SALT)


def test_the_orderer_cannot_bid_on_its_own_job(market: OfflineMarket) -> None:
    """Attack 7: an orderer that is also a registered robot cannot bid on its job (to learn the
    sealed prices and cancel the auction for a fee); from a second account, see below."""
    (so,) = registered(market, 1)
    job_id = market.create_job(so)
    with reject("the orderer cannot bid on its own job"):
        market.commit(so, job_id, 0, SALT)
    assert market.job(job_id).bids == 0


def test_the_bidders_gate_reads_the_bidders_record(market: OfflineMarket) -> None:
    """Issue 14: a new identity (its record all zeros, or no record box at all) has no paid job
    and scores 5,000; a job's gate refuses it below those, before any money moves. The devnet
    tests: test_market_gate.py."""
    so = market.account()
    (robot,) = registered(market, 1)
    jobs = market.create_job(so, detail=detail(50, 900, min_jobs=1))
    with reject("too few paid jobs for the job's gate"):
        market.commit(robot, jobs, 1, SALT)
    score = market.create_job(so, detail=detail(50, 900, min_score_bps=5_001))
    with reject("score below the job's gate"):
        market.commit(robot, score, 1, SALT)
    assert market.job(jobs).bids == market.job(score).bids == 0
    prior = market.create_job(so, detail=detail(50, 900, min_score_bps=5_000))
    record = b"r" + robot.bytes.value
    assert market.box_value(record) == bytes(48)  # registration made it, all zeros
    market.ctx.ledger.delete_box(market.app, record)
    assert market.box_value(record) is None
    market.commit(robot, prior, 1, SALT)  # no record box counts as zeros: 5,000 passes
    assert market.bid(prior, robot) is not None


def test_reveal_bid_checks_window_commitment_and_price(market: OfflineMarket) -> None:
    so = market.account()
    robot, other = registered(market, 2)
    start = market.round
    job_id = market.create_job(so, max_price=1_000)
    market.commit(robot, job_id, 1_001, SALT)  # above max_price: can never be revealed
    market.commit(other, job_id, 700, SALT)
    with reject("reveal window not open yet"):
        market.reveal(other, job_id, 700, SALT)
    market.at(start + W.commit + 1)
    with reject("no bid from the caller"):
        market.reveal(market.account(), job_id, 700, SALT)
    with reject("does not match the commitment"):
        market.reveal(other, job_id, 701, SALT)
    with reject("does not match the commitment"):
        market.reveal(other, job_id, 700, b"\x00" * 32)
    with reject("price above max_price"):
        market.reveal(robot, job_id, 1_001, SALT)
    call = market.reveal(other, job_id, 700, SALT)
    assert call.events == [
        client.Event("BidRevealed", {"job_id": job_id, "bidder": str(other), "price": 700})
    ]
    assert market.bid(job_id, other).revealed and market.bid(job_id, other).price == 700
    with reject("already revealed"):
        market.reveal(other, job_id, 700, SALT)
    market.at(start + W.commit + W.reveal + 1)
    with reject("reveal window closed"):
        market.reveal(robot, job_id, 1_001, SALT)
    market.close(so, job_id)
    with reject("auction closed"):
        market.reveal(robot, job_id, 1_001, SALT)


def test_close_auction_awards_the_lowest_price_at_its_own_price(market: OfflineMarket) -> None:
    """First price only (attack 5: a second price can be set by the orderer's shills)."""
    so, robots = market.account(), registered(market, 3)
    job_id, call = market.auction(so, list(zip(robots, [800, 600, 700], strict=True)))
    job = market.job(job_id)
    assert job.status == client.Status.AWARDED
    assert (job.winner, job.price, job.reveals) == (str(robots[1]), 600, 3)
    assert job.delivery_end == market.round + W.delivery
    assert call.events == [
        client.Event(
            "Awarded",
            {
                "job_id": job_id,
                "winner": str(robots[1]),
                "price": 600,
                "delivery_end": market.round + W.delivery,
            },
        )
    ]


def test_the_delivery_window_counts_from_the_award(market: OfflineMarket) -> None:
    """Attack 2: the orderer closing the auction in its first possible round cannot shorten the
    delivery window, and a late close cannot eat it either."""
    so, (robot,) = market.account(), registered(market, 1)
    job_id = market.create_job(so)
    market.commit(robot, job_id, 100, SALT)
    market.at(market.job(job_id).commit_end + 1)
    market.reveal(robot, job_id, 100, SALT)
    closing = market.job(job_id).reveal_end + 500
    market.at(closing)
    assert market.close(market.account(), job_id).events[0].args["delivery_end"] == closing + 20
    market.at(closing + W.delivery)
    assert market.deliver(robot, job_id).events[0].name == "Delivered"


@pytest.mark.parametrize("order", list(permutations(range(3))))
@pytest.mark.parametrize(
    ("prices", "winner"),
    [((500, 500, 500), 0), ((600, 500, 500), 1), ((500, 600, 500), 0), ((600, 600, 500), 2)],
)
def test_ties_go_to_the_earliest_commitment_in_every_reveal_order(
    market: OfflineMarket, order: tuple[int, ...], prices: tuple[int, ...], winner: int
) -> None:
    """Issue 21: "ties go to the later reveal" survived a tie test that revealed in one order.
    Three bids in each of the six reveal orders leave no rule but the right one standing."""
    so, robots = market.account(), registered(market, 3)
    bids = list(zip(robots, prices, strict=True))
    job_id, call = market.auction(so, bids, reveal=list(order))
    assert call.events[0].name == "Awarded"
    assert call.events[0].args["winner"] == str(robots[winner])
    assert call.events[0].args["price"] == prices[winner]
    job = market.job(job_id)
    assert (job.winner, job.best_price, job.best_seq) == (
        str(robots[winner]),
        prices[winner],
        winner,
    )


@pytest.mark.parametrize("prices", [(700, 500), (500, 700)])
@pytest.mark.parametrize("order", [(0, 1), (1, 0)])
def test_a_new_lowest_bid_displaces_the_old_one_in_either_reveal_order(
    market: OfflineMarket, prices: tuple[int, int], order: tuple[int, int]
) -> None:
    """After each reveal the job names the lowest bid so far; a lower one revealed later takes its
    place whichever was committed first, a higher one never does."""
    so, robots = market.account(), registered(market, 2)
    job_id = market.create_job(so)
    for i, robot in enumerate(robots):
        market.commit(robot, job_id, prices[i], market.salt(i))
    market.at(market.job(job_id).commit_end + 1)
    lowest = None
    for i in order:
        market.reveal(robots[i], job_id, prices[i], market.salt(i))
        if lowest is None or prices[i] < prices[lowest]:
            lowest = i
        job = market.job(job_id)
        assert (job.winner, job.best_price, job.best_seq) == (
            str(robots[lowest]),
            prices[lowest],
            lowest,
        )
    market.at(market.job(job_id).reveal_end + 1)
    cheaper = prices.index(500)
    assert market.close(so, job_id).events[0].args["winner"] == str(robots[cheaper])
    assert market.job(job_id).price == 500


def test_close_auction_rejections_and_expiry_without_bids(market: OfflineMarket) -> None:
    so = market.account()
    start = market.round
    job_id = market.create_job(so)
    with reject("no such job"):
        market.close(so, job_id + 1)
    market.at(start + W.commit + W.reveal)
    with reject("reveal window still open"):
        market.close(so, job_id)
    market.at(start + W.commit + W.reveal + 1)
    call = market.close(market.account(), job_id)  # anyone may close
    assert call.events == [
        client.Event("Expired", {"job_id": job_id, "orderer": str(so), "bids": 0, "reveals": 0})
    ]
    assert market.job(job_id).status == client.Status.EXPIRED
    with reject("auction already closed"):
        market.close(so, job_id)


@pytest.mark.parametrize("fault", ["never", "wrong_salt", "above_max_price"])
def test_one_unopened_commitment_voids_the_auction(market: OfflineMarket, fault: str) -> None:
    """A commitment never revealed, revealed wrongly, or for a price that cannot be revealed:
    nobody wins, although a lower valid price was revealed."""
    so, (honest, faulty) = market.account(), registered(market, 2)
    job_id = market.create_job(so, max_price=1_000)
    market.commit(honest, job_id, 100, SALT)
    market.commit(faulty, job_id, 1_001 if fault == "above_max_price" else 900, SALT)
    market.at(market.job(job_id).commit_end + 1)
    market.reveal(honest, job_id, 100, SALT)
    if fault == "wrong_salt":
        with reject("does not match the commitment"):
            market.reveal(faulty, job_id, 900, bytes(32))
    elif fault == "above_max_price":
        with reject("price above max_price"):
            market.reveal(faulty, job_id, 1_001, SALT)
    market.at(market.job(job_id).reveal_end + 1)
    call = market.close(so, job_id)
    assert call.events == [
        client.Event("Expired", {"job_id": job_id, "orderer": str(so), "bids": 2, "reveals": 1})
    ]
    assert market.job(job_id).status == client.Status.EXPIRED


def _selective_reveal(market: OfflineMarket, attacker_prices: list[int], honest_price: int):
    """One party commits several prices from as many accounts, an honest robot reveals, and the
    party opens only the price just below the honest one."""
    so = market.account()
    attacker = registered(market, len(attacker_prices))
    (honest,) = registered(market, 1)
    market.net.clear()
    robots = [*zip(attacker, attacker_prices, strict=True), (honest, honest_price)]
    opened = max(i for i, p in enumerate(attacker_prices) if p < honest_price)
    job_id, call = market.auction(so, robots, reveal=[len(attacker), opened], max_price=10_000_000)
    for robot in (*attacker, honest):
        market.settle(market.account(), job_id, robot)
    market.reclaim(market.account(), job_id)
    return so, attacker, honest, job_id, call


def test_selective_reveal_wins_nothing_and_burns_the_discarded_bonds(market: OfflineMarket) -> None:
    """Attack 6: commits of 1, 2, 3 and 3.9 ALGO from four accounts, the competitor reveals 4,
    only 3.9 is opened. The auction is void: nobody is paid, the three sealed bonds burn."""
    prices = [1_000_000, 2_000_000, 3_000_000, 3_900_000]
    so, attacker, honest, job_id, call = _selective_reveal(market, prices, 4_000_000)
    bond = bond_of(10_000_000)
    assert bond == 500_000  # 5 % of what is at stake, not a flat fee
    assert call.events[0] == client.Event(
        "Expired", {"job_id": job_id, "orderer": str(so), "bids": 5, "reveals": 2}
    )
    assert sum(market.net[str(a)] for a in attacker) == -3 * bond
    assert market.net[str(honest)] == 0  # the victim loses nothing
    assert market.net[str(so)] == 0  # and the orderer gains nothing from the forfeits
    assert market.burned == 3 * bond
    assert not market.has_job(job_id)


def test_an_orderers_shills_cannot_set_the_price_and_pay_for_trying(market: OfflineMarket) -> None:
    """Attack 5: the orderer's shill accounts commit between the honest prices and open only
    the one just above the lowest honest bid. First price pays the winner its own price
    whatever others bid; and the shills left sealed void the auction and burn."""
    so, (low, high, shill_a, shill_b) = market.account(), registered(market, 4)
    bids = [(low, 3_000_000), (high, 4_000_000), (shill_a, 3_050_000), (shill_b, 3_500_000)]
    job_id, call = market.auction(so, bids, max_price=5_000_000)
    assert call.events[0].args["winner"] == str(low)
    assert call.events[0].args["price"] == 3_000_000  # not 3.05: the shill set nothing
    market.net.clear()
    job_id, call = market.auction(so, bids, reveal=[0, 1, 2], max_price=5_000_000)
    assert call.events[0].name == "Expired"
    for robot in (low, high, shill_a, shill_b):
        market.settle(so, job_id, robot)
    market.reclaim(so, job_id)
    assert market.net[str(so)] + market.net[str(shill_a)] + market.net[str(shill_b)] == -BOND
    assert market.net[str(low)] == market.net[str(high)] == 0
    assert market.burned == BOND


def test_an_orderers_second_account_that_wins_and_walks_away_loses_its_bond(
    market: OfflineMarket,
) -> None:
    """Attack 7: the orderer bids 0 from a second account, learns every sealed price, never
    delivers and reclaims. The escrow comes back, the second account's bond is burned."""
    so, (honest, second) = market.account(), registered(market, 2)
    market.net.clear()
    job_id, call = market.auction(so, [(honest, 3_000_000), (second, 0)])
    assert call.events[0].args["winner"] == str(second)
    market.settle(so, job_id, honest)
    market.at(market.job(job_id).delivery_end + 1)
    market.reclaim(so, job_id)
    assert market.net[str(so)] + market.net[str(second)] == -BOND
    assert market.net[str(honest)] == 0
    assert market.burned == BOND


# ------------------------------------------------------------------ settling bids


def test_settle_bid_after_an_award_refunds_the_losers(market: OfflineMarket) -> None:
    so = market.account()
    winner, loser = registered(market, 2)
    job_id = market.create_job(so)
    with reject("auction not closed"):
        market.settle(so, job_id, loser)
    market.net.clear()
    job_id, _ = market.auction(so, [(winner, 100), (loser, 200)])
    with reject("the winner's bond is settled with the job"):
        market.settle(so, job_id, winner)
    with reject("no such bid"):
        market.settle(so, job_id, so)
    call = market.settle(market.account(), job_id, loser)  # anyone may settle
    assert call.flow.payments == [(str(loser), BOND + client.BID_BOX_MBR)]
    assert call.events == [
        client.Event(
            "BidSettled", {"job_id": job_id, "bidder": str(loser), "refunded": BOND, "burned": 0}
        )
    ]
    assert market.net[str(loser)] == 0
    assert market.bid(job_id, loser) is None
    assert market.job(job_id).open_bids == 1 and market.burned == 0
    with reject("no such bid"):
        market.settle(so, job_id, loser)


def test_an_expired_jobs_bids_are_all_settled_and_only_sealed_bonds_burn(
    market: OfflineMarket,
) -> None:
    """Attack 3: a bond lost for want of a reveal is burned, not paid to the orderer that might
    have crowded the reveal window. The lowest revealer of a void auction gets its bond back."""
    so = market.account()
    lowest, higher, silent = registered(market, 3)
    market.net.clear()
    job_id, _ = market.auction(so, [(lowest, 100), (higher, 200), (silent, 50)], reveal=[1, 0])
    assert market.job(job_id).winner == ZERO_ADDRESS  # the lowest revealed, yet nobody won
    call = market.settle(so, job_id, lowest)
    assert call.flow.payments == [(str(lowest), BOND + client.BID_BOX_MBR)]
    assert call.events[0].args == {
        "job_id": job_id,
        "bidder": str(lowest),
        "refunded": BOND,
        "burned": 0,
    }
    market.settle(so, job_id, higher)
    call = market.settle(so, job_id, silent)
    assert call.flow.payments == [(str(silent), client.BID_BOX_MBR)]
    assert call.events[0].args == {
        "job_id": job_id,
        "bidder": str(silent),
        "refunded": 0,
        "burned": BOND,
    }
    assert market.burned == BOND
    call = market.reclaim(so, job_id)
    assert call.flow.payments == [(str(so), ESCROW + client.JOB_BOX_MBR)]
    assert call.events == [
        client.Event(
            "Reclaimed", {"job_id": job_id, "orderer": str(so), "amount": ESCROW, "burned": 0}
        )
    ]
    assert (market.net[str(so)], market.net[str(lowest)], market.net[str(higher)]) == (0, 0, 0)
    assert market.net[str(silent)] == -BOND
    assert not market.has_job(job_id)


def test_the_lowest_revealer_of_an_expired_job_is_refunded_after_the_reclaim(
    market: OfflineMarket,
) -> None:
    """Anyone may close and reclaim a void auction at once. The bid that revealed the lowest
    price is no winner's bid and must still be settled after that: its bond, its bid deposit,
    its stake and the job box's deposit would otherwise be locked for good."""
    so = market.account()
    lowest, silent = registered(market, 2)
    market.net.clear()
    job_id, _ = market.auction(so, [(lowest, 100), (silent, 50)], reveal=[0])
    market.reclaim(market.account(), job_id)
    market.settle(so, job_id, silent)
    call = market.settle(so, job_id, lowest)
    assert call.flow.payments == [
        (str(lowest), BOND + client.BID_BOX_MBR),
        (str(so), client.JOB_BOX_MBR),
    ]
    assert not market.has_job(job_id)
    assert market.provider(lowest).open_bids == 0
    assert (market.net[str(so)], market.net[str(lowest)]) == (0, 0)


def test_a_closed_bidder_account_cannot_block_the_settlement(market: OfflineMarket) -> None:
    """A bidder that never reveals and closes its account: its deposit refund could not be paid
    (below the minimum balance), so it is burned with the bond, and the job still ends."""
    so, (silent,) = market.account(), registered(market, 1)
    job_id, _ = market.auction(so, [(silent, 10)], reveal=[])
    market.reclaim(so, job_id)
    market.close_account(silent)
    call = market.settle(so, job_id, silent)
    assert call.flow.payments == [(str(so), client.JOB_BOX_MBR)]
    assert call.events[0].args["refunded"] == 0
    assert call.events[0].args["burned"] == BOND + client.BID_BOX_MBR  # the event says all of it
    assert market.burned == BOND + client.BID_BOX_MBR
    assert not market.has_job(job_id)


def test_a_closed_loser_account_is_refunded_when_the_refund_reopens_it(
    market: OfflineMarket,
) -> None:
    """A revealed loser's refund (bond and deposit, above the minimum balance) reopens a closed
    account; with a bond too small for that (floor 1), it is burned instead of failing."""
    so, (winner, loser) = market.account(), registered(market, 2)
    job_id = market.awarded_job(so, [(winner, 100), (loser, 200)])
    market.close_account(loser)
    assert BOND + client.BID_BOX_MBR >= ACCOUNT_MIN_BALANCE
    assert market.settle(so, job_id, loser).flow.payments == [
        (str(loser), BOND + client.BID_BOX_MBR)
    ]
    assert market.burned == 0


def test_a_refund_too_small_to_reopen_a_closed_account_is_burned() -> None:
    """With a bond of 1 a loser's refund is below the minimum balance: a closed account cannot
    take it, so it is burned instead of failing the settlement (or going to the orderer)."""
    with algopy_testing_context() as ctx:
        market = OfflineMarket(ctx, make_rules(bond_floor=arc4.UInt64(1), bond_bps=arc4.UInt64(0)))
        so, (winner, loser) = market.account(), registered(market, 2)
        job_id = market.awarded_job(so, [(winner, 100), (loser, 200)])
        market.close_account(loser)
        call = market.settle(so, job_id, loser)
        assert call.flow.payments == []
        assert call.events[0].args == {
            "job_id": job_id,
            "bidder": str(loser),
            "refunded": 0,
            "burned": 1 + client.BID_BOX_MBR,  # its bond and deposit, which it could not take
        }
        assert market.burned == 1 + client.BID_BOX_MBR


# ------------------------------------------------------------------ delivery and payment


def _awarded(market: OfflineMarket, price: int = 1_000_000, **job) -> tuple[Account, Account, int]:
    so, (robot,) = market.account(), registered(market, 1)
    job_id = market.awarded_job(so, [(robot, price)], **job)
    return so, robot, job_id


def test_deliver_mints_the_arc19_nft_and_leaves_the_registry_alone(market: OfflineMarket) -> None:
    so, robot, job_id = _awarded(market, cell_id=CELLS[-1])
    digest, content = bytes(range(32)), b"\x77" * 32
    call = market.deliver(robot, job_id, digest, content, 990, 25)
    (asset_id,) = call.flow.created
    assert call.value == asset_id
    asset = market.ctx.ledger.get_asset(asset_id)
    assert int(asset.total) == 1 and int(asset.decimals) == 0
    assert asset.unit_name.value == b"HEXMAP"
    assert asset.name.value == f"HexMap {CELLS[-1]}@arc3".encode()
    assert asset.url.value == b"template-ipfs://{ipfscid:0:dag-pb:reserve:sha2-256}"
    assert asset.reserve.bytes.value == digest
    assert asset.metadata_hash.value == digest
    assert asset.manager == market.app.address
    assert str(asset.freeze) == str(asset.clawback) == ZERO_ADDRESS
    assert market.registry(CELLS[-1]) is None  # only a paid job writes the registry
    job = market.job(job_id)
    assert job.status == client.Status.DELIVERED and job.asset == asset_id
    assert (job.content_hash, job.coverage, job.resolution_mm) == (content, 990, 25)
    assert job.accept_end == market.round + W.accept
    assert job.escrow == MAX_PRICE + client.REGISTRY_BOX_MBR  # the NFT's balance is spent
    assert [e.name for e in call.events] == ["Delivered"]
    assert call.events[0].args["cid_digest"] == digest
    assert call.events[0].args["cell_id"] == CELLS[-1]


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"coverage": 899}, "coverage below the order"),
        ({"coverage": 1_001}, "coverage is per mille"),
        ({"resolution_mm": 0}, "resolution must be positive"),
        ({"resolution_mm": 51}, "resolution coarser than the order"),
        ({"cid_digest": bytes(32)}, "empty CID digest"),
    ],
)
def test_deliver_checks_the_order(market: OfflineMarket, change: dict, message: str) -> None:
    _, robot, job_id = _awarded(market)
    with reject(message):
        market.deliver(robot, job_id, **change)


def test_deliver_only_by_the_winner_in_time(market: OfflineMarket) -> None:
    so, (robot,) = market.account(), registered(market, 1)
    job_id = market.create_job(so)
    with reject("not awaiting delivery"):
        market.deliver(robot, job_id)
    job_id = market.awarded_job(so, [(robot, 10)])
    with reject("only the winner delivers"):
        market.deliver(market.account(), job_id)
    market.at(market.job(job_id).delivery_end + 1)
    with reject("delivery deadline passed"):
        market.deliver(robot, job_id)


def test_accept_pays_everyone_records_the_map_and_deletes_the_boxes(market: OfflineMarket) -> None:
    so, robot, job_id = _awarded(market, price=1_200_000)
    asset_id = market.deliver(robot, job_id).value
    with reject("only the orderer accepts"):
        market.accept(robot, job_id)
    call = market.accept(so, job_id)
    assert call.flow.transfers == [(str(so), asset_id, 1)]
    assert call.flow.payments == [
        (str(robot), 1_200_000 + BOND + client.BID_BOX_MBR),
        (str(so), MAX_PRICE - 1_200_000 + client.JOB_BOX_MBR),  # the registry deposit is spent
    ]
    assert call.events == [
        client.Event("Recorded", {"cell_id": CELL, "asset": asset_id, "job_id": job_id}),
        client.Event(
            "Paid",
            {
                "job_id": job_id,
                "winner": str(robot),
                "amount": 1_200_000 + BOND + client.BID_BOX_MBR,
                "burned": 0,
            },
        ),
        client.Event("Accepted", {"job_id": job_id, "orderer": str(so), "asset": asset_id}),
    ]
    assert market.registry(CELL) == client.MapRecord(
        asset=asset_id, job_id=job_id, coverage=950, resolution_mm=40
    )
    assert not market.has_job(job_id)
    assert market.bid(job_id, robot) is None
    # What the orderer paid in the end: the price and the lasting NFT and registry balances.
    assert market.net[str(so)] == -(1_200_000 + client.MINT_RESERVE)
    assert market.net[str(robot)] == 1_200_000 - REGISTRATION
    with reject("no such job"):
        market.accept(so, job_id)


def test_accept_before_delivery_is_refused(market: OfflineMarket) -> None:
    so, _, job_id = _awarded(market)
    with reject("nothing delivered"):
        market.accept(so, job_id)


def test_claim_payment_after_the_acceptance_deadline_records_the_map(
    market: OfflineMarket,
) -> None:
    so, robot, job_id = _awarded(market, price=2_000_000)
    with reject("not awaiting acceptance"):
        market.claim(robot, job_id)
    asset_id = market.deliver(robot, job_id).value
    deadline = market.job(job_id).accept_end
    market.at(deadline)
    with reject("acceptance window still open"):
        market.claim(robot, job_id)
    market.at(deadline + 1)
    with reject("only the winner claims"):
        market.claim(so, job_id)
    call = market.claim(robot, job_id)
    assert call.flow.payments == [
        (str(robot), 2_000_000 + BOND + client.BID_BOX_MBR),
        (str(so), MAX_PRICE - 2_000_000),
    ]
    assert [e.name for e in call.events] == ["Recorded", "Paid"]
    assert market.registry(CELL).asset == asset_id
    assert market.job(job_id).status == client.Status.PAID
    with reject("not awaiting acceptance"):
        market.claim(robot, job_id)
    # The orderer still collects the NFT it paid for; then the job box goes.
    call = market.accept(so, job_id)
    assert call.flow.transfers == [(str(so), asset_id, 1)]
    assert call.flow.payments == [(str(so), client.JOB_BOX_MBR)]
    assert [e.name for e in call.events] == ["Accepted"]
    assert not market.has_job(job_id)
    assert market.net[str(so)] == -(2_000_000 + client.MINT_RESERVE)


@pytest.mark.parametrize(
    ("coverage", "resolution", "replaces"),
    [
        (950, 40, True),  # as good: the newer map
        (1_000, 40, True),
        (950, 25, True),
        (1_000, 25, True),
        (940, 40, False),  # less coverage
        (950, 45, False),  # coarser cells
        (1_000, 45, False),  # better on one figure, worse on the other
        (900, 25, False),
    ],
)
def test_a_paid_map_replaces_the_cells_entry_only_if_no_worse(
    market: OfflineMarket, coverage: int, resolution: int, replaces: bool
) -> None:
    """A paid job's map becomes the cell's entry only if it is no worse on both figures; the
    second job's registry reserve goes back to its orderer either way (no new entry)."""
    so, robot, first = _awarded(market)
    old = market.deliver(robot, first, coverage=950, resolution_mm=40).value
    market.accept(so, first)
    other = market.account()
    second = market.awarded_job(other, [(robot, 1_000_000)])
    new = market.deliver(robot, second, coverage=coverage, resolution_mm=resolution).value
    call = market.accept(other, second)
    assert call.flow.payments[-1] == (
        str(other),
        MAX_PRICE - 1_000_000 + client.REGISTRY_BOX_MBR + client.JOB_BOX_MBR,
    )
    assert ("Recorded" in [e.name for e in call.events]) is replaces
    expected = (new, second, coverage, resolution) if replaces else (old, first, 950, 40)
    assert market.registry(CELL) == client.MapRecord(*expected)
    assert market.net[str(other)] == -(1_000_000 + client.ASSET_MBR)


def test_a_survey_never_becomes_the_cells_map(market: OfflineMarket) -> None:
    """Attack 8: a registered provider cannot replace a cell's accepted map with junk through
    publish_map, nor make an unmapped cell look mapped."""
    so, robot, job_id = _awarded(market)
    asset_id = market.deliver(robot, job_id).value
    market.accept(so, job_id)
    before = market.registry(CELL)
    assert before.asset == asset_id
    market.publish(robot, CELL, coverage=500, resolution_mm=100, price=100_000)
    market.publish(robot, CELLS[3], coverage=1_000, resolution_mm=1)
    assert market.registry(CELL) == before
    assert market.registry(CELLS[3]) is None


def test_reclaim_after_a_missed_delivery_burns_the_winners_bond(market: OfflineMarket) -> None:
    """The escrow goes back, to the orderer whoever calls; the late winner's bond is burned
    rather than paid to the orderer, who might have set the deadline to be missed."""
    so, robot, job_id = _awarded(market)
    market.net.clear()
    stranger = market.account()
    with reject("delivery deadline not passed"):
        market.reclaim(stranger, job_id)
    market.at(market.job(job_id).delivery_end + 1)
    call = market.reclaim(stranger, job_id)
    assert call.flow.payments == [
        (str(robot), client.BID_BOX_MBR),
        (str(so), ESCROW + client.JOB_BOX_MBR),
    ]
    assert call.events == [
        client.Event(
            "Reclaimed", {"job_id": job_id, "orderer": str(so), "amount": ESCROW, "burned": BOND}
        )
    ]
    assert (market.net[str(so)], market.net[str(robot)], market.net[str(stranger)]) == (
        ESCROW + client.JOB_BOX_MBR,
        client.BID_BOX_MBR,
        0,
    )
    assert market.burned == BOND
    assert market.provider(robot).open_bids == 0
    assert not market.has_job(job_id)


def test_reclaim_an_expired_job_and_settle_its_sealed_bid(market: OfflineMarket) -> None:
    so, (robot,) = market.account(), registered(market, 1)
    job_id = market.create_job(so)
    with reject("nothing to reclaim"):
        market.reclaim(so, job_id)
    market.net.clear()
    job_id, _ = market.auction(so, [(robot, 10)], reveal=[])
    call = market.reclaim(so, job_id)
    assert call.flow.payments == [(str(so), ESCROW)]
    assert market.has_job(job_id)  # one bid is still to settle
    with reject("nothing to reclaim"):
        market.reclaim(so, job_id)
    call = market.settle(so, job_id, robot)
    assert call.flow.payments == [(str(robot), client.BID_BOX_MBR), (str(so), client.JOB_BOX_MBR)]
    assert not market.has_job(job_id)
    assert (market.net[str(so)], market.net[str(robot)]) == (0, -BOND)
    assert market.burned == BOND
    with reject("no such job"):
        market.reclaim(so, job_id)


def test_a_closed_winner_account_cannot_block_the_reclaim(market: OfflineMarket) -> None:
    so, robot, job_id = _awarded(market)
    market.close_account(robot)
    market.at(market.job(job_id).delivery_end + 1)
    call = market.reclaim(so, job_id)
    assert call.flow.payments == [(str(so), ESCROW + client.JOB_BOX_MBR)]
    assert market.burned == BOND + client.BID_BOX_MBR  # the bond, and a deposit nobody can take
    assert not market.has_job(job_id)


def test_a_winner_that_cannot_be_paid_is_burned_not_given_to_the_orderer() -> None:
    """With a bond of 1 and a tiny price, a closed winner account cannot take its payment;
    accept still completes, and the orderer gets its change, not the winner's money."""
    with algopy_testing_context() as ctx:
        market = OfflineMarket(ctx, make_rules(bond_floor=arc4.UInt64(1), bond_bps=arc4.UInt64(0)))
        so, (robot,) = market.account(), registered(market, 1)
        job_id = market.awarded_job(so, [(robot, 1_000)])
        market.deliver(robot, job_id)
        market.close_account(robot)
        call = market.accept(so, job_id)
        assert call.events[1] == client.Event(
            "Paid",
            {
                "job_id": job_id,
                "winner": str(robot),
                "amount": 0,
                "burned": 1_000 + 1 + client.BID_BOX_MBR,
            },
        )
        assert call.flow.payments == [(str(so), MAX_PRICE - 1_000 + client.JOB_BOX_MBR)]
        assert market.burned == 1_000 + 1 + client.BID_BOX_MBR


def test_an_orderer_that_closed_its_account_gets_its_refund_later(market: OfflineMarket) -> None:
    """claim_payment never fails on the orderer's side: a refund a closed orderer account could
    not take stays in escrow and comes with the job box's deposit when the NFT is collected."""
    so, robot, job_id = _awarded(market, price=4_950_000)
    market.deliver(robot, job_id)
    market.close_account(so)
    market.at(market.job(job_id).accept_end + 1)
    call = market.claim(robot, job_id)
    assert call.flow.payments == [(str(robot), 4_950_000 + BOND + client.BID_BOX_MBR)]
    assert market.job(job_id).escrow == 50_000
    call = market.accept(so, job_id)
    assert call.flow.payments == [(str(so), 50_000 + client.JOB_BOX_MBR)]
    assert market.burned == 0


# ------------------------------------------------------------------ listings


def _owned_map(market: OfflineMarket, cell_id: int = CELL) -> tuple[Account, int]:
    so, robot, job_id = _awarded(market, cell_id=cell_id)
    asset_id = market.deliver(robot, job_id).value
    market.accept(so, job_id)
    # The emulator does not move asset balances itself: give the orderer the NFT it received.
    market.ctx.ledger.update_asset_holdings(asset_id, so, balance=1)
    return so, asset_id


def _list(market: OfflineMarket, seller: Account, asset_id: int, price: int, **fields):
    asset = market.ctx.ledger.get_asset(asset_id)
    pay = market.pay(seller, fields.pop("deposit", client.LISTING_BOX_MBR))
    axfer = market.axfer(seller, asset, **fields)
    return market.call(seller, "list_map", pay, axfer, UInt64(price))


def test_list_buy_and_delist(market: OfflineMarket) -> None:
    seller, asset_id = _owned_map(market)
    asset = market.ctx.ledger.get_asset(asset_id)
    call = _list(market, seller, asset_id, 700_000)
    expires = market.round + 1_000
    assert market.listing(CELL, asset_id) == client.Listing(
        seller=str(seller), price=700_000, expires_round=expires
    )
    assert call.events == [
        client.Event(
            "Listed",
            {
                "asset": asset_id,
                "cell_id": CELL,
                "seller": str(seller),
                "price": 700_000,
                "expires_round": expires,
            },
        )
    ]
    buyer = market.account()
    with reject("wrong payment amount"):
        market.call(buyer, "buy_map", market.pay(buyer, 699_999), asset)
    with reject("only the seller delists"):
        market.call(buyer, "delist_map", asset)
    market.at(expires)  # the last round it can be bought
    call = market.call(buyer, "buy_map", market.pay(buyer, 700_000), asset)
    assert call.flow.transfers == [(str(buyer), asset_id, 1)]
    assert call.flow.payments == [(str(seller), 700_000 + client.LISTING_BOX_MBR)]
    assert call.events == [
        client.Event(
            "Sold",
            {
                "asset": asset_id,
                "cell_id": CELL,
                "seller": str(seller),
                "buyer": str(buyer),
                "price": 700_000,
            },
        )
    ]
    assert market.listing(CELL, asset_id) is None
    assert market.net[str(buyer)] == -700_000
    with reject("not listed"):
        market.call(buyer, "buy_map", market.pay(buyer, 700_000), asset)
    with reject("not listed"):
        market.call(seller, "delist_map", asset)


def test_a_listing_asks_at_least_an_accounts_minimum_balance(market: OfflineMarket) -> None:
    """Attack 10: a sale pays the seller at least 0.1 ALGO, so it reopens even a seller account
    closed to zero and can never fail on the seller's side."""
    seller, asset_id = _owned_map(market)
    with reject("a listing asks at least 0.1 ALGO"):
        _list(market, seller, asset_id, client.MIN_LISTING_PRICE - 1)
    _list(market, seller, asset_id, client.MIN_LISTING_PRICE)
    assert client.MIN_LISTING_PRICE == market_contract.MIN_LISTING_PRICE == ACCOUNT_MIN_BALANCE
    market.close_account(seller)
    buyer = market.account()
    asset = market.ctx.ledger.get_asset(asset_id)
    call = market.call(buyer, "buy_map", market.pay(buyer, client.MIN_LISTING_PRICE), asset)
    (payment,) = call.flow.payments
    assert payment == (str(seller), client.MIN_LISTING_PRICE + client.LISTING_BOX_MBR)
    assert payment[1] >= ACCOUNT_MIN_BALANCE


def test_an_expired_listing_cannot_be_bought_but_its_seller_takes_it_back(
    market: OfflineMarket,
) -> None:
    """Attack 10: no listing stays forever; once expired only its seller can take it back."""
    seller, asset_id = _owned_map(market)
    asset = market.ctx.ledger.get_asset(asset_id)
    _list(market, seller, asset_id, 300_000)
    market.at(market.listing(CELL, asset_id).expires_round + 1)
    buyer = market.account()
    with reject("listing expired"):
        market.call(buyer, "buy_map", market.pay(buyer, 300_000), asset)
    with reject("only the seller delists"):
        market.call(buyer, "delist_map", asset)
    call = market.call(seller, "delist_map", asset)
    assert call.flow.transfers == [(str(seller), asset_id, 1)]
    assert call.flow.payments == [(str(seller), client.LISTING_BOX_MBR)]
    assert market.listing(CELL, asset_id) is None


def test_delist_returns_nft_and_deposit(market: OfflineMarket) -> None:
    seller, asset_id = _owned_map(market)
    asset = market.ctx.ledger.get_asset(asset_id)
    _list(market, seller, asset_id, 500_000)
    market.net.clear()
    call = market.call(seller, "delist_map", asset)
    assert call.flow.transfers == [(str(seller), asset_id, 1)]
    assert call.flow.payments == [(str(seller), client.LISTING_BOX_MBR)]
    assert call.events == [
        client.Event("Delisted", {"asset": asset_id, "cell_id": CELL, "seller": str(seller)})
    ]
    assert market.net[str(seller)] == client.LISTING_BOX_MBR


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"asset_amount": UInt64(0)}, "wrong asset amount"),
        ({"asset_receiver": "other"}, "transfer not to the app"),
        ({"sender": "other"}, "transfer not from the caller"),
        ({"asset_sender": "other"}, "clawback not allowed"),
        ({"asset_close_to": "other"}, "close-to not allowed"),
        ({"rekey_to": "other"}, "rekey-to not allowed"),
    ],
)
def test_every_received_transfer_is_checked(
    market: OfflineMarket, change: dict, message: str
) -> None:
    seller, asset_id = _owned_map(market)
    other = market.account()
    fields = {k: other if v == "other" else v for k, v in change.items()}
    with reject(message):
        _list(market, seller, asset_id, 500_000, **fields)


@pytest.mark.parametrize(
    ("creator", "unit", "name", "message"),
    [
        ("seller", b"HEXMAP", f"HexMap {CELL}@arc3", "not a map of this market"),  # a look-alike
        ("app", b"HEXMAX", f"HexMap {CELL}@arc3", "not a map of this market"),
        ("app", b"HEXMAP", "HexMap @arc3", "not a map of this market"),
        ("app", b"HEXMAP", "HexMap 1x@arc3", "not a cell id"),
        ("app", b"HEXMAP", f"HexMap {'9' * 21}@arc3", "not a cell id"),
    ],
)
def test_only_this_markets_maps_can_be_listed(
    market: OfflineMarket, creator: str, unit: bytes, name: str, message: str
) -> None:
    seller = market.account()
    foreign = market.ctx.any.asset(
        creator=seller if creator == "seller" else market.app.address,
        unit_name=Bytes(unit),
        name=Bytes(name.encode()),
        total=UInt64(1),
    )
    pay = market.pay(seller, client.LISTING_BOX_MBR)
    with reject(message):
        market.call(seller, "list_map", pay, market.axfer(seller, foreign), UInt64(500_000))


def test_listing_deposit_is_exact(market: OfflineMarket) -> None:
    seller, asset_id = _owned_map(market)
    for deposit in (client.LISTING_BOX_MBR - 1, client.LISTING_BOX_MBR + 1):
        with reject("wrong payment amount"):
            _list(market, seller, asset_id, 500_000, deposit=deposit)


def test_publish_map_mints_and_lists_a_providers_own_survey(market: OfflineMarket) -> None:
    (surveyor,) = registered(market, 1)
    market.net.clear()
    cost = client.ASSET_MBR + client.LISTING_BOX_MBR  # no registry entry: surveys never have one
    call = market.publish(surveyor, CELLS[5], 990, 40, 800_000)
    asset_id = call.value
    assert call.flow.created == [asset_id]
    asset = market.ctx.ledger.get_asset(asset_id)
    assert bytes(asset.name.value) == f"HexMap {CELLS[5]}@arc3".encode()
    assert bytes(asset.url.value) == client.ARC19_URL.encode()
    assert bytes(asset.reserve.bytes.value) == b"d" * 32
    assert bytes(asset.metadata_hash.value) == b"d" * 32
    assert int(asset.total) == 1 and int(asset.decimals) == 0
    assert [e.name for e in call.events] == ["Published", "Listed"]
    assert call.events[0].args == {
        "asset": asset_id,
        "cell_id": CELLS[5],
        "publisher": str(surveyor),
        "cid_digest": b"d" * 32,
        "content_hash": b"c" * 32,
        "coverage": 990,
        "resolution_mm": 40,
    }
    assert market.listing(CELLS[5], asset_id) == client.Listing(
        seller=str(surveyor), price=800_000, expires_round=market.round + 1_000
    )
    assert market.registry(CELLS[5]) is None
    assert market.net[str(surveyor)] == -cost
    assert market.publish(surveyor, CELLS[5]).value != asset_id  # the same price again
    assert market.net[str(surveyor)] == -2 * cost


def test_publish_map_at_the_market_floor(market: OfflineMarket) -> None:
    (surveyor,) = registered(market, 1)
    call = market.publish(surveyor, coverage=500, resolution_mm=100, price=100_000)
    assert call.events[0].args["coverage"] == 500
    assert call.events[0].args["resolution_mm"] == 100


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"cell_id": NON_CELLS[0]}, "not a cell of the grid"),
        ({"cell_id": 2**64 - 1}, "not a cell of the grid"),
        ({"coverage": 499}, "coverage below the market's"),
        ({"coverage": 1_001}, "coverage is per mille"),
        ({"resolution_mm": 0}, "resolution must be positive"),
        ({"resolution_mm": 101}, "resolution below the market's"),
        ({"cid_digest": bytes(32)}, "empty CID digest"),
        ({"price": 99_999}, "a listing asks at least 0.1 ALGO"),
    ],
)
def test_publish_map_rejections(market: OfflineMarket, change: dict, message: str) -> None:
    """Attacks 8 and 9: no survey of a cell that does not exist, none below the market's
    quality floor."""
    (surveyor,) = registered(market, 1)
    with reject(message):
        market.publish(surveyor, **change)


def test_publish_map_wants_a_provider_and_the_exact_payment(market: OfflineMarket) -> None:
    (surveyor,) = registered(market, 1)
    stranger = market.account()
    cost = client.ASSET_MBR + client.LISTING_BOX_MBR
    with reject("not a registered provider"):
        market.publish(stranger)
    for amount in (cost - 1, cost + 1, cost + client.REGISTRY_BOX_MBR):
        with reject("wrong payment amount"):
            market.publish(surveyor, payment=market.pay(surveyor, amount))


def test_commitment_matches_the_contracts_hash(market: OfflineMarket) -> None:
    """The client's commitment is what reveal_bid recomputes (a wrong byte order would fail)."""
    so, (robot,) = market.account(), registered(market, 1)
    start = market.round
    job_id = market.create_job(so, max_price=2**40)
    price = 2**40 - 3  # more than 4 bytes: byte order matters
    market.commit(robot, job_id, price, SALT)
    market.at(start + W.commit + 1)
    assert market.reveal(robot, job_id, price, SALT).events[0].args["price"] == price


# ------------------------------------------------------------------ properties of the rules

ROUNDS = 2**32  # the most a window may last


def _near(low: int, high: int):
    """A window length: at or just outside the bounds, or anywhere (overflowing ones too)."""
    return st.one_of(
        st.sampled_from([low - 1, low, high, high + 1]),
        st.integers(low, high),
        st.integers(0, 2 * ROUNDS),
        st.just(2**64 - 1),
    )


@settings(
    max_examples=30,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(data=st.data(), start=st.one_of(st.just(START_ROUND), st.integers(1, 2**40)))
def test_create_job_accepts_exactly_the_windows_inside_the_bounds(data, start: int) -> None:
    """For random bounds and windows: create_job accepts the windows iff each is within its
    bounds (as `windows_problem` predicts, naming the same window), and a job at the longest
    windows and the latest calls runs to its end with every deadline where the rules put it."""
    limits = {}
    for name in WINDOWS:
        low = data.draw(st.one_of(st.integers(1, 50), st.integers(1, ROUNDS)), label=f"{name} min")
        high = data.draw(
            st.one_of(
                st.just(low), st.integers(low, min(low + 50, ROUNDS)), st.integers(low, ROUNDS)
            ),
            label=f"{name} max",
        )
        limits[name] = (low, high)
    windows = client.Windows(
        **{name: data.draw(_near(*limits[name]), label=name) for name in WINDOWS}
    )
    rules = make_rules(**{name: bounds(*limits[name]) for name in WINDOWS})
    with algopy_testing_context() as ctx:
        market = OfflineMarket(ctx, rules)
        market.at(start)
        problem = client.windows_problem(market.client_rules, windows)
        so, (robot,) = market.account(), registered(market, 1)
        if problem is not None:
            first_bad = problem.split()[0]
            assert first_bad in WINDOWS
            with reject(f"{first_bad} window out of bounds"):
                market.create_job(so, windows=windows)
            return
        job_id = market.create_job(so, windows=windows)
        job = market.job(job_id)
        assert job.windows == windows
        assert (job.commit_end, job.reveal_end) == (
            start + windows.commit,
            start + windows.commit + windows.reveal,
        )
        market.at(job.commit_end)
        market.commit(robot, job_id, 7, SALT)
        market.at(job.reveal_end)
        market.reveal(robot, job_id, 7, SALT)
        closing = job.reveal_end + 1 + data.draw(st.integers(0, ROUNDS), label="close late by")
        market.at(closing)
        market.close(so, job_id)
        assert market.job(job_id).delivery_end == closing + windows.delivery
        market.at(closing + windows.delivery)
        market.deliver(robot, job_id)
        assert market.job(job_id).accept_end == closing + windows.delivery + windows.accept
        market.at(market.job(job_id).accept_end + 1)
        market.claim(robot, job_id)
        market.accept(so, job_id)
        assert not market.has_job(job_id)
        assert market.net[str(robot)] == 7 - REGISTRATION


LARGEST_PRICE = 2**64 - 1 - client.MINT_RESERVE - client.JOB_BOX_MBR


@settings(max_examples=40, deadline=None, derandomize=True)
@given(
    floor=st.one_of(st.integers(1, 10**6), st.integers(1, 2**64 - 1)),
    bps=st.one_of(st.sampled_from([0, 1, 500, 9_999, 10_000]), st.integers(0, 10_000)),
    max_price=st.one_of(
        st.integers(1, 10**8),
        st.sampled_from([1, 9_999, 10_000, 10_001, LARGEST_PRICE]),
        st.integers(1, LARGEST_PRICE),
    ),
)
def test_the_stored_bond_is_the_floor_or_the_share_and_never_overflows(
    floor: int, bps: int, max_price: int
) -> None:
    """bond = max(floor, bps x max_price / 10,000) rounded down, computed without overflow for
    every escrow a payment can carry, and the client computes the same."""
    rules = make_rules(bond_floor=arc4.UInt64(floor), bond_bps=arc4.UInt64(bps))
    with algopy_testing_context() as ctx:
        market = OfflineMarket(ctx, rules)
        job_id = market.create_job(market.account(), max_price=max_price)
        expected = max(floor, max_price * bps // 10_000)
        assert market.bond(job_id) == expected
        assert client.job_bond(market.client_rules, max_price) == expected
        assert market.job(job_id).escrow == max_price + client.MINT_RESERVE

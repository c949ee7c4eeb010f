"""The bidders' gate of issue 14 on the compiled TEAL, under the market's default rules: a job
may ask its bidders for a least number of paid jobs (`Detail.min_jobs`) and a least score
(`Detail.min_score_bps`, the integer Beta(1, 1) mean of the record).

Each test keeps books on every account it involves (chain_market.Books): a refused bidder loses
nothing, not even a fee (the bond is in the refused group), the orderer gets its escrow back
from a job nobody may bid on, and every microalgo is accounted for. The last test measures what
the gate really costs an attacker: farming a record with its own Sybil orderer.
"""

from __future__ import annotations

import random

import pytest
from chain_market import Books, balance, fresh_cells, land_at, new_market, rejected

from deploy.market import DEFAULT_RULES
from market import client as mk

pytestmark = pytest.mark.devnet

RULES = DEFAULT_RULES
CELLS = fresh_cells(70_000)
ALGO = 1_000_000
PRICE = 1_000_000
MAP = {"cid_digest": b"\x31" * 32, "content_hash": b"\x32" * 32, "coverage": 950}
MAX_UINT64 = 2**64 - 1
MAX_UINT32 = 2**32 - 1
FIELDS = [f.name for f in mk.APP_SPEC.structs["Reputation"]]


def gate(min_jobs: int = 0, min_score_bps: int = 0) -> mk.Detail:
    return mk.Detail(
        resolution_mm=50, min_coverage=900, min_jobs=min_jobs, min_score_bps=min_score_bps
    )


@pytest.fixture(scope="module")
def market(chain, tmp_path_factory) -> mk.Market:
    return new_market(chain, tmp_path_factory.mktemp("gate"), rules=RULES, name="Gate")


def provider(chain, market, name: str, algos: float = 10):
    account = chain.new_account(algos)
    market.register_provider(account.address, name)
    return account


def open_job(market, books, orderer, detail: mk.Detail, *, max_price=5 * ALGO, reveal=4, cell=None):
    """A job under the default rules' shortest windows (a longer reveal window if asked)."""
    windows = mk.Windows(
        commit=RULES.commit.min_rounds + 2,
        reveal=max(RULES.reveal.min_rounds, reveal),
        delivery=RULES.delivery.min_rounds,
        accept=RULES.accept.min_rounds,
    )
    cell = next(CELLS) if cell is None else cell
    created = market.create_job(
        orderer.address, cell, max_price=max_price, detail=detail, windows=windows
    )
    return books(created, orderer.address).value


def commit(market, books, job_id: int, robot, price: int) -> bytes:
    salt = mk.new_salt()
    books(market.commit_bid(robot.address, job_id, price=price, salt=salt), robot.address)
    return salt


def win_and_deliver(chain, market, books, job_id, orderer, robot, price, salt) -> None:
    """`robot` (the only bidder, committed) reveals, is awarded, delivers and is accepted."""
    land_at(chain, market.job(job_id).commit_end + 1)
    books(market.reveal_bid(robot.address, job_id, price=price, salt=salt), robot.address)
    land_at(chain, market.job(job_id).reveal_end + 1)
    books(market.close_auction(orderer.address, job_id), orderer.address)
    assert market.job(job_id).winner == robot.address
    books(market.deliver(robot.address, job_id, **MAP, resolution_mm=40), robot.address)
    books(market.accept(orderer.address, job_id), orderer.address)


def paid_job(chain, market, books, orderer, robot, *, price=PRICE, cell=None) -> None:
    """One whole job `robot` alone bids on and is paid for: one more paid job on its record."""
    job_id = open_job(market, books, orderer, gate(), max_price=max(price, 1), cell=cell)
    salt = commit(market, books, job_id, robot, price)
    win_and_deliver(chain, market, books, job_id, orderer, robot, price, salt)


def expire_and_reclaim(chain, market, books, job_id: int, orderer) -> None:
    land_at(chain, market.job(job_id).reveal_end + 1)
    books(market.close_auction(orderer.address, job_id), orderer.address)
    assert market.job(job_id).status == mk.Status.EXPIRED
    books(market.reclaim(orderer.address, job_id), orderer.address)
    assert market.job(job_id) is None


def refused(chain, market, robot, job_id: int, message: str) -> None:
    """`robot`'s commitment is refused by the gate, and costs it nothing: not the bond, not the
    deposit, not a fee (the whole group fails)."""
    before = balance(chain, robot.address)
    with rejected(message):
        market.commit_bid(robot.address, job_id, price=PRICE, salt=mk.new_salt())
    assert balance(chain, robot.address) == before
    assert market.bid(job_id, robot.address) is None


@pytest.fixture(scope="module")
def veteran(chain, market):
    """A provider with one paid job on its record: score (1 + 1) x 10,000 // 3 = 6,666."""
    robot = provider(chain, market, "Veteran Rovers", algos=20)
    orderer = chain.new_account(10)
    books = Books(chain, market, [orderer.address, robot.address])
    paid_job(chain, market, books, orderer, robot)
    record = market.reputation(robot.address)
    assert (mk.paid_jobs(record), mk.score_bps(record)) == (1, 6_666)
    return robot


# ------------------------------------------------------------------ the score, on chain and off


def test_the_contract_and_the_client_compute_the_same_figures(chain, market) -> None:
    """Paid jobs and score of the contract's subroutine (its read-only method, the one commit_bid
    calls) against market.client's, on the counters' corners and on random records."""
    rng = random.Random(14)
    corners = [dict.fromkeys(FIELDS, 0), dict.fromkeys(FIELDS, MAX_UINT32)]
    corners += [
        {**dict.fromkeys(FIELDS, 0), name: value} for name in FIELDS for value in (1, MAX_UINT32)
    ]
    small = [{name: rng.randrange(6) for name in FIELDS} for _ in range(120)]
    wide = [
        {name: rng.choice((rng.randrange(100), rng.randrange(MAX_UINT32 + 1))) for name in FIELDS}
        for _ in range(40)
    ]
    records = [mk.Reputation(**values) for values in corners + small + wide]
    onchain = market.record_figures(chain.dispenser.address, records)
    offchain = [(mk.paid_jobs(r), mk.score_bps(r)) for r in records]
    assert onchain == offchain
    assert offchain[0] == (0, 5_000)  # a new identity: the neutral prior
    assert offchain[1] == (3 * MAX_UINT32, (4 * MAX_UINT32 + 1) * 10_000 // (10 * MAX_UINT32 + 2))
    assert mk.score_bps(None) == 5_000 and mk.paid_jobs(None) == 0
    # The basis points are the float score rounded down (where a float holds it exactly).
    assert all(
        mk.score_bps(r) == int(mk.reputation_score(r) * 10_000 + 1e-9) for r in records[:-40]
    )


# ------------------------------------------------------------------ attacks


def test_a_fresh_sybil_cannot_bid_on_a_gated_job_and_loses_nothing(chain, market) -> None:
    orderer = chain.new_account(20)
    sybil = provider(chain, market, "Fresh Sybil")
    books = Books(chain, market, [orderer.address, sybil.address])
    jobs_gate = open_job(market, books, orderer, gate(min_jobs=1))
    refused(chain, market, sybil, jobs_gate, "too few paid jobs for the job's gate")
    score_gate = open_job(market, books, orderer, gate(min_score_bps=5_001))
    refused(chain, market, sybil, score_gate, "score below the job's gate")
    # At exactly the neutral prior a new identity may bid: 5,000 is its score.
    prior = open_job(market, books, orderer, gate(min_score_bps=5_000))
    salt = commit(market, books, prior, sybil, PRICE)
    assert market.job(prior).bids == 1
    win_and_deliver(chain, market, books, prior, orderer, sybil, PRICE, salt)
    for job_id in (jobs_gate, score_gate):
        assert market.job(job_id).bids == 0
        expire_and_reclaim(chain, market, books, job_id, orderer)
    assert books.delta(sybil.address) == PRICE  # its only money in or out: the price it won
    assert books.delta(orderer.address) == -(PRICE + mk.MINT_RESERVE)
    books.check_conserved()


def test_a_provider_that_meets_the_gate_bids_and_wins_as_before(chain, market, veteran) -> None:
    orderer = chain.new_account(20)
    newcomer = provider(chain, market, "Newcomer")
    books = Books(chain, market, [orderer.address, veteran.address, newcomer.address])
    job_id = open_job(market, books, orderer, gate(min_jobs=1, min_score_bps=6_666))
    refused(chain, market, newcomer, job_id, "too few paid jobs")
    salt = commit(market, books, job_id, veteran, 700_000)
    win_and_deliver(chain, market, books, job_id, orderer, veteran, 700_000, salt)
    assert market.job(job_id) is None  # settled, box gone
    assert books.delta(veteran.address) == 700_000
    assert books.delta(orderer.address) == -(700_000 + mk.MINT_RESERVE)
    assert books.delta(newcomer.address) == 0
    assert mk.paid_jobs(market.reputation(veteran.address)) == 2
    books.check_conserved()


def test_a_sunk_record_is_refused_and_the_gate_traps_no_bond(chain, market) -> None:
    """A provider's record sinks below a gate while one of its gated bids is open: new gated
    bids are refused, the open one is revealed, won and paid as usual."""
    robot = provider(chain, market, "Sinking Works", algos=20)
    orderer = chain.new_account(40)
    books = Books(chain, market, [orderer.address, robot.address])
    sealed = open_job(market, books, orderer, gate())
    commit(market, books, sealed, robot, PRICE)  # never opened
    gated = open_job(market, books, orderer, gate(min_score_bps=5_000), reveal=30)  # a newcomer's
    salt = commit(market, books, gated, robot, PRICE)
    land_at(chain, market.job(sealed).reveal_end + 1)
    books(market.close_auction(orderer.address, sealed), orderer.address)
    books(market.settle_bid(orderer.address, sealed, bidder=robot.address), orderer.address)
    bond = int(market.bond_for(5 * ALGO))
    assert books.burned() == bond
    record = market.reputation(robot.address)
    assert (record.unrevealed, mk.score_bps(record)) == (1, 3_333)  # 10,000 // 3
    later = open_job(market, books, orderer, gate(min_score_bps=5_000))
    refused(chain, market, robot, later, "score below the job's gate")
    assert market.job(gated).status == mk.Status.OPEN  # its reveal window is still ahead
    win_and_deliver(chain, market, books, gated, orderer, robot, PRICE, salt)
    books(market.reclaim(orderer.address, sealed), orderer.address)
    expire_and_reclaim(chain, market, books, later, orderer)
    assert books.delta(robot.address) == PRICE - bond  # its map paid, its sealed bond burned
    assert books.delta(orderer.address) == -(PRICE + mk.MINT_RESERVE)
    books.check_conserved()


def test_hostile_gates_are_refused_or_give_the_escrow_back(chain, market, veteran) -> None:
    orderer = chain.new_account(20)
    books = Books(chain, market, [orderer.address, veteran.address])
    before = balance(chain, orderer.address)
    for score in (10_001, MAX_UINT64):
        with rejected("min_score_bps is at most 10,000"):
            market.create_job(
                orderer.address,
                next(CELLS),
                max_price=5 * ALGO,
                detail=gate(min_score_bps=score),
                windows=mk.Windows(4, 4, 20, 10),
            )
    assert balance(chain, orderer.address) == before  # not even a fee
    # Gates no record can meet: as many paid jobs as a uint64 holds, a perfect score (the
    # Beta mean never reaches 1). Nobody bids, and the orderer's escrow comes back whole.
    for detail in (gate(min_jobs=MAX_UINT64), gate(min_score_bps=10_000)):
        job_id = open_job(market, books, orderer, detail)
        refused(chain, market, veteran, job_id, "job's gate")
        expire_and_reclaim(chain, market, books, job_id, orderer)
    assert books.delta(orderer.address) == 0
    assert books.delta(veteran.address) == 0
    assert books.burned() == 0
    books.check_conserved()


# ------------------------------------------------------------------ what beating the gate costs


def test_farming_a_record_costs_the_fees_and_the_nfts_reserve_per_job(chain, market) -> None:
    """The gate's limit: an attacker that orders jobs from its own Sybil orderer and bids on
    them alone (at a max_price no honest robot bids at) builds the record any gate asks for.
    What it pays per farmed job is exact: the job's fees and the NFT's minimum balance the app
    keeps for good (the cell's registry entry once); the price goes from one of its accounts
    to the other, and every bond and deposit comes back."""
    farms = 2
    victim = chain.new_account(20)
    sybil_orderer = chain.new_account(20)
    sybil = provider(chain, market, "Farmed Identity")
    attacker = [sybil_orderer.address, sybil.address]
    books = Books(chain, market, [victim.address, *attacker])
    early = open_job(market, books, victim, gate(min_jobs=farms))
    refused(chain, market, sybil, early, "too few paid jobs")
    first_round = chain.last_round() + 1
    farm_cell = next(CELLS)
    for _ in range(farms):
        paid_job(chain, market, books, sybil_orderer, sybil, price=1, cell=farm_cell)
    rounds = chain.last_round() + 1 - first_round
    fees = sum(books.fees.get(a, 0) for a in attacker)
    spent = fees - sum(books.delta(a) for a in attacker)
    assert spent == farms * (13_000 + mk.ASSET_MBR) + mk.REGISTRY_BOX_MBR
    assert fees == farms * 13_000  # create 2, commit 2, reveal 1, close 1, deliver 2, accept 5
    print(
        f"\nfarming {farms} paid jobs: {spent:,} microalgo, {rounds} rounds: per job 13,000 fees"
        f" + {mk.ASSET_MBR:,} NFT reserve kept by the app, plus {mk.REGISTRY_BOX_MBR:,} once"
    )
    assert mk.paid_jobs(market.reputation(sybil.address)) == farms
    job_id = open_job(market, books, victim, gate(min_jobs=farms))
    salt = commit(market, books, job_id, sybil, PRICE)  # the gate is beaten
    win_and_deliver(chain, market, books, job_id, victim, sybil, PRICE, salt)
    expire_and_reclaim(chain, market, books, early, victim)
    assert books.delta(victim.address) == -(PRICE + mk.MINT_RESERVE)
    books.check_conserved()

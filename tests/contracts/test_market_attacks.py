"""The threat model of contracts/mapping_market/README.md, attack by attack, on the compiled
TEAL under the market's default rules (deploy.market.DEFAULT_RULES).

Each test plays the other party at its worst (hostile parameters, timing, extra accounts,
silence, junk) and keeps books on every account: the attacker gains nothing, the victim loses
nothing but the fees of its own transactions, and every microalgo is accounted for (what the
market burned stays in the app for good).
"""

from __future__ import annotations

import pytest
from algokit_utils import AlgoAmount, AssetTransferParams, PaymentParams
from chain_market import (
    DETAIL,
    Books,
    fresh_cells,
    land_at,
    moon_cell,
    new_market,
    publish_survey,
    rejected,
)

from deploy.market import DEFAULT_RULES
from market import client as mk

pytestmark = pytest.mark.devnet

RULES = DEFAULT_RULES
CELLS = fresh_cells(50_000)
ALGO = 1_000_000
# The shortest windows the default rules allow.
SHORTEST = mk.Windows(
    commit=RULES.commit.min_rounds,
    reveal=RULES.reveal.min_rounds,
    delivery=RULES.delivery.min_rounds,
    accept=RULES.accept.min_rounds,
)
GOOD_MAP = {
    "cid_digest": b"\x11" * 32,
    "content_hash": b"\x22" * 32,
    "coverage": 950,
    "resolution_mm": 40,
}


@pytest.fixture(scope="module")
def market(chain, tmp_path_factory) -> mk.Market:
    return new_market(chain, tmp_path_factory.mktemp("attacks"), rules=RULES, name="Attacks")


def provider(chain, market, name: str, algos: float = 20):
    account = chain.new_account(algos)
    market.register_provider(account.address, name)
    return account


@pytest.fixture
def orderer(chain):
    return chain.new_account(40)


@pytest.fixture
def honest(chain, market):
    """Two robots of two honest companies."""
    return [provider(chain, market, "Honest A"), provider(chain, market, "Honest B")]


def open_job(market, books, orderer, bids: int = 1, windows=SHORTEST, cell=None):
    """A job whose commit window fits `bids` commitments (each one is a block on the devnet)."""
    cell = next(CELLS) if cell is None else cell
    windows = mk.Windows(**{**windows.__dict__, "commit": max(windows.commit, bids + 1)})
    result = books(
        market.create_job(
            orderer.address, cell, max_price=5 * ALGO, detail=DETAIL, windows=windows
        ),
        orderer.address,
    )
    return result.value, cell


def commit_all(market, books, job_id: int, bids) -> dict[str, bytes]:
    salts = {}
    for robot, price in bids:
        salts[robot.address] = mk.new_salt()
        books(
            market.commit_bid(robot.address, job_id, price=price, salt=salts[robot.address]),
            robot.address,
        )
    return salts


def reveal(market, books, job_id: int, robot, price: int, salts) -> None:
    books(
        market.reveal_bid(robot.address, job_id, price=price, salt=salts[robot.address]),
        robot.address,
    )


def close(chain, market, books, job_id: int, closer) -> mk.JobRequest:
    land_at(chain, market.job(job_id).reveal_end + 1)
    books(market.close_auction(closer.address, job_id), closer.address)
    return market.job(job_id)


def to_reveals(chain, market, job_id: int) -> None:
    land_at(chain, market.job(job_id).commit_end + 1)


def sole_bid_won(
    chain, market, books, orderer, robot, price: int, **job
) -> tuple[int, mk.JobRequest]:
    """A job (`open_job`'s options) that `robot` alone bids on, reveals and is awarded: the id
    and the job as the auction's close left it."""
    job_id, _ = open_job(market, books, orderer, **job)
    salts = commit_all(market, books, job_id, [(robot, price)])
    to_reveals(chain, market, job_id)
    reveal(market, books, job_id, robot, price, salts)
    return job_id, close(chain, market, books, job_id, orderer)


def settle_everything(market, books, job_id: int, payer) -> None:
    for result in market.settle_all(payer.address, job_id):
        books(result, payer.address)


def refused_windows(market, orderer, **change) -> None:
    windows = mk.Windows(**{**SHORTEST.__dict__, **change})
    with rejected("window out of bounds"):
        market.create_job(
            orderer.address, next(CELLS), max_price=ALGO, detail=DETAIL, windows=windows
        )


# ------------------------------------------------------------------ 1-4: the orderer's windows


def test_1_4_no_window_outside_the_protocols_bounds(chain, market, orderer) -> None:
    """Attacks 1 and 4: an acceptance window near 2^64 (every delivery overflowed) or of 2^63
    rounds (the winner's price and bond locked for good); attacks 2 and 3: a delivery or reveal
    window of one round. Each bound is refused at creation, at both ends."""
    for name in ("commit", "reveal", "delivery", "accept"):
        bounds = getattr(RULES, name)
        refused_windows(market, orderer, **{name: bounds.min_rounds - 1})
        refused_windows(market, orderer, **{name: bounds.max_rounds + 1})
    refused_windows(market, orderer, accept=2**64 - 1)
    refused_windows(market, orderer, accept=2**63)
    refused_windows(market, orderer, delivery=1)
    refused_windows(market, orderer, reveal=1)


def test_1_the_longest_windows_cannot_overflow_a_deadline(chain, market, orderer, honest) -> None:
    """With every window at its maximum, delivery and acceptance deadlines are plain sums far
    below 2^64: the winner delivers and its acceptance deadline is a bounded wait."""
    longest = mk.Windows(
        commit=RULES.commit.min_rounds,
        reveal=RULES.reveal.min_rounds,
        delivery=RULES.delivery.max_rounds,
        accept=RULES.accept.max_rounds,
    )
    robot = honest[0]
    books = Books(chain, market, [orderer.address, robot.address])
    job_id, job = sole_bid_won(chain, market, books, orderer, robot, ALGO, windows=longest)
    assert job.delivery_end == chain.last_round() + RULES.delivery.max_rounds
    delivered = books(market.deliver(robot.address, job_id, **GOOD_MAP), robot.address)
    job = market.job(job_id)
    assert job.accept_end == delivered.round + RULES.accept.max_rounds
    books(market.accept(orderer.address, job_id), orderer.address)
    assert books.delta(robot.address) == ALGO
    books.check_conserved()


def test_2_the_delivery_deadline_counts_from_the_award(chain, market, orderer, honest) -> None:
    """Attack 2: the orderer closes the auction in the first possible round, then pushes rounds
    (on a dev-mode chain every transaction is a round). The winner still has the protocol's
    whole delivery window from the award, delivers in its last round and is paid."""
    robot = honest[0]
    books = Books(chain, market, [orderer.address, robot.address])
    # closed in the first possible round
    job_id, job = sole_bid_won(chain, market, books, orderer, robot, 2 * ALGO)
    awarded_round = chain.last_round()
    assert job.delivery_end == awarded_round + RULES.delivery.min_rounds
    land_at(chain, job.delivery_end)  # the orderer burns every round it can
    with rejected("delivery deadline not passed"):
        market.reclaim(orderer.address, job_id)
    books(market.deliver(robot.address, job_id, **GOOD_MAP), robot.address)
    books(market.accept(orderer.address, job_id), orderer.address)
    assert books.delta(robot.address) == 2 * ALGO
    assert books.delta(orderer.address) == -(2 * ALGO + mk.MINT_RESERVE)
    books.check_conserved()


def test_3_an_orderer_gains_nothing_from_reveals_it_crowds_out(
    chain, market, orderer, honest
) -> None:
    """Attack 3: the orderer fills the reveal window with its own transactions. A reveal in the
    window's last round still counts; and a bid that misses the window is burned, not paid to
    the orderer, which gets exactly its escrow back."""
    a, b = honest
    books = Books(chain, market, [orderer.address, a.address, b.address])
    job_id, _ = open_job(market, books, orderer, bids=2)
    salts = commit_all(market, books, job_id, [(a, ALGO), (b, 2 * ALGO)])
    job = market.job(job_id)
    land_at(chain, job.reveal_end)  # the orderer spends all but the last reveal round
    reveal(market, books, job_id, a, ALGO, salts)  # in the last round: counts
    with rejected("reveal window closed"):
        market.reveal_bid(b.address, job_id, price=2 * ALGO, salt=salts[b.address])
    job = close(chain, market, books, job_id, orderer)
    assert job.status == mk.Status.EXPIRED  # b's bid stayed sealed: no award
    books(market.reclaim(orderer.address, job_id), orderer.address)
    settle_everything(market, books, job_id, orderer)
    assert market.job(job_id) is None
    assert books.delta(orderer.address) == 0  # the orderer: its escrow, nothing more
    assert books.delta(a.address) == 0
    assert books.delta(b.address) == -int(job.bond)
    assert books.burned() == int(job.bond)
    books.check_conserved()


def test_4_the_winner_is_never_locked_beyond_the_acceptance_bound(
    chain, market, orderer, honest
) -> None:
    """Attack 4: a silent orderer. After the bounded acceptance window the winner claims its
    price and bond; the orderer can still collect the NFT it paid for."""
    robot = honest[1]
    books = Books(chain, market, [orderer.address, robot.address])
    job_id, _ = sole_bid_won(chain, market, books, orderer, robot, 3 * ALGO)
    books(market.deliver(robot.address, job_id, **GOOD_MAP), robot.address)
    job = market.job(job_id)
    assert job.accept_end - chain.last_round() == RULES.accept.min_rounds
    land_at(chain, job.accept_end + 1)
    books(market.claim_payment(robot.address, job_id), robot.address)
    assert books.delta(robot.address) == 3 * ALGO
    books(market.accept(orderer.address, job_id), orderer.address)
    books.check_conserved()


# ------------------------------------------------------------------ 5-7: extra accounts


def test_5_shill_bids_do_not_lower_the_price(chain, market, orderer, honest) -> None:
    """Attack 5 (it paid under second price, which the market no longer offers): the orderer
    registers four shill accounts and commits between the honest prices, then, having seen
    the honest reveals, opens only the shill just above the lowest. The auction is void: nobody
    is paid less, the honest bonds come back, the shills' sealed bonds are burned."""
    a, b = honest
    shills = [provider(chain, market, f"Shill {i}", algos=5) for i in range(4)]
    attacker = [orderer.address, *(s.address for s in shills)]
    books = Books(chain, market, [*attacker, a.address, b.address])
    job_id, _ = open_job(market, books, orderer, bids=6)
    shill_prices = [1_050_000, 1_500_000, 2_000_000, 2_500_000]
    salts = commit_all(
        market, books, job_id, [(a, ALGO), (b, 3 * ALGO), *zip(shills, shill_prices, strict=True)]
    )
    to_reveals(chain, market, job_id)
    reveal(market, books, job_id, a, ALGO, salts)
    reveal(market, books, job_id, b, 3 * ALGO, salts)
    reveal(market, books, job_id, shills[0], shill_prices[0], salts)
    job = close(chain, market, books, job_id, orderer)
    assert job.status == mk.Status.EXPIRED
    books(market.reclaim(orderer.address, job_id), orderer.address)
    settle_everything(market, books, job_id, orderer)
    bond = int(job.bond)
    assert sum(books.delta(x) for x in attacker) == -3 * bond  # three sealed shills burned
    assert books.delta(a.address) == books.delta(b.address) == 0
    assert books.burned() == 3 * bond
    books.check_conserved()


def test_5_revealed_shills_change_nothing_under_first_price(chain, market, orderer, honest) -> None:
    """The same shills, all revealed: the lowest honest bid wins at its own price."""
    a, b = honest
    shill = provider(chain, market, "Open Shill", algos=5)
    books = Books(chain, market, [orderer.address, shill.address, a.address, b.address])
    job_id, _ = open_job(market, books, orderer, bids=3)
    salts = commit_all(market, books, job_id, [(a, ALGO), (b, 3 * ALGO), (shill, 1_050_000)])
    to_reveals(chain, market, job_id)
    for robot, price in ((a, ALGO), (b, 3 * ALGO), (shill, 1_050_000)):
        reveal(market, books, job_id, robot, price, salts)
    job = close(chain, market, books, job_id, orderer)
    assert (job.winner, job.price) == (a.address, ALGO)
    books(market.deliver(a.address, job_id, **GOOD_MAP), a.address)
    books(market.accept(orderer.address, job_id), orderer.address)
    settle_everything(market, books, job_id, orderer)
    assert books.delta(a.address) == ALGO  # paid its own price, not less
    assert books.delta(b.address) == books.delta(shill.address) == 0
    books.check_conserved()


def test_6_a_selective_reveal_does_not_win(chain, market, orderer, honest) -> None:
    """Attack 6: one company commits 1, 2, 3 and 3.9 ALGO from four accounts, sees its
    competitor reveal 4 and opens only 3.9. Honest play wins at 1 ALGO; the attack wins
    nothing and burns three bonds, and the competitor keeps its bond."""
    competitor = honest[0]
    sybils = [provider(chain, market, "Selective Co", algos=5) for _ in range(4)]
    prices = [ALGO, 2 * ALGO, 3 * ALGO, 3_900_000]
    books = Books(
        chain, market, [orderer.address, competitor.address, *(s.address for s in sybils)]
    )
    job_id, _ = open_job(market, books, orderer, bids=5)
    salts = commit_all(
        market, books, job_id, [*zip(sybils, prices, strict=True), (competitor, 4 * ALGO)]
    )
    to_reveals(chain, market, job_id)
    reveal(market, books, job_id, competitor, 4 * ALGO, salts)
    reveal(market, books, job_id, sybils[3], prices[3], salts)
    job = close(chain, market, books, job_id, orderer)
    assert job.status == mk.Status.EXPIRED
    books(market.reclaim(competitor.address, job_id), competitor.address)  # anyone may
    settle_everything(market, books, job_id, competitor)
    bond = int(job.bond)
    assert sum(books.delta(s.address) for s in sybils) == -3 * bond
    assert books.delta(competitor.address) == 0
    assert books.delta(orderer.address) == 0
    books.check_conserved()


def test_7_an_orderer_cannot_cancel_its_auction_for_free(chain, market, orderer, honest) -> None:
    """Attack 7: the orderer bids 0 on its own job to learn every price and then never
    delivers. Its own account may not bid; a second account that wins and stays silent loses
    its bond to the burn, while the honest bidder gets its bond back."""
    robot = honest[0]
    with rejected("cannot bid on its own job"):
        market.register_provider(orderer.address, "Orderer Itself")
        job_id, _ = open_job(market, Books(chain, market, [orderer.address]), orderer)
        market.commit_bid(orderer.address, job_id, price=0, salt=mk.new_salt())
    shill = provider(chain, market, "Orderer's Shill", algos=5)
    books = Books(chain, market, [orderer.address, shill.address, robot.address])
    job_id, _ = open_job(market, books, orderer, bids=2)
    salts = commit_all(market, books, job_id, [(robot, 2 * ALGO), (shill, 0)])
    to_reveals(chain, market, job_id)
    reveal(market, books, job_id, robot, 2 * ALGO, salts)
    reveal(market, books, job_id, shill, 0, salts)
    job = close(chain, market, books, job_id, orderer)
    assert job.winner == shill.address
    land_at(chain, job.delivery_end + 1)
    books(market.reclaim(orderer.address, job_id), orderer.address)
    settle_everything(market, books, job_id, robot)
    bond = int(job.bond)
    assert books.delta(orderer.address) + books.delta(shill.address) == -bond
    assert books.delta(robot.address) == 0
    books.check_conserved()


# ------------------------------------------------------------------ 8-9: the registry and cells


def test_8_a_survey_cannot_replace_a_cells_map(chain, market, orderer, honest) -> None:
    """Attack 8: junk through publish_map (coverage 0, resolution 10^9 mm) is refused outright;
    a survey that meets the market's floor is listed but never becomes the cell's map; and a
    worse map paid through a colluding job cannot push out the better one."""
    robot = honest[0]
    vandal, colluder = provider(chain, market, "Vandal", algos=5), chain.new_account(10)
    books = Books(chain, market, [orderer.address, robot.address, vandal.address, colluder.address])
    cell = next(CELLS)
    job_id, _ = sole_bid_won(chain, market, books, orderer, robot, ALGO, cell=cell)
    asset = books(market.deliver(robot.address, job_id, **GOOD_MAP), robot.address).value
    books(market.accept(orderer.address, job_id), orderer.address)
    assert market.map_of_cell(cell).asset == asset

    junk = {"cid_digest": b"\x33" * 32, "content_hash": b"\x44" * 32}
    with rejected("coverage below the market's"):
        market.publish_map(vandal.address, cell, **junk, coverage=0, resolution_mm=40, price=ALGO)
    with rejected("resolution below the market's"):
        market.publish_map(
            vandal.address, cell, **junk, coverage=950, resolution_mm=10**9, price=ALGO
        )
    floor = {"coverage": RULES.min_coverage, "resolution_mm": RULES.max_resolution_mm}
    survey = books(
        market.publish_map(vandal.address, cell, **junk, **floor, price=ALGO), vandal.address
    )
    assert market.map_of_cell(cell).asset == asset  # listed, not recorded
    assert survey.value in market.listings_for_cell(cell)

    # A colluding orderer orders the cell at the market's floor and accepts its shill's map.
    worse = mk.Detail(resolution_mm=RULES.max_resolution_mm, min_coverage=RULES.min_coverage)
    created = market.create_job(
        colluder.address, cell, max_price=100_000, detail=worse, windows=SHORTEST
    )
    job2 = books(created, colluder.address).value
    salts = commit_all(market, books, job2, [(vandal, 100_000)])
    to_reveals(chain, market, job2)
    reveal(market, books, job2, vandal, 100_000, salts)
    close(chain, market, books, job2, colluder)
    books(
        market.deliver(
            vandal.address, job2, cid_digest=b"\x55" * 32, content_hash=b"\x66" * 32, **floor
        ),
        vandal.address,
    )
    accepted = books(market.accept(colluder.address, job2), colluder.address)
    assert "Recorded" not in [e.name for e in accepted.events]
    assert market.map_of_cell(cell).asset == asset
    books.check_conserved()


def test_8_the_registry_weighs_each_figure_of_a_map(chain, market, orderer, honest) -> None:
    """Attack 8, figure by figure: a later map with less coverage at the same resolution, or
    coarser cells at more coverage, leaves the cell's map in place; one better on coverage and
    as fine replaces it."""
    robot = honest[0]
    books = Books(chain, market, [orderer.address, robot.address])
    cell = next(CELLS)

    def paid_map(fill: int, coverage: int, resolution_mm: int) -> tuple[int, mk.CallResult]:
        job_id, _ = sole_bid_won(chain, market, books, orderer, robot, ALGO, cell=cell)
        fields = {"cid_digest": bytes([fill]) * 32, "content_hash": bytes([fill + 1]) * 32}
        delivered = market.deliver(
            robot.address, job_id, **fields, coverage=coverage, resolution_mm=resolution_mm
        )
        asset = books(delivered, robot.address).value
        return asset, books(market.accept(orderer.address, job_id), orderer.address)

    first, _ = paid_map(0x71, coverage=950, resolution_mm=40)
    assert market.map_of_cell(cell).asset == first
    for fill, coverage, resolution_mm in ((0x73, 920, 40), (0x75, 990, 50)):
        _, accepted = paid_map(fill, coverage=coverage, resolution_mm=resolution_mm)
        assert "Recorded" not in [e.name for e in accepted.events]
        assert market.map_of_cell(cell).asset == first
    better, accepted = paid_map(0x77, coverage=990, resolution_mm=40)
    assert accepted.event("Recorded").args["asset"] == better
    assert market.map_of_cell(cell).asset == better
    books.check_conserved()


def test_9_cell_ids_must_name_cells_of_the_grid(chain, market, orderer, honest) -> None:
    """Attack 9: a job for cell 2^64 - 1, a survey past the last cell."""
    last_tile = moon_cell(0) >> (2 * 19)
    past_the_end = (12 << 38) | 5
    for bad in (2**64 - 1, past_the_end, (last_tile << 38) | (302_078 << 19)):
        with rejected("not a cell of the grid"):
            market.create_job(orderer.address, bad, max_price=ALGO, detail=DETAIL, windows=SHORTEST)
        with rejected("not a cell of the grid"):
            publish_survey(market, honest[0].address, cell=bad, fill=1, price=ALGO)


# ------------------------------------------------------------------ 10-11: listings, identities


def list_unchecked(market, sender: str, asset: int, *, price: int) -> mk.CallResult:
    """A list_map call as a client without the price check would send it."""
    axfer = market.algorand.create_transaction.asset_transfer(
        AssetTransferParams(sender=sender, asset_id=asset, amount=1, receiver=market.address)
    )
    pay = market._payment(sender, mk.LISTING_BOX_MBR)
    boxes = [mk.listing_box(market.cell_of_asset(asset), asset)]
    params = market._params(sender, boxes=boxes, assets=[asset])
    return market.send(market._group().list_map((pay, axfer, price), params))


def test_10_a_closed_sellers_listing_can_still_be_bought(chain, market, honest) -> None:
    """Attack 10: the seller closes its account after listing. A listing asks at least the
    minimum balance, so its proceeds reopen the account: the buyer gets the NFT, the seller
    its price and deposit. A listing below that floor is refused."""
    seller, sink, buyer = chain.new_account(5), chain.new_account(1), chain.new_account(5)
    maker = honest[0]
    published = publish_survey(market, maker.address, cell=next(CELLS), fill=7, price=200_000)
    asset = published.value
    market.buy_map(seller.address, asset)  # the seller owns the NFT
    with pytest.raises(ValueError, match="at least 100000"):
        market.list_map(seller.address, asset, price=99_999)
    with rejected("a listing asks at least 0.1 ALGO"):  # the contract's own rule, past the client
        list_unchecked(market, seller.address, asset, price=99_999)
    books = Books(chain, market, [seller.address, sink.address, buyer.address])
    books(market.list_map(seller.address, asset, price=mk.MIN_LISTING_PRICE), seller.address)
    opt_out = chain.algorand.send.asset_transfer(
        AssetTransferParams(
            sender=seller.address,
            receiver=market.address,
            asset_id=asset,
            amount=0,
            close_asset_to=market.address,
        )
    )
    books.pay_fee(seller.address, int(opt_out.transaction.asset_transfer.fee))
    closing = chain.algorand.send.payment(
        PaymentParams(
            sender=seller.address,
            receiver=sink.address,
            amount=AlgoAmount(micro_algo=0),
            close_remainder_to=sink.address,
        )
    )
    books.pay_fee(seller.address, int(closing.transaction.payment.fee))
    books(market.buy_map(buyer.address, asset), buyer.address)
    holding = chain.algorand.client.algod.account_asset_info(buyer.address, asset)
    assert holding["asset-holding"]["amount"] == 1
    assert chain.algorand.client.algod.account_info(seller.address)["amount"] == (
        mk.MIN_LISTING_PRICE + mk.LISTING_BOX_MBR
    )
    books.check_conserved()


def test_10_an_expired_listing_cannot_be_bought_and_goes_back(chain, tmp_path) -> None:
    """No listing stays for sale forever: after the market's listing rounds it cannot be
    bought, and its seller takes the NFT and deposit back."""
    import dataclasses

    rules = dataclasses.replace(RULES, listing_rounds=3)
    short = new_market(chain, tmp_path, rules=rules, name="ShortListings")
    maker, buyer = provider(chain, short, "Lister", algos=5), chain.new_account(5)
    books = Books(chain, short, [maker.address, buyer.address])
    published = books(
        publish_survey(short, maker.address, cell=next(CELLS), fill=9, price=ALGO),
        maker.address,
    )
    expires = published.event("Listed").args["expires_round"]
    assert expires == published.round + 3
    land_at(chain, expires + 1)
    with pytest.raises(LookupError, match="expired"):
        short.buy_map(buyer.address, published.value)
    books(short.delist_map(maker.address, published.value), maker.address)
    assert books.delta(maker.address) == -mk.ASSET_MBR  # the NFT's minimum balance, for good
    books.check_conserved()


def test_11_an_identity_costs_a_stake_held_while_bids_are_open(chain, market, orderer) -> None:
    """Attack 11: registration used to be a free, refundable box. It now locks the market's
    stake, and a provider cannot take it back while a bid of its is open."""
    robot = chain.new_account(5)
    books = Books(chain, market, [robot.address, orderer.address])
    books(market.register_provider(robot.address, "Sybil 1"), robot.address)
    assert books.delta(robot.address) == -mk.registration_payment(RULES, "Sybil 1")
    assert RULES.provider_stake == ALGO
    job_id, _ = open_job(market, books, orderer)
    salts = commit_all(market, books, job_id, [(robot, ALGO)])
    assert market.provider(robot.address).open_bids == 1
    with rejected("bids still open"):
        market.unregister_provider(robot.address)
    to_reveals(chain, market, job_id)
    reveal(market, books, job_id, robot, ALGO, salts)
    job = close(chain, market, books, job_id, orderer)
    land_at(chain, job.delivery_end + 1)
    books(market.reclaim(orderer.address, job_id), orderer.address)  # it never delivered
    assert market.provider(robot.address).open_bids == 0
    books(market.unregister_provider(robot.address), robot.address)
    # stake back, the late bond burned, the reputation box (and its default) kept for good
    assert books.delta(robot.address) == -int(job.bond) - mk.REPUTATION_BOX_MBR
    books.check_conserved()

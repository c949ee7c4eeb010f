"""The MappingMarket's lifecycles running its compiled TEAL on a chain, through the generated typed
client (wrapped by market.client). The chain is whatever the `chain` fixture gives: the embedded
devnet by default, AlgoKit LocalNet under `make test-localnet`.

Every lifecycle keeps books (chain_market.Books): the algos of all accounts involved (the app's
included) plus the fees they paid stay constant, and the app's spendable balance grows by exactly
what the market burned, so nothing is stranded in it. The attacks of the threat model are in
test_market_attacks.py.
"""

from __future__ import annotations

import base64
import dataclasses
import hashlib
import os
import subprocess
import sys
from pathlib import Path

import pytest
from algokit_utils import (
    AlgoAmount,
    AppDeleteParams,
    AppUpdateParams,
    AssetCreateParams,
    AssetTransferParams,
    PaymentParams,
)
from algosdk import encoding
from algosdk.atomic_transaction_composer import TransactionWithSigner
from algosdk.error import AlgodHTTPError
from algosdk.transaction import OnComplete
from chain_market import (
    DETAIL,
    MAX_PRICE,
    NAMES,
    TEST_RULES,
    Books,
    balance,
    fresh_cells,
    land_at,
    map_fields,
    moon_cell,
    new_market,
    rejected,
    run_auction,
    settle_losers,
    unique,
    windows,
)

from deploy.market import MarketConfig, deploy_market
from market import client as mk
from market import metadata as meta

pytestmark = pytest.mark.devnet

FRESH_CELLS = fresh_cells(1_000)


def open_job(
    market: mk.Market, orderer, commits: int, reveals: int, cell: int | None = None
) -> int:
    """A job at the test's maximum price whose windows fit `commits` and `reveals` transactions,
    on `cell` (a fresh one by default): its id."""
    cell = next(FRESH_CELLS) if cell is None else cell
    w = windows(commits, reveals)
    return market.create_job(orderer, cell, max_price=MAX_PRICE, detail=DETAIL, windows=w).value


@pytest.fixture(scope="module")
def market(chain, tmp_path_factory) -> mk.Market:
    return new_market(chain, tmp_path_factory.mktemp("deploy"), name="MappingMarketTest")


@pytest.fixture(scope="module")
def orderer(chain):
    return chain.new_account(60)


@pytest.fixture(scope="module")
def robots(chain, market):
    accounts = [chain.new_account(20) for _ in NAMES]
    for account, name in zip(accounts, NAMES, strict=True):
        market.register_provider(account.address, name)
    return accounts


def auction_on_a_fresh_cell(market, chain, books, orderer, bids, **kw) -> object:
    return run_auction(market, chain, books, orderer, bids, next(FRESH_CELLS), **kw)


def metadata_for(market: mk.Market, job_id: int, cell_id: int, robot, company: str) -> bytes:
    files = meta.MapFiles.from_bytes(
        b"P5\n2 2\n255\n\x00\x00\x00\x00", b"resolution: 0.04\n", b"png"
    )
    return meta.build_metadata(
        grid=meta.GridParams(market.grid.m, market.grid.n, float(market.grid.radius_m)),
        cell_id=cell_id,
        files=files,
        robot_address=robot.address,
        company=company,
        job_id=job_id,
        app_id=market.app_id,
        quality=meta.DeclaredQuality(950, 0.04, 0.1, 120.0, 5_000.0),
    )


# ------------------------------------------------------------------ whole lifecycles


def test_full_job_first_price(chain, market, orderer, robots) -> None:
    books = Books(chain, market, [orderer.address, *(r.address for r in robots)])
    app_min_before = int(chain.algorand.client.algod.account_info(market.address)["min-balance"])
    start = chain.last_round() + 1
    cell = moon_cell(123, 456)
    bids = [(robots[0], 900_000, True), (robots[1], 700_000, True), (robots[2], 800_000, True)]
    auction = run_auction(market, chain, books, orderer, bids, cell)
    winner = robots[1]
    assert auction.job.status == mk.Status.AWARDED
    assert (auction.job.winner, auction.job.price) == (winner.address, 700_000)

    metadata = metadata_for(market, auction.job_id, cell, winner, NAMES[1])
    digest = bytes(meta.metadata_cid(metadata).raw_digest)  # what the reserve address holds
    content = hashlib.sha256(b"the map").digest()
    delivered = books(
        market.deliver(
            winner.address,
            auction.job_id,
            cid_digest=digest,
            content_hash=content,
            coverage=950,
            resolution_mm=40,
        ),
        winner.address,
    )
    asset_id = delivered.value
    assert delivered.event("Delivered").args["asset"] == asset_id
    assert market.map_of_cell(cell) is None  # recorded once paid, not on delivery

    asset = chain.algorand.client.algod.asset_info(asset_id)
    params = asset["params"]
    assert meta.check_arc19_asset(asset, metadata).ok
    assert params["creator"] == params["manager"] == market.address
    assert params["reserve"] == encoding.encode_address(digest)
    assert base64.b64decode(params["metadata-hash"]) == digest
    assert (params["name"], params["unit-name"]) == (f"HexMap {cell}@arc3", "HEXMAP")
    assert "freeze" not in params or params["freeze"] == encoding.encode_address(bytes(32))
    assert "clawback" not in params or params["clawback"] == encoding.encode_address(bytes(32))

    accepted = books(market.accept(orderer.address, auction.job_id), orderer.address)
    assert [e.name for e in accepted.events] == ["Recorded", "Paid", "Accepted"]
    record = market.map_of_cell(cell)
    assert (record.asset, record.job_id, record.coverage) == (asset_id, auction.job_id, 950)
    holding = chain.algorand.client.algod.account_asset_info(orderer.address, asset_id)
    assert holding["asset-holding"]["amount"] == 1
    settle_losers(market, books, auction, robots)

    assert market.job(auction.job_id) is None
    assert all(market.bid(auction.job_id, r.address) is None for r in robots)
    assert books.delta(winner.address) == 700_000
    assert books.delta(robots[0].address) == books.delta(robots[2].address) == 0
    # The orderer pays the price and the NFT's lasting minimum balance (asset + registry entry).
    assert books.delta(orderer.address) == -(700_000 + mk.MINT_RESERVE)
    app_min_after = int(chain.algorand.client.algod.account_info(market.address)["min-balance"])
    assert app_min_after - app_min_before == mk.MINT_RESERVE
    books.check_conserved()
    # The whole story, from the chain alone (the indexer's view of the app's logs).
    story = [
        e.event.name
        for e in market.events(min_round=start)
        if e.event.args.get("job_id") == auction.job_id
    ]
    assert story == [
        "JobCreated",
        *["BidCommitted"] * 3,
        *["BidRevealed"] * 3,
        "Awarded",
        "Delivered",
        "Recorded",
        "Paid",
        "Accepted",
        *["BidSettled"] * 2,
    ]


@pytest.mark.parametrize("reveal_order", [[0, 1, 2], [2, 1, 0], [1, 2, 0]])
def test_a_tie_goes_to_the_earliest_commitment_in_any_reveal_order(
    chain, market, orderer, robots, reveal_order
) -> None:
    books = Books(chain, market, [orderer.address, *(r.address for r in robots)])
    bids = [(robots[0], 500_000, True), (robots[1], 500_000, True), (robots[2], 500_000, True)]
    auction = auction_on_a_fresh_cell(
        market, chain, books, orderer, bids, reveal_order=reveal_order
    )
    assert (auction.job.winner, auction.job.price) == (robots[0].address, 500_000)
    # Settle: the winner lets the delivery deadline pass; anyone may then reclaim for the SO.
    land_at(chain, auction.job.delivery_end + 1)
    books(market.reclaim(robots[1].address, auction.job_id), robots[1].address)
    settle_losers(market, books, auction, robots)
    bond = int(auction.job.bond)
    assert books.delta(robots[0].address) == -bond
    assert books.burned() == bond  # the late winner's bond: nobody's gain
    assert books.delta(orderer.address) == 0
    books.check_conserved()


def test_a_new_lowest_bid_displaces_the_old_in_either_reveal_order(
    chain, market, orderer, robots
) -> None:
    books = Books(chain, market, [orderer.address, robots[0].address, robots[1].address])
    for order in ([0, 1], [1, 0]):
        bids = [(robots[0], 800_000, True), (robots[1], 600_000, True)]
        auction = auction_on_a_fresh_cell(market, chain, books, orderer, bids, reveal_order=order)
        assert (auction.job.winner, auction.job.price) == (robots[1].address, 600_000)
        land_at(chain, auction.job.delivery_end + 1)
        books(market.reclaim(orderer.address, auction.job_id), orderer.address)
        settle_losers(market, books, auction, robots[:2])
    books.check_conserved()


def test_no_bids_expires_and_the_orderer_reclaims_everything(chain, market, orderer) -> None:
    books = Books(chain, market, [orderer.address])
    auction = auction_on_a_fresh_cell(market, chain, books, orderer, [])
    assert auction.job.status == mk.Status.EXPIRED
    result = books(market.reclaim(orderer.address, auction.job_id), orderer.address)
    assert result.event("Reclaimed").args["amount"] == MAX_PRICE + mk.MINT_RESERVE
    assert market.job(auction.job_id) is None
    assert books.delta(orderer.address) == 0
    books.check_conserved()


def test_a_bid_left_sealed_voids_the_auction_and_burns_its_bond(
    chain, market, orderer, robots
) -> None:
    """Whoever keeps a commitment sealed cannot choose its price after seeing the others': the
    auction has no winner, the revealed bonds come back, the sealed one is burned, and the
    orderer gets its whole escrow back."""
    books = Books(chain, market, [orderer.address, robots[0].address, robots[1].address])
    bids = [(robots[0], 400_000, True), (robots[1], 100_000, False)]
    auction = auction_on_a_fresh_cell(market, chain, books, orderer, bids)
    assert auction.job.status == mk.Status.EXPIRED
    assert (auction.job.bids, auction.job.reveals) == (2, 1)
    settled = books(
        market.settle_bid(orderer.address, auction.job_id, bidder=robots[1].address),
        orderer.address,
    )
    bond = int(auction.job.bond)
    assert settled.event("BidSettled").args == {
        "job_id": auction.job_id, "bidder": robots[1].address, "refunded": 0, "burned": bond,
    }  # fmt: skip
    books(market.reclaim(orderer.address, auction.job_id), orderer.address)
    settle_losers(market, books, auction, robots[:1])
    assert market.job(auction.job_id) is None
    assert books.delta(robots[0].address) == 0
    assert books.delta(robots[1].address) == -bond
    assert books.delta(orderer.address) == 0
    assert books.burned() == bond
    books.check_conserved()


def test_delivery_timeout_and_reclaim(chain, market, orderer, robots) -> None:
    robot = robots[2]
    books = Books(chain, market, [orderer.address, robot.address])
    auction = auction_on_a_fresh_cell(market, chain, books, orderer, [(robot, 300_000, True)])
    with rejected("delivery deadline not passed"):
        market.reclaim(orderer.address, auction.job_id)
    land_at(chain, auction.job.delivery_end + 1)
    with rejected("delivery deadline passed"):
        market.deliver(
            robot.address,
            auction.job_id,
            **map_fields(5),
        )
    books(market.reclaim(orderer.address, auction.job_id), orderer.address)
    assert market.job(auction.job_id) is None
    bond = int(auction.job.bond)
    assert books.delta(orderer.address) == 0  # its escrow back, and nobody's bond
    assert books.delta(robot.address) == -bond
    assert books.burned() == bond
    assert market.provider(robot.address).open_bids == 0
    books.check_conserved()


def test_acceptance_timeout_and_claim(chain, market, orderer, robots) -> None:
    robot = robots[0]
    books = Books(chain, market, [orderer.address, robot.address])
    auction = auction_on_a_fresh_cell(market, chain, books, orderer, [(robot, 1_000_000, True)])
    delivered = books(
        market.deliver(
            robot.address,
            auction.job_id,
            **map_fields(7),
        ),
        robot.address,
    )
    job = market.job(auction.job_id)
    with rejected("acceptance window still open"):
        market.claim_payment(robot.address, auction.job_id)
    land_at(chain, job.accept_end + 1)
    claimed = books(market.claim_payment(robot.address, auction.job_id), robot.address)
    assert [e.name for e in claimed.events] == ["Recorded", "Paid"]
    assert market.job(auction.job_id).status == mk.Status.PAID
    assert books.delta(robot.address) == 1_000_000
    # The orderer collects the NFT it paid for later; the job box goes then.
    books(market.accept(orderer.address, auction.job_id), orderer.address)
    holding = chain.algorand.client.algod.account_asset_info(orderer.address, delivered.value)
    assert holding["asset-holding"]["amount"] == 1
    assert market.job(auction.job_id) is None
    books.check_conserved()


def close_account(chain, account, sink: str) -> int:
    """Close `account` to `sink`; returns the fee paid."""
    result = chain.algorand.send.payment(
        PaymentParams(
            sender=account.address,
            receiver=sink,
            amount=AlgoAmount(micro_algo=0),
            close_remainder_to=sink,
        )
    )
    return int(result.transaction.payment.fee)


def test_a_bidder_closing_its_account_cannot_block_the_orderer(chain, market, orderer) -> None:
    """A bid that is never revealed, from an account then closed: the bid box's deposit cannot
    be refunded to it (below the minimum balance), so it is burned with the bond; the orderer's
    job settles all the same and it gets exactly its escrow back."""
    silent, sink = chain.new_account(3), chain.new_account(1)
    market.register_provider(silent.address, "Gone Tomorrow")
    books = Books(chain, market, [orderer.address, silent.address, sink.address])
    auction = auction_on_a_fresh_cell(market, chain, books, orderer, [(silent, 100, False)])
    books.pay_fee(silent.address, close_account(chain, silent, sink.address))
    books(market.reclaim(orderer.address, auction.job_id), orderer.address)
    settled = books(
        market.settle_bid(orderer.address, auction.job_id, bidder=silent.address), orderer.address
    )
    assert settled.event("BidSettled").args["refunded"] == 0
    assert market.job(auction.job_id) is None
    assert books.delta(orderer.address) == 0
    assert books.burned() == int(auction.job.bond) + mk.BID_BOX_MBR
    assert balance(chain, silent.address) == 0
    books.check_conserved()


def test_a_winner_closing_its_account_cannot_block_the_reclaim(chain, market, orderer) -> None:
    winner, sink = chain.new_account(3), chain.new_account(1)
    market.register_provider(winner.address, "Gone Tomorrow Too")
    books = Books(chain, market, [orderer.address, winner.address, sink.address])
    auction = auction_on_a_fresh_cell(market, chain, books, orderer, [(winner, 100, True)])
    books.pay_fee(winner.address, close_account(chain, winner, sink.address))
    land_at(chain, auction.job.delivery_end + 1)
    books(market.reclaim(orderer.address, auction.job_id), orderer.address)
    assert market.job(auction.job_id) is None
    assert books.delta(orderer.address) == 0
    assert books.burned() == int(auction.job.bond) + mk.BID_BOX_MBR
    books.check_conserved()


# ------------------------------------------------------------------ refusals


def test_late_commit_early_and_late_reveal(chain, market, orderer, robots) -> None:
    cell = next(FRESH_CELLS)
    job_id = open_job(market, orderer.address, commits=2, reveals=1, cell=cell)
    salt = mk.new_salt()
    market.commit_bid(robots[0].address, job_id, price=10, salt=salt)
    job = market.job(job_id)
    with rejected("reveal window not open yet"):
        market.reveal_bid(robots[0].address, job_id, price=10, salt=salt)
    land_at(chain, job.commit_end + 1)
    with rejected("commit window closed"):
        market.commit_bid(robots[1].address, job_id, price=10, salt=salt)
    land_at(chain, job.reveal_end + 1)
    with rejected("reveal window closed"):
        market.reveal_bid(robots[0].address, job_id, price=10, salt=salt)
    market.close_auction(orderer.address, job_id)
    market.reclaim(orderer.address, job_id)
    market.settle_bid(orderer.address, job_id, bidder=robots[0].address)
    assert market.job(job_id) is None


def test_wrong_reveal_double_bid_and_unregistered_bidder(chain, market, orderer, robots) -> None:
    stranger = chain.new_account(2)
    job_id = open_job(market, orderer.address, commits=3, reveals=3)
    salt = mk.new_salt()
    with rejected("not a registered provider"):
        market.commit_bid(stranger.address, job_id, price=10, salt=salt)
    market.commit_bid(robots[0].address, job_id, price=10, salt=salt)
    with rejected("one bid per bidder per job"):
        market.commit_bid(robots[0].address, job_id, price=20, salt=mk.new_salt())
    land_at(chain, market.job(job_id).commit_end + 1)
    with rejected("does not match the commitment"):
        market.reveal_bid(robots[0].address, job_id, price=11, salt=salt)
    with rejected("does not match the commitment"):
        market.reveal_bid(robots[0].address, job_id, price=10, salt=mk.new_salt())
    market.reveal_bid(robots[0].address, job_id, price=10, salt=salt)
    land_at(chain, market.job(job_id).reveal_end + 1)
    market.close_auction(orderer.address, job_id)
    with rejected("only the winner delivers"):
        market.deliver(
            robots[1].address,
            job_id,
            **map_fields(9),
        )
    land_at(chain, market.job(job_id).delivery_end + 1)
    market.reclaim(orderer.address, job_id)
    assert market.job(job_id) is None


def test_a_price_above_max_price_can_never_be_revealed(chain, market, orderer, robots) -> None:
    """A bidder cannot win above the orderer's cap: its reveal is refused, its commitment stays
    sealed, the auction is void and the orderer gets its whole escrow back."""
    books = Books(chain, market, [orderer.address, robots[0].address])
    created = market.create_job(
        orderer.address,
        next(FRESH_CELLS),
        max_price=MAX_PRICE,
        detail=DETAIL,
        windows=windows(1, 1),
    )
    job_id = books(created, orderer.address).value
    salt = mk.new_salt()
    books(market.commit_bid(robots[0].address, job_id, price=MAX_PRICE + 1, salt=salt),
          robots[0].address)  # fmt: skip
    land_at(chain, market.job(job_id).commit_end + 1)
    with rejected("price above max_price"):
        market.reveal_bid(robots[0].address, job_id, price=MAX_PRICE + 1, salt=salt)
    land_at(chain, market.job(job_id).reveal_end + 1)
    books(market.close_auction(orderer.address, job_id), orderer.address)
    assert market.job(job_id).status == mk.Status.EXPIRED
    books(market.settle_bid(orderer.address, job_id, bidder=robots[0].address), orderer.address)
    books(market.reclaim(orderer.address, job_id), orderer.address)
    assert market.job(job_id) is None
    assert books.delta(orderer.address) == 0  # fees aside, the orderer lost nothing
    assert books.delta(robots[0].address) == -int(market.bond_for(MAX_PRICE))  # burned
    books.check_conserved()


def test_wrong_payment_amount_receiver_and_asset(chain, market, orderer, robots) -> None:
    o = orderer.address
    cell = next(FRESH_CELLS)
    short = market._payment(o, mk.job_payment(MAX_PRICE) - 1)
    with rejected("wrong payment amount"):
        market.create_job(
            o, cell, max_price=MAX_PRICE, detail=DETAIL, windows=windows(1, 1), payment=short
        )
    job_id = open_job(market, o, commits=1, reveals=1, cell=cell)
    robot = robots[0].address
    bond = market.bond_for(MAX_PRICE)
    elsewhere = market._payment(robot, mk.bid_payment(bond), receiver=o)
    with rejected("payment not to the app"):
        market.commit_bid(robot, job_id, price=10, salt=mk.new_salt(), payment=elsewhere)
    # A market-looking NFT made by someone else cannot be listed.
    fake = chain.algorand.send.asset_create(
        AssetCreateParams(
            sender=robot, total=1, decimals=0, asset_name=f"HexMap {cell}@arc3", unit_name="HEXMAP"
        )
    ).asset_id
    with pytest.raises(ValueError, match="not a map NFT"):
        market.list_map(robot, fake, price=1_000_000)
    # Sent anyway, the ledger refuses it first: the app never opts in to an asset it did not
    # create (the contract's own creator check is exercised offline).
    with pytest.raises(AlgodHTTPError, match="must optin"):
        market.send(_raw_list(market, robot, fake, cell=cell))
    land_at(chain, market.job(job_id).reveal_end + 1)
    market.close_auction(o, job_id)
    market.reclaim(o, job_id)


def _raw_list(market: mk.Market, seller: str, asset_id: int, cell: int):
    """A list_map group built by hand (the client wrapper refuses foreign assets itself)."""
    pay = market._payment(seller, mk.LISTING_BOX_MBR)
    axfer = market.algorand.create_transaction.asset_transfer(
        AssetTransferParams(sender=seller, asset_id=asset_id, amount=1, receiver=market.address)
    )
    params = market._params(seller, boxes=[mk.listing_box(cell, asset_id)], assets=[asset_id])
    return market._group().list_map((pay, axfer, 1_000_000), params)


def test_rekey_to_and_close_to_are_refused(chain, market, orderer, robots) -> None:
    """Groups the ledger would accept, so that the contract's own checks are what refuse them:
    after a rekeying payment the app call is signed by the new key; after a closing payment the
    payment covers the app call's fee (the closed account could not pay it)."""
    robot = robots[1].address
    thief = chain.new_account(1)
    job_id = open_job(market, orderer.address, commits=1, reveals=1)
    amount = mk.bid_payment(market.bond_for(MAX_PRICE))
    boxes = [mk.job_box(job_id), mk.bid_box(job_id, robot), mk.provider_box(robot)]
    boxes.append(mk.reputation_box(robot))  # the job's gate reads the bidder's record
    sealed = mk.commitment(job_id, robot, 10, mk.new_salt())

    rekeying = TransactionWithSigner(
        market._payment(robot, amount, rekey_to=thief.address), robots[1].signer
    )
    call = dataclasses.replace(market._params(robot, boxes=boxes), signer=thief.signer)
    with rejected("rekey-to not allowed"):
        market.send(market._group().commit_bid((job_id, sealed, rekeying), call))

    fee_for_both = AlgoAmount(micro_algo=2 * mk.MIN_FEE)
    closing = market._payment(
        robot, amount, close_remainder_to=thief.address, static_fee=fee_for_both
    )
    call = dataclasses.replace(
        market._params(robot, boxes=boxes), static_fee=AlgoAmount(micro_algo=0)
    )
    with rejected("close-to not allowed"):
        market.send(market._group().commit_bid((job_id, sealed, closing), call))

    info = chain.algorand.client.algod.account_info(robot)
    assert "auth-addr" not in info and info["amount"] > 1_000_000
    land_at(chain, market.job(job_id).reveal_end + 1)
    market.close_auction(orderer.address, job_id)
    market.reclaim(orderer.address, job_id)


# ------------------------------------------------------------------ the buy side


def test_listing_buying_and_delisting(chain, market, orderer, robots) -> None:
    buyer = chain.new_account(10)
    robot = robots[2]
    cell = next(FRESH_CELLS)
    books = Books(chain, market, [orderer.address, robot.address, buyer.address])
    auction = run_auction(market, chain, books, orderer, [(robot, 500_000, True)], cell)
    asset_id = books(
        market.deliver(
            robot.address,
            auction.job_id,
            **map_fields(11),
        ),
        robot.address,
    ).value
    books(market.accept(orderer.address, auction.job_id), orderer.address)

    listed = books(market.list_map(orderer.address, asset_id, price=2_000_000), orderer.address)
    assert listed.event("Listed").args == {
        "asset": asset_id,
        "cell_id": cell,
        "seller": orderer.address,
        "price": 2_000_000,
        "expires_round": listed.round + TEST_RULES.listing_rounds,
    }
    found = market.listings_for_cell(cell)
    assert list(found) == [asset_id] and found[asset_id].price == 2_000_000
    assert market.listings_for_cell(cell + 1) == {}
    with rejected("wrong payment amount"):
        market.buy_map(buyer.address, asset_id, payment=market._payment(buyer.address, 1_999_999))
    with rejected("only the seller delists"):
        market.delist_map(buyer.address, asset_id)
    sold = books(market.buy_map(buyer.address, asset_id), buyer.address)
    assert sold.event("Sold").args["buyer"] == buyer.address
    holding = chain.algorand.client.algod.account_asset_info(buyer.address, asset_id)
    assert holding["asset-holding"]["amount"] == 1
    assert market.listings_for_cell(cell) == {}

    books(market.list_map(buyer.address, asset_id, price=3_000_000), buyer.address)
    books(market.delist_map(buyer.address, asset_id), buyer.address)
    holding = chain.algorand.client.algod.account_asset_info(buyer.address, asset_id)
    assert holding["asset-holding"]["amount"] == 1
    assert books.delta(buyer.address) == -2_000_000
    assert books.delta(orderer.address) == 2_000_000 - 500_000 - mk.MINT_RESERVE
    books.check_conserved()


def test_a_provider_publishes_its_own_survey_for_sale(chain, market, orderer, robots) -> None:
    """The make-or-buy market's supply side: a robot maps a cell on its own initiative, the
    market mints the NFT and lists it; a buyer gets it; an unsold one goes back to its maker."""
    surveyor, buyer = robots[0], chain.new_account(10)
    cell = next(FRESH_CELLS)
    books = Books(chain, market, [surveyor.address, buyer.address])
    digest = hashlib.sha256(b"survey metadata").digest()

    def survey(publisher: str, content: bytes = b"\x01" * 32, price: int = 700_000, **payment):
        return market.publish_map(
            publisher,
            cell,
            cid_digest=digest,
            content_hash=content,
            coverage=990,
            resolution_mm=40,
            price=price,
            **payment,
        )

    with rejected("not a registered provider"):
        survey(buyer.address)
    with rejected("wrong payment amount"):
        survey(
            surveyor.address,
            payment=market._payment(surveyor.address, market.publish_payment() - 1),
        )
    published = books(survey(surveyor.address), surveyor.address)
    asset_id = published.value
    assert published.event("Published").args["publisher"] == surveyor.address
    assert published.event("Listed").args == {
        "asset": asset_id, "cell_id": cell, "seller": surveyor.address, "price": 700_000,
        "expires_round": published.round + TEST_RULES.listing_rounds,
    }  # fmt: skip
    params = chain.algorand.client.algod.asset_info(asset_id)["params"]
    assert params["url"] == mk.ARC19_URL and params["total"] == 1 and params["decimals"] == 0
    assert encoding.decode_address(params["reserve"]) == digest
    assert base64.b64decode(params["metadata-hash"]) == digest
    assert market.map_of_cell(cell) is None  # a survey is found by its listing, not recorded
    assert list(market.listings_for_cell(cell)) == [asset_id]
    books(market.buy_map(buyer.address, asset_id), buyer.address)
    assert books.delta(surveyor.address) == 700_000 - mk.ASSET_MBR
    assert books.delta(buyer.address) == -700_000

    unsold = books(survey(surveyor.address, b"\x02" * 32, 900_000), surveyor.address).value
    assert market.map_of_cell(cell) is None
    books(market.delist_map(surveyor.address, unsold), surveyor.address)  # opt-in grouped in
    holding = chain.algorand.client.algod.account_asset_info(surveyor.address, unsold)
    assert holding["asset-holding"]["amount"] == 1
    books.check_conserved()


def test_unregister_returns_the_stake_and_deposit(chain, market) -> None:
    robot = chain.new_account(3)
    books = Books(chain, market, [robot.address])
    registered = books(market.register_provider(robot.address, "Short Lived"), robot.address)
    assert registered.event("ProviderRegistered").args["stake"] == TEST_RULES.provider_stake
    assert books.delta(robot.address) == -mk.registration_payment(TEST_RULES, "Short Lived")
    assert market.provider(robot.address).name == "Short Lived"
    books(market.unregister_provider(robot.address), robot.address)
    assert market.provider(robot.address) is None
    # everything back but the reputation box, kept for good so that leaving washes no record
    assert books.delta(robot.address) == -mk.REPUTATION_BOX_MBR
    books.check_conserved()


# ------------------------------------------------------------------ deployment


def test_deploy_is_idempotent_and_records_the_app(chain, tmp_path: Path) -> None:
    from deploy.market import DeployError, read_records, recorded_market

    path = tmp_path / "deployments.json"
    config = MarketConfig(name=unique("MappingMarketDeployTest"))
    first = deploy_market(chain.algorand, chain.dispenser, config, path=path)
    other = dataclasses.replace(config, rules=dataclasses.replace(config.rules, bond_bps=1))
    with pytest.raises(DeployError, match="created under other rules"):
        deploy_market(chain.algorand, chain.dispenser, other, path=path)
    again = deploy_market(chain.algorand, chain.dispenser, config, path=path)
    assert first.operation == "created" and again.operation == "reused"
    assert again.deployment.app_id == first.deployment.app_id
    assert first.funded == 100_000 and again.funded == 0
    (record,) = read_records(path).values()
    assert record["app_id"] == first.deployment.app_id
    assert recorded_market(chain.algorand, config.name, path).app_id == first.deployment.app_id


def _cli(chain, *args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    if chain.devnet is not None:  # our own devnet: point the command at it
        env.update(chain.devnet.env())
    return subprocess.run(
        [sys.executable, "-m", "deploy", *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )


def test_deploy_command(chain, tmp_path: Path) -> None:
    path = str(tmp_path / "deployments.json")
    name = unique("MappingMarketCli")
    first = _cli(chain, "--name", name, "--deployments", path)
    assert first.returncode == 0, first.stderr
    assert f"{name} app" in first.stdout and ": created" in first.stdout
    second = _cli(chain, "--name", name, "--deployments", path)
    assert second.returncode == 0 and ": reused" in second.stdout
    bad = _cli(chain, "--bond-floor", "0", "--deployments", path)
    assert bad.returncode == 1
    assert bad.stderr.strip() == "error: bonds need a floor of at least 1 microalgo"


def test_a_stale_record_is_not_trusted(chain, tmp_path: Path) -> None:
    import json

    from deploy.market import DeployError, recorded_market

    path = tmp_path / "deployments.json"
    config = MarketConfig(name=unique("MappingMarketStale"))
    result = deploy_market(chain.algorand, chain.dispenser, config, path=path)
    records = json.loads(path.read_text())
    (genesis_hash,) = records
    records[genesis_hash]["app_id"] = 987_654_321  # as after a devnet reset
    path.write_text(json.dumps(records))
    with pytest.raises(DeployError, match="no longer exists"):
        recorded_market(chain.algorand, config.name, path)
    records[genesis_hash]["app_id"] = result.deployment.app_id
    records[genesis_hash]["approval_sha256"] = "0" * 64  # the id now names another program
    path.write_text(json.dumps(records))
    with pytest.raises(DeployError, match="another program"):
        recorded_market(chain.algorand, config.name, path)
    again = deploy_market(chain.algorand, chain.dispenser, config, path=path)
    assert recorded_market(chain.algorand, config.name, path).app_id == again.deployment.app_id


def test_the_app_can_be_neither_updated_nor_deleted(chain, market) -> None:
    """What Tealer's is-updatable / is-deletable findings claim, refused on chain: the creator's
    own UpdateApplication and DeleteApplication calls fail the NoOp-only guard."""
    creator = chain.algorand.client.algod.application_info(market.app_id)["params"]["creator"]
    assert creator == chain.dispenser.address
    programs = chain.algorand.client.algod.application_info(market.app_id)["params"]
    approval = base64.b64decode(programs["approval-program"])
    clear = base64.b64decode(programs["clear-state-program"])
    update = AppUpdateParams(  # algokit-utils 4.2.3 leaves on_complete NoOp unless told
        sender=creator,
        app_id=market.app_id,
        approval_program=approval,
        clear_state_program=clear,
        on_complete=OnComplete.UpdateApplicationOC,
    )
    with pytest.raises(Exception, match="assert failed"):
        chain.algorand.send.app_update(update)
    with pytest.raises(Exception, match="assert failed"):
        chain.algorand.send.app_delete(AppDeleteParams(sender=creator, app_id=market.app_id))
    assert chain.algorand.client.algod.application_info(market.app_id)["params"] == programs


def test_deploy_without_an_indexer_trusts_only_a_checked_record(chain, tmp_path: Path) -> None:
    """On an algod-only network the factory cannot look the app up: the record stands in for
    the indexer, and only once the chain confirms it."""
    from deploy.network import algorand_client

    env = dict(chain.devnet.env()) if chain.devnet is not None else dict(os.environ)
    env = {k: v for k, v in env.items() if not k.startswith("INDEXER_")}
    algod_only = algorand_client(env)
    assert algod_only.client.indexer_if_present is None
    algod_only.account.set_signer_from_account(chain.dispenser)
    path = tmp_path / "deployments.json"
    config = MarketConfig(name=unique("MappingMarketAlgodOnly"))
    first = deploy_market(algod_only, chain.dispenser, config, path=path)
    again = deploy_market(algod_only, chain.dispenser, config, path=path)
    assert (first.operation, again.operation) == ("created", "reused")
    assert again.deployment.app_id == first.deployment.app_id
    path.unlink()  # no record: nothing to trust, so a new app
    third = deploy_market(algod_only, chain.dispenser, config, path=path)
    assert third.operation == "created" and third.deployment.app_id != first.deployment.app_id


def test_creates_composed_against_one_count_all_land_within_the_lookahead(chain, tmp_path) -> None:
    """Orderers who compose create_job against the same job count (on a busy network their
    calls land in one block) all get their job up to the lookahead: eight job boxes named by
    the call itself, more on noop calls of its group. Past it, the late call misses its box
    and is refused whole: its orderer pays nothing."""
    market = new_market(chain, tmp_path, name="LookaheadMarket")
    orderers = [chain.new_account(60) for _ in range(3)]
    cells = fresh_cells(7_000)
    w = windows(4, 4, 20, 10)

    def compose(orderer, lookahead: int):
        return market.compose_create_job(
            orderer.address,
            next(cells),
            max_price=MAX_PRICE,
            detail=DETAIL,
            windows=w,
            lookahead=lookahead,
        )

    first = market.job_count() + 1
    free = [compose(orderers[i % 3], mk.CREATE_LOOKAHEAD) for i in range(8)]
    assert len(free[0].composer().build().transactions) == 2  # the payment and the call
    ids = [int(market.send(group).value) for group in free]
    assert ids == list(range(first, first + 8))

    first = market.job_count() + 1
    carried = [compose(orderers[i % 3], 12) for i in range(12)]
    assert len(carried[0].composer().build().transactions) == 3  # a noop carries four more
    ids = [int(market.send(group).value) for group in carried]
    assert ids == list(range(first, first + 12))

    late = [compose(orderers[i % 3], 4) for i in range(5)]  # the old lookahead of four
    for group in late[:4]:
        market.send(group)
    before = balance(chain, orderers[4 % 3].address)
    with pytest.raises(Exception, match="invalid Box reference"):
        market.send(late[4])
    assert balance(chain, orderers[4 % 3].address) == before
    with pytest.raises(ValueError, match="lookahead must be 1 to 120"):
        compose(orderers[0], mk.MAX_CREATE_LOOKAHEAD + 1)

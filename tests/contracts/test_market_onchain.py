"""The MappingMarket's lifecycles running its compiled TEAL on a chain, through the generated typed
client (wrapped by agents.market). The chain is whatever the `chain` fixture gives: the embedded
devnet by default, AlgoKit LocalNet under `make test-localnet`.

Every lifecycle keeps books: the algos of all accounts involved (the app's included) plus the fees
they paid stay constant, and the app's spendable balance (balance minus minimum balance) is the
same before and after, so nothing is stranded in it.
"""

from __future__ import annotations

import base64
import dataclasses
import hashlib
import itertools
import os
import secrets
import subprocess
import sys
from dataclasses import dataclass, field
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
from algokit_utils.errors import LogicError
from algosdk import encoding
from algosdk.atomic_transaction_composer import TransactionWithSigner
from algosdk.error import AlgodHTTPError
from algosdk.transaction import OnComplete

from agents import market as mk
from agents import nft_metadata as meta
from deploy.market import MarketConfig, deploy_market

pytestmark = pytest.mark.devnet

DETAIL = mk.Detail(resolution_mm=50, min_coverage=900)
MAX_PRICE = 3_000_000
NAMES = ("Selene Robotics", "Tranquility Rovers", "Mare Works")
FRESH_CELLS = itertools.count(1_000_000)


def unique(name: str) -> str:
    """An app name no earlier run used (LocalNet and TestNet keep their apps)."""
    return f"{name}-{secrets.token_hex(4)}"


@pytest.fixture(scope="module")
def market(chain, tmp_path_factory) -> mk.Market:
    path = tmp_path_factory.mktemp("deploy") / "deployments.json"
    config = MarketConfig(name=unique("MappingMarketTest"))
    result = deploy_market(chain.algorand, chain.dispenser, config, path=path)
    return mk.Market(chain.algorand, result.deployment.app_id)


@pytest.fixture(scope="module")
def orderer(chain):
    return chain.new_account(60)


@pytest.fixture(scope="module")
def robots(chain, market):
    accounts = [chain.new_account(20) for _ in NAMES]
    for account, name in zip(accounts, NAMES, strict=True):
        market.register_provider(account.address, name)
    return accounts


# ------------------------------------------------------------------ helpers


def balance(chain, address: str) -> int:
    return int(chain.algorand.client.algod.account_info(address)["amount"])


def spendable(chain, address: str) -> int:
    info = chain.algorand.client.algod.account_info(address)
    return int(info["amount"]) - int(info["min-balance"])


@dataclass
class Books:
    """Balances of a set of accounts and the fees their transactions paid."""

    chain: object
    market: mk.Market
    accounts: list[str]
    fees: dict[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.accounts = [*dict.fromkeys([*self.accounts, self.market.address])]
        self.start = {a: balance(self.chain, a) for a in self.accounts}
        self.app_spendable = spendable(self.chain, self.market.address)

    def __call__(self, result: mk.CallResult, payer: str) -> mk.CallResult:
        self.fees[payer] = self.fees.get(payer, 0) + result.fees
        return result

    def delta(self, address: str) -> int:
        """Balance change of `address`, its fees added back."""
        return balance(self.chain, address) - self.start[address] + self.fees.get(address, 0)

    def check_conserved(self) -> None:
        total_now = sum(balance(self.chain, a) for a in self.accounts)
        assert total_now + sum(self.fees.values()) == sum(self.start.values())
        assert spendable(self.chain, self.market.address) == self.app_spendable


def land_at(chain, target: int) -> None:
    """Advance so that the next transaction is confirmed in round `target` (or later)."""
    gap = target - 1 - chain.last_round()
    if gap > 0:
        chain.advance_rounds(gap)


def rejected(message: str):
    return pytest.raises(LogicError, match=message)


def windows(commits: int, reveals: int) -> mk.Windows:
    """The shortest windows that fit the test's transactions (each one makes a block)."""
    return mk.Windows(commit=max(1, commits), reveal=max(1, reveals), delivery=3, accept=3)


@dataclass
class Auction:
    job_id: int
    job: mk.JobRequest
    salts: dict[str, bytes]


def run_auction(
    market: mk.Market,
    chain,
    books: Books,
    orderer,
    bids: list[tuple[object, int, bool]],  # (robot, price, reveals?)
    pricing: mk.Pricing = mk.Pricing.FIRST,
    cell_id: int | None = None,
    reveal_order: list[int] | None = None,
) -> Auction:
    """Create a job (on a cell never mapped before unless `cell_id` is given), commit every bid,
    reveal those that reveal (in `reveal_order`), and close the auction."""
    cell_id = next(FRESH_CELLS) if cell_id is None else cell_id
    n_reveals = sum(1 for _, _, r in bids if r)
    created = market.create_job(
        orderer.address, cell_id, MAX_PRICE, DETAIL, windows(len(bids), n_reveals), pricing
    )
    job_id = books(created, orderer.address).value
    salts = {}
    for robot, price, _ in bids:
        salts[robot.address] = mk.new_salt()
        books(market.commit_bid(robot.address, job_id, price, salts[robot.address]), robot.address)
    job = market.job(job_id)
    land_at(chain, job.commit_end + 1)
    for i in reveal_order or range(len(bids)):
        robot, price, reveals = bids[i]
        if reveals:
            result = market.reveal_bid(robot.address, job_id, price, salts[robot.address])
            books(result, robot.address)
    land_at(chain, job.reveal_end + 1)
    books(market.close_auction(orderer.address, job_id), orderer.address)
    return Auction(job_id, market.job(job_id), salts)


def settle_losers(market: mk.Market, books: Books, auction: Auction, bidders) -> None:
    for robot in bidders:
        if robot.address != auction.job.winner:
            books(market.settle_bid(robot.address, auction.job_id, robot.address), robot.address)


def metadata_for(market: mk.Market, job_id: int, cell_id: int, robot, company: str) -> bytes:
    files = meta.MapFiles.from_bytes(
        b"P5\n2 2\n255\n\x00\x00\x00\x00", b"resolution: 0.04\n", b"png"
    )
    return meta.build_metadata(
        grid=meta.GoldbergGrid(market.grid.m, market.grid.n, float(market.grid.radius_m)),
        cell_id=cell_id,
        files=files,
        robot_address=robot.address,
        company=company,
        job_id=job_id,
        app_id=market.app_id,
        quality=meta.MapQuality(950, 0.04, 0.1, 120.0, 5_000.0),
    )


# ------------------------------------------------------------------ whole lifecycles


def test_full_job_first_price(chain, market, orderer, robots) -> None:
    books = Books(chain, market, [orderer.address, *(r.address for r in robots)])
    app_min_before = int(chain.algorand.client.algod.account_info(market.address)["min-balance"])
    start = chain.last_round() + 1
    cell = 123_456_789
    bids = [(robots[0], 900_000, True), (robots[1], 700_000, True), (robots[2], 800_000, True)]
    auction = run_auction(market, chain, books, orderer, bids, cell_id=cell)
    winner = robots[1]
    assert auction.job.status == mk.Status.AWARDED
    assert (auction.job.winner, auction.job.price) == (winner.address, 700_000)

    metadata = metadata_for(market, auction.job_id, cell, winner, NAMES[1])
    digest = hashlib.sha256(metadata).digest()
    content = hashlib.sha256(b"the map").digest()
    delivered = books(
        market.deliver(winner.address, auction.job_id, digest, content, 950, 40), winner.address
    )
    asset_id = delivered.value
    assert delivered.event("Delivered").args["asset"] == asset_id
    assert market.map_of_cell(cell) == asset_id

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
    assert [e.name for e in accepted.events] == ["Paid", "Accepted"]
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
        "Paid",
        "Accepted",
        *["BidSettled"] * 2,
    ]


def test_second_price_pays_the_runner_up_price(chain, market, orderer, robots) -> None:
    books = Books(chain, market, [orderer.address, robots[0].address, robots[1].address])
    bids = [(robots[0], 600_000, True), (robots[1], 650_000, True)]
    auction = run_auction(market, chain, books, orderer, bids, mk.Pricing.SECOND)
    assert (auction.job.winner, auction.job.price) == (robots[0].address, 650_000)
    books(
        market.deliver(robots[0].address, auction.job_id, b"\x01" * 32, b"\x02" * 32, 990, 50),
        robots[0].address,
    )
    books(market.accept(orderer.address, auction.job_id), orderer.address)
    assert set(market.bids_of_job(auction.job_id)) == {robots[1].address}
    for result in market.settle_all(orderer.address, auction.job_id):
        books(result, orderer.address)
    assert market.job(auction.job_id) is None
    assert books.delta(robots[0].address) == 650_000
    assert books.delta(robots[1].address) == 0
    books.check_conserved()


def test_tie_goes_to_the_earliest_commitment(chain, market, orderer, robots) -> None:
    books = Books(chain, market, [orderer.address, robots[0].address, robots[1].address])
    bids = [(robots[0], 500_000, True), (robots[1], 500_000, True)]
    auction = run_auction(market, chain, books, orderer, bids, reveal_order=[1, 0])
    assert auction.job.winner == robots[0].address
    # Settle: the orderer reclaims after the winner lets the delivery deadline pass.
    land_at(chain, auction.job.delivery_end + 1)
    books(market.reclaim(orderer.address, auction.job_id), orderer.address)
    settle_losers(market, books, auction, robots[:2])
    assert books.delta(robots[0].address) == -market.bond
    books.check_conserved()


def test_no_bids_expires_and_the_orderer_reclaims_everything(chain, market, orderer) -> None:
    books = Books(chain, market, [orderer.address])
    auction = run_auction(market, chain, books, orderer, [])
    assert auction.job.status == mk.Status.EXPIRED
    result = books(market.reclaim(orderer.address, auction.job_id), orderer.address)
    assert result.event("Reclaimed").args["amount"] == MAX_PRICE + mk.MINT_RESERVE
    assert market.job(auction.job_id) is None
    assert books.delta(orderer.address) == 0
    books.check_conserved()


def test_a_bidder_that_never_reveals_loses_its_bond(chain, market, orderer, robots) -> None:
    books = Books(chain, market, [orderer.address, robots[0].address, robots[1].address])
    bids = [(robots[0], 400_000, True), (robots[1], 100_000, False)]
    auction = run_auction(market, chain, books, orderer, bids)
    assert auction.job.winner == robots[0].address  # the silent lower bid does not count
    settled = books(
        market.settle_bid(orderer.address, auction.job_id, robots[1].address), orderer.address
    )
    assert settled.event("BidSettled").args["forfeited"] == market.bond
    books(
        market.deliver(robots[0].address, auction.job_id, b"\x03" * 32, b"\x04" * 32, 900, 50),
        robots[0].address,
    )
    books(market.accept(orderer.address, auction.job_id), orderer.address)
    assert books.delta(robots[1].address) == -market.bond
    assert books.delta(orderer.address) == market.bond - 400_000 - mk.MINT_RESERVE
    books.check_conserved()


def test_delivery_timeout_and_reclaim(chain, market, orderer, robots) -> None:
    robot = robots[2]
    books = Books(chain, market, [orderer.address, robot.address])
    auction = run_auction(market, chain, books, orderer, [(robot, 300_000, True)])
    with rejected("delivery deadline not passed"):
        market.reclaim(orderer.address, auction.job_id)
    land_at(chain, auction.job.delivery_end + 1)
    with rejected("delivery deadline passed"):
        market.deliver(robot.address, auction.job_id, b"\x05" * 32, b"\x06" * 32, 950, 40)
    with rejected("only the orderer reclaims"):
        market.reclaim(robot.address, auction.job_id)
    books(market.reclaim(orderer.address, auction.job_id), orderer.address)
    assert market.job(auction.job_id) is None
    assert books.delta(orderer.address) == market.bond
    assert books.delta(robot.address) == -market.bond
    books.check_conserved()


def test_acceptance_timeout_and_claim(chain, market, orderer, robots) -> None:
    robot = robots[0]
    books = Books(chain, market, [orderer.address, robot.address])
    auction = run_auction(market, chain, books, orderer, [(robot, 1_000_000, True)], cell_id=77)
    delivered = books(
        market.deliver(robot.address, auction.job_id, b"\x07" * 32, b"\x08" * 32, 950, 40),
        robot.address,
    )
    job = market.job(auction.job_id)
    with rejected("acceptance window still open"):
        market.claim_payment(robot.address, auction.job_id)
    land_at(chain, job.accept_end + 1)
    books(market.claim_payment(robot.address, auction.job_id), robot.address)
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
    be refunded to it (below the minimum balance), so it goes to the orderer with the bond."""
    silent, sink = chain.new_account(2), chain.new_account(1)
    market.register_provider(silent.address, "Gone Tomorrow")
    books = Books(chain, market, [orderer.address, silent.address, sink.address])
    auction = run_auction(market, chain, books, orderer, [(silent, 100, False)])
    books.fees[silent.address] = books.fees.get(silent.address, 0) + close_account(
        chain, silent, sink.address
    )
    books(market.reclaim(orderer.address, auction.job_id), orderer.address)
    settled = books(
        market.settle_bid(orderer.address, auction.job_id, silent.address), orderer.address
    )
    assert settled.event("BidSettled").args["refunded"] == 0
    assert market.job(auction.job_id) is None
    assert books.delta(orderer.address) == market.bond + mk.BID_BOX_MBR
    assert balance(chain, silent.address) == 0
    books.check_conserved()


def test_a_winner_closing_its_account_cannot_block_the_reclaim(chain, market, orderer) -> None:
    winner, sink = chain.new_account(2), chain.new_account(1)
    market.register_provider(winner.address, "Gone Tomorrow Too")
    books = Books(chain, market, [orderer.address, winner.address, sink.address])
    auction = run_auction(market, chain, books, orderer, [(winner, 100, True)])
    books.fees[winner.address] = books.fees.get(winner.address, 0) + close_account(
        chain, winner, sink.address
    )
    land_at(chain, auction.job.delivery_end + 1)
    books(market.reclaim(orderer.address, auction.job_id), orderer.address)
    assert market.job(auction.job_id) is None
    assert books.delta(orderer.address) == market.bond + mk.BID_BOX_MBR
    books.check_conserved()


# ------------------------------------------------------------------ refusals


def test_late_commit_early_and_late_reveal(chain, market, orderer, robots) -> None:
    job_id = market.create_job(orderer.address, 5, MAX_PRICE, DETAIL, mk.Windows(2, 1, 3, 3)).value
    salt = mk.new_salt()
    market.commit_bid(robots[0].address, job_id, 10, salt)
    job = market.job(job_id)
    with rejected("reveal window not open yet"):
        market.reveal_bid(robots[0].address, job_id, 10, salt)
    land_at(chain, job.commit_end + 1)
    with rejected("commit window closed"):
        market.commit_bid(robots[1].address, job_id, 10, salt)
    land_at(chain, job.reveal_end + 1)
    with rejected("reveal window closed"):
        market.reveal_bid(robots[0].address, job_id, 10, salt)
    market.close_auction(orderer.address, job_id)
    market.reclaim(orderer.address, job_id)
    market.settle_bid(orderer.address, job_id, robots[0].address)
    assert market.job(job_id) is None


def test_wrong_reveal_double_bid_and_unregistered_bidder(chain, market, orderer, robots) -> None:
    stranger = chain.new_account(2)
    job_id = market.create_job(orderer.address, 6, MAX_PRICE, DETAIL, mk.Windows(3, 3, 3, 3)).value
    salt = mk.new_salt()
    with rejected("not a registered provider"):
        market.commit_bid(stranger.address, job_id, 10, salt)
    market.commit_bid(robots[0].address, job_id, 10, salt)
    with rejected("one bid per bidder per job"):
        market.commit_bid(robots[0].address, job_id, 20, mk.new_salt())
    land_at(chain, market.job(job_id).commit_end + 1)
    with rejected("does not match the commitment"):
        market.reveal_bid(robots[0].address, job_id, 11, salt)
    with rejected("does not match the commitment"):
        market.reveal_bid(robots[0].address, job_id, 10, mk.new_salt())
    market.reveal_bid(robots[0].address, job_id, 10, salt)
    land_at(chain, market.job(job_id).reveal_end + 1)
    market.close_auction(orderer.address, job_id)
    with rejected("only the winner delivers"):
        market.deliver(robots[1].address, job_id, b"\x09" * 32, b"\x0a" * 32, 950, 40)
    land_at(chain, market.job(job_id).delivery_end + 1)
    market.reclaim(orderer.address, job_id)
    assert market.job(job_id) is None


def test_wrong_payment_amount_receiver_and_asset(chain, market, orderer, robots) -> None:
    o = orderer.address
    short = market._payment(o, mk.job_payment(MAX_PRICE) - 1)
    with rejected("wrong payment amount"):
        market.create_job(o, 8, MAX_PRICE, DETAIL, windows(1, 1), payment=short)
    job_id = market.create_job(o, 8, MAX_PRICE, DETAIL, windows(1, 1)).value
    robot = robots[0].address
    elsewhere = market._payment(robot, mk.bid_payment(market.bond), receiver=o)
    with rejected("payment not to the app"):
        market.commit_bid(robot, job_id, 10, mk.new_salt(), payment=elsewhere)
    # A market-looking NFT made by someone else cannot be listed.
    fake = chain.algorand.send.asset_create(
        AssetCreateParams(
            sender=robot, total=1, decimals=0, asset_name="HexMap 8@arc3", unit_name="HEXMAP"
        )
    ).asset_id
    with pytest.raises(ValueError, match="not a map NFT"):
        market.list_map(robot, fake, 1_000)
    # Sent anyway, the ledger refuses it first: the app never opts in to an asset it did not
    # create (the contract's own creator check is exercised offline).
    with pytest.raises(AlgodHTTPError, match="must optin"):
        market.send(_raw_list(market, robot, fake, cell=8))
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
    return market._group().list_map((pay, axfer, 5), params)


def test_rekey_to_and_close_to_are_refused(chain, market, orderer, robots) -> None:
    """Groups the ledger would accept, so that the contract's own checks are what refuse them:
    after a rekeying payment the app call is signed by the new key; after a closing payment the
    payment covers the app call's fee (the closed account could not pay it)."""
    robot = robots[1].address
    thief = chain.new_account(1)
    job_id = market.create_job(orderer.address, 9, MAX_PRICE, DETAIL, windows(1, 1)).value
    amount = mk.bid_payment(market.bond)
    boxes = [mk.job_box(job_id), mk.bid_box(job_id, robot), mk.provider_box(robot)]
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
    cell = 4_242
    books = Books(chain, market, [orderer.address, robot.address, buyer.address])
    auction = run_auction(market, chain, books, orderer, [(robot, 500_000, True)], cell_id=cell)
    asset_id = books(
        market.deliver(robot.address, auction.job_id, b"\x0b" * 32, b"\x0c" * 32, 950, 40),
        robot.address,
    ).value
    books(market.accept(orderer.address, auction.job_id), orderer.address)

    listed = books(market.list_map(orderer.address, asset_id, 2_000_000), orderer.address)
    assert listed.event("Listed").args == {
        "asset": asset_id,
        "cell_id": cell,
        "seller": orderer.address,
        "price": 2_000_000,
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

    books(market.list_map(buyer.address, asset_id, 3_000_000), buyer.address)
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
    with rejected("not a registered provider"):
        market.publish_map(buyer.address, cell, digest, b"\x01" * 32, 990, 40, 700_000)
    with rejected("wrong payment amount"):
        market.publish_map(
            surveyor.address, cell, digest, b"\x01" * 32, 990, 40, 700_000,
            payment=market._payment(surveyor.address, market.publish_payment(cell) - 1),
        )  # fmt: skip
    published = books(
        market.publish_map(surveyor.address, cell, digest, b"\x01" * 32, 990, 40, 700_000),
        surveyor.address,
    )
    asset_id = published.value
    assert published.event("Published").args["publisher"] == surveyor.address
    assert published.event("Listed").args == {
        "asset": asset_id, "cell_id": cell, "seller": surveyor.address, "price": 700_000,
    }  # fmt: skip
    params = chain.algorand.client.algod.asset_info(asset_id)["params"]
    assert params["url"] == mk.ARC19_URL and params["total"] == 1 and params["decimals"] == 0
    assert encoding.decode_address(params["reserve"]) == digest
    assert base64.b64decode(params["metadata-hash"]) == digest
    assert market.map_of_cell(cell) == asset_id
    assert list(market.listings_for_cell(cell)) == [asset_id]
    books(market.buy_map(buyer.address, asset_id), buyer.address)
    assert books.delta(surveyor.address) == 700_000 - mk.MINT_RESERVE
    assert books.delta(buyer.address) == -700_000

    unsold = books(
        market.publish_map(surveyor.address, cell, digest, b"\x02" * 32, 990, 40, 900_000),
        surveyor.address,
    ).value
    assert market.map_of_cell(cell) == unsold  # the newest map of the cell
    books(market.delist_map(surveyor.address, unsold), surveyor.address)  # opt-in grouped in
    holding = chain.algorand.client.algod.account_asset_info(surveyor.address, unsold)
    assert holding["asset-holding"]["amount"] == 1
    books.check_conserved()


def test_unregister_returns_the_deposit(chain, market) -> None:
    robot = chain.new_account(2)
    books = Books(chain, market, [robot.address])
    books(market.register_provider(robot.address, "Short Lived"), robot.address)
    assert market.provider(robot.address).name == "Short Lived"
    books(market.unregister_provider(robot.address), robot.address)
    assert market.provider(robot.address) is None
    assert books.delta(robot.address) == 0
    books.check_conserved()


# ------------------------------------------------------------------ deployment


def test_deploy_is_idempotent_and_records_the_app(chain, tmp_path: Path) -> None:
    from deploy.market import read_records, recorded_market

    path = tmp_path / "deployments.json"
    config = MarketConfig(name=unique("MappingMarketDeployTest"))
    first = deploy_market(chain.algorand, chain.dispenser, config, path=path)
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
    bad = _cli(chain, "--bond", "-1", "--deployments", path)
    assert bad.returncode == 1
    assert bad.stderr.strip() == "error: the bid bond cannot be negative"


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

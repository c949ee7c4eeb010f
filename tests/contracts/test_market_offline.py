"""Every MappingMarket method and each of its rejections, in the algorand-python-testing emulator.

These run the contract's Python source, not its TEAL: fast, and precise about which rule refused a
call. The same lifecycles run the compiled TEAL on a chain in test_market_onchain.py.
"""

from __future__ import annotations

import pytest
from algopy import Account, UInt64, arc4
from algopy_testing import algopy_testing_context
from offline_market import (
    BOND,
    DETAIL,
    GRID,
    Call,
    OfflineMarket,
    h32,
)

from agents import market as client
from contracts.mapping_market.types import Detail, Grid

W = client.Windows(10, 10, 20, 20)
SALT = b"\x5a" * 32


def reject(message: str):
    return pytest.raises(AssertionError, match=message)


# ------------------------------------------------------------------ market and providers


def test_create_stores_bond_and_grid(market: OfflineMarket) -> None:
    assert int(market.contract.bond.value) == BOND
    assert market.contract.grid.value == GRID
    assert int(market.contract.job_count.value) == 0


@pytest.mark.parametrize(
    ("grid", "message"),
    [
        (Grid(m=arc4.UInt64(0), n=arc4.UInt64(1), radius_m=arc4.UInt64(10)), "m >= 1"),
        (Grid(m=arc4.UInt64(2), n=arc4.UInt64(0), radius_m=arc4.UInt64(0)), "radius"),
    ],
)
def test_create_refuses_a_degenerate_grid(market: OfflineMarket, grid: Grid, message: str) -> None:
    from contracts.mapping_market.contract import MappingMarket

    with reject(message):
        MappingMarket().create(UInt64(1), grid)


def test_register_provider_stores_name_and_takes_the_exact_deposit(market: OfflineMarket) -> None:
    robot = market.account()
    call = market.register(robot, "Selene Robotics")
    record = client.decode_struct("Provider", market.box_value(client.provider_box(str(robot))))
    assert record.name == "Selene Robotics"
    assert record.registered_round == market.round
    assert market.net[str(robot)] == -client.provider_deposit("Selene Robotics")
    assert call.events == [
        client.Event("ProviderRegistered", {"provider": str(robot), "name": "Selene Robotics"})
    ]


def test_register_provider_rejections(market: OfflineMarket) -> None:
    robot = market.account()
    deposit = client.provider_deposit("acme")
    with reject("wrong payment amount"):
        market.call(robot, "register_provider", market.pay(robot, deposit - 1), arc4.String("acme"))
    with reject("name must be 1 to 64 bytes"):
        market.call(robot, "register_provider", market.pay(robot, 0), arc4.String(""))
    with reject("name must be 1 to 64 bytes"):
        long_name = "x" * 65
        pay = market.pay(robot, client.provider_deposit(long_name))
        market.call(robot, "register_provider", pay, arc4.String(long_name))
    market.register(robot, "acme")
    with reject("already registered"):
        market.register(robot, "acme")


def test_unregister_provider_returns_the_deposit(market: OfflineMarket) -> None:
    robot = market.account()
    market.register(robot, "acme")
    call = market.call(robot, "unregister_provider")
    assert call.flow.payments == [(str(robot), client.provider_deposit("acme"))]
    assert market.net[str(robot)] == 0
    assert market.box_value(client.provider_box(str(robot))) is None
    with reject("not registered"):
        market.call(robot, "unregister_provider")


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
    pay = market.pay(robot, client.provider_deposit("acme"), **{field: other})
    with reject(message):
        market.call(robot, "register_provider", pay, arc4.String("acme"))


# ------------------------------------------------------------------ jobs


def test_create_job_records_the_request(market: OfflineMarket) -> None:
    so = market.account()
    job_id = market.create_job(so, cell_id=77, max_price=3_000_000, pricing=1, windows=W)
    assert job_id == 1
    job = market.job(job_id)
    assert (job.orderer, job.cell_id, job.max_price, job.pricing) == (str(so), 77, 3_000_000, 1)
    assert job.status == client.Status.OPEN
    assert (job.grid.m, job.grid.n, job.grid.radius_m) == (3, 1, 1_737_400)
    assert (job.detail.resolution_mm, job.detail.min_coverage) == (50, 900)
    r = market.round
    assert (job.commit_end, job.reveal_end, job.delivery_end) == (r + 10, r + 20, r + 40)
    assert job.escrow == 3_000_000 + client.MINT_RESERVE
    assert job.second_price == 3_000_000
    assert market.net[str(so)] == -client.job_payment(3_000_000)
    assert market.create_job(so) == 2


def test_create_job_emits_job_created(market: OfflineMarket) -> None:
    so = market.account()
    pay = market.pay(so, client.job_payment(1_000))
    args = (UInt64(5), GRID.copy(), DETAIL.copy(), UInt64(1_000))
    windows = (UInt64(3), UInt64(4), UInt64(5), UInt64(6))
    call = market.call(so, "create_job", pay, *args, *windows, arc4.UInt8(0))
    r = market.round
    assert call.events == [
        client.Event(
            "JobCreated",
            {
                "job_id": 1,
                "orderer": str(so),
                "cell_id": 5,
                "max_price": 1_000,
                "pricing": 0,
                "commit_end": r + 3,
                "reveal_end": r + 7,
                "delivery_end": r + 12,
            },
        )
    ]


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"max_price": 0}, "max_price must be positive"),
        ({"pricing": 2}, "pricing must be 0"),
        ({"windows": client.Windows(0, 1, 1, 1)}, "at least one round"),
        ({"windows": client.Windows(1, 0, 1, 1)}, "at least one round"),
        ({"windows": client.Windows(1, 1, 0, 1)}, "at least one round"),
        ({"windows": client.Windows(1, 1, 1, 0)}, "at least one round"),
        ({"detail": Detail(resolution_mm=arc4.UInt64(0), min_coverage=arc4.UInt64(1))}, "res"),
        ({"detail": Detail(resolution_mm=arc4.UInt64(5), min_coverage=arc4.UInt64(1001))}, "mille"),
        (
            {"grid": Grid(m=arc4.UInt64(3), n=arc4.UInt64(2), radius_m=arc4.UInt64(1_737_400))},
            "not this market's grid",
        ),
    ],
)
def test_create_job_rejections(market: OfflineMarket, change: dict, message: str) -> None:
    so = market.account()
    with reject(message):
        market.create_job(so, **change)


def test_create_job_wants_the_exact_escrow(market: OfflineMarket) -> None:
    so = market.account()
    for amount in (client.job_payment(1_000) - 1, client.job_payment(1_000) + 1):
        with reject("wrong payment amount"):
            market.create_job(so, max_price=1_000, payment=market.pay(so, amount))


# ------------------------------------------------------------------ sealed bids


def test_commit_bid_stores_the_commitment_and_takes_the_bond(market: OfflineMarket) -> None:
    so, robot = market.account(), market.account()
    market.register(robot)
    job_id = market.create_job(so)
    call = market.commit(robot, job_id, 900, SALT)
    assert call.value == 0
    bid = client.decode_struct("Bid", market.box_value(client.bid_box(job_id, str(robot))))
    assert bid.commitment == client.commitment(job_id, str(robot), 900, SALT)
    assert (bid.seq, bid.revealed, bid.price) == (0, False, 0)
    assert market.job(job_id).bids == 1 and market.job(job_id).open_bids == 1
    assert call.events == [
        client.Event("BidCommitted", {"job_id": job_id, "bidder": str(robot), "seq": 0})
    ]


def test_commit_bid_rejections(market: OfflineMarket) -> None:
    so, robot, stranger = market.account(), market.account(), market.account()
    market.register(robot)
    job_id = market.create_job(so, windows=W)
    with reject("not a registered provider"):
        market.commit(stranger, job_id, 1, SALT)
    with reject("no such job"):
        market.commit(robot, job_id + 1, 1, SALT)
    with reject("wrong payment amount"):
        market.commit(robot, job_id, 1, SALT, bond=BOND - 1)
    market.commit(robot, job_id, 1, SALT)
    with reject("one bid per bidder per job"):
        market.commit(robot, job_id, 2, SALT)
    late = market.account()
    market.register(late)
    market.at(market.round + W.commit + 1)
    with reject("commit window closed"):
        market.commit(late, job_id, 1, SALT)


def test_reveal_bid_checks_window_commitment_and_price(market: OfflineMarket) -> None:
    so, robot = market.account(), market.account()
    market.register(robot)
    start = market.round
    job_id = market.create_job(so, max_price=1_000, windows=W)
    market.commit(robot, job_id, 1_001, SALT)  # above max_price: can never be revealed
    other = market.account()
    market.register(other)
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
    with reject("already revealed"):
        market.reveal(other, job_id, 700, SALT)
    market.at(start + W.commit + W.reveal + 1)
    with reject("reveal window closed"):
        market.reveal(robot, job_id, 1_001, SALT)
    market.close(so, job_id)
    with reject("auction closed"):
        market.reveal(robot, job_id, 1_001, SALT)


def test_close_auction_awards_the_lowest_price_first_price(market: OfflineMarket) -> None:
    so = market.account()
    robots = [market.account() for _ in range(3)]
    for r in robots:
        market.register(r)
    job_id = market.awarded_job(so, list(zip(robots, [800, 600, 700], strict=True)))
    job = market.job(job_id)
    assert job.status == client.Status.AWARDED
    assert (job.winner, job.price, job.reveals) == (str(robots[1]), 600, 3)


def test_second_price_pays_the_second_lowest(market: OfflineMarket) -> None:
    so = market.account()
    robots = [market.account() for _ in range(3)]
    for r in robots:
        market.register(r)
    job_id = market.awarded_job(so, list(zip(robots, [800, 600, 700], strict=True)), pricing=1)
    job = market.job(job_id)
    assert (job.winner, job.price) == (str(robots[1]), 700)


def test_second_price_with_one_bidder_pays_max_price(market: OfflineMarket) -> None:
    so, robot = market.account(), market.account()
    market.register(robot)
    job_id = market.awarded_job(so, [(robot, 100)], pricing=1, max_price=9_000)
    assert market.job(job_id).price == 9_000


def test_ties_go_to_the_earliest_commitment_whatever_the_reveal_order(
    market: OfflineMarket,
) -> None:
    so = market.account()
    first, second = market.account(), market.account()
    for r in (first, second):
        market.register(r)
    start = market.round
    job_id = market.create_job(so, windows=W, pricing=1)
    market.commit(first, job_id, 500, SALT)
    market.commit(second, job_id, 500, SALT)
    market.at(start + W.commit + 1)
    market.reveal(second, job_id, 500, SALT)  # the later commitment reveals first
    market.reveal(first, job_id, 500, SALT)
    market.at(start + W.commit + W.reveal + 1)
    call = market.close(so, job_id)
    assert call.events == [
        client.Event("Awarded", {"job_id": job_id, "winner": str(first), "price": 500})
    ]


def test_close_auction_rejections_and_expiry(market: OfflineMarket) -> None:
    so = market.account()
    start = market.round
    job_id = market.create_job(so, windows=W)
    with reject("no such job"):
        market.close(so, job_id + 1)
    market.at(start + W.commit + W.reveal)
    with reject("reveal window still open"):
        market.close(so, job_id)
    market.at(start + W.commit + W.reveal + 1)
    call = market.close(market.account(), job_id)  # anyone may close
    assert call.events == [client.Event("Expired", {"job_id": job_id, "orderer": str(so)})]
    assert market.job(job_id).status == client.Status.EXPIRED
    with reject("auction already closed"):
        market.close(so, job_id)


def test_settle_bid_refunds_revealed_and_forfeits_unrevealed_bonds(market: OfflineMarket) -> None:
    so = market.account()
    winner, loser, silent = market.account(), market.account(), market.account()
    for r in (winner, loser, silent):
        market.register(r)
    start = market.round
    job_id = market.create_job(so, windows=W)
    market.commit(winner, job_id, 100, SALT)
    market.commit(loser, job_id, 200, SALT)
    market.commit(silent, job_id, 50, SALT)
    market.at(start + W.commit + 1)
    market.reveal(winner, job_id, 100, SALT)
    market.reveal(loser, job_id, 200, SALT)
    with reject("auction not closed"):
        market.settle(so, job_id, loser)
    market.at(start + W.commit + W.reveal + 1)
    market.close(so, job_id)
    with reject("the winner's bond is settled with the job"):
        market.settle(so, job_id, winner)
    with reject("no such bid"):
        market.settle(so, job_id, so)
    call = market.settle(market.account(), job_id, loser)
    assert call.flow.payments == [(str(loser), BOND + client.BID_BOX_MBR)]
    assert call.events[0].args == {
        "job_id": job_id,
        "bidder": str(loser),
        "refunded": BOND,
        "forfeited": 0,
    }
    escrow = market.job(job_id).escrow
    call = market.settle(so, job_id, silent)
    # The forfeited bond joins the escrow: the orderer gets it with the rest once the job is done.
    assert call.flow.payments == [(str(silent), client.BID_BOX_MBR)]
    assert market.job(job_id).escrow == escrow + BOND
    registration = client.provider_deposit("Selene Robotics")
    assert market.net[str(silent)] == -BOND - registration
    assert market.net[str(loser)] == -registration
    assert market.box_value(client.bid_box(job_id, str(loser))) is None
    market.deliver(winner, job_id)
    call = market.call(so, "accept", UInt64(job_id))
    refund = escrow - client.MINT_RESERVE - 100 + BOND + client.JOB_BOX_MBR
    assert call.flow.payments[-1] == (str(so), refund)


def test_a_closed_bidder_account_cannot_block_the_settlement(market: OfflineMarket) -> None:
    """A bidder that never reveals and closes its account: its deposit refund could not be paid
    (below the minimum balance), so it goes to the orderer with the forfeited bond."""
    so, silent = market.account(), market.account()
    market.register(silent)
    start = market.round
    job_id = market.create_job(so, windows=W)
    market.commit(silent, job_id, 10, SALT)
    market.at(start + W.commit + W.reveal + 1)
    market.close(so, job_id)
    market.call(so, "reclaim", UInt64(job_id))
    market.close_account(silent)
    call = market.settle(so, job_id, silent)
    assert call.flow.payments == [(str(so), BOND + client.BID_BOX_MBR + client.JOB_BOX_MBR)]
    assert call.events[0].args["refunded"] == 0 and call.events[0].args["forfeited"] == BOND
    assert not market.has_job(job_id)


def test_a_closed_winner_account_cannot_block_the_reclaim(market: OfflineMarket) -> None:
    so, robot = market.account(), market.account()
    market.register(robot)
    job_id = market.awarded_job(so, [(robot, 1_000)])
    market.close_account(robot)
    market.at(market.job(job_id).delivery_end + 1)
    call = market.call(so, "reclaim", UInt64(job_id))
    escrow = 5_000_000 + client.MINT_RESERVE
    assert call.flow.payments == [
        (str(so), escrow + BOND + client.BID_BOX_MBR + client.JOB_BOX_MBR)
    ]
    assert not market.has_job(job_id)


def test_a_winner_that_cannot_be_paid_leaves_the_money_to_the_orderer() -> None:
    """With no bond and a tiny price, a closed winner account cannot take its payment; accept
    still completes and the orderer gets it back."""
    with algopy_testing_context() as ctx:
        market = OfflineMarket(ctx, bond=0)
        so, robot = market.account(), market.account()
        market.register(robot)
        job_id = market.awarded_job(so, [(robot, 1_000)])
        market.deliver(robot, job_id)
        market.close_account(robot)
        call = market.call(so, "accept", UInt64(job_id))
        assert call.events[0] == client.Event(
            "Paid", {"job_id": job_id, "winner": str(robot), "amount": 0}
        )
        assert call.flow.payments == [
            (str(so), 5_000_000 + client.BID_BOX_MBR + client.JOB_BOX_MBR)
        ]


def test_an_orderer_that_closed_its_account_gets_its_refund_later() -> None:
    """claim_payment never fails on the orderer's side: a refund a closed orderer account could
    not take stays in escrow and comes with the job box's deposit when the NFT is collected."""
    with algopy_testing_context() as ctx:
        market = OfflineMarket(ctx)
        so, robot = market.account(), market.account()
        market.register(robot)
        job_id = market.awarded_job(so, [(robot, 4_950_000)])
        market.deliver(robot, job_id)
        market.close_account(so)
        market.at(market.job(job_id).accept_end + 1)
        call = market.call(robot, "claim_payment", UInt64(job_id))
        assert call.flow.payments == [(str(robot), 4_950_000 + BOND + client.BID_BOX_MBR)]
        assert market.job(job_id).escrow == 50_000
        call = market.call(so, "accept", UInt64(job_id))
        assert call.flow.payments == [(str(so), 50_000 + client.JOB_BOX_MBR)]


# ------------------------------------------------------------------ delivery and payment


def _awarded(market: OfflineMarket, price: int = 1_000_000, **job) -> tuple[Account, Account, int]:
    so, robot = market.account(), market.account()
    market.register(robot)
    job_id = market.awarded_job(so, [(robot, price)], **job)
    return so, robot, job_id


def test_deliver_mints_the_arc19_nft_and_records_the_cell(market: OfflineMarket) -> None:
    so, robot, job_id = _awarded(market, cell_id=123_456_789_012)
    digest, content = bytes(range(32)), b"\x77" * 32
    call = market.deliver(robot, job_id, digest, content, 990, 25)
    (asset_id,) = call.flow.created
    assert call.value == asset_id
    asset = market.ctx.ledger.get_asset(asset_id)
    assert int(asset.total) == 1 and int(asset.decimals) == 0
    assert asset.unit_name.value == b"HEXMAP"
    assert asset.name.value == b"HexMap 123456789012@arc3"
    assert asset.url.value == b"template-ipfs://{ipfscid:1:raw:reserve:sha2-256}"
    assert asset.reserve.bytes.value == digest
    assert asset.metadata_hash.value == digest
    assert asset.manager == market.app.address
    assert str(asset.freeze) == str(asset.clawback) == client.encoding.encode_address(bytes(32))
    assert market.box_value(client.registry_box(123_456_789_012)) == asset_id.to_bytes(8, "big")
    job = market.job(job_id)
    assert job.status == client.Status.DELIVERED and job.asset == asset_id
    assert (job.content_hash, job.coverage, job.resolution_mm) == (content, 990, 25)
    assert job.accept_end == market.round + 20
    assert job.escrow == 5_000_000  # the mint reserve is spent: NFT and new registry entry
    assert call.events[0].name == "Delivered"
    assert call.events[0].args["cid_digest"] == digest
    assert call.events[0].args["cell_id"] == 123_456_789_012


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
    so, robot = market.account(), market.account()
    market.register(robot)
    job_id = market.create_job(so, windows=W)
    with reject("not awaiting delivery"):
        market.deliver(robot, job_id)
    market.commit(robot, job_id, 10, SALT)
    start = market.round
    market.at(start + W.commit + 1)
    market.reveal(robot, job_id, 10, SALT)
    market.at(start + W.commit + W.reveal + 1)
    market.close(so, job_id)
    with reject("only the winner delivers"):
        market.deliver(market.account(), job_id)
    market.at(market.job(job_id).delivery_end + 1)
    with reject("delivery deadline passed"):
        market.deliver(robot, job_id)


def test_second_map_of_a_cell_replaces_the_registry_entry_and_refunds_its_reserve(
    market: OfflineMarket,
) -> None:
    so, robot, first = _awarded(market, cell_id=9)
    old = market.deliver(robot, first).value
    second = market.awarded_job(so, [(robot, 1_000_000)], cell_id=9)
    new = market.deliver(robot, second).value
    assert market.box_value(client.registry_box(9)) == new.to_bytes(8, "big") != old
    assert market.job(second).escrow == 5_000_000 + client.REGISTRY_BOX_MBR


def test_accept_pays_everyone_and_deletes_the_boxes(market: OfflineMarket) -> None:
    so, robot, job_id = _awarded(market, price=1_200_000)
    asset_id = market.deliver(robot, job_id).value
    with reject("only the orderer accepts"):
        market.call(robot, "accept", UInt64(job_id))
    call = market.call(so, "accept", UInt64(job_id))
    assert call.flow.transfers == [(str(so), asset_id, 1)]
    assert call.flow.payments == [
        (str(robot), 1_200_000 + BOND + client.BID_BOX_MBR),
        (str(so), 5_000_000 - 1_200_000 + client.JOB_BOX_MBR),
    ]
    assert [e.name for e in call.events] == ["Paid", "Accepted"]
    assert call.events[0].args["amount"] == 1_200_000 + BOND
    assert not market.has_job(job_id)
    assert market.box_value(client.bid_box(job_id, str(robot))) is None
    # What the orderer paid in the end: the price and the NFT's lasting minimum balance.
    assert market.net[str(so)] == -(1_200_000 + client.MINT_RESERVE)
    assert market.net[str(robot)] == 1_200_000 - client.provider_deposit("Selene Robotics")


def test_accept_before_delivery_is_refused(market: OfflineMarket) -> None:
    so, _, job_id = _awarded(market)
    with reject("nothing delivered"):
        market.call(so, "accept", UInt64(job_id))


def test_claim_payment_after_the_acceptance_deadline(market: OfflineMarket) -> None:
    so, robot, job_id = _awarded(market, price=2_000_000)
    with reject("not awaiting acceptance"):
        market.call(robot, "claim_payment", UInt64(job_id))
    asset_id = market.deliver(robot, job_id).value
    deadline = market.job(job_id).accept_end
    market.at(deadline)
    with reject("acceptance window still open"):
        market.call(robot, "claim_payment", UInt64(job_id))
    market.at(deadline + 1)
    with reject("only the winner claims"):
        market.call(so, "claim_payment", UInt64(job_id))
    call = market.call(robot, "claim_payment", UInt64(job_id))
    assert call.flow.payments == [
        (str(robot), 2_000_000 + BOND + client.BID_BOX_MBR),
        (str(so), 3_000_000),
    ]
    assert market.job(job_id).status == client.Status.PAID
    # The orderer still collects the NFT it paid for; then the job box goes.
    call = market.call(so, "accept", UInt64(job_id))
    assert call.flow.transfers == [(str(so), asset_id, 1)]
    assert call.flow.payments == [(str(so), client.JOB_BOX_MBR)]
    assert [e.name for e in call.events] == ["Accepted"]
    assert not market.has_job(job_id)


def test_reclaim_after_a_missed_delivery_takes_the_winners_bond(market: OfflineMarket) -> None:
    so, robot, job_id = _awarded(market)
    with reject("delivery deadline not passed"):
        market.call(so, "reclaim", UInt64(job_id))
    market.at(market.job(job_id).delivery_end + 1)
    with reject("only the orderer reclaims"):
        market.call(robot, "reclaim", UInt64(job_id))
    call = market.call(so, "reclaim", UInt64(job_id))
    escrow = 5_000_000 + client.MINT_RESERVE
    assert call.flow.payments == [
        (str(robot), client.BID_BOX_MBR),
        (str(so), escrow + BOND + client.JOB_BOX_MBR),
    ]
    assert call.events[0].args["amount"] == escrow + BOND
    assert market.net[str(so)] == BOND
    assert not market.has_job(job_id)


def test_reclaim_an_expired_job_and_its_unrevealed_bonds(market: OfflineMarket) -> None:
    so, robot = market.account(), market.account()
    market.register(robot)
    start = market.round
    job_id = market.create_job(so, windows=W)
    with reject("nothing to reclaim"):
        market.call(so, "reclaim", UInt64(job_id))
    market.commit(robot, job_id, 10, SALT)  # never revealed
    market.at(start + W.commit + W.reveal + 1)
    market.close(so, job_id)
    call = market.call(so, "reclaim", UInt64(job_id))
    assert call.flow.payments == [(str(so), 5_000_000 + client.MINT_RESERVE)]
    assert market.has_job(job_id)  # one bid is still to settle
    call = market.settle(so, job_id, robot)
    assert call.flow.payments == [
        (str(robot), client.BID_BOX_MBR),
        (str(so), BOND + client.JOB_BOX_MBR),
    ]
    assert not market.has_job(job_id)
    assert market.net[str(so)] == BOND
    with reject("no such job"):
        market.call(so, "reclaim", UInt64(job_id))


# ------------------------------------------------------------------ listings


def _owned_map(market: OfflineMarket, cell_id: int = 31) -> tuple[Account, int]:
    so, robot, job_id = _awarded(market, cell_id=cell_id)
    asset_id = market.deliver(robot, job_id).value
    market.call(so, "accept", UInt64(job_id))
    # The emulator does not move asset balances itself: give the orderer the NFT it received.
    market.ctx.ledger.update_asset_holdings(asset_id, so, balance=1)
    return so, asset_id


def test_list_buy_and_delist(market: OfflineMarket) -> None:
    seller, asset_id = _owned_map(market, cell_id=31)
    asset = market.ctx.ledger.get_asset(asset_id)
    pay = market.pay(seller, client.LISTING_BOX_MBR)
    call = market.call(seller, "list_map", pay, market.axfer(seller, asset), UInt64(700_000))
    raw = market.box_value(client.listing_box(31, asset_id))
    listing = client.decode_struct("Listing", raw)
    assert (listing.seller, listing.price) == (str(seller), 700_000)
    assert call.events[0] == client.Event(
        "Listed", {"asset": asset_id, "cell_id": 31, "seller": str(seller), "price": 700_000}
    )
    buyer = market.account()
    with reject("wrong payment amount"):
        market.call(buyer, "buy_map", market.pay(buyer, 699_999), asset)
    with reject("only the seller delists"):
        market.call(buyer, "delist_map", asset)
    call = market.call(buyer, "buy_map", market.pay(buyer, 700_000), asset)
    assert call.flow.transfers == [(str(buyer), asset_id, 1)]
    assert call.flow.payments == [(str(seller), 700_000 + client.LISTING_BOX_MBR)]
    assert call.events[0].name == "Sold" and call.events[0].args["buyer"] == str(buyer)
    assert market.box_value(client.listing_box(31, asset_id)) is None
    with reject("not listed"):
        market.call(buyer, "buy_map", market.pay(buyer, 700_000), asset)
    with reject("not listed"):
        market.call(seller, "delist_map", asset)


def test_delist_returns_nft_and_deposit(market: OfflineMarket) -> None:
    seller, asset_id = _owned_map(market)
    asset = market.ctx.ledger.get_asset(asset_id)
    pay = market.pay(seller, client.LISTING_BOX_MBR)
    market.call(seller, "list_map", pay, market.axfer(seller, asset), UInt64(5))
    call = market.call(seller, "delist_map", asset)
    assert call.flow.transfers == [(str(seller), asset_id, 1)]
    assert call.flow.payments == [(str(seller), client.LISTING_BOX_MBR)]
    assert call.events[0].name == "Delisted"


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
    asset = market.ctx.ledger.get_asset(asset_id)
    other = market.account()
    fields = {k: other if v == "other" else v for k, v in change.items()}
    pay = market.pay(seller, client.LISTING_BOX_MBR)
    with reject(message):
        market.call(seller, "list_map", pay, market.axfer(seller, asset, **fields), UInt64(5))


def test_only_this_markets_maps_can_be_listed(market: OfflineMarket) -> None:
    seller = market.account()
    foreign = market.ctx.any.asset(
        creator=seller, unit_name=b"HEXMAP", name=b"HexMap 5@arc3", total=UInt64(1)
    )
    pay = market.pay(seller, client.LISTING_BOX_MBR)
    with reject("not a map of this market"):
        market.call(seller, "list_map", pay, market.axfer(seller, foreign), UInt64(5))


def test_listing_deposit_is_exact(market: OfflineMarket) -> None:
    seller, asset_id = _owned_map(market)
    asset = market.ctx.ledger.get_asset(asset_id)
    pay = market.pay(seller, client.LISTING_BOX_MBR - 1)
    with reject("wrong payment amount"):
        market.call(seller, "list_map", pay, market.axfer(seller, asset), UInt64(5))


def test_publish_map_mints_and_lists_a_providers_own_survey(market: OfflineMarket) -> None:
    surveyor, stranger = market.account(), market.account()
    market.register(surveyor)
    cell, digest, content = 77, h32(b"d" * 32), h32(b"c" * 32)
    cost = client.ASSET_MBR + client.REGISTRY_BOX_MBR + client.LISTING_BOX_MBR

    def publish(who: Account, amount: int = cost) -> Call:
        args = (UInt64(cell), digest, content, UInt64(990), UInt64(40), UInt64(800_000))
        return market.call(who, "publish_map", market.pay(who, amount), *args)

    with reject("not a registered provider"):
        publish(stranger)
    with reject("wrong payment amount"):
        publish(surveyor, cost - 1)
    call = publish(surveyor)
    asset_id = call.value
    assert call.flow.created == [asset_id]
    asset = market.ctx.ledger.get_asset(asset_id)
    assert bytes(asset.url.value) == client.ARC19_URL.encode()
    assert bytes(asset.reserve.bytes.value) == b"d" * 32
    assert bytes(asset.metadata_hash.value) == b"d" * 32
    assert int(asset.total) == 1 and int(asset.decimals) == 0
    assert [e.name for e in call.events] == ["Published", "Listed"]
    listing = client.decode_struct("Listing", market.box_value(client.listing_box(cell, asset_id)))
    assert (listing.seller, listing.price) == (str(surveyor), 800_000)
    registry = market.box_value(client.registry_box(cell))
    assert int.from_bytes(registry, "big") == asset_id
    # A second survey of the same cell needs no new registry entry.
    with reject("wrong payment amount"):
        publish(surveyor)
    assert publish(surveyor, cost - client.REGISTRY_BOX_MBR).value != asset_id


def test_commitment_matches_the_contracts_hash(market: OfflineMarket) -> None:
    """The client's commitment is what reveal_bid recomputes (a wrong byte order would fail)."""
    so, robot = market.account(), market.account()
    market.register(robot)
    start = market.round
    job_id = market.create_job(so, max_price=2**40, windows=W)
    price = 2**40 - 3  # more than 4 bytes: byte order matters
    market.commit(robot, job_id, price, SALT)
    market.at(start + W.commit + 1)
    assert market.reveal(robot, job_id, price, SALT).events[0].args["price"] == price
    assert h32(SALT).bytes.value == SALT

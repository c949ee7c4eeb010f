"""Helpers for the MappingMarket tests that run its compiled TEAL on a chain: accounts' books,
round control, a whole sealed auction, cells of the Moon grid.

Books are the proof the attack tests rest on: the algos of every account involved (the app's
included) plus the fees they paid stay constant, and the app's spendable balance (balance minus
minimum balance) grows by exactly what the market burned, so nothing is stranded and nobody but
the rules moved money.
"""

from __future__ import annotations

import itertools
import secrets
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from algokit_utils.errors import LogicError

from deploy.market import DEFAULT_DISPUTE_RULES, DEFAULT_RULES, MarketConfig, deploy_market
from market import client as mk

DETAIL = mk.Detail(resolution_mm=50, min_coverage=900)
MAX_PRICE = 3_000_000
NAMES = ("Selene Robotics", "Tranquility Rovers", "Mare Works")
# Cells of the Moon grid GP(302078, 0): tile 1 (a northern diamond), lattice points (i, 0).
MOON_BITS = 19  # bit_length(302078)


def moon_cell(i: int, j: int = 0) -> int:
    return (1 << (2 * MOON_BITS)) | (i << MOON_BITS) | j


def fresh_cells(start: int) -> Iterator[int]:
    return (moon_cell(i) for i in itertools.count(start))


# Short windows for the lifecycle tests (every transaction makes a block on the devnet); the
# attack tests also run under the default rules.
TEST_RULES = mk.Rules(
    commit=mk.Bounds(1, 1_000),
    reveal=mk.Bounds(1, 1_000),
    delivery=mk.Bounds(1, 1_000),
    accept=mk.Bounds(1, 1_000),
    bond_floor=DEFAULT_RULES.bond_floor,
    bond_bps=DEFAULT_RULES.bond_bps,
    provider_stake=DEFAULT_RULES.provider_stake,
    min_coverage=DEFAULT_RULES.min_coverage,
    max_resolution_mm=DEFAULT_RULES.max_resolution_mm,
    listing_rounds=1_000,
)


def map_fields(fill: int) -> dict:
    """A delivered or published map's fields: CID digest of bytes `fill`, content hash of
    `fill + 1` (so that each test's map is its own), 95 % coverage, 4 cm cells."""
    return {
        "cid_digest": bytes([fill]) * 32,
        "content_hash": bytes([fill + 1]) * 32,
        "coverage": 950,
        "resolution_mm": 40,
    }


def publish_survey(
    market: mk.Market, maker: str, *, cell: int, fill: int, price: int
) -> mk.CallResult:
    """`maker` publishes its own map of `cell` for sale at `price` (`map_fields(fill)`)."""
    return market.publish_map(maker, cell, **map_fields(fill), price=price)


def unique(name: str) -> str:
    """An app name no earlier run used (LocalNet and TestNet keep their apps)."""
    return f"{name}-{secrets.token_hex(4)}"


def new_market(
    chain,
    folder: Path,
    rules: mk.Rules = TEST_RULES,
    name: str = "Market",
    disputes: mk.DisputeRules = DEFAULT_DISPUTE_RULES,
    arbiter: str | None = None,
) -> mk.Market:
    config = MarketConfig(rules=rules, name=unique(name), disputes=disputes, arbiter=arbiter)
    result = deploy_market(chain.algorand, chain.dispenser, config, path=folder / "d.json")
    return mk.Market(chain.algorand, result.deployment.app_id)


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
        self.burned_start = self.market.burned()

    def __call__(self, result: mk.CallResult, payer: str) -> mk.CallResult:
        self.fees[payer] = self.fees.get(payer, 0) + result.fees
        return result

    def pay_fee(self, payer: str, fee: int) -> None:
        self.fees[payer] = self.fees.get(payer, 0) + fee

    def delta(self, address: str) -> int:
        """Balance change of `address`, its fees added back."""
        return balance(self.chain, address) - self.start[address] + self.fees.get(address, 0)

    def burned(self) -> int:
        return self.market.burned() - self.burned_start

    def check_conserved(self) -> None:
        """Every microalgo is accounted for, and the app keeps spendable only what it burned."""
        total_now = sum(balance(self.chain, a) for a in self.accounts)
        assert total_now + sum(self.fees.values()) == sum(self.start.values())
        assert spendable(self.chain, self.market.address) == self.app_spendable + self.burned()


def land_at(chain, target: int) -> None:
    """Advance so that the next transaction is confirmed in round `target` (or later)."""
    gap = target - 1 - chain.last_round()
    if gap > 0:
        chain.advance_rounds(gap)


def rejected(message: str):
    return pytest.raises(LogicError, match=message)


def windows(commits: int, reveals: int, delivery: int = 3, accept: int = 3) -> mk.Windows:
    """The shortest windows that fit the test's transactions (each one makes a block)."""
    return mk.Windows(
        commit=max(1, commits), reveal=max(1, reveals), delivery=delivery, accept=accept
    )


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
    cell_id: int,
    reveal_order: list[int] | None = None,
    job_windows: mk.Windows | None = None,
    max_price: int = MAX_PRICE,
) -> Auction:
    """Create a job, commit every bid, reveal those that reveal (in `reveal_order`), and close
    the auction."""
    n_reveals = sum(1 for _, _, r in bids if r)
    w = job_windows or windows(len(bids), n_reveals)
    created = market.create_job(
        orderer.address, cell_id, max_price=max_price, detail=DETAIL, windows=w
    )
    job_id = books(created, orderer.address).value
    salts = {}
    for robot, price, _ in bids:
        salts[robot.address] = mk.new_salt()
        books(
            market.commit_bid(robot.address, job_id, price=price, salt=salts[robot.address]),
            robot.address,
        )
    job = market.job(job_id)
    land_at(chain, job.commit_end + 1)
    for i in reveal_order if reveal_order is not None else range(len(bids)):
        robot, price, reveals = bids[i]
        if reveals:
            result = market.reveal_bid(
                robot.address, job_id, price=price, salt=salts[robot.address]
            )
            books(result, robot.address)
    land_at(chain, job.reveal_end + 1)
    books(market.close_auction(orderer.address, job_id), orderer.address)
    return Auction(job_id, market.job(job_id), salts)


def settle_losers(market: mk.Market, books: Books, auction: Auction, bidders) -> None:
    """Each losing bidder settles its own bid (its bond comes back)."""
    for robot in bidders:
        if robot.address != auction.job.winner:
            books(
                market.settle_bid(robot.address, auction.job_id, bidder=robot.address),
                robot.address,
            )

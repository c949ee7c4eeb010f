"""Drive the MappingMarket contract in algorand-python-testing's emulator (no chain).

`OfflineMarket` runs each ABI method as one sender at one round, and records what moved: the
payments and transfers the caller grouped in, and the inner transactions the app sent out, so
tests can check money flows exactly. The emulator does not roll back a failed call, so tests
only inspect state after calls that succeeded.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from algopy import Account, Asset, Bytes, UInt64, arc4
from algopy_testing import AlgopyTestContext

from contracts.mapping_market.contract import MappingMarket
from contracts.mapping_market.types import (
    Bounds,
    Detail,
    DisputeRules,
    Grid,
    Hash32,
    Rules,
    Windows,
)
from deploy.market import DEFAULT_DISPUTE_TERMS
from market import client as client
from sim.grid.grid import GoldbergGrid

ASSET_CREATE_MBR = 100_000  # the consensus value (the emulator's default differs)
ACCOUNT_MIN_BALANCE = 100_000
FUNDS = 1_000_000_000  # every test account's balance (the emulator does not move algos)
BOND_FLOOR = 250_000
BOND_BPS = 500
STAKE = 1_000_000
GRID = Grid(m=arc4.UInt64(3), n=arc4.UInt64(1), radius_m=arc4.UInt64(1_737_400))
# Every cell of GP(3, 1), as sim.grid numbers them (132 = 10 T + 2 for T = 13).
CELLS = [int(c) for c in GoldbergGrid(3, 1, 1_737_400.0).all_cells()]
CELL = CELLS[40]


def detail(
    resolution_mm: int, min_coverage: int, min_jobs: int = 0, min_score_bps: int = 0
) -> Detail:
    """A job's Detail struct; the bidders' gate 0 and 0 (none) unless given."""
    return Detail(
        resolution_mm=arc4.UInt64(resolution_mm),
        min_coverage=arc4.UInt64(min_coverage),
        min_jobs=arc4.UInt64(min_jobs),
        min_score_bps=arc4.UInt64(min_score_bps),
    )


DETAIL = detail(50, 900)
START_ROUND = 1_000
W = client.Windows(commit=10, reveal=10, delivery=20, accept=20)


def bounds(low: int, high: int) -> Bounds:
    return Bounds(min_rounds=arc4.UInt64(low), max_rounds=arc4.UInt64(high))


def make_rules(**changes: Any) -> Rules:
    """The test market's rules (windows of 2 to 1,000 rounds), with `changes` applied."""
    values: dict[str, Any] = {
        "commit": bounds(2, 1_000),
        "reveal": bounds(2, 1_000),
        "delivery": bounds(2, 1_000),
        "accept": bounds(2, 1_000),
        "bond_floor": arc4.UInt64(BOND_FLOOR),
        "bond_bps": arc4.UInt64(BOND_BPS),
        "provider_stake": arc4.UInt64(STAKE),
        "min_coverage": arc4.UInt64(500),
        "max_resolution_mm": arc4.UInt64(100),
        "listing_rounds": arc4.UInt64(1_000),
    }
    values.update(changes)
    return Rules(**values)


RULES = make_rules()
# The deployed dispute terms, as the contract's ARC-4 struct.
DISPUTE_RULES = DisputeRules(**{k: arc4.UInt64(v) for k, v in DEFAULT_DISPUTE_TERMS.items()})


ARBITER = client.encoding.encode_address(b"\xab" * 32)


def create(contract: MappingMarket, grid: Grid, rules: Rules) -> None:
    """`create` with the default dispute terms and an arbiter of its own."""
    contract.create(grid, rules, DISPUTE_RULES.copy(), Account(ARBITER))


# The same rules as the client's dataclass (for the client's pure functions).
CLIENT_RULES = client.decode_struct("Rules", RULES.bytes.value)


def bond_of(max_price: int) -> int:
    return client.job_bond(CLIENT_RULES, max_price)


def arc4_windows(windows: client.Windows) -> Windows:
    return Windows(
        commit=arc4.UInt64(windows.commit),
        reveal=arc4.UInt64(windows.reveal),
        delivery=arc4.UInt64(windows.delivery),
        accept=arc4.UInt64(windows.accept),
    )


def h32(data: bytes) -> Hash32:
    return Hash32.from_bytes(data)


@dataclass
class Flow:
    """Inner transactions one call sent: payments (receiver, amount), transfers
    (receiver, asset, amount), and created assets."""

    payments: list[tuple[str, int]] = field(default_factory=list)
    transfers: list[tuple[str, int, int]] = field(default_factory=list)
    created: list[int] = field(default_factory=list)


@dataclass
class Call:
    value: Any
    flow: Flow
    logs: list[bytes]

    @property
    def events(self) -> list[client.Event]:
        """The call's ARC-28 events, decoded by the client's own decoder (what an agent following
        the chain sees), on demand: a test that reads no event does not depend on the decoder."""
        return client.decode_events(self.logs)


class OfflineMarket:
    def __init__(self, ctx: AlgopyTestContext, rules: Rules | None = None) -> None:
        self.ctx = ctx
        self.round = START_ROUND
        ctx.ledger.patch_global_fields(
            asset_create_min_balance=UInt64(ASSET_CREATE_MBR),
            min_balance=UInt64(ACCOUNT_MIN_BALANCE),
            round=UInt64(self.round),
        )
        self.rules = (rules or RULES).copy()
        self.client_rules = client.decode_struct("Rules", self.rules.bytes.value)
        self.contract = MappingMarket()
        create(self.contract, GRID.copy(), self.rules.copy())
        self.app = ctx.ledger.get_app(self.contract)
        self.address = str(self.app.address)
        self.net: dict[str, int] = defaultdict(int)  # algos received from the app minus paid in

    # ---- time and accounts

    def at(self, round_: int) -> None:
        self.round = round_
        self.ctx.ledger.patch_global_fields(round=UInt64(round_))

    def account(self) -> Account:
        return self.ctx.any.account(balance=UInt64(FUNDS))

    def close_account(self, account: Account) -> None:
        """Make `account` look closed to zero (as after a close-remainder-to payment)."""
        self.ctx.ledger.update_account(account, balance=UInt64(0))

    # ---- transactions the caller groups in

    def pay(self, payer: Account, amount: int, **fields: Any) -> Any:
        """A payment from `payer` to the app; `fields` override any field (e.g. sender)."""
        fields = {"sender": payer, "receiver": self.app.address, **fields}
        return self.ctx.any.txn.payment(amount=UInt64(amount), **fields)

    def axfer(self, holder: Account, asset: Asset, **fields: Any) -> Any:
        """One unit of `asset` from `holder` to the app; `fields` override any field."""
        fields = {"sender": holder, "asset_receiver": self.app.address, **fields}
        fields.setdefault("asset_amount", UInt64(1))
        return self.ctx.any.txn.asset_transfer(xfer_asset=asset, **fields)

    # ---- calling

    def call(self, sender: Account, method: str, *args: Any) -> Call:
        fn: Callable[..., Any] = getattr(self.contract, method)
        with self.ctx.txn.create_group(active_txn_overrides={"sender": sender}):
            value = fn(*args)
        if isinstance(value, UInt64):
            value = int(value)
        group = self.ctx.txn.last_group
        for txn in group.txns:
            if txn.type.name == "Payment" and str(txn.receiver) == self.address:
                self.net[str(txn.sender)] -= int(txn.amount)
        flow = Flow()
        for itxns in group.itxn_groups:
            for itxn in itxns:
                kind = itxn.type.name
                if kind == "Payment":
                    flow.payments.append((str(itxn.receiver), int(itxn.amount)))
                    self.net[str(itxn.receiver)] += int(itxn.amount)
                elif kind == "AssetTransfer":
                    flow.transfers.append(
                        (str(itxn.asset_receiver), int(itxn.xfer_asset.id), int(itxn.asset_amount))
                    )
                elif kind == "AssetConfig":
                    flow.created.append(int(itxn.created_asset.id))
        active = group.active_txn
        logs = [bytes(active.logs(i)) for i in range(int(active.num_logs))]
        return Call(value, flow, logs)

    # ---- the market's methods with correct payments (tests change one thing at a time)

    def register(self, robot: Account, name: str = "Selene Robotics") -> Call:
        pay = self.pay(robot, client.registration_payment(self.client_rules, name))
        return self.call(robot, "register_provider", pay, arc4.String(name))

    def create_job(
        self,
        orderer: Account,
        cell_id: int = CELL,
        max_price: int = 5_000_000,
        windows: client.Windows = W,
        detail: Detail | None = None,
        grid: Grid | None = None,
        payment: Any = None,
    ) -> int:
        pay = payment or self.pay(orderer, client.job_payment(max_price))
        result = self.call(
            orderer,
            "create_job",
            pay,
            UInt64(cell_id),
            (grid or GRID).copy(),
            (detail or DETAIL).copy(),
            UInt64(max_price),
            arc4_windows(windows),
        )
        return int(result.value)

    def bond(self, job_id: int) -> int:
        return int(self.job(job_id).bond)

    def commit(
        self, robot: Account, job_id: int, price: int, salt: bytes, bond: int | None = None
    ) -> Call:
        sealed = client.commitment(job_id, str(robot), price, salt)
        pay = self.pay(robot, client.bid_payment(self.bond(job_id) if bond is None else bond))
        return self.call(robot, "commit_bid", UInt64(job_id), h32(sealed), pay)

    def reveal(self, robot: Account, job_id: int, price: int, salt: bytes) -> Call:
        return self.call(robot, "reveal_bid", UInt64(job_id), UInt64(price), h32(salt))

    def close(self, anyone: Account, job_id: int) -> Call:
        return self.call(anyone, "close_auction", UInt64(job_id))

    def settle(self, anyone: Account, job_id: int, bidder: Account) -> Call:
        return self.call(anyone, "settle_bid", UInt64(job_id), bidder)

    def deliver(
        self,
        robot: Account,
        job_id: int,
        cid_digest: bytes = b"\x11" * 32,
        content_hash: bytes = b"\x22" * 32,
        coverage: int = 950,
        resolution_mm: int = 40,
    ) -> Call:
        return self.call(
            robot,
            "deliver",
            UInt64(job_id),
            h32(cid_digest),
            h32(content_hash),
            UInt64(coverage),
            UInt64(resolution_mm),
        )

    def accept(self, orderer: Account, job_id: int) -> Call:
        return self.call(orderer, "accept", UInt64(job_id))

    def claim(self, robot: Account, job_id: int) -> Call:
        return self.call(robot, "claim_payment", UInt64(job_id))

    def reclaim(self, anyone: Account, job_id: int) -> Call:
        return self.call(anyone, "reclaim", UInt64(job_id))

    def publish(
        self,
        robot: Account,
        cell_id: int = CELL,
        coverage: int = 950,
        resolution_mm: int = 40,
        price: int = 800_000,
        cid_digest: bytes = b"d" * 32,
        payment: Any = None,
    ) -> Call:
        pay = payment or self.pay(robot, client.ASSET_MBR + client.LISTING_BOX_MBR)
        args = (UInt64(cell_id), h32(cid_digest), h32(b"c" * 32), UInt64(coverage))
        return self.call(robot, "publish_map", pay, *args, UInt64(resolution_mm), UInt64(price))

    # ---- reading state

    @property
    def burned(self) -> int:
        return int(self.contract.burned.value)

    def job(self, job_id: int) -> client.JobRequest:
        """The stored job, decoded by the client's own decoder."""
        return client.decode_struct("JobRequest", self.contract.jobs[UInt64(job_id)].bytes.value)

    def has_job(self, job_id: int) -> bool:
        return UInt64(job_id) in self.contract.jobs

    def box_value(self, name: bytes) -> bytes | None:
        if not self.ctx.ledger.box_exists(self.app, name):
            return None
        return bytes(self.ctx.ledger.get_box(self.app, Bytes(name)))

    def _struct(self, name: str, box: bytes) -> Any:
        raw = self.box_value(box)
        return None if raw is None else client.decode_struct(name, raw)

    def provider(self, robot: Account) -> client.Provider | None:
        return self._struct("Provider", client.provider_box(str(robot)))

    def bid(self, job_id: int, robot: Account) -> client.Bid | None:
        return self._struct("Bid", client.bid_box(job_id, str(robot)))

    def registry(self, cell_id: int) -> client.MapRecord | None:
        return self._struct("MapRecord", client.registry_box(cell_id))

    def listing(self, cell_id: int, asset_id: int) -> client.Listing | None:
        return self._struct("Listing", client.listing_box(cell_id, asset_id))

    # ---- whole auctions

    @staticmethod
    def salt(i: int) -> bytes:
        return bytes([i + 1]) * 32

    def auction(
        self,
        orderer: Account,
        robots: list[tuple[Account, int]],
        reveal: list[int] | None = None,
        **job: Any,
    ) -> tuple[int, Call]:
        """Create a job, commit the robots' prices in list order, reveal those at the indices in
        `reveal` in that order (every one, in list order, by default), and close the auction in
        its first possible round. Returns the job id and the close call."""
        job_id = self.create_job(orderer, **job)
        windows = job.get("windows", W)
        start = self.round
        for i, (robot, price) in enumerate(robots):
            self.commit(robot, job_id, price, self.salt(i))
        self.at(start + windows.commit + 1)
        for i in range(len(robots)) if reveal is None else reveal:
            robot, price = robots[i]
            self.reveal(robot, job_id, price, self.salt(i))
        self.at(start + windows.commit + windows.reveal + 1)
        return job_id, self.close(orderer, job_id)

    def awarded_job(self, orderer: Account, robots: list[tuple[Account, int]], **job: Any) -> int:
        """A job whose auction ran with every robot revealing its price, then closed."""
        return self.auction(orderer, robots, **job)[0]

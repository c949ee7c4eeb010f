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

from agents import market as client
from contracts.mapping_market.contract import MappingMarket
from contracts.mapping_market.types import Detail, Grid, Hash32

ASSET_CREATE_MBR = 100_000  # the consensus value (the emulator's default differs)
ACCOUNT_MIN_BALANCE = 100_000
FUNDS = 1_000_000_000  # every test account's balance (the emulator does not move algos)
BOND = 250_000
GRID = Grid(m=arc4.UInt64(3), n=arc4.UInt64(1), radius_m=arc4.UInt64(1_737_400))
DETAIL = Detail(resolution_mm=arc4.UInt64(50), min_coverage=arc4.UInt64(900))
START_ROUND = 1_000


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
    events: list[client.Event]


class OfflineMarket:
    def __init__(self, ctx: AlgopyTestContext, bond: int = BOND) -> None:
        self.ctx = ctx
        self.round = START_ROUND
        ctx.ledger.patch_global_fields(
            asset_create_min_balance=UInt64(ASSET_CREATE_MBR),
            min_balance=UInt64(ACCOUNT_MIN_BALANCE),
            round=UInt64(self.round),
        )
        self.bond = bond
        self.contract = MappingMarket()
        self.contract.create(UInt64(bond), GRID.copy())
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
        return Call(value, flow, client.decode_events(logs))

    # ---- the market's methods with correct payments (tests change one thing at a time)

    def register(self, robot: Account, name: str = "Selene Robotics") -> Call:
        pay = self.pay(robot, client.provider_deposit(name))
        return self.call(robot, "register_provider", pay, arc4.String(name))

    def create_job(
        self,
        orderer: Account,
        cell_id: int = 4242,
        max_price: int = 5_000_000,
        pricing: int = client.Pricing.FIRST,
        windows: client.Windows = client.Windows(10, 10, 20, 20),  # noqa: B008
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
            UInt64(windows.commit),
            UInt64(windows.reveal),
            UInt64(windows.delivery),
            UInt64(windows.accept),
            arc4.UInt8(int(pricing)),
        )
        return int(result.value)

    def commit(
        self, robot: Account, job_id: int, price: int, salt: bytes, bond: int | None = None
    ) -> Call:
        sealed = client.commitment(job_id, str(robot), price, salt)
        pay = self.pay(robot, client.bid_payment(self.bond if bond is None else bond))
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

    def job(self, job_id: int) -> client.JobRequest:
        """The stored job, decoded by the client's own decoder."""
        return client.decode_struct("JobRequest", self.contract.jobs[UInt64(job_id)].bytes.value)

    def has_job(self, job_id: int) -> bool:
        return UInt64(job_id) in self.contract.jobs

    def box_value(self, name: bytes) -> bytes | None:
        if not self.ctx.ledger.box_exists(self.app, name):
            return None
        return bytes(self.ctx.ledger.get_box(self.app, Bytes(name)))

    def awarded_job(
        self,
        orderer: Account,
        robots: list[tuple[Account, int]],
        pricing: int = client.Pricing.FIRST,
        **job: Any,
    ) -> int:
        """A job whose auction ran with every robot revealing its price, then closed."""
        job_id = self.create_job(orderer, pricing=pricing, **job)
        windows = job.get("windows", client.Windows(10, 10, 20, 20))
        start = self.round
        salts = {}
        for robot, price in robots:
            salts[str(robot)] = bytes([len(salts) + 1]) * 32
            self.commit(robot, job_id, price, salts[str(robot)])
        self.at(start + windows.commit + 1)
        for robot, price in robots:
            self.reveal(robot, job_id, price, salts[str(robot)])
        self.at(start + windows.commit + windows.reveal + 1)
        self.close(orderer, job_id)
        return job_id

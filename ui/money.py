"""What an order costs the orderer, cell by cell and in total, and where its ALGO sits.

A person who orders wants to know, before clicking, by how much the balance will fall and why:
the budget held in escrow (most of it back if the auction is won for less), the deposits the
market keeps while its boxes live, the price of a map bought now, the transaction fees, and the
minimum balance an NFT opt-in locks. The figures are the contract's own (market.client: the
same numbers `create_job` and `buy_map` check), so the total is what the account pays.

The make estimate is per cell: each live robot's distance from where it says it is (its own
status file) to a tour of the cell, times the price per metre that robot was paid for the maps
it delivered (else the market's). Without positions or deliveries it is the agent's current
estimate, and the quote says which.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from agents.make_or_buy import Decision
from agents.orderer.funds import FEES_PER_JOB
from market.client import ASSET_MBR, JOB_BOX_MBR, MIN_FEE, MINT_RESERVE

CREATE_FEES = 2 * MIN_FEE  # the escrow payment and the create_job call, sent with the order
BUY_FEES = 5 * MIN_FEE  # the NFT opt-in, the payment, buy_map and its two inner transfers
TOUR_FACTOR = 5 / (6 * math.sqrt(3))  # six triangle centroids of a hexagon: 5 legs of edge/sqrt3


@dataclass(frozen=True)
class CellCost:
    """One cell's money, in microalgo. `total` is what the account pays (escrow and deposit
    included: they leave the account now, part comes back later); `mbr` is locked on top."""

    cell_id: int
    decision: str
    ordered: bool  # False: nothing is paid for this cell (owned, under way, over budget...)
    escrow: int = 0  # the budget and the NFT's mint reserve, held by the market
    deposit: int = 0  # the job box's minimum balance, back when the box is deleted
    price: int = 0  # a listed map bought now
    fees: int = 0  # the orderer's transaction fees, at most, over the job's life
    fees_now: int = 0  # of which sent with the order
    mbr: int = 0  # the orderer's minimum balance rises by this (the NFT opt-in)

    @property
    def total(self) -> int:
        return self.escrow + self.deposit + self.price + self.fees

    @property
    def now(self) -> int:
        """What leaves the account when the order is placed (a sequential order's later jobs
        pay theirs when they open)."""
        return self.escrow + self.deposit + self.price + self.fees_now

    def to_json(self) -> dict[str, int | str | bool]:
        return {**asdict(self), "total": self.total, "now": self.now}


def cell_cost(cell_id: int, decision: str, *, budget: int, buy_price: int | None,
              anyway: bool = False) -> CellCost:  # fmt: skip
    """The money of one cell's decision; UNSERVED cells cost something only `anyway`."""
    made = decision == Decision.MAKE or (decision == Decision.UNSERVED and anyway)
    if made:
        return CellCost(
            cell_id, decision, True, escrow=budget + MINT_RESERVE, deposit=JOB_BOX_MBR,
            fees=FEES_PER_JOB, fees_now=CREATE_FEES, mbr=ASSET_MBR,
        )  # fmt: skip
    if decision == Decision.BUY and buy_price is not None:
        return CellCost(
            cell_id, decision, True, price=buy_price, fees=BUY_FEES, fees_now=BUY_FEES,
            mbr=ASSET_MBR,
        )  # fmt: skip
    return CellCost(cell_id, decision, False)


def totals(costs: Iterable[CellCost]) -> dict[str, int]:
    costs = list(costs)
    keys = ("escrow", "deposit", "price", "fees", "fees_now", "mbr", "total", "now")
    out = {k: sum(int(c.to_json()[k]) for c in costs) for k in keys}
    out["cells"] = sum(c.ordered for c in costs)
    return out


# ---------------------------------------------------------------------- where the ALGO sits


@dataclass(frozen=True)
class Holdings:
    """The orderer's ALGO: `available` to spend; `locked` = the account's minimum balance plus
    what its open jobs hold in the market (escrow and box deposits)."""

    amount: int  # algod's `amount`
    min_balance: int  # algod's `min-balance`
    escrow: int  # the escrow of the orderer's live jobs, from their boxes
    deposits: int  # their job boxes' deposits
    open_jobs: int

    @property
    def available(self) -> int:
        return self.amount - self.min_balance

    @property
    def locked(self) -> int:
        return self.min_balance + self.escrow + self.deposits

    def to_json(self) -> dict[str, int]:
        return {**asdict(self), "available": self.available, "locked": self.locked}


def holdings(account: Mapping[str, object], escrows: Sequence[int]) -> Holdings:
    """From algod's account record and the escrow of each live job box of the orderer."""
    return Holdings(
        amount=int(account.get("amount", 0)),  # type: ignore[arg-type]
        min_balance=int(account.get("min-balance", 0)),  # type: ignore[arg-type]
        escrow=sum(int(e) for e in escrows),
        deposits=JOB_BOX_MBR * len(escrows),
        open_jobs=len(escrows),
    )


# ---------------------------------------------------------------------- make estimate per cell


@dataclass(frozen=True)
class Delivery:
    """A delivered map: who made it, what it was paid, how far it drove (its metadata)."""

    robot: str  # address
    price: int
    distance_m: float


@dataclass(frozen=True)
class RobotAt:
    name: str
    address: str
    x: float
    y: float


@dataclass(frozen=True)
class MakeGuess:
    price_microalgo: int
    source: str  # "robots": from their positions and past prices; "market": the agent's
    method: str


def price_per_metre(deliveries: Iterable[Delivery]) -> tuple[dict[str, float], float | None, int]:
    """(per robot address, the market's, how many deliveries): median microalgo per metre."""
    per: dict[str, list[float]] = {}
    for d in deliveries:
        if d.distance_m > 0 and d.price > 0:
            per.setdefault(d.robot, []).append(d.price / d.distance_m)
    every = [r for rates in per.values() for r in rates]
    market = statistics.median(every) if every else None
    return {k: statistics.median(v) for k, v in per.items()}, market, len(every)


def tour_m(polygon: np.ndarray, start: tuple[float, float]) -> float:
    """How far a robot at `start` drives to map the cell: to the cell, then around the six
    triangle centroids (a regular cell's tour; the paper's exploration)."""
    poly = np.asarray(polygon, dtype=np.float64)
    centre = poly.mean(axis=0)
    perimeter = float(np.linalg.norm(np.roll(poly, -1, axis=0) - poly, axis=1).sum())
    reach = float(np.hypot(centre[0] - start[0], centre[1] - start[1]))
    return reach + TOUR_FACTOR * perimeter


def robot_guess(
    polygon: np.ndarray | None,
    robots: Sequence[RobotAt],
    deliveries: Sequence[Delivery],
) -> MakeGuess | None:
    """The lowest of the robots' expected prices for the cell (a reverse auction awards the
    lowest bid), or None without a polygon, a robot position or a delivery to price by."""
    if polygon is None or not robots:
        return None
    rates, market, count = price_per_metre(deliveries)
    if market is None:
        return None
    best: tuple[float, RobotAt, float, bool] | None = None
    for r in robots:
        rate = rates.get(r.address)
        dist = tour_m(polygon, (r.x, r.y))
        price = dist * (rate if rate is not None else market)
        if best is None or price < best[0]:
            best = (price, r, dist, rate is not None)
    price, robot, dist, own = best
    rate_text = "its own price per metre" if own else "the market's price per metre"
    return MakeGuess(
        math.ceil(price),
        "robots",
        f"from the robots' positions: {robot.name} is cheapest, {dist:.1f} m to drive at "
        f"{rate_text} ({(price / dist) / 1e6:.6f} ALGO/m, from {count} delivered map"
        f"{'s' if count != 1 else ''})",
    )

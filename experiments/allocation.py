"""The interface every allocation method implements, and what it hands back.

A method gets a `Problem` (and the shared time-zero `Planning`) and returns an `Allocation`:
for every robot the hexagons it maps, in the order it maps them, and one `Contract` per
allocated hexagon (who is paid what, and the priced job behind the price). Market methods also
return their `AuctionRecord`s (every sealed bid and the award), so anyone can check the award
against `market.award.award`.

The full-stack mode (contracts on the devnet, robot processes) is one more `Method`: it also
fills `chain` (transactions, fees) and, because its robots drive themselves, `outcomes` (the
measured jobs); `experiments.runner` then skips its own simulation and records the rest the
same way as for every other method.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol

from agents.cost import CostBreakdown
from experiments.problem import Planning, Problem
from market.award import Award, SealedBid
from sim.jobs import MappingResult


@dataclass(frozen=True)
class Contract:
    """One allocated hexagon: the robot that maps it, what the SO pays, the priced job."""

    hexagon: str
    robot: str
    paid_microalgo: int
    bid: CostBreakdown  # the robot's price for the job (bid.price_microalgo) and its factors


@dataclass(frozen=True)
class AuctionRecord:
    """One sealed-bid auction: every bid and the award (None: no valid bid, the job expired)."""

    hexagon: str
    bids: tuple[SealedBid, ...]
    award: Award | None


@dataclass(frozen=True)
class ChainStats:
    """What the market cost on chain (filled by the full-stack mode only)."""

    transactions: int
    fees_microalgo: int
    rounds: int | None = None
    deposits_microalgo: int | None = None  # box/asset minimum balances locked (refundable)


@dataclass(frozen=True)
class JobOutcome:
    """One mapped hexagon as measured: the true distance driven, simulated time, energy."""

    robot: str
    hexagon: str
    distance_m: float
    time_s: float
    energy_j: float
    coverage_permille: float
    complete: bool

    @classmethod
    def from_result(cls, r: MappingResult) -> JobOutcome:
        return cls(
            robot=r.robot,
            hexagon=r.hexagon.id,
            distance_m=r.distance_m,
            time_s=r.time_s,
            energy_j=r.energy_j,
            coverage_permille=r.coverage_permille,
            complete=r.complete,
        )


@dataclass(frozen=True)
class Allocation:
    """Who maps what, in which order, and for how much."""

    method: str
    routes: Mapping[str, tuple[str, ...]]  # every robot -> hexagons in mapping order
    contracts: tuple[Contract, ...]  # one per allocated hexagon
    auctions: tuple[AuctionRecord, ...] = ()
    unallocated: tuple[str, ...] = ()  # requested but not awarded (no valid bid)
    chain: ChainStats | None = None
    outcomes: tuple[JobOutcome, ...] | None = None  # set when the method drove the jobs itself
    wall_s: float = 0.0  # time the method took to decide
    notes: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        routed = [h for route in self.routes.values() for h in route]
        contracted = [c.hexagon for c in self.contracts]
        if sorted(routed) != sorted(contracted):
            raise ValueError(
                f"{self.method}: routes {sorted(routed)} and contracts {sorted(contracted)} differ"
            )
        if len(set(routed)) != len(routed):
            raise ValueError(f"{self.method}: a hexagon is routed twice: {routed}")

    def route_key(self) -> tuple[tuple[str, tuple[str, ...]], ...]:
        """Identifies what the robots will drive (equal keys: the same simulation run)."""
        return tuple(sorted((r, tuple(q)) for r, q in self.routes.items() if q))

    def contract(self, hexagon: str) -> Contract:
        for c in self.contracts:
            if c.hexagon == hexagon:
                return c
        raise KeyError(hexagon)


class Method(Protocol):
    """An allocation method: a name for the records, and the decision."""

    name: str

    def allocate(self, problem: Problem, planning: Planning) -> Allocation: ...


class ExperimentError(RuntimeError):
    """A method that could not run (e.g. the full-stack market timed out): one error line and
    exit code 1, not a traceback."""


def applies(method: Method, problem: Problem) -> bool:
    """Whether a method can run on this problem (the optimum only for small k)."""
    check = getattr(method, "applies", None)
    return True if check is None else bool(check(problem))

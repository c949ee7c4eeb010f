"""The service orderer's make-or-buy decision, cell by cell, as pure functions over plain data.

The paper adapts the seven steps of the make-or-buy framework; here each step is a piece of data
or a function, and each decision carries its reasons, prefixed by the step that gave them:

1. trigger: the SO's `Order` (cells, detail required in metres per map cell, minimum coverage,
   optional budget per cell);
2. own maps: does the SO already hold a map NFT of the cell that meets the order (`OwnedMap`)?
3. supply: which maps of the cell are listed for sale on the market, and which meet the order
   (`ListingOffer`)? A sale is final (no review window, no audit), so the seller's record is
   the buyer's only protection: a listing whose seller's provider score
   (`agents.reputation`) is below the order's `min_seller_score` falls short, and between
   listings at one price the better record is bought;
4. cost estimates: the cheapest suitable listing (buy) against the expected price of having the map
   made (`estimate_make_price`, from recent auction prices or robots' published cost parameters);
5. decision: owned / buy / make / none affordable (`decide`);
6. performance measures, after the fact: cost saving against the alternative, quality met, time
   (`measure_performance`, `summarize`).

No chain access here: the orderer agent reads owned maps, listings and auction prices from the
chain and feeds them in.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from enum import StrEnum

from agents.cost import CostParams, format_algo, paper_cost

RESOLUTION_TOLERANCE = 1e-9  # metres: a 0.05 m map meets a 0.05 m order despite float noise


class Decision(StrEnum):
    OWNED = "owned"  # the SO already holds a suitable map
    BUY = "buy"  # buy a listed map
    MAKE = "make"  # open an auction to have it made
    NONE = "none"  # neither buying nor making fits the budget
    IN_PROGRESS = "in_progress"  # the SO's own job (or order) for the cell is not finished yet
    UNSERVED = "unserved"  # making it is the only way, but no robot works there: nobody would bid


@dataclass(frozen=True)
class Order:
    """Step 1, the trigger: what the SO wants."""

    cells: tuple[int, ...]
    resolution_m: float  # detail required: map cells no coarser than this (metres per cell)
    min_coverage_permille: int  # share of the hexagon's area the map must cover, 0..1000
    max_price_microalgo: int | None = None  # budget per cell; None = no cap
    min_seller_score: float = 0.0  # listings of sellers scoring below this fall short (0..1)

    def __post_init__(self) -> None:
        cells = tuple(self.cells)
        if not cells:
            raise ValueError("an order needs at least one cell")
        for cell in cells:
            if isinstance(cell, bool) or not isinstance(cell, int) or cell < 0:
                raise ValueError(f"cell ids are integers >= 0 (got {cell!r})")
        if len(set(cells)) != len(cells):
            raise ValueError("an order names each cell once")
        object.__setattr__(self, "cells", cells)
        if not (math.isfinite(self.resolution_m) and self.resolution_m > 0):
            raise ValueError(f"the ordered resolution must be > 0 m (got {self.resolution_m!r})")
        if not 0 <= self.min_coverage_permille <= 1000:
            raise ValueError(
                f"minimum coverage is per mille, 0..1000 (got {self.min_coverage_permille!r})"
            )
        if self.max_price_microalgo is not None and self.max_price_microalgo < 0:
            raise ValueError(f"the budget must be >= 0 (got {self.max_price_microalgo!r})")
        if not (math.isfinite(self.min_seller_score) and 0 <= self.min_seller_score <= 1):
            raise ValueError(f"the minimum seller score is 0..1 (got {self.min_seller_score!r})")


@dataclass(frozen=True)
class OwnedMap:
    """Step 2: a map NFT the SO already holds."""

    cell_id: int
    asset_id: int
    resolution_m: float
    coverage_permille: int


@dataclass(frozen=True)
class ListingOffer:
    """Step 3: a map NFT listed for sale on the market."""

    cell_id: int
    listing_id: int
    asset_id: int
    seller: str
    price_microalgo: int
    resolution_m: float
    coverage_permille: int
    seller_score: float | None = None  # the seller's provider score; None = not looked up


@dataclass(frozen=True)
class MakeEvidence:
    """Step 4 input: what the SO knows about the price of having a cell mapped.

    recent_prices_microalgo: winning prices of recent auctions of cells of this grid, oldest
        first (cells of one Goldberg grid have nearly the same area, so their prices compare).
    robot_quotes_microalgo: prices the robots would ask for this cell, computed from their
        published cost parameters and a distance estimate (see `robot_quotes`).
    """

    recent_prices_microalgo: tuple[int, ...] = ()
    robot_quotes_microalgo: tuple[int, ...] = ()


@dataclass(frozen=True)
class MakeEstimate:
    price_microalgo: int
    method: str  # how it was computed, for the reasons


MIN_AUCTIONS = 3  # fewer recent auctions than this: prefer the robots' own cost parameters
AUCTION_WINDOW = 10  # the most recent auctions used


def estimate_make_price(evidence: MakeEvidence) -> MakeEstimate | None:
    """The expected price of having a cell made, or None without any evidence.

    Method: with at least MIN_AUCTIONS recent auctions, the median winning price of the last
    AUCTION_WINDOW of them (what the market really paid; the median shrugs off one odd auction).
    Otherwise the lowest robot quote, since a reverse auction awards the lowest bid. With only a
    few auctions and no quotes, the median of those few.
    """
    recent = evidence.recent_prices_microalgo[-AUCTION_WINDOW:]
    quotes = evidence.robot_quotes_microalgo
    if len(recent) >= MIN_AUCTIONS:
        return MakeEstimate(
            math.ceil(statistics.median(recent)), f"median of the last {len(recent)} auction prices"
        )
    if quotes:
        return MakeEstimate(
            min(quotes), f"lowest of {len(quotes)} robots' prices from their cost parameters"
        )
    if recent:
        return MakeEstimate(
            math.ceil(statistics.median(recent)),
            f"median of only {len(recent)} auction price{'s' if len(recent) > 1 else ''}",
        )
    return None


def robot_quotes(params: Iterable[CostParams], distance_m: float) -> tuple[int, ...]:
    """What robots with these published parameters would bid for a tour of `distance_m`."""
    return tuple(paper_cost(p, distance_m).price_microalgo for p in params)


def quality_shortfalls(order: Order, resolution_m: float, coverage_permille: int) -> list[str]:
    """Why a map does not meet the order (empty when it does)."""
    problems = []
    if resolution_m > order.resolution_m + RESOLUTION_TOLERANCE:
        problems.append(
            f"resolution {resolution_m:g} m/cell is coarser than the {order.resolution_m:g} m ordered"
        )
    if coverage_permille < order.min_coverage_permille:
        problems.append(
            f"coverage {coverage_permille}‰ is below the {order.min_coverage_permille}‰ ordered"
        )
    return problems


def seller_shortfalls(order: Order, listing: ListingOffer) -> list[str]:
    """Why the seller's record does not meet the order (empty when it does, or is unknown
    and the order asks for none)."""
    minimum = order.min_seller_score
    if minimum <= 0:
        return []
    score = _score(listing)
    if score >= minimum:
        return []
    known = "" if listing.seller_score is not None else " (not looked up: counted as new)"
    return [f"its seller's record scores {score:.2f}{known}, below the {minimum:.2f} ordered"]


def _score(listing: ListingOffer) -> float:
    """The seller's score, a new identity's 0.5 when it was not looked up."""
    return 0.5 if listing.seller_score is None else listing.seller_score


@dataclass(frozen=True)
class CellDecision:
    """Step 5: what to do for one cell, and why."""

    cell_id: int
    decision: Decision
    reasons: tuple[str, ...]
    owned: OwnedMap | None = None  # the suitable map already held
    listing: ListingOffer | None = None  # the cheapest suitable listing, bought or not
    make_estimate: MakeEstimate | None = None
    expected_cost_microalgo: int | None = None  # of the chosen action; None if unknown

    @property
    def alternative_microalgo(self) -> int | None:
        """The price of the option not taken (for the cost saving), if known."""
        buy = self.listing.price_microalgo if self.listing else None
        make = self.make_estimate.price_microalgo if self.make_estimate else None
        if self.decision is Decision.BUY:
            return make
        if self.decision is Decision.MAKE:
            return buy
        if self.decision is Decision.OWNED:
            known = [p for p in (buy, make) if p is not None]
            return min(known) if known else None
        return None


def decide_cell(
    order: Order,
    cell_id: int,
    owned: Sequence[OwnedMap],
    listings: Sequence[ListingOffer],
    evidence: MakeEvidence,
    in_progress: str | None = None,
    unserved: str | None = None,
) -> CellDecision:
    """Steps 2-5 for one cell of the order (supply and cost are looked at even for an owned map,
    so that the performance measures know what owning it saved). `in_progress` says what the SO
    already has under way for the cell (a job still open, a cell queued in an earlier order):
    like a held map, it is not made or bought twice. `unserved` says why no robot works in the
    cell (outside every robot's site): a cell that would be made is then UNSERVED instead, since
    its escrow would wait out an auction nobody enters (the SO may order it anyway)."""
    reasons: list[str] = []
    # Step 2: own maps.
    mine = [m for m in owned if m.cell_id == cell_id]
    good = [m for m in mine if not quality_shortfalls(order, m.resolution_m, m.coverage_permille)]
    for m in mine:
        if m not in good:
            why = "; ".join(quality_shortfalls(order, m.resolution_m, m.coverage_permille))
            reasons.append(f"own maps: your NFT {m.asset_id} of this cell falls short: {why}")
    best = min(good, key=lambda m: (m.resolution_m, -m.coverage_permille, m.asset_id), default=None)
    if best:
        reasons.append(
            f"own maps: you already hold NFT {best.asset_id} ({best.resolution_m:g} m/cell, "
            f"{best.coverage_permille}‰), which meets the order"
        )
    elif not mine:
        reasons.append("own maps: you hold no map of this cell")

    # Step 3: supply.
    offered = [ls for ls in listings if ls.cell_id == cell_id]
    suitable = []
    for ls in offered:
        short = quality_shortfalls(order, ls.resolution_m, ls.coverage_permille)
        short += seller_shortfalls(order, ls)
        if short:
            reasons.append(f"supply: {_listing_name(ls)} falls short: {'; '.join(short)}")
        else:
            suitable.append(ls)
    listing = min(
        suitable,
        key=lambda ls: (
            ls.price_microalgo,
            -_score(ls),
            ls.resolution_m,
            -ls.coverage_permille,
            ls.listing_id,
        ),
        default=None,
    )
    if listing:
        record = (
            "" if listing.seller_score is None else f" (seller scores {listing.seller_score:.2f})"
        )
        reasons.append(
            f"supply: cheapest suitable is {_listing_name(listing)} at "
            f"{format_algo(listing.price_microalgo)}{record}"
        )
    elif not offered:
        reasons.append("supply: no map of this cell is listed for sale")

    # Step 4: cost estimates.
    estimate = estimate_make_price(evidence)
    if estimate:
        reasons.append(
            f"cost: making it is estimated at {format_algo(estimate.price_microalgo)} "
            f"({estimate.method})"
        )
    else:
        reasons.append("cost: no evidence of what making it costs (no auctions, no robot prices)")

    # Step 5: decision.
    budget = order.max_price_microalgo
    buy_ok = listing is not None and (budget is None or listing.price_microalgo <= budget)
    make_ok = budget is None or estimate is None or estimate.price_microalgo <= budget
    buy_price = listing.price_microalgo if listing else None
    make_price = estimate.price_microalgo if estimate else None

    def result(decision: Decision, why: str, cost: int | None) -> CellDecision:
        reasons.append(f"decision: {decision.value}: {why}")
        return CellDecision(
            cell_id, decision, tuple(reasons), best, listing, estimate, expected_cost_microalgo=cost
        )

    if best:  # the other options are still priced, for the performance measures
        return result(Decision.OWNED, "nothing to buy or make", 0)
    if in_progress:
        reasons.append(f"own jobs: {in_progress}")
        return result(Decision.IN_PROGRESS, "one job per cell at a time: wait for it", 0)
    if buy_ok and (make_price is None or not make_ok or buy_price <= make_price):
        if make_price is None:
            why = "its price is known, making it has no price evidence"
        elif not make_ok:
            why = f"making it ({format_algo(make_price)}) is over the budget {format_algo(budget)}"
        elif buy_price == make_price:
            why = "it costs the same as making it, and the map exists now"
        else:
            why = f"it saves {_saving(make_price, buy_price)} against making it"
        return result(Decision.BUY, f"{_listing_name(listing)}: {why}", buy_price)
    if make_ok and unserved:
        reasons.append(f"service: nobody serves this cell: {unserved}")
        return result(
            Decision.UNSERVED,
            "no robot is expected to bid; order it anyway to open a job all the same",
            make_price,
        )
    if make_ok:
        if listing is None:
            why = "no suitable map is for sale"
        elif not buy_ok:
            why = f"the cheapest suitable listing is over the budget {format_algo(budget)}"
        else:
            why = f"it is expected to save {_saving(buy_price, make_price)} against buying"
        if make_price is None:
            why += (
                f"; the auction cannot pay more than the budget {format_algo(budget)}"
                if budget is not None
                else "; its price is open (no budget cap)"
            )
        return result(Decision.MAKE, why, make_price)
    over = [f"making it ({format_algo(make_price)})"]
    if listing:
        over.insert(0, f"buying it ({format_algo(buy_price)})")
    return result(
        Decision.NONE,
        f"{' and '.join(over)} exceed{'s' if len(over) == 1 else ''} the budget "
        f"{format_algo(budget)}",
        None,
    )


def decide(
    order: Order,
    owned: Sequence[OwnedMap],
    listings: Sequence[ListingOffer],
    evidence: MakeEvidence | Mapping[int, MakeEvidence],
) -> tuple[CellDecision, ...]:
    """Steps 2-5 for every cell; `evidence` is one for all cells or one per cell id."""
    decisions = []
    for cell in order.cells:
        ev = evidence if isinstance(evidence, MakeEvidence) else evidence.get(cell, MakeEvidence())
        decisions.append(decide_cell(order, cell, owned, listings, ev))
    return tuple(decisions)


# --- step 6: performance measures -------------------------------------------------------------


@dataclass(frozen=True)
class CellOutcome:
    """What happened for a cell once the decision was carried out."""

    cell_id: int
    paid_microalgo: int
    resolution_m: float | None  # of the map now held; None if there is none
    coverage_permille: int | None
    elapsed_s: float  # from the order to the map in hand


@dataclass(frozen=True)
class Performance:
    """Step 6 for one cell: did the decision reach the trigger's targets?"""

    cell_id: int
    decision: Decision
    paid_microalgo: int
    expected_microalgo: int | None  # what the decision expected to pay
    alternative_microalgo: int | None  # the option not taken
    cost_saving_microalgo: int | None  # alternative - paid (negative: the other option was cheaper)
    quality_met: bool
    quality_notes: tuple[str, ...]
    within_budget: bool
    elapsed_s: float

    @property
    def saving_fraction(self) -> float | None:
        alt = self.alternative_microalgo
        if self.cost_saving_microalgo is None or not alt:
            return None
        return self.cost_saving_microalgo / alt


def measure_performance(order: Order, decision: CellDecision, outcome: CellOutcome) -> Performance:
    """Compare what was paid and received with the alternative and the order's targets."""
    if outcome.cell_id != decision.cell_id:
        raise ValueError(f"outcome of cell {outcome.cell_id} given for cell {decision.cell_id}")
    if outcome.resolution_m is None or outcome.coverage_permille is None:
        notes = ["no map was obtained"]
    else:
        notes = quality_shortfalls(order, outcome.resolution_m, outcome.coverage_permille)
    alt = decision.alternative_microalgo
    budget = order.max_price_microalgo
    return Performance(
        cell_id=decision.cell_id,
        decision=decision.decision,
        paid_microalgo=outcome.paid_microalgo,
        expected_microalgo=decision.expected_cost_microalgo,
        alternative_microalgo=alt,
        cost_saving_microalgo=None if alt is None else alt - outcome.paid_microalgo,
        quality_met=not notes,
        quality_notes=tuple(notes),
        within_budget=budget is None or outcome.paid_microalgo <= budget,
        elapsed_s=outcome.elapsed_s,
    )


@dataclass(frozen=True)
class OrderPerformance:
    """Step 6 over the whole order."""

    cells: int
    paid_microalgo: int
    cost_saving_microalgo: int  # over the cells with a known alternative
    cells_with_alternative: int
    quality_met: int  # cells whose map meets the order
    within_budget: int
    elapsed_s: float  # until the last map was in hand
    by_decision: dict[str, int] = field(default_factory=dict)


def summarize(performances: Sequence[Performance]) -> OrderPerformance:
    """Totals of the per-cell measures."""
    known = [p for p in performances if p.cost_saving_microalgo is not None]
    counts: dict[str, int] = {}
    for p in performances:
        counts[p.decision.value] = counts.get(p.decision.value, 0) + 1
    return OrderPerformance(
        cells=len(performances),
        paid_microalgo=sum(p.paid_microalgo for p in performances),
        cost_saving_microalgo=sum(p.cost_saving_microalgo for p in known),
        cells_with_alternative=len(known),
        quality_met=sum(p.quality_met for p in performances),
        within_budget=sum(p.within_budget for p in performances),
        elapsed_s=max((p.elapsed_s for p in performances), default=0.0),
        by_decision=counts,
    )


def _listing_name(ls: ListingOffer) -> str:
    seller = ls.seller if len(ls.seller) <= 12 else f"{ls.seller[:6]}…{ls.seller[-4:]}"
    return f"listing {ls.listing_id} (NFT {ls.asset_id} by {seller})"


def _saving(more: int, less: int) -> str:
    saved = more - less
    share = f" ({saved / more:.0%})" if more else ""
    return f"{format_algo(saved)}{share}"

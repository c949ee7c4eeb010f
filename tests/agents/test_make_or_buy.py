"""The SO's make-or-buy decision: each step's outcome and the reasons a person reads."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from agents.cost import CostParams, paper_cost
from agents.make_or_buy import (
    RESOLUTION_TOLERANCE,
    CellOutcome,
    Decision,
    ListingOffer,
    MakeEvidence,
    Order,
    OwnedMap,
    decide,
    decide_cell,
    estimate_make_price,
    measure_performance,
    quality_shortfalls,
    robot_quotes,
    summarize,
)

SELLER = "SELLERAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAA"
ORDER = Order(cells=(42, 43), resolution_m=0.05, min_coverage_permille=900)
AUCTIONS = MakeEvidence(recent_prices_microalgo=(300_000, 320_000, 340_000))  # median 320 000


def listing(price, resolution=0.05, coverage=950, listing_id=1, cell=42):
    return ListingOffer(cell, listing_id, 5000 + listing_id, SELLER, price, resolution, coverage)


def reasons_text(decision) -> str:
    return "\n".join(decision.reasons)


def test_owned_map_that_meets_the_order():
    owned = [OwnedMap(42, 777, 0.04, 990), OwnedMap(42, 778, 0.05, 920)]
    d = decide_cell(ORDER, 42, owned, [listing(1)], AUCTIONS)
    assert d.decision is Decision.OWNED
    assert d.owned.asset_id == 777  # the finer of the two
    assert "you already hold NFT 777 (0.04 m/cell, 990‰)" in reasons_text(d)
    assert d.expected_cost_microalgo == 0


def test_buy_when_a_suitable_listing_is_cheaper_than_making():
    owned = [OwnedMap(42, 777, 0.1, 990)]  # too coarse
    d = decide_cell(ORDER, 42, owned, [listing(250_000)], AUCTIONS)
    assert d.decision is Decision.BUY
    assert d.listing.listing_id == 1 and d.expected_cost_microalgo == 250_000
    text = reasons_text(d)
    assert (
        "own maps: your NFT 777 of this cell falls short: resolution 0.1 m/cell is coarser" in text
    )
    assert (
        "supply: cheapest suitable is listing 1 (NFT 5001 by SELLER…AAAA) at 0.250000 ALGO" in text
    )
    assert "making it is estimated at 0.320000 ALGO (median of the last 3 auction prices)" in text
    assert (
        "decision: buy: listing 1 (NFT 5001 by SELLER…AAAA): it saves 0.070000 ALGO (22%)" in text
    )
    assert d.alternative_microalgo == 320_000


def test_make_when_buying_costs_more():
    d = decide_cell(ORDER, 42, [], [listing(400_000)], AUCTIONS)
    assert d.decision is Decision.MAKE and d.expected_cost_microalgo == 320_000
    assert "own maps: you hold no map of this cell" in d.reasons
    assert "decision: make: it is expected to save 0.080000 ALGO (20%) against buying" in d.reasons


def test_a_cell_already_under_way_is_neither_made_nor_bought_again():
    under_way = "your job 8 for this cell is awarded"
    for listings in ([], [listing(1)]):  # even a bargain: the map on its way is already paid for
        d = decide_cell(ORDER, 42, [], listings, AUCTIONS, in_progress=under_way)
        assert d.decision is Decision.IN_PROGRESS and d.expected_cost_microalgo == 0
        assert f"own jobs: {under_way}" in d.reasons
    owned = [OwnedMap(42, 777, 0.04, 990)]  # a held map still comes first
    assert decide_cell(ORDER, 42, owned, [], AUCTIONS, under_way).decision is Decision.OWNED
    assert decide_cell(ORDER, 42, [], [], AUCTIONS, None).decision is Decision.MAKE


def test_a_cell_nobody_serves_is_not_made_but_can_be_bought():
    outside = "it is outside the robots' site (site.toml, 19 cells)"
    d = decide_cell(ORDER, 42, [], [], AUCTIONS, unserved=outside)
    assert d.decision is Decision.UNSERVED
    assert d.expected_cost_microalgo == 320_000  # what ordering it anyway would cost
    assert f"service: nobody serves this cell: {outside}" in d.reasons
    assert d.reasons[-1].startswith("decision: unserved: no robot is expected to bid")
    # a listed map needs no robot: buying it is still the answer, and so is a map held
    assert decide_cell(ORDER, 42, [], [listing(1)], AUCTIONS, unserved=outside).decision is (
        Decision.BUY
    )
    owned = [OwnedMap(42, 777, 0.04, 990)]
    assert decide_cell(ORDER, 42, owned, [], AUCTIONS, unserved=outside).decision is (
        Decision.OWNED
    )
    # over the budget it is NONE, as for a served cell: ordering anyway would not help
    cheap = Order(cells=(42,), resolution_m=0.05, min_coverage_permille=900, max_price_microalgo=1)
    assert decide_cell(cheap, 42, [], [], AUCTIONS, unserved=outside).decision is Decision.NONE
    assert decide_cell(cheap, 42, [], [], AUCTIONS).reasons[-1] == (
        "decision: none: making it (0.320000 ALGO) exceeds the budget 0.000001 ALGO"
    )
    assert decide_cell(ORDER, 42, [], [], AUCTIONS, unserved=None).decision is Decision.MAKE


def test_listings_that_fall_short_are_named_and_not_bought():
    offered = [listing(10, resolution=0.2, coverage=500, listing_id=3), listing(10, cell=99)]
    d = decide_cell(ORDER, 42, [], offered, AUCTIONS)
    assert d.decision is Decision.MAKE and d.listing is None
    text = reasons_text(d)
    assert (
        "supply: listing 3 (NFT 5003 by SELLER…AAAA) falls short: resolution 0.2 m/cell is "
        "coarser than the 0.05 m ordered; coverage 500‰ is below the 900‰ ordered"
    ) in text
    assert "decision: make: no suitable map is for sale" in text


def test_cheapest_suitable_listing_wins_ties_broken_by_quality():
    offered = [listing(300, 0.05, 950, 1), listing(200, 0.05, 950, 2), listing(200, 0.04, 950, 3)]
    d = decide_cell(ORDER, 42, [], offered, AUCTIONS)
    assert d.decision is Decision.BUY and d.listing.listing_id == 3
    as_fine = [listing(200, 0.05, 950, 2), listing(200, 0.05, 990, 4)]
    assert decide_cell(ORDER, 42, [], as_fine, AUCTIONS).listing.listing_id == 4  # the fuller


def test_equal_prices_favour_the_map_that_exists():
    d = decide_cell(ORDER, 42, [], [listing(320_000)], AUCTIONS)
    assert d.decision is Decision.BUY
    assert d.reasons[-1] == (
        "decision: buy: listing 1 (NFT 5001 by SELLER…AAAA): it costs the same as making it, "
        "and the map exists now"
    )


def test_budget_rules():
    tight = Order((42,), 0.05, 900, max_price_microalgo=300_000)
    d = decide_cell(tight, 42, [], [listing(310_000)], MakeEvidence((250_000,) * 3))
    assert d.decision is Decision.MAKE
    assert "the cheapest suitable listing is over the budget 0.300000 ALGO" in reasons_text(d)
    d = decide_cell(
        tight, 42, [], [listing(290_000)], MakeEvidence((200_000,) * 2 + (900_000,) * 3)
    )
    assert d.decision is Decision.BUY  # the median of the last auctions is 900 000: over budget
    assert "making it (0.900000 ALGO) is over the budget 0.300000 ALGO" in reasons_text(d)
    d = decide_cell(tight, 42, [], [listing(310_000)], MakeEvidence((400_000,) * 3))
    assert d.decision is Decision.NONE and d.expected_cost_microalgo is None
    assert (
        "decision: none: buying it (0.310000 ALGO) and making it (0.400000 ALGO) exceed the "
        "budget 0.300000 ALGO"
    ) in d.reasons


def test_without_price_evidence():
    d = decide_cell(ORDER, 42, [], [listing(500_000)], MakeEvidence())
    assert d.decision is Decision.BUY
    assert "no evidence of what making it costs" in reasons_text(d)
    assert d.reasons[-1] == (
        "decision: buy: listing 1 (NFT 5001 by SELLER…AAAA): its price is known, making it has "
        "no price evidence"
    )
    capped = Order((42,), 0.05, 900, max_price_microalgo=1_000_000)
    d = decide_cell(capped, 42, [], [], MakeEvidence())
    assert d.decision is Decision.MAKE and d.expected_cost_microalgo is None
    assert "the auction cannot pay more than the budget 1.000000 ALGO" in reasons_text(d)


def test_the_reasons_of_a_cell_with_nothing_known_read_in_full():
    nothing_known = (
        "own maps: you hold no map of this cell",
        "supply: no map of this cell is listed for sale",
        "cost: no evidence of what making it costs (no auctions, no robot prices)",
    )
    capped = Order((42,), 0.05, 900, max_price_microalgo=1_000_000)
    assert decide_cell(capped, 42, [], [], MakeEvidence()).reasons == (
        *nothing_known,
        "decision: make: no suitable map is for sale; the auction cannot pay more than the "
        "budget 1.000000 ALGO",
    )
    assert decide_cell(Order((42,), 0.05, 900), 42, [], [], MakeEvidence()).reasons == (
        *nothing_known,
        "decision: make: no suitable map is for sale; its price is open (no budget cap)",
    )
    # listed maps that all fall short are named instead of "no map ... is listed"
    short = decide_cell(ORDER, 42, [], [listing(1, coverage=10)], MakeEvidence())
    assert nothing_known[1] not in short.reasons
    assert short.reasons[1].startswith("supply: listing 1 (NFT 5001 by SELLER…AAAA) falls short")


def test_a_price_exactly_at_the_budget_fits_it():
    at = Order((42,), 0.05, 900, max_price_microalgo=320_000)  # AUCTIONS: median 320 000
    assert decide_cell(at, 42, [], [], AUCTIONS).decision is Decision.MAKE
    d = decide_cell(at, 42, [], [listing(320_000)], MakeEvidence((900_000,) * 3))
    assert d.decision is Decision.BUY and d.expected_cost_microalgo == 320_000


def test_the_decision_line_of_a_held_map_and_of_a_cell_under_way():
    held = decide_cell(ORDER, 42, [OwnedMap(42, 777, 0.04, 990)], [], AUCTIONS)
    assert held.reasons[-1] == "decision: owned: nothing to buy or make"
    busy = decide_cell(ORDER, 42, [], [], AUCTIONS, in_progress="your job 8 is open")
    assert busy.reasons[-2:] == (
        "own jobs: your job 8 is open",
        "decision: in_progress: one job per cell at a time: wait for it",
    )


def test_make_estimate_methods():
    # Enough auctions: median of the last 10 (the two old outliers fall out of the window).
    prices = (10_000_000, 10_000_000) + tuple(range(100_000, 110_000, 1000))
    e = estimate_make_price(MakeEvidence(prices, robot_quotes_microalgo=(1,)))
    assert e.price_microalgo == 104_500 and e.method == "median of the last 10 auction prices"
    # Too few auctions: the lowest robot quote (a reverse auction awards the lowest bid).
    e = estimate_make_price(MakeEvidence((500_000,), robot_quotes_microalgo=(330_000, 310_000)))
    assert e.price_microalgo == 310_000 and "lowest of 2 robots' prices" in e.method
    e = estimate_make_price(MakeEvidence((500_000, 600_001)))
    assert e.price_microalgo == 550_001 and e.method == "median of only 2 auction prices"
    assert estimate_make_price(MakeEvidence((500_000,))).method == "median of only 1 auction price"
    assert estimate_make_price(MakeEvidence()) is None


def test_robot_quotes_come_from_their_published_cost_parameters():
    fleet = [CostParams(), CostParams(margin=0.5, energy_j_per_m=30.0)]
    quotes = robot_quotes(fleet, 40.0)
    assert quotes == tuple(paper_cost(p, 40.0).price_microalgo for p in fleet)
    e = estimate_make_price(MakeEvidence(robot_quotes_microalgo=quotes))
    assert e.price_microalgo == min(quotes)


def test_decide_every_cell_with_per_cell_evidence():
    owned = [OwnedMap(43, 900, 0.05, 1000)]
    offered = [listing(100_000, cell=42)]
    evidence = {42: MakeEvidence(robot_quotes_microalgo=(90_000,))}
    decisions = decide(ORDER, owned, offered, evidence)
    assert [(d.cell_id, d.decision) for d in decisions] == [
        (42, Decision.MAKE),
        (43, Decision.OWNED),
    ]


def test_performance_measures():
    order = Order((42, 43, 44), 0.05, 900, max_price_microalgo=400_000)
    evidence = MakeEvidence((300_000, 320_000, 340_000))
    buy, make, owned = decide(order, [OwnedMap(44, 1, 0.05, 950)], [listing(250_000)], evidence)
    p_buy = measure_performance(order, buy, CellOutcome(42, 250_000, 0.05, 950, elapsed_s=4.0))
    assert p_buy.cost_saving_microalgo == 70_000 and p_buy.saving_fraction == pytest.approx(0.21875)
    assert p_buy.quality_met and p_buy.within_budget
    # The auction came in at 330 000 and the map missed the coverage ordered.
    p_make = measure_performance(order, make, CellOutcome(43, 330_000, 0.05, 850, elapsed_s=95.0))
    assert p_make.alternative_microalgo is None and p_make.cost_saving_microalgo is None
    assert p_make.expected_microalgo == 320_000
    assert not p_make.quality_met
    assert p_make.quality_notes == ("coverage 850‰ is below the 900‰ ordered",)
    p_owned = measure_performance(order, owned, CellOutcome(44, 0, 0.05, 950, elapsed_s=0.0))
    assert p_owned.cost_saving_microalgo == 320_000  # the cheaper of buy (none) and make
    total = summarize([p_buy, p_make, p_owned])
    assert total.paid_microalgo == 580_000
    assert total.cost_saving_microalgo == 390_000 and total.cells_with_alternative == 2
    assert (total.quality_met, total.within_budget, total.elapsed_s) == (2, 3, 95.0)
    assert total.by_decision == {"buy": 1, "make": 1, "owned": 1}
    nothing = measure_performance(order, make, CellOutcome(43, 0, None, None, elapsed_s=200.0))
    assert nothing.quality_notes == ("no map was obtained",)
    with pytest.raises(ValueError, match="outcome of cell 42 given for cell 43"):
        measure_performance(order, make, CellOutcome(42, 0, None, None, 0.0))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"cells": ()}, "at least one cell"),
        ({"cells": (1, 1)}, "each cell once"),
        ({"cells": (-3,)}, "cell ids are integers >= 0"),
        ({"resolution_m": 0}, "resolution must be > 0"),
        ({"min_coverage_permille": 1200}, "per mille, 0..1000"),
        ({"max_price_microalgo": -1}, "budget must be >= 0"),
    ],
)
def test_bad_orders_are_clear_errors(kwargs, message):
    base = {"cells": (1,), "resolution_m": 0.05, "min_coverage_permille": 900}
    with pytest.raises(ValueError, match=message):
        Order(**{**base, **kwargs})


@pytest.mark.parametrize(
    ("cells", "message"),
    [
        ((), "an order needs at least one cell"),
        ((1, 1), "an order names each cell once"),
        ((True,), "cell ids are integers >= 0 (got True)"),
        (("7",), "cell ids are integers >= 0 (got '7')"),
        ((2.0,), "cell ids are integers >= 0 (got 2.0)"),
    ],
)
def test_an_order_of_bad_cells_says_exactly_what_is_wrong(cells, message):
    with pytest.raises(ValueError) as err:
        Order(cells, 0.05, 900)
    assert str(err.value) == message


def test_the_edges_of_an_order_are_valid():
    assert Order([0, 5], 0.05, 900).cells == (0, 5)  # cell 0 is a cell; a list becomes a tuple
    for coverage in (0, 1000):
        assert Order((1,), 0.05, coverage).min_coverage_permille == coverage
    assert Order((1,), 0.05, 900, max_price_microalgo=0).max_price_microalgo == 0
    for coverage in (-1, 1001):
        with pytest.raises(ValueError, match="per mille, 0..1000"):
            Order((1,), 0.05, coverage)


def test_a_map_exactly_at_the_ordered_figures_meets_the_order():
    assert quality_shortfalls(ORDER, 0.05, 900) == []
    assert quality_shortfalls(ORDER, 0.05 + RESOLUTION_TOLERANCE, 900) == []  # float noise
    assert quality_shortfalls(ORDER, 0.051, 899) == [
        "resolution 0.051 m/cell is coarser than the 0.05 m ordered",
        "coverage 899‰ is below the 900‰ ordered",
    ]


def test_an_owned_map_short_on_both_counts_names_both():
    d = decide_cell(ORDER, 42, [OwnedMap(42, 777, 0.1, 850)], [], AUCTIONS)
    assert (
        "own maps: your NFT 777 of this cell falls short: resolution 0.1 m/cell is coarser than "
        "the 0.05 m ordered; coverage 850‰ is below the 900‰ ordered"
    ) in d.reasons


def test_of_two_owned_maps_as_fine_the_fuller_is_used():
    owned = [OwnedMap(42, 777, 0.05, 920), OwnedMap(42, 778, 0.05, 990)]
    assert decide_cell(ORDER, 42, owned, [], AUCTIONS).owned.asset_id == 778


def test_a_short_seller_name_is_shown_whole_a_long_one_shortened():
    for seller, shown in (("ABCDEFGHIJKL", "ABCDEFGHIJKL"), ("ABCDEFGHIJKLM", "ABCDEF…JKLM")):
        offer = ListingOffer(42, 1, 5001, seller, 250_000, 0.05, 950)
        d = decide_cell(ORDER, 42, [], [offer], AUCTIONS)
        assert f"supply: cheapest suitable is listing 1 (NFT 5001 by {shown}) at" in d.reasons[1]


listing_strategy = st.builds(
    lambda i, price, res, cov: listing(price, res, cov, listing_id=i),
    st.integers(1, 50),
    st.integers(0, 2_000_000),
    st.sampled_from([0.02, 0.05, 0.1]),
    st.integers(800, 1000),
)


@given(
    st.lists(listing_strategy, max_size=6),
    st.lists(st.integers(1, 2_000_000), max_size=5),
    st.one_of(st.none(), st.integers(0, 2_000_000)),
)
def test_decisions_respect_budget_and_pick_the_cheapest(listings, prices, budget):
    order = Order((42,), 0.05, 900, max_price_microalgo=budget)
    d = decide_cell(order, 42, [], listings, MakeEvidence(tuple(prices)))
    suitable = [ls for ls in listings if ls.resolution_m <= 0.05 and ls.coverage_permille >= 900]
    if d.decision is Decision.BUY:
        assert d.expected_cost_microalgo == min(ls.price_microalgo for ls in suitable)
    if budget is not None and d.expected_cost_microalgo is not None:
        assert d.expected_cost_microalgo <= budget
    if d.decision is Decision.NONE:
        assert budget is not None and d.make_estimate.price_microalgo > budget
        assert all(ls.price_microalgo > budget for ls in suitable)
    assert d.reasons[-1].startswith(f"decision: {d.decision.value}")


def test_a_map_with_half_its_figures_missing_is_no_map():
    order = Order((43,), 0.05, 900)
    (make,) = decide(order, [], [], AUCTIONS)
    for resolution, coverage in ((None, 950), (0.05, None)):
        p = measure_performance(order, make, CellOutcome(43, 1, resolution, coverage, 1.0))
        assert p.quality_notes == ("no map was obtained",) and not p.quality_met
        assert p.cell_id == 43


def test_paying_exactly_the_budget_is_within_it():
    order = Order((43,), 0.05, 900, max_price_microalgo=320_000)
    (make,) = decide(order, [], [], AUCTIONS)
    at_budget = measure_performance(order, make, CellOutcome(43, 320_000, 0.05, 950, 1.0))
    over = measure_performance(order, make, CellOutcome(43, 320_001, 0.05, 950, 1.0))
    assert at_budget.within_budget and not over.within_budget
    uncapped = Order((43,), 0.05, 900)
    (make,) = decide(uncapped, [], [], AUCTIONS)
    assert measure_performance(uncapped, make, CellOutcome(43, 10**9, 0.05, 950, 1.0)).within_budget


def test_the_order_summary_counts_every_cell_and_decision():
    order = Order((42, 43, 44), 0.05, 900)
    offered = [listing(100_000, cell=42), listing(100_000, listing_id=2, cell=43)]
    decisions = decide(order, [], offered, AUCTIONS)
    assert [d.decision for d in decisions] == [Decision.BUY, Decision.BUY, Decision.MAKE]
    outcomes = [
        CellOutcome(d.cell_id, 100_000, 0.05, 950, 3.0 + i) for i, d in enumerate(decisions)
    ]
    total = summarize(
        [measure_performance(order, d, o) for d, o in zip(decisions, outcomes, strict=True)]
    )
    assert total.cells == 3 and total.by_decision == {"buy": 2, "make": 1}
    assert total.elapsed_s == 5.0
    nothing = summarize([])
    assert (nothing.cells, nothing.paid_microalgo, nothing.elapsed_s, nothing.by_decision) == (
        0, 0, 0.0, {},
    )  # fmt: skip


# --- the seller's record (a sale is final: no review window, no audit) ---------------------


def scored(price, score, listing_id):
    return ListingOffer(42, listing_id, 5000 + listing_id, SELLER, price, 0.05, 950, score)


def test_a_seller_below_the_minimum_score_is_not_bought_from():
    picky = Order(cells=(42,), resolution_m=0.05, min_coverage_permille=900, min_seller_score=0.6)
    junk_seller, good_seller = scored(100_000, 0.25, 1), scored(280_000, 0.9, 2)
    d = decide_cell(picky, 42, [], [junk_seller, good_seller], AUCTIONS)
    assert d.decision is Decision.BUY and d.listing.listing_id == 2
    text = reasons_text(d)
    assert (
        "listing 1 (NFT 5001 by SELLER…AAAA) falls short: its seller's record scores 0.25, "
        "below the 0.60 ordered" in text
    )
    assert "at 0.280000 ALGO (seller scores 0.90)" in text
    # without a minimum the cheap listing wins, whoever sells it
    d = decide_cell(ORDER, 42, [], [junk_seller, good_seller], AUCTIONS)
    assert d.listing.listing_id == 1


def test_only_bad_sellers_means_making_it():
    picky = Order(cells=(42,), resolution_m=0.05, min_coverage_permille=900, min_seller_score=0.6)
    d = decide_cell(picky, 42, [], [scored(100_000, 0.4, 1), listing(120_000, listing_id=3)],
                    AUCTIONS)  # fmt: skip
    assert d.decision is Decision.MAKE  # 0.4 recorded, 0.5 for one not looked up: both short
    assert "scores 0.50 (not looked up: counted as new)" in reasons_text(d)


def test_at_one_price_the_better_record_is_bought():
    d = decide_cell(ORDER, 42, [], [scored(200_000, 0.55, 1), scored(200_000, 0.8, 2)], AUCTIONS)
    assert d.listing.listing_id == 2


@pytest.mark.parametrize("score", [-0.1, 1.5, float("nan")])
def test_a_minimum_seller_score_outside_0_to_1_is_refused(score):
    with pytest.raises(ValueError, match="minimum seller score is 0..1"):
        Order(cells=(42,), resolution_m=0.05, min_coverage_permille=900, min_seller_score=score)


def test_a_seller_exactly_at_the_minimum_is_bought_from_and_a_minimum_of_one_is_allowed():
    picky = Order(cells=(42,), resolution_m=0.05, min_coverage_permille=900, min_seller_score=0.6)
    d = decide_cell(picky, 42, [], [scored(100_000, 0.6, 1)], AUCTIONS)
    assert d.decision is Decision.BUY and d.listing.listing_id == 1
    strictest = Order(cells=(42,), resolution_m=0.05, min_coverage_permille=900, min_seller_score=1)
    d = decide_cell(strictest, 42, [], [scored(100_000, 0.99, 1)], AUCTIONS)
    assert d.decision is Decision.MAKE


def test_a_listing_whose_seller_was_not_looked_up_names_no_record():
    d = decide_cell(ORDER, 42, [], [listing(120_000, listing_id=3)], AUCTIONS)
    supply = [r for r in d.reasons if r.startswith("supply:")]
    assert len(supply) == 1 and supply[0].endswith(" at 0.120000 ALGO"), supply

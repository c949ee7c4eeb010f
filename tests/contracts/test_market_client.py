"""The pure parts of market.client (what the contract's offline tests do not already pin down),
held to the contract's own constants, and the deploy defaults."""

from __future__ import annotations

import dataclasses

import pytest
from algopy import arc4
from algopy_testing import algopy_testing_context
from algosdk import abi, encoding
from hypothesis import given, settings
from hypothesis import strategies as st
from offline_market import create

from contracts.mapping_market import contract
from contracts.mapping_market import types as arc4_types
from deploy.market import DEFAULT_RULES, MOON_GRID, DeployError, MarketConfig, rules_problem
from market import client as mk
from sim.grid.grid import GoldbergGrid


def rules(**changes) -> mk.Rules:
    """The deploy defaults with `changes` (the client's dataclass)."""
    return dataclasses.replace(DEFAULT_RULES, **changes)


def arc4_rules(value: mk.Rules) -> arc4_types.Rules:
    """The client's Rules as the contract's ARC-4 struct."""

    def window(bounds: mk.Bounds) -> arc4_types.Bounds:
        low, high = arc4.UInt64(bounds.min_rounds), arc4.UInt64(bounds.max_rounds)
        return arc4_types.Bounds(min_rounds=low, max_rounds=high)

    numbers = ("bond_floor", "bond_bps", "provider_stake", "min_coverage", "max_resolution_mm")
    return arc4_types.Rules(
        commit=window(value.commit),
        reveal=window(value.reveal),
        delivery=window(value.delivery),
        accept=window(value.accept),
        **{name: arc4.UInt64(getattr(value, name)) for name in (*numbers, "listing_rounds")},
    )


def arc4_grid(grid: mk.Grid) -> arc4_types.Grid:
    return arc4_types.Grid(
        m=arc4.UInt64(grid.m), n=arc4.UInt64(grid.n), radius_m=arc4.UInt64(grid.radius_m)
    )


def create_refuses(grid: mk.Grid, value: mk.Rules) -> bool:
    with algopy_testing_context():
        try:
            create(contract.MappingMarket(), arc4_grid(grid), arc4_rules(value))
        except AssertionError:
            return True
    return False


# ------------------------------------------------------------------ names, ids, commitments


def test_cell_id_round_trips_through_the_asset_name() -> None:
    for cell in (0, 7, 912_511_180_841, 2**64 - 1):
        name = mk.map_asset_name(cell)
        assert len(name.encode()) <= 32  # the asset-name field's limit
        assert mk.cell_of_asset_name(name) == cell
    for foreign in (
        "HexMap 12",
        "HexMap @arc3",
        "HexMap -1@arc3",
        "Other 5@arc3",
        "HexMap 1a@arc3",
    ):
        assert mk.cell_of_asset_name(foreign) is None


def test_commitment_needs_a_32_byte_salt() -> None:
    bidder = encoding.encode_address(bytes(range(32)))
    with pytest.raises(ValueError, match="32 bytes"):
        mk.commitment(1, bidder, 10, b"short")
    assert mk.commitment(1, bidder, 10, bytes(32)) != mk.commitment(1, bidder, 11, bytes(32))
    assert mk.commitment(1, bidder, 10, bytes(32)) != mk.commitment(2, bidder, 10, bytes(32))


def test_box_names_have_the_contracts_lengths() -> None:
    bidder = encoding.encode_address(bytes(range(32)))
    assert len(mk.job_box(1)) == contract.JOB_KEY_LEN and mk.job_box(1)[:1] == b"j"
    assert len(mk.bid_box(1, bidder)) == contract.BID_KEY_LEN
    assert len(mk.provider_box(bidder)) == contract.PROVIDER_KEY_LEN
    assert len(mk.registry_box(5)) == contract.REGISTRY_KEY_LEN
    assert mk.listing_box(5, 1001) == b"l" + (5).to_bytes(8, "big") + (1001).to_bytes(8, "big")


# ------------------------------------------------------------------ what each call must pay


def test_deposits_are_the_contracts_own() -> None:
    """Every deposit and reserve the client pays is what the contract computes (the box sizes of
    the ARC-56 spec against the contract's subroutines)."""
    assert mk.struct_size("JobRequest") == 329 and mk.struct_size("Bid") == 49
    assert mk.struct_size("MapRecord") == 32 and mk.struct_size("Listing") == 48
    with algopy_testing_context():
        assert mk.JOB_BOX_MBR == int(contract.job_box_mbr()) == 2_500 + 400 * (9 + 329)
        assert mk.BID_BOX_MBR == int(contract.bid_box_mbr()) == 2_500 + 400 * (41 + 49)
        assert mk.REGISTRY_BOX_MBR == int(contract.registry_box_mbr()) == 2_500 + 400 * (9 + 32)
        assert mk.LISTING_BOX_MBR == int(contract.listing_box_mbr()) == 2_500 + 400 * (17 + 48)
        assert mk.MINT_RESERVE == int(contract.mint_reserve()) == 100_000 + mk.REGISTRY_BOX_MBR
    assert mk.ASSET_MBR == contract.ASSET_MBR
    assert mk.MIN_LISTING_PRICE == contract.MIN_LISTING_PRICE == 100_000


def test_registration_pays_the_box_and_the_stake() -> None:
    # Provider(registered_round, open_bids, name): 8 + 8 + offset 2 + length 2 + the name
    assert mk.provider_deposit("ab") == 2_500 + 400 * (33 + 8 + 8 + 2 + 2 + 2)
    assert mk.provider_deposit("é") == mk.provider_deposit("ab")  # bytes, not characters
    free = rules(provider_stake=0)
    assert mk.registration_payment(free, "ab", new_identity=False) == mk.provider_deposit("ab")
    assert mk.registration_payment(free, "ab") == mk.provider_deposit("ab") + 2_500 + 400 * 81
    assert mk.registration_payment(DEFAULT_RULES, "ab") == (
        mk.provider_deposit("ab") + 1_000_000 + mk.REPUTATION_BOX_MBR
    )


def test_job_and_bid_payments() -> None:
    assert mk.job_payment(1_000) == 1_000 + mk.MINT_RESERVE + mk.JOB_BOX_MBR
    assert mk.bid_payment(250_000) == 250_000 + mk.BID_BOX_MBR


@pytest.mark.parametrize(
    ("floor", "bps", "max_price", "bond"),
    [
        (250_000, 500, 1, 250_000),  # the floor
        (250_000, 500, 5_000_000, 250_000),  # the share is the floor exactly
        (250_000, 500, 5_000_020, 250_001),  # 250,001.0 once the share passes it
        (250_000, 500, 5_000_039, 250_001),  # rounded down
        (1, 0, 10**12, 1),  # no share at all
        (1, 10_000, 2**64 - 1, 2**64 - 1),  # the whole price, no overflow
        (1, 1, 9_999, 1),
        (1, 1, 20_000, 2),
    ],
)
def test_job_bond_is_the_floor_or_the_share_rounded_down(
    floor: int, bps: int, max_price: int, bond: int
) -> None:
    assert mk.job_bond(rules(bond_floor=floor, bond_bps=bps), max_price) == bond


def test_windows_problem_names_the_first_window_out_of_bounds() -> None:
    r = DEFAULT_RULES
    assert mk.windows_problem(r, mk.Windows(4, 4, 20, 10)) is None  # every minimum
    assert mk.windows_problem(r, mk.Windows(2_000, 2_000, 200_000, 30_000)) is None  # maxima
    assert (
        mk.windows_problem(r, mk.Windows(3, 4, 20, 10))
        == "commit window of 3 rounds is outside the market's 4..2000"
    )
    assert (
        mk.windows_problem(r, mk.Windows(4, 2_001, 20, 10))
        == "reveal window of 2001 rounds is outside the market's 4..2000"
    )
    assert mk.windows_problem(r, mk.Windows(4, 4, 19, 10)).startswith("delivery window of 19")
    assert mk.windows_problem(r, mk.Windows(4, 4, 20, 2**64 - 1)).startswith("accept window")
    assert mk.windows_problem(r, mk.Windows(0, 0, 0, 0)).startswith("commit window")  # the first


def test_decode_struct_reads_the_contracts_encoding() -> None:
    with algopy_testing_context():
        raw = arc4_rules(DEFAULT_RULES).bytes.value
        assert mk.decode_struct("Rules", raw) == DEFAULT_RULES
        windows = arc4_types.Windows(
            commit=arc4.UInt64(1),
            reveal=arc4.UInt64(2),
            delivery=arc4.UInt64(3),
            accept=arc4.UInt64(2**64 - 1),
        )
        assert mk.decode_struct("Windows", windows.bytes.value) == mk.Windows(1, 2, 3, 2**64 - 1)
        record = arc4_types.MapRecord(
            asset=arc4.UInt64(9),
            job_id=arc4.UInt64(8),
            coverage=arc4.UInt64(7),
            resolution_mm=arc4.UInt64(6),
        )
        assert mk.decode_struct("MapRecord", record.bytes.value) == mk.MapRecord(9, 8, 7, 6)


# ------------------------------------------------------------------ events


def test_an_abi_return_log_is_not_an_event() -> None:
    assert mk.decode_event(bytes.fromhex("151f7c75") + (5).to_bytes(8, "big")) is None
    assert mk.decode_events([]) == []
    assert {"Awarded", "Expired", "Recorded", "Published", "Reclaimed"} <= mk.EVENT_NAMES
    assert len(mk.EVENT_NAMES) == 25


def test_an_events_struct_argument_decodes_as_its_dataclass() -> None:
    """JobCreated carries the job's Windows: windows of more than 255 rounds are numbers, not
    bytes (an agent following the chain reads every job's windows from this event)."""
    event = next(e for e in mk.APP_SPEC.events if e.name == "JobCreated")
    signature = f"JobCreated({','.join(a.type for a in event.args)})"
    selector = encoding.checksum(signature.encode())[:4]
    orderer = encoding.encode_address(bytes(range(32)))
    args = [1, orderer, 5, 6_000_000, 300_000, 1_010, 1_410, [300, 400, 50_000, 2**64 - 1]]
    raw = abi.ABIType.from_string(f"({','.join(a.type for a in event.args)})").encode(args)
    decoded = mk.decode_event(selector + raw)
    assert decoded.name == "JobCreated"
    assert decoded.args["windows"] == mk.Windows(300, 400, 50_000, 2**64 - 1)
    assert decoded.args["orderer"] == orderer and decoded.args["bond"] == 300_000


# ------------------------------------------------------------------ deploy defaults


def test_default_grid_is_the_grid_modules_4m_moon_grid() -> None:
    grid = GoldbergGrid.for_cell_size(1_737_400.0, 4.0)
    assert (grid.m, grid.n, grid.radius_m) == (MOON_GRID.m, MOON_GRID.n, MOON_GRID.radius_m)


def test_the_default_market_is_one_the_contract_creates() -> None:
    assert rules_problem(DEFAULT_RULES) is None
    assert not create_refuses(MOON_GRID, DEFAULT_RULES)
    assert MarketConfig().rules == DEFAULT_RULES


BOUNDS = st.builds(
    mk.Bounds,
    min_rounds=st.one_of(st.integers(0, 3), st.integers(0, 2**32 + 1)),
    max_rounds=st.one_of(st.sampled_from([0, 1, 2**32, 2**32 + 1]), st.integers(0, 2**32 + 1)),
)


@settings(max_examples=100, deadline=None, derandomize=True)
@given(
    commit=BOUNDS,
    reveal=BOUNDS,
    delivery=BOUNDS,
    accept=BOUNDS,
    bond_floor=st.integers(0, 3),
    bond_bps=st.sampled_from([0, 10_000, 10_001]),
    min_coverage=st.sampled_from([0, 1_000, 1_001]),
    max_resolution_mm=st.integers(0, 2),
    listing_rounds=st.sampled_from([0, 1, 2**32, 2**32 + 1]),
)
def test_deploy_refuses_exactly_the_rules_create_refuses(**fields) -> None:
    """`rules_problem` says so before a deployment sends a create the chain would refuse."""
    value = rules(**fields)
    assert (rules_problem(value) is not None) == create_refuses(MOON_GRID, value)


@pytest.mark.parametrize(
    ("grid", "too_fine"),
    [
        (mk.Grid(m=2**28 - 3, n=1, radius_m=1), False),  # m + 2n just fits the cell id check
        (mk.Grid(m=2**28 - 2, n=1, radius_m=1), True),  # one bit more than it allows
        (mk.Grid(m=1, n=2**27, radius_m=1), True),
    ],
)
def test_deploy_refuses_the_grids_create_refuses(grid: mk.Grid, too_fine: bool) -> None:
    """A grid whose cell ids the contract cannot check is refused in one line before deploying,
    not by a create that fails on chain."""
    assert create_refuses(grid, DEFAULT_RULES) is too_fine
    if too_fine:
        with pytest.raises(DeployError):
            MarketConfig(grid=grid)
    else:
        assert MarketConfig(grid=grid).grid == grid


def test_deploy_without_a_network_says_so_in_one_line(tmp_path) -> None:
    import os
    import socket
    import subprocess
    import sys

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = dict(os.environ, ALGOD_SERVER="http://127.0.0.1", ALGOD_PORT=str(port), ALGOD_TOKEN="")
    proc = subprocess.run(
        [sys.executable, "-m", "deploy", "--deployments", str(tmp_path / "d.json")],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    assert proc.returncode == 1
    assert proc.stderr.count("\n") == 1
    assert proc.stderr.startswith(f"error: cannot reach algod at http://127.0.0.1:{port}")

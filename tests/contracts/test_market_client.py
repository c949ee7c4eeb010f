"""The pure parts of agents.market (what the contract's offline tests do not already pin down),
and the deploy defaults."""

from __future__ import annotations

import pytest
from algosdk import encoding

from agents import market as mk
from deploy.market import MOON_GRID
from sim.grid.grid import GoldbergGrid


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
    assert len(mk.job_box(1)) == 9 and mk.job_box(1)[:1] == b"j"
    assert len(mk.bid_box(1, bidder)) == 41
    assert len(mk.provider_box(bidder)) == 33
    assert len(mk.registry_box(5)) == 9
    assert mk.listing_box(5, 1001) == b"l" + (5).to_bytes(8, "big") + (1001).to_bytes(8, "big")


def test_deposits_follow_the_box_sizes_in_the_spec() -> None:
    assert mk.struct_size("JobRequest") == 290 and mk.struct_size("Bid") == 49
    assert mk.JOB_BOX_MBR == 2_500 + 400 * (9 + 290)
    assert mk.job_payment(1_000) == 1_000 + mk.MINT_RESERVE + mk.JOB_BOX_MBR
    assert mk.provider_deposit("ab") == 2_500 + 400 * (33 + 14)


def test_an_abi_return_log_is_not_an_event() -> None:
    assert mk.decode_event(bytes.fromhex("151f7c75") + (5).to_bytes(8, "big")) is None
    assert mk.decode_events([]) == []
    assert "Awarded" in mk.EVENT_NAMES and "Published" in mk.EVENT_NAMES
    assert len(mk.EVENT_NAMES) == 15


def test_default_grid_is_the_grid_modules_4m_moon_grid() -> None:
    grid = GoldbergGrid.for_cell_size(1_737_400.0, 4.0)
    assert (grid.m, grid.n, grid.radius_m) == (MOON_GRID.m, MOON_GRID.n, MOON_GRID.radius_m)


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

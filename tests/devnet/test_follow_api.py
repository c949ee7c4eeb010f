"""What a follower of the chain reads, as algod serves it: blocks with every header field a block
reader expects, a long poll that answers when the next round exists, and box lists in pages
(algod 4.x: `limit`, `next`, `prefix`, `include=values`, `round`)."""

from __future__ import annotations

import base64
import threading
import time

import msgpack
import pytest
from algokit_utils import CommonAppCallParams
from algosdk.error import AlgodHTTPError

pytestmark = pytest.mark.devnet

NOTES = [f"{letter}{i:02d}" for letter in "ab" for i in range(13)]  # 26 boxes: "na00".."nb12"


def algod_get(chain, path: str, **params):
    return chain.algorand.client.algod.algod_request("GET", path, params=params or None)


def test_blocks_carry_the_header_fields_block_readers_read(chain) -> None:
    """algokit-subscriber reads `seed`, `rwcalr` and `prev` as keys of every block: they are
    there in both forms, 32 zero bytes and 0 as this ledger holds them."""
    chain.advance_rounds(1)
    rnd = chain.last_round()
    raw = chain.algorand.client.algod.block_info(rnd, response_format="msgpack")
    block = msgpack.unpackb(raw, raw=False, strict_map_key=False)["block"]
    for key in ("rnd", "ts", "gen", "gh", "prev", "seed", "fees", "rwd", "rwcalr", "proto"):
        assert key in block, key
    assert block["rnd"] == rnd and len(block["seed"]) == 32 and len(block["prev"]) == 32
    assert isinstance(block["rwcalr"], int)
    previous = msgpack.unpackb(
        chain.algorand.client.algod.block_info(rnd - 1, response_format="msgpack"),
        raw=False,
        strict_map_key=False,
    )["block"]
    assert block["prev"] != previous["prev"]  # a chain of hashes, not a constant
    shown = chain.algorand.client.algod.block_info(rnd)["block"]
    assert base64.b64decode(shown["seed"]) == block["seed"] and "rwcalr" in shown


def test_wait_for_block_after_is_a_long_poll(chain) -> None:
    """It answers at once for a round that already has a successor, as soon as the next block
    is made (not at the timeout), and with the current status once its timeout passes."""
    algod = chain.algorand.client.algod
    last = chain.last_round()
    t0 = time.monotonic()
    assert algod.status_after_block(last - 1)["last-round"] == last
    assert time.monotonic() - t0 < 1.0

    threading.Timer(1.0, chain.advance_rounds, args=(1,)).start()
    t0 = time.monotonic()
    status = algod.status_after_block(last)
    waited = time.monotonic() - t0
    assert status["last-round"] == last + 1
    assert 0.8 < waited < 9.5, f"answered after {waited:.2f} s, not when the block came"

    if chain.devnet is None:
        return  # algod's own timeout is a minute: too long for a test
    config = chain.devnet.chain.config
    saved, config.wait_for_block_s = config.wait_for_block_s, 1.5
    try:
        t0 = time.monotonic()
        status = algod.status_after_block(last + 1)
        waited = time.monotonic() - t0
    finally:
        config.wait_for_block_s = saved
    assert status["last-round"] == last + 1
    assert 1.4 < waited < 9.5, f"a poll with no block answered after {waited:.2f} s"


@pytest.fixture(scope="module")
def noted(chain, new_probe):
    """A Probe app holding the 26 boxes of NOTES (two groups, two blocks)."""
    client = new_probe(chain, chain.new_account(20))
    for part in (NOTES[:13], NOTES[13:]):
        group = client.new_group()
        for note in part:
            box = CommonAppCallParams(box_references=[b"n" + note.encode()], note=note.encode())
            group.put_note(args=(note, f"value of {note}"), params=box)
        group.send()
    return client


def names(page) -> list[bytes]:
    return [base64.b64decode(b["name"]) for b in page["boxes"]]


def test_the_box_list_pages_in_name_order_to_the_end(chain, noted) -> None:
    path = f"/applications/{noted.app_id}/boxes"
    seen, token, pages = [], None, 0
    first = algod_get(chain, path, limit=10)
    page = first
    while True:
        pages += 1
        assert len(page["boxes"]) <= 10 and "value" not in page["boxes"][0]
        seen += names(page)
        token = page.get("next-token")
        if token is None:
            break
        page = algod_get(chain, path, limit=10, next=token, round=first["round"])
    want = sorted(b"n" + n.encode() for n in NOTES)
    assert seen == want and pages == 3
    assert base64.b64decode(first["next-token"].removeprefix("b64:")) == want[10]


def test_a_box_page_filters_by_prefix_and_carries_values(chain, noted) -> None:
    page = algod_get(
        chain, f"/applications/{noted.app_id}/boxes", prefix="str:nb", include="values"
    )
    assert names(page) == sorted(b"n" + n.encode() for n in NOTES if n.startswith("b"))
    assert "next-token" not in page
    values = {base64.b64decode(b["name"]): base64.b64decode(b["value"]) for b in page["boxes"]}
    assert values[b"nb05"][-len("value of b05") :] == b"value of b05"


def test_an_unpaged_list_is_all_or_refused(chain, noted) -> None:
    path = f"/applications/{noted.app_id}/boxes"
    assert len(algod_get(chain, path)["boxes"]) == len(NOTES)
    assert len(algod_get(chain, path, max=len(NOTES))["boxes"]) == len(NOTES)
    with pytest.raises(AlgodHTTPError, match="Result limit exceeded") as refused:
        algod_get(chain, path, max=5)  # algod refuses rather than cut the list short
    assert refused.value.code == 400
    assert len(chain.algorand.app.get_box_names(noted.app_id)) == len(NOTES)


def test_a_page_pinned_to_a_round_before_a_change_is_refused(chain, noted) -> None:
    if chain.devnet is None:
        pytest.skip("algod keeps old rounds' boxes; only the devnet refuses them")
    path = f"/applications/{noted.app_id}/boxes"
    first = algod_get(chain, path, limit=5)
    box = CommonAppCallParams(box_references=[b"nzz"])
    noted.send.put_note(args=("zz", "late"), params=box)
    with pytest.raises(AlgodHTTPError, match="keeps the boxes of the latest round"):
        algod_get(chain, path, limit=5, next=first["next-token"], round=first["round"])
    noted.send.delete_note(args=("zz",), params=box)

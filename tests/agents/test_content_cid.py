"""CIDs must be the ones a real IPFS node gives: cross-checked against Debian's `ipfs_cid`.

`ipfs_cid FILE` prints {"CIDv0": ..., "CIDv1": ...}: CIDv0 is plain `ipfs add` (256 KiB chunks,
dag-pb leaves, balanced DAG of 174 links); its CIDv1 is that same DAG's root written as a CIDv1
(what `ipfs cid format -v 1` gives; for one chunk it equals `ipfs add --cid-version 1
--raw-leaves=false`). The raw forms are checked against a hand-rolled base32 of the multihash.
"""

from __future__ import annotations

import base64
import hashlib
import json
import math
import random
import shutil
import subprocess

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from multiformats import CID

from market.content import (
    CHUNK_SIZE,
    MAX_LINKS,
    ContentIntegrityError,
    content_cid,
    parse_cid,
    raw_cid,
    unixfs_cid,
    unixfs_dag,
    verify_cid,
)

SIZES = {
    "empty": 0,
    "one byte": 1,
    "exactly one chunk": CHUNK_SIZE,
    "one chunk + 1": CHUNK_SIZE + 1,
    "multi-MB": 3 * 1024 * 1024 + 12345,
    "one full level": MAX_LINKS * CHUNK_SIZE,
    "two levels": MAX_LINKS * CHUNK_SIZE + 1,
}


@pytest.fixture(scope="module")
def ipfs_cid_tool() -> str:
    path = shutil.which("ipfs_cid")
    if path is None:
        pytest.fail(
            "ipfs_cid is missing: install Debian's package with `apt-get install -y ipfs-cid`"
        )
    return path


def _data(size: int) -> bytes:
    return random.Random(size).randbytes(size)


def _reference(tool: str, data: bytes, tmp_path) -> dict[str, str]:
    path = tmp_path / "file.bin"
    path.write_bytes(data)
    out = subprocess.run([tool, str(path)], capture_output=True, text=True, check=True).stdout
    return json.loads(out)


@pytest.mark.parametrize("size", SIZES.values(), ids=SIZES.keys())
def test_unixfs_cid_matches_ipfs_cid(size, ipfs_cid_tool, tmp_path):
    data = _data(size)
    ref = _reference(ipfs_cid_tool, data, tmp_path)
    v0 = unixfs_cid(data, cid_version=0, raw_leaves=False)
    assert str(v0) == ref["CIDv0"]
    assert str(v0.set(version=1, base="base32")) == ref["CIDv1"]
    if size <= CHUNK_SIZE:  # a single node: no links inside, so the CIDv1 DAG is the same block
        assert str(unixfs_cid(data, cid_version=1, raw_leaves=False)) == ref["CIDv1"]


def test_well_known_empty_file_cids():
    # The empty file's CIDs published all over the IPFS docs and tools.
    assert str(unixfs_cid(b"", cid_version=0, raw_leaves=False)) == (
        "QmbFMke1KXqnYyBBWxB74N4c5SBnJMVAiMNRcGu6x1AwQH"
    )
    assert str(raw_cid(b"")) == "bafkreihdwdcefgh4dqkjv67uzcmw7ojee6xedzdetojuzjevtenxquvyku"


def _raw_cid_by_hand(data: bytes) -> str:
    prefix = bytes([0x01, 0x55, 0x12, 0x20])  # CIDv1, raw, sha2-256, 32 bytes
    b32 = base64.b32encode(prefix + hashlib.sha256(data).digest()).decode().lower().rstrip("=")
    return "b" + b32


@pytest.mark.parametrize("size", [0, 1, 1000, CHUNK_SIZE])
def test_raw_cid_and_store_cid_of_one_chunk(size):
    data = _data(size)
    assert str(raw_cid(data)) == _raw_cid_by_hand(data)
    # Plain `ipfs add` wraps even one chunk in a UnixFS dag-pb node: the store's CID is not raw.
    assert content_cid(data) == unixfs_cid(data, cid_version=0, raw_leaves=False)
    assert content_cid(data).version == 0 and content_cid(data) != raw_cid(data)


def _read_pb(buf: bytes) -> list[tuple[int, int | bytes]]:
    """A minimal protobuf reader for the test's own look inside blocks."""
    fields, i = [], 0
    while i < len(buf):
        key, i = _varint(buf, i)
        if key & 7 == 0:
            value, i = _varint(buf, i)
        else:
            size, i = _varint(buf, i)
            value, i = buf[i : i + size], i + size
        fields.append((key >> 3, value))
    return fields


def _varint(buf: bytes, i: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        byte = buf[i]
        value |= (byte & 0x7F) << shift
        i, shift = i + 1, shift + 7
        if byte < 0x80:
            return value, i


def test_raw_leaves_dag_of_a_large_file():
    # `ipfs add --raw-leaves` makes a dag-pb root over raw leaves (the store's form is CIDv0).
    data = _data(2 * CHUNK_SIZE + 5)
    dag = unixfs_dag(data)
    assert dag.root == unixfs_cid(data, cid_version=1, raw_leaves=True)
    assert dag.root.codec.name == "dag-pb" and dag.root.version == 1
    root = _read_pb(dag.blocks[dag.root])
    links = [dict(_read_pb(v)) for k, v in root if k == 2]
    chunks = [data[i : i + CHUNK_SIZE] for i in range(0, len(data), CHUNK_SIZE)]
    assert [CID.decode(link[1]) for link in links] == [raw_cid(c) for c in chunks]
    assert [link[3] for link in links] == [len(c) for c in chunks]  # Tsize of a raw leaf
    unixfs = _read_pb(dict(root)[1])
    assert unixfs[0] == (1, 2)  # Type = File
    assert (3, len(data)) in unixfs  # filesize
    assert [v for k, v in unixfs if k == 4] == [len(c) for c in chunks]  # blocksizes


def test_the_default_cid_is_ipfs_add_cid_version_1():
    # `ipfs add --cid-version 1` (raw leaves are its default): a CIDv1 dag-pb root over raw leaves
    data = _data(CHUNK_SIZE + 7)
    root = unixfs_cid(data)
    assert root == unixfs_cid(data, cid_version=1, raw_leaves=True) == unixfs_dag(data).root
    assert root.version == 1 and root.codec.name == "dag-pb"
    assert root != unixfs_cid(data, cid_version=1, raw_leaves=False)


def _file_of(dag, cid=None, depth=0) -> tuple[bytes, set[int]]:
    """The file bytes a DAG holds, read back block by block, and the depths of its leaves."""
    cid = dag.root if cid is None else cid
    block = dag.blocks[cid]
    if cid.codec.name == "raw":
        return block, {depth}
    node = _read_pb(block)
    links = [dict(_read_pb(v)) for k, v in node if k == 2]
    unixfs = dict(_read_pb(dict(node)[1]))
    if not links:
        return unixfs.get(2, b""), {depth}
    parts = [_file_of(dag, CID.decode(link[1]), depth + 1) for link in links]
    data = b"".join(p[0] for p in parts)
    assert unixfs[3] == len(data)  # filesize
    return data, set().union(*(p[1] for p in parts))


@pytest.mark.parametrize("raw_leaves", [True, False])
@pytest.mark.parametrize("size", [1, 2, 3, 5, 9, 10])
def test_a_dag_of_tiny_chunks_holds_the_file_balanced(size, raw_leaves):
    # chunks of 1 byte, 3 links a node: several levels from a few bytes
    data = bytes(range(size))
    dag = unixfs_dag(data, cid_version=0, raw_leaves=raw_leaves, chunk_size=1, max_links=3)
    back, depths = _file_of(dag)
    assert back == data
    assert len(depths) == 1  # every leaf at the same depth
    assert depths.pop() == math.ceil(round(math.log(size, 3), 9))  # as shallow as 3 links allow
    for cid, block in dag.blocks.items():
        if cid.codec.name == "dag-pb":
            assert len([k for k, _ in _read_pb(block) if k == 2]) <= 3


def test_dag_parameters_are_checked():
    assert _file_of(unixfs_dag(b"abc", chunk_size=1, max_links=2))[0] == b"abc"
    with pytest.raises(ValueError) as err:
        unixfs_dag(b"abc", cid_version=2)
    assert str(err.value) == "CID version must be 0 or 1 (got 2)"
    for bad in (dict(chunk_size=0), dict(max_links=1)):
        with pytest.raises(ValueError) as err:
            unixfs_dag(b"abc", **bad)
        assert str(err.value) == "chunk size must be >= 1 and max links >= 2"


def test_two_level_dag_shape():
    data = _data(MAX_LINKS * CHUNK_SIZE + 1)
    dag = unixfs_dag(data, cid_version=0, raw_leaves=False)
    root_links = [v for k, v in _read_pb(dag.blocks[dag.root]) if k == 2]
    assert len(root_links) == 2  # a full node of 174 chunks and a node holding the last one
    assert len(dag.blocks) == MAX_LINKS + 1 + 2 + 1


def test_verify_accepts_every_form_and_rejects_changed_bytes():
    data = _data(CHUNK_SIZE + 100)
    for cid in (
        content_cid(data),
        unixfs_cid(data, cid_version=0, raw_leaves=False),
        unixfs_cid(data, cid_version=1, raw_leaves=False),
        unixfs_cid(data, cid_version=1, raw_leaves=True),  # `ipfs add --cid-version 1`
        str(content_cid(data)),
    ):
        verify_cid(cid, data)
        with pytest.raises(ContentIntegrityError, match="does not match its CID"):
            verify_cid(cid, data[:-1] + bytes([data[-1] ^ 1]))
    small = b"hello map"
    verify_cid(raw_cid(small), small)
    with pytest.raises(ContentIntegrityError):
        verify_cid(raw_cid(small), small + b"!")


@settings(max_examples=60, deadline=None)
@given(st.binary(max_size=2000), st.data())
def test_any_changed_byte_is_caught(data, draw):
    cid = content_cid(data)
    verify_cid(cid, data)
    if data:
        i = draw.draw(st.integers(0, len(data) - 1))
        with pytest.raises(ContentIntegrityError):
            verify_cid(cid, data[:i] + bytes([data[i] ^ 0xFF]) + data[i + 1 :])


def test_unsupported_cids_are_clear_errors():
    sha512 = CID("base32", 1, "raw", ("sha2-512", hashlib.sha512(b"x").digest()))
    with pytest.raises(ContentIntegrityError, match="only sha2-256"):
        verify_cid(sha512, b"x")
    cbor = CID("base32", 1, "dag-cbor", ("sha2-256", hashlib.sha256(b"x").digest()))
    with pytest.raises(ContentIntegrityError, match="has codec dag-cbor; expected raw or dag-pb"):
        verify_cid(cbor, b"x")
    with pytest.raises(ValueError, match="not a CID: 'bafy-nonsense'"):
        parse_cid("bafy-nonsense")
    assert parse_cid("ipfs://" + str(raw_cid(b"x"))) == raw_cid(b"x")


def test_a_cidv0_names_plain_ipfs_add_only():
    """CIDv0 is what plain `ipfs add` gives (dag-pb leaves); raw leaves come with CIDv1. The
    same bytes are not accepted under a CIDv0 root that links raw leaves."""
    data = _data(CHUNK_SIZE + 10)
    verify_cid(unixfs_cid(data, cid_version=0, raw_leaves=False), data)
    odd = unixfs_cid(data, cid_version=0, raw_leaves=True)
    assert odd.version == 0 and odd.codec.name == "dag-pb"
    with pytest.raises(ContentIntegrityError, match="does not match its CID"):
        verify_cid(odd, data)

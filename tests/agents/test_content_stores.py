"""Content stores: local files and an IPFS node (a small fake Kubo RPC server stands in)."""

from __future__ import annotations

import base64
import hashlib
import json
import random
import shutil
import socket
import subprocess
import threading
import urllib.parse
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from market.content import (
    CHUNK_SIZE,
    ContentIntegrityError,
    ContentNotFoundError,
    ContentStore,
    ContentStoreError,
    KuboContentStore,
    LocalContentStore,
    content_cid,
    content_store_from_config,
    raw_cid,
)

# --- local store ---------------------------------------------------------------------------


def test_local_round_trip_small_and_large(tmp_path):
    store = LocalContentStore(tmp_path / "content")
    assert isinstance(store, ContentStore)
    for data in (b"P5\n3 1\n255\n\x00\x7f\xff", bytes(range(256)) * 2000):
        cid = store.put(data)
        assert cid == content_cid(data)
        assert store.get(cid) == data
        assert store.get(str(cid)) == data
        assert (tmp_path / "content" / str(cid)).read_bytes() == data
    assert content_cid(bytes(range(256)) * 2000).codec.name == "dag-pb"  # > 256 KiB


def test_local_put_is_idempotent(tmp_path):
    store = LocalContentStore(tmp_path)
    cid = store.put(b"same map")
    mtime = (tmp_path / str(cid)).stat().st_mtime_ns
    assert store.put(b"same map") == cid
    assert (tmp_path / str(cid)).stat().st_mtime_ns == mtime  # not rewritten
    assert sorted(p.name for p in tmp_path.iterdir()) == [str(cid)]  # no temp files left


def test_local_read_of_tampered_file_is_refused_and_put_heals_it(tmp_path):
    store = LocalContentStore(tmp_path)
    cid = store.put(b"the true map")
    (tmp_path / str(cid)).write_bytes(b"a forged map")
    with pytest.raises(ContentIntegrityError, match=f"does not match its CID {cid}"):
        store.get(cid)
    assert store.put(b"the true map") == cid
    assert store.get(cid) == b"the true map"


def test_local_missing_content(tmp_path):
    store = LocalContentStore(tmp_path)
    cid = raw_cid(b"never stored")
    assert not store.has(cid)
    with pytest.raises(ContentNotFoundError, match=f"no content {cid}"):
        store.get(cid)


# --- a fake IPFS node (Kubo RPC API) -----------------------------------------------------


def _raw_cid_by_hand(data: bytes) -> str:
    """The fake node's own CID computation, independent of market.content."""
    return _cidv1_by_hand(0x55, data)


def _cidv1_by_hand(codec: int, block: bytes) -> str:
    digest = hashlib.sha256(block).digest()
    return "b" + base64.b32encode(
        bytes([0x01, codec, 0x12, 0x20]) + digest
    ).decode().lower().rstrip("=")


def _varint(n: int) -> bytes:
    out = b""
    while n > 0x7F:
        out, n = out + bytes([n & 0x7F | 0x80]), n >> 7
    return out + bytes([n])


def _pb(field: int, value: bytes | int) -> bytes:
    """One protobuf field: bytes (wire type 2) or a varint (wire type 0)."""
    if isinstance(value, int):
        return _varint(field << 3) + _varint(value)
    return _varint(field << 3 | 2) + _varint(len(value)) + value


def _file_root_by_hand(data: bytes, raw_leaves: bool) -> bytes:
    """The dag-pb root block `ipfs add` makes of a file of 2 to 174 chunks of 256 KiB: one
    link per chunk (Hash, empty Name, Tsize) before the UnixFS Data (File, filesize, blocksizes).
    Leaves are raw blocks (`--raw-leaves`, CIDv1 links) or UnixFS dag-pb nodes (CIDv0 links)."""
    chunks = [data[i : i + CHUNK_SIZE] for i in range(0, len(data), CHUNK_SIZE)]
    assert 2 <= len(chunks) <= 174, "one level of links only"
    links = b""
    for chunk in chunks:
        if raw_leaves:
            leaf, prefix = chunk, bytes([0x01, 0x55])
        else:
            leaf, prefix = _pb(1, _pb(1, 2) + _pb(2, chunk) + _pb(3, len(chunk))), b""
        link_hash = prefix + b"\x12\x20" + hashlib.sha256(leaf).digest()
        links += _pb(2, _pb(1, link_hash) + _pb(2, b"") + _pb(3, len(leaf)))
    unixfs = _pb(1, 2) + _pb(3, len(data)) + b"".join(_pb(4, len(c)) for c in chunks)
    return links + _pb(1, unixfs)


def _base58(raw: bytes) -> str:
    alphabet = "123456789ABCDEFGHJKLMNPQRSTUVWXYZabcdefghijkmnopqrstuvwxyz"
    number, out = int.from_bytes(raw, "big"), ""
    while number:
        number, digit = divmod(number, 58)
        out = alphabet[digit] + out
    return "1" * (len(raw) - len(raw.lstrip(b"\0"))) + out


def _kubo_cid_by_hand(data: bytes) -> str:
    """What a real node answers to plain `add` (cid-version=0): the base58 multihash of the
    UnixFS dag-pb leaf of a file of one chunk, of the dag-pb root over such leaves otherwise."""
    if len(data) <= CHUNK_SIZE:
        unixfs = _pb(1, 2) + (_pb(2, data) if data else b"") + _pb(3, len(data))
        block = _pb(1, unixfs)
    else:
        block = _file_root_by_hand(data, raw_leaves=False)
    return _base58(b"\x12\x20" + hashlib.sha256(block).digest())


class FakeKubo(BaseHTTPRequestHandler):
    blobs: dict[str, bytes]
    calls: list[tuple[str, dict[str, str], dict[str, str]]]
    mode: str = "honest"  # "tamper": cat returns changed bytes; "wrong-cid": add lies

    def log_message(self, *args) -> None:
        pass

    def do_POST(self) -> None:
        url = urllib.parse.urlparse(self.path)
        query = dict(urllib.parse.parse_qsl(url.query))
        self.calls.append((url.path, query, dict(self.headers)))
        body = self.rfile.read(int(self.headers.get("Content-Length", 0)))
        if url.path == "/api/v0/add":
            boundary = self.headers["Content-Type"].split("boundary=")[1].encode()
            part = body.split(b"--" + boundary)[1]
            data = part.split(b"\r\n\r\n", 1)[1][: -len(b"\r\n")]
            cid = _kubo_cid_by_hand(data)
            self.blobs[cid] = data
            if self.mode == "wrong-cid":
                cid = _kubo_cid_by_hand(data + b"x")
            reply = {"Name": "blob", "Hash": cid, "Size": str(len(data))}
            self._send(200, (json.dumps(reply) + "\n").encode())
        elif url.path == "/api/v0/cat":
            data = self.blobs.get(query["arg"])
            if data is None:
                message = (
                    f"block was not found locally (offline): ipld: could not find {query['arg']}"
                )
                error = {"Message": message, "Code": 0, "Type": "error"}
                self._send(500, json.dumps(error).encode())
            else:
                self._send(200, data + b"!" if self.mode == "tamper" else data)
        else:
            self._send(404, b"404 page not found")

    def _send(self, status: int, body: bytes) -> None:
        self.send_response(status)
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)


@pytest.fixture
def kubo():
    handler = type("Handler", (FakeKubo,), {"blobs": {}, "calls": [], "mode": "honest"})
    server = ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, args=(0.02,), daemon=True)
    thread.start()
    yield handler, f"http://127.0.0.1:{server.server_address[1]}"
    server.shutdown()
    server.server_close()
    thread.join()


def test_kubo_round_trip_uses_plain_ipfs_add_cids(kubo):
    handler, url = kubo
    store = KuboContentStore(url)
    data = b"P5\n2 2\n255\n\x00\x10\x20\x30"
    cid = store.put(data)
    assert str(cid) == _kubo_cid_by_hand(data) and str(cid).startswith("Qm")
    assert store.get(cid) == data
    path, query, _ = handler.calls[0]
    assert path == "/api/v0/add"
    assert query["cid-version"] == "0" and query["raw-leaves"] == "false"
    assert query["hash"] == "sha2-256" and query["chunker"] == f"size-{CHUNK_SIZE}"
    assert handler.calls[1][0] == "/api/v0/cat" and handler.calls[1][1]["arg"] == str(cid)


@pytest.mark.parametrize("chunks", [1.5, 3, 4])
def test_kubo_file_over_one_chunk_gets_the_root_cid_a_real_node_gives(kubo, chunks):
    handler, url = kubo
    store = KuboContentStore(url)
    data = random.Random(chunks).randbytes(int(chunks * CHUNK_SIZE))
    cid = store.put(data)  # the store checks the node's answer against its own computation
    assert str(cid) == _kubo_cid_by_hand(data) and cid.codec.name == "dag-pb"
    assert store.get(cid) == data
    assert store.get(str(cid)) == data


def test_the_fake_nodes_dag_is_the_one_ipfs_cid_computes(tmp_path):
    """The fake's hand-made root is checked against Debian's `ipfs_cid`, which builds the same
    DAG with dag-pb leaves (plain `ipfs add`) and prints its root as CIDv0 and CIDv1."""
    tool = shutil.which("ipfs_cid")
    if tool is None:
        pytest.fail("ipfs_cid is missing: install Debian's package with `apt-get install ipfs-cid`")
    for size in (CHUNK_SIZE + 1, 3 * CHUNK_SIZE, 3 * CHUNK_SIZE + 777):
        data = random.Random(size).randbytes(size)
        (tmp_path / "file.bin").write_bytes(data)
        printed = subprocess.run(
            [tool, str(tmp_path / "file.bin")], capture_output=True, text=True, check=True
        ).stdout
        root = _file_root_by_hand(data, raw_leaves=False)
        assert json.loads(printed)["CIDv1"] == _cidv1_by_hand(0x70, root), size


def test_kubo_read_is_verified_locally(kubo):
    handler, url = kubo
    store = KuboContentStore(url)
    cid = store.put(b"honest bytes")
    handler.mode = "tamper"
    with pytest.raises(ContentIntegrityError, match=f"does not match its CID {cid}"):
        store.get(cid)


def test_kubo_node_giving_another_cid_is_refused(kubo):
    handler, url = kubo
    handler.mode = "wrong-cid"
    with pytest.raises(ContentIntegrityError, match="stored the content as .* but its CID is"):
        KuboContentStore(url).put(b"some map")


def test_kubo_missing_content(kubo):
    _, url = kubo
    with pytest.raises(ContentNotFoundError, match="could not find"):
        KuboContentStore(url).get(raw_cid(b"nobody added this"))


def test_kubo_unreachable_node_is_one_clear_error():
    with socket.socket() as probe:  # a port nobody listens on
        probe.bind(("127.0.0.1", 0))
        url = f"http://127.0.0.1:{probe.getsockname()[1]}"
    with pytest.raises(ContentStoreError, match=f"cannot reach IPFS node at {url}"):
        KuboContentStore(url, timeout_s=2).get(raw_cid(b"x"))


def test_kubo_token_from_environment_is_sent_and_never_shown(kubo, monkeypatch):
    handler, url = kubo
    monkeypatch.setenv("TEST_IPFS_TOKEN", "s3cret")
    store = content_store_from_config(
        {"store": "kubo", "api_url": url, "token_env": "TEST_IPFS_TOKEN"}
    )
    store.put(b"pinned map")
    assert handler.calls[0][2]["Authorization"] == "Bearer s3cret"
    assert "s3cret" not in repr(store)


# --- configuration -----------------------------------------------------------------------


def test_config_chooses_the_store(tmp_path):
    url = "http://127.0.0.1:5001"
    local = content_store_from_config(None, base_dir=tmp_path)
    assert isinstance(local, LocalContentStore)
    assert local.directory == tmp_path / "out" / "content"
    chosen = content_store_from_config({"store": "local", "dir": "maps"}, base_dir=tmp_path)
    assert chosen.directory == tmp_path / "maps"
    remote = content_store_from_config({"store": "kubo", "api_url": url, "timeout_s": 5})
    assert isinstance(remote, KuboContentStore) and remote.timeout_s == 5


@pytest.mark.parametrize(
    ("config", "message"),
    [
        ({"store": "s3"}, "content store 's3' is unknown: use 'local' or 'kubo'"),
        ({"store": "local", "api_url": "x"}, "unknown key 'api_url' for the local content store"),
        ({"store": "kubo"}, "needs 'api_url'"),
        ({"store": "kubo", "api_url": "localhost:5001"}, "must be http"),
        (
            {"store": "kubo", "api_url": "http://h:1", "timeout_s": "5"},
            "'timeout_s' must be a number",
        ),
        ({"store": "kubo", "api_url": "http://h:1", "timeout_s": 0}, "timeout must be > 0"),
        ({"store": "kubo", "api_url": "http://h:1", "token_env": "NO_SUCH_VAR_X"}, "is not set"),
    ],
)
def test_bad_config_is_one_clear_error(config, message):
    with pytest.raises(ValueError, match=message):
        content_store_from_config(config)

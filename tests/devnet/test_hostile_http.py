"""Hostile and careless HTTP against the devnet's three APIs: every malformed request gets a 4xx
JSON answer with algod's ``{"message": ...}``, bodies have a limit, silent connections are
dropped, a client that hangs up is no error, and the server keeps serving throughout."""

from __future__ import annotations

import base64
import json
import shutil
import socket
import time
from collections.abc import Iterator

import msgpack
import pytest
from algosdk import encoding, transaction
from http_probes import assert_silent_connections_closed

from deploy import network
from devnet import Devnet, DevnetConfig, genesis
from devnet.codec import address
from fleet.chain import scratch_dir

pytestmark = pytest.mark.devnet

TOKEN = "a" * 64
IDLE_S = 2.0


@pytest.fixture(scope="module")
def net() -> Iterator[Devnet]:
    data_dir = scratch_dir("devnet-hostile-")
    config = DevnetConfig(
        data_dir=data_dir, algod_port=0, kmd_port=0, indexer_port=0, http_timeout_s=IDLE_S
    )
    try:
        with Devnet(config) as devnet:
            yield devnet
    finally:
        shutil.rmtree(data_dir, ignore_errors=True)


def raw_request(port: int, data: bytes, timeout: float = 10) -> bytes:
    """Send raw bytes, return everything the server sends back until it closes or goes
    quiet."""
    with socket.create_connection(("127.0.0.1", port), timeout=timeout) as sock:
        sock.sendall(data)
        chunks = []
        try:
            while chunk := sock.recv(65536):
                chunks.append(chunk)
                if _complete(b"".join(chunks)):
                    break
        except TimeoutError:
            pass
    return b"".join(chunks)


def _complete(data: bytes) -> bool:
    head, sep, body = data.partition(b"\r\n\r\n")
    if not sep:
        return False
    for line in head.split(b"\r\n"):
        if line.lower().startswith(b"content-length:"):
            return len(body) >= int(line.split(b":")[1])
    return False


def parse(response: bytes) -> tuple[int, dict]:
    head, _, body = response.partition(b"\r\n\r\n")
    assert head.startswith(b"HTTP/1."), response[:200]
    status = int(head.split()[1])
    assert b"content-type: application/json" in head.lower(), head
    return status, json.loads(body)


def request(port: int, method: str, path: str, body: bytes = b"", headers: str = "") -> bytes:
    head = f"{method} {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Algo-API-Token: {TOKEN}\r\n"
    head += f"X-KMD-API-Token: {TOKEN}\r\n{headers}"
    if body and "Content-Length" not in headers:
        head += f"Content-Length: {len(body)}\r\n"
    return raw_request(port, head.encode() + b"\r\n" + body)


def assert_4xx(response: bytes) -> dict:
    status, data = parse(response)
    assert 400 <= status < 500, (status, data)
    assert isinstance(data.get("message"), str) and data["message"], data
    return data


def still_serving(net: Devnet) -> None:
    algod = network.algorand_client(net.env()).client.algod
    assert algod.status()["last-round"] >= 1


@pytest.mark.parametrize("length", ["abc", "-5", str(10**15), "1e3", "٣"])
def test_a_malformed_content_length_gets_an_answer(net: Devnet, length: str) -> None:
    response = request(
        net.ports["algod"], "POST", "/v2/transactions", b"x", f"Content-Length: {length}\r\n"
    )
    data = assert_4xx(response)
    assert "Content-Length" in data["message"] or "limit" in data["message"]
    still_serving(net)


def test_a_body_over_the_limit_is_413(net: Devnet) -> None:
    port = net.ports["algod"]
    big = 10 * 1024 * 1024 + 1
    head = f"POST /v2/transactions HTTP/1.1\r\nHost: x\r\nContent-Length: {big}\r\n\r\n"
    status, data = parse(raw_request(port, head.encode()))  # no body sent: no wait for it
    assert status == 413 and "limit" in data["message"]
    still_serving(net)


def test_chunked_bodies_are_refused_not_misread(net: Devnet) -> None:
    body = b"5\r\nhello\r\n0\r\n\r\n"
    response = request(
        net.ports["algod"], "POST", "/v2/transactions", body, "Transfer-Encoding: chunked\r\n"
    )
    status, data = parse(response)
    assert status == 411
    still_serving(net)


@pytest.mark.parametrize(
    "path",
    [
        "/v2/blocks/18446744073709551616",
        "/v2/blocks/99999999999999999999999",
        "/v2/blocks/-1",
        "/v2/applications/18446744073709551616",
        "/v2/accounts/NOTANADDRESS",
    ],
)
def test_out_of_range_numbers_in_paths_are_400(net: Devnet, path: str) -> None:
    data = assert_4xx(request(net.ports["algod"], "GET", path))
    assert "internal error" not in data["message"]


def test_a_round_past_the_last_but_within_uint64_is_404(net: Devnet) -> None:
    status, data = parse(request(net.ports["algod"], "GET", f"/v2/blocks/{2**64 - 1}"))
    assert status == 404


@pytest.mark.parametrize(
    "query, status, found",
    [
        (f"min-round={2**70}", 400, None),
        (f"max-round={2**64 - 1}", 200, True),
        (f"application-id={2**63}", 200, False),
        (f"min-round={2**63}", 200, False),
        ("next=99999999999999999999:1", 200, False),
        ("limit=abc", 400, None),
    ],
)
def test_indexer_bounds(net: Devnet, query: str, status: int, found: bool | None) -> None:
    got, data = parse(request(net.ports["indexer"], "GET", f"/v2/transactions?{query}"))
    assert got == status, data
    if found is None:
        assert data["message"]
    else:
        assert bool(data["transactions"]) is found


def signed_payment_dict(net: Devnet, **changes) -> dict:
    """A correctly signed payment, decoded, with some fields changed."""
    algorand = network.algorand_client(net.env())
    dispenser = network.dispenser(algorand, net.env())
    sp = algorand.client.algod.suggested_params()
    txn = transaction.PaymentTxn(dispenser.address, sp, dispenser.address, 0)
    signed = dispenser.signer.sign_transactions([txn], [0])[0]
    obj = msgpack.unpackb(base64.b64decode(encoding.msgpack_encode(signed)), raw=False)
    obj["txn"].update(changes)
    return obj


@pytest.mark.parametrize(
    "changes",
    [{"fv": "1"}, {"lv": [1]}, {"fee": -5}, {"snd": "me"}, {"gh": 5}, {"type": 1}],
)
def test_a_transaction_with_wrongly_typed_fields_is_400(net: Devnet, changes: dict) -> None:
    body = msgpack.packb(signed_payment_dict(net, **changes), use_bin_type=True)
    data = assert_4xx(request(net.ports["algod"], "POST", "/v2/transactions", body))
    assert "internal error" not in data["message"]
    field = next(iter(changes))
    assert field in data["message"] or "msgpack" in data["message"]


@pytest.mark.parametrize(
    "sim",
    [
        {"txn-groups": [1, 2]},
        {"txn-groups": [{"txns": 5}]},
        {"txn-groups": [{"txns": [{"txn": {"fv": "x"}}]}], "allow-empty-signatures": True},
        {"txn-groups": [], "extra-opcode-budget": b"\x00"},
        {"txn-groups": [], "exec-trace-config": [1]},
    ],
)
def test_malformed_simulate_requests_are_4xx(net: Devnet, sim: dict) -> None:
    body = msgpack.packb(sim, use_bin_type=True)
    response = request(
        net.ports["algod"],
        "POST",
        "/v2/transactions/simulate",
        body,
        "Content-Type: application/msgpack\r\n",
    )
    status, data = parse(response)
    if status == 200:  # a well-formed request about a bad transaction: algod's failure shape
        (group,) = data["txn-groups"]
        assert "field fv" in group["failure-message"]
    else:
        assert 400 <= status < 500 and data["message"], (status, data)


@pytest.mark.parametrize(
    "path, body",
    [
        ("/v1/wallet", {"wallet_name": {"a": 1}}),
        ("/v1/wallet", {"wallet_name": ["x"]}),
        ("/v1/wallet/init", {"wallet_id": 7}),
        ("/v1/key/list", {"wallet_handle_token": {"x": 1}}),
        ("/v1/transaction/sign", {"wallet_handle_token": "HANDLE", "transaction": "x"}),
        ("/v1/transaction/sign", {"wallet_handle_token": "HANDLE", "public_key": "%%%"}),
    ],
)
def test_kmd_refuses_wrongly_typed_fields_with_400(net: Devnet, path: str, body: dict) -> None:
    port = net.ports["kmd"]
    wallets = parse(request(port, "GET", "/v1/wallets"))[1]["wallets"]
    wallet_id = wallets[0]["id"]
    handle = parse(
        request(port, "POST", "/v1/wallet/init", json.dumps({"wallet_id": wallet_id}).encode())
    )[1]["wallet_handle_token"]
    if body.get("wallet_handle_token") == "HANDLE":
        body = dict(body, wallet_handle_token=handle)
        if "transaction" not in body:
            algorand = network.algorand_client(net.env())
            sp = algorand.client.algod.suggested_params()
            dispenser = genesis.dispenser_key().address
            txn = transaction.PaymentTxn(dispenser, sp, dispenser, 0)
            body["transaction"] = encoding.msgpack_encode(txn)
    data = assert_4xx(request(port, "POST", path, json.dumps(body).encode()))
    assert "internal error" not in data["message"]


@pytest.mark.parametrize(
    "raw, status",
    [
        (b"GARBAGE\r\n\r\n", 400),
        (b"GET /v2/status HTTP/9.9\r\n\r\n", 505),
        (b"GET /" + b"a" * 70_000 + b" HTTP/1.1\r\n\r\n", 414),
        (b"BREW /v2/status HTTP/1.1\r\nHost: x\r\n\r\n", 405),
        (b"PUT /v2/status HTTP/1.1\r\nHost: x\r\nX-Algo-API-Token: " + TOKEN.encode()
         + b"\r\n\r\n", 405),
        (b"GET /v2/status HTTP/1.1\r\n" + b"X-A: b\r\n" * 200 + b"\r\n", 431),
    ],
)  # fmt: skip
def test_protocol_errors_are_answered_in_json(net: Devnet, raw: bytes, status: int) -> None:
    got, data = parse(raw_request(net.ports["algod"], raw))
    assert (got, bool(data.get("message"))) == (status, True), data
    still_serving(net)


def test_silent_connections_are_closed_after_the_timeout(net: Devnet) -> None:
    port = net.ports["algod"]
    assert_silent_connections_closed(port, count=40, path="/v2/status", within_s=IDLE_S + 10)
    still_serving(net)


def test_a_client_that_hangs_up_is_not_an_error(net: Devnet, capfd, caplog) -> None:
    """A client gives up on a long answer (a long-poll here) and resets the connection; the
    server's write fails. Nothing may be logged as an error, and no traceback printed."""
    algorand = network.algorand_client(net.env())
    last = algorand.client.algod.status()["last-round"]
    for _ in range(5):
        sock = socket.create_connection(("127.0.0.1", net.ports["algod"]))
        path = f"/v2/status/wait-for-block-after/{last + 1000}"
        sock.sendall(
            f"GET {path} HTTP/1.1\r\nHost: x\r\nX-Algo-API-Token: {TOKEN}\r\n\r\n".encode()
        )
        time.sleep(0.1)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, b"\x01\x00\x00\x00\x00\x00\x00\x00")
        sock.close()  # RST
    network.advance_rounds(algorand, 1)  # the long-polls answer now, into closed sockets
    for _ in range(5):  # and big answers read only in part
        sock = socket.create_connection(("127.0.0.1", net.ports["algod"]))
        sock.sendall(
            f"GET /v2/blocks/2 HTTP/1.1\r\nHost: x\r\nX-Algo-API-Token: {TOKEN}\r\n\r\n".encode()
        )
        sock.recv(10)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, b"\x01\x00\x00\x00\x00\x00\x00\x00")
        sock.close()
    time.sleep(1.5)
    out, err = capfd.readouterr()
    assert "Traceback" not in out + err
    assert "BrokenPipe" not in out + err and "ConnectionReset" not in out + err
    assert not [r for r in caplog.records if r.levelno >= 40], caplog.records
    still_serving(net)


def test_round_0_and_1_are_served_like_any_round(net: Devnet) -> None:
    algod = network.algorand_client(net.env()).client.algod
    assert algod.block_info(1)["block"]["rnd"] == 1
    assert algod.block_info(0)["block"]["gen"] == genesis.GENESIS_ID


def test_the_rewards_pool_reads_what_genesis_gave_it(net: Devnet) -> None:
    """Sums over the genesis accounts come out whole: the rewards pool is not 0 until some
    transaction names it."""
    algorand = network.algorand_client(net.env())
    algod = algorand.client.algod
    pool = algod.account_info(address(genesis.REWARDS_POOL))
    assert pool["amount"] == genesis.REWARDS_POOL_BALANCE
    doc = algod.algod_request("GET", "/genesis")
    alloc = {a["addr"]: a["state"].get("algo", 0) for a in doc["alloc"]}
    now = {a: algod.account_info(a)["amount"] for a in alloc}
    assert sum(now.values()) == sum(alloc.values())

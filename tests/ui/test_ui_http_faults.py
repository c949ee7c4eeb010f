"""The dashboard under hostile and careless HTTP (issue 15): the same rules as the devnet's APIs,
in the dashboard's own error shape `{"error": ...}`: malformed requests get a 4xx JSON answer,
bodies have a limit, silent connections are closed, hang-ups are no error."""

from __future__ import annotations

import json
import socket
import threading
import time

import pytest
from http_probes import assert_silent_connections_closed

from ui.server import make_server

pytestmark = [pytest.mark.devnet, pytest.mark.slow]


def exchange(port: int, data: bytes, timeout: float = 10) -> tuple[int, dict]:
    with socket.create_connection(("127.0.0.1", port), timeout=timeout) as sock:
        sock.sendall(data)
        received = b""
        try:
            while chunk := sock.recv(65536):
                received += chunk
                head, sep, body = received.partition(b"\r\n\r\n")
                lengths = [
                    int(line.split(b":")[1])
                    for line in head.split(b"\r\n")
                    if line.lower().startswith(b"content-length:")
                ]
                if sep and lengths and len(body) >= lengths[0]:
                    break
        except TimeoutError:
            pass
    head, _, body = received.partition(b"\r\n\r\n")
    assert head.startswith(b"HTTP/1.1 "), received[:200]
    assert b"application/json" in head.lower()
    return int(head.split()[1]), json.loads(body)


def post(port: int, length: str, body: bytes = b"{}") -> bytes:
    return (
        f"POST /api/quote HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n"
        f"Content-Type: application/json\r\nContent-Length: {length}\r\n\r\n"
    ).encode() + body


@pytest.mark.parametrize("length", ["abc", "-5", str(10**15), "1e3"])
def test_a_malformed_content_length_gets_a_json_answer(live, length: str) -> None:
    status, data = exchange(live.server.port, post(live.server.port, length))
    assert 400 <= status < 500 and data["error"], (status, data)
    assert live.call("GET", "/api/network")[0] == 200


def test_an_overlong_query_value_is_400_not_500(live) -> None:
    status, data = live.call("GET", "/api/state?centre=" + "9" * 5000)
    assert status == 400 and "too long" in data["error"]
    status, _ = live.call("GET", "/api/area?centre=" + "1" * 300 + "&rings=1")
    assert status == 400


@pytest.mark.parametrize(
    "raw, status",
    [
        (b"GARBAGE\r\n\r\n", 400),
        (b"GET /api/network HTTP/1.1\r\n" + b"X-A: b\r\n" * 200 + b"\r\n", 431),
        (b"BREW /api/network HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n", 405),
    ],
)
def test_protocol_errors_are_answered_in_json(live, raw: bytes, status: int) -> None:
    got, data = exchange(live.server.port, raw)
    assert got == status and data["error"], data


@pytest.fixture
def quick_server(live):
    """The same dashboard behind a second server with a 2 s idle timeout."""
    server = make_server(live.dashboard, "127.0.0.1", 0, idle_timeout_s=2.0)
    thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.1})
    thread.start()
    try:
        yield server
    finally:
        server.shutdown()
        thread.join(timeout=10)
        server.server_close()


def test_silent_and_half_open_connections_are_closed(quick_server) -> None:
    assert_silent_connections_closed(quick_server.port, count=30, path="/api/network", within_s=12)


def test_a_client_that_hangs_up_is_not_an_error(quick_server, capfd, caplog) -> None:
    for _ in range(10):
        sock = socket.create_connection(("127.0.0.1", quick_server.port))
        request = b"GET /static/app.js HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n"
        sock.sendall(request * 50)  # pipelined: answers keep coming after the reset
        sock.recv(5)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, b"\x01\x00\x00\x00\x00\x00\x00\x00")
        sock.close()  # RST with most of the answer unread
    time.sleep(1.0)
    out, err = capfd.readouterr()
    assert "Traceback" not in out + err
    assert "BrokenPipe" not in out + err and "ConnectionReset" not in out + err
    assert not [r for r in caplog.records if r.levelno >= 40 and r.name.startswith(("ui", "http"))]

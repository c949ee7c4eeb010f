"""Probes of an HTTP server's connection hygiene, shared by the devnet's and the dashboard's
fault tests: both must close connections that stay silent or never finish their headers."""

from __future__ import annotations

import socket
import time


def assert_silent_connections_closed(port: int, *, count: int, path: str, within_s: float) -> None:
    """Open `count` silent connections and one that stops mid-headers; the server must close
    every one of them within `within_s` seconds."""
    socks = [socket.create_connection(("127.0.0.1", port)) for _ in range(count)]
    half = socket.create_connection(("127.0.0.1", port))
    half.sendall(f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\n".encode())  # never finished
    socks.append(half)
    try:
        deadline = time.time() + within_s
        for sock in socks:
            sock.settimeout(max(0.1, deadline - time.time()))
            assert sock.recv(1024) == b"", f"the server on port {port} kept a connection open"
    finally:
        for sock in socks:
            sock.close()

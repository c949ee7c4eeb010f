"""HTTP hygiene for the standard library's server, shared by the devnet's APIs and the dashboard.

``http.server`` assumes polite clients. Facing a hostile or careless one it drops the connection
without a word on a malformed ``Content-Length``, allocates whatever length it is told, keeps a
thread for every connection that never sends a byte, answers protocol errors with HTML, and
prints a traceback for every client that hangs up before its answer is written. Here:

- every malformed request gets a 4xx JSON answer (``error_body`` gives its shape);
- a body has a size limit (413) and a well-formed ``Content-Length`` (400, 411 for chunked);
- idle and half-open connections are closed after ``timeout`` seconds;
- a client that hangs up is not an error (logged at debug level only).
"""

from __future__ import annotations

import contextlib
import json
import logging
import sys
from collections.abc import Callable
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

log = logging.getLogger("http")

IDLE_TIMEOUT_S = 20.0
HANGUPS = (ConnectionError, TimeoutError)  # BrokenPipe, ConnectionReset, ... and timeouts


class BodyError(Exception):
    """A request whose body cannot be read as sent; answered with ``status`` and closed."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message


class ClientGone(Exception):
    """The client closed the connection before sending the body it announced."""


class GuardedServer(ThreadingHTTPServer):
    """A threading HTTP server whose threads never outlive a silent client, and that does not
    log a client's hang-up as an error."""

    daemon_threads = True
    block_on_close = False
    request_queue_size = 128  # the base's 5 makes a burst of clients wait seconds to connect

    def handle_error(self, request: Any, client_address: Any) -> None:
        exc = sys.exception()
        if isinstance(exc, HANGUPS):
            log.debug("client %s went away: %s", client_address, exc)
            return
        log.error("unexpected error serving %s", client_address, exc_info=exc)


class GuardedHandler(BaseHTTPRequestHandler):
    """Request handler base: JSON protocol errors, a read timeout, quiet hang-ups."""

    protocol_version = "HTTP/1.1"
    default_request_version = "HTTP/1.1"  # a garbled request line still gets a status line
    timeout = IDLE_TIMEOUT_S  # every read and write on the socket (StreamRequestHandler.setup)
    max_body = 10 * 1024 * 1024

    def error_body(self, status: int, message: str) -> dict[str, Any]:
        """The JSON object of an error answer (the devnet: algod's ``{"message": ...}``)."""
        return {"message": message}

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 (the base's name)
        log.debug("%s %s", self.address_string(), format % args)

    def send_error(self, code: int, message: str | None = None, explain: str | None = None) -> None:
        """The base class's answer to a malformed request line or headers, as JSON. An unknown
        method is the client's mistake (405), not a missing feature of the server (501)."""
        if code == HTTPStatus.NOT_IMPLEMENTED:
            code, message = HTTPStatus.METHOD_NOT_ALLOWED, f"method {self.command!r} not allowed"
        text = message or HTTPStatus(code).phrase
        self.close_connection = True
        body = json.dumps(self.error_body(code, text)).encode()
        try:
            self.send_response(code)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Connection", "close")
            self.end_headers()
            if self.command != "HEAD":
                self.wfile.write(body)
        except HANGUPS:
            pass

    def read_body(self) -> bytes:
        """The request's body, by a ``Content-Length`` that must be a plain number within
        ``max_body``. Raises BodyError (the answer to send, then close) or ClientGone."""
        if self.headers.get("Transfer-Encoding"):
            raise BodyError(411, "send the body with a Content-Length (no chunked encoding)")
        raw = self.headers.get("Content-Length")
        if raw is None:
            return b""
        raw = raw.strip()
        if not (raw.isascii() and raw.isdigit()):
            raise BodyError(400, f"Content-Length must be a number of bytes, not {raw[:40]!r}")
        if len(raw) > 12 or int(raw) > self.max_body:
            raise BodyError(413, f"request body over the limit of {self.max_body} bytes")
        length = int(raw)
        body = self.rfile.read(length) if length else b""
        if len(body) < length:
            raise ClientGone
        return body

    def refuse_body(self, exc: BodyError, send: Callable[[int, dict[str, Any]], None]) -> None:
        """Answer a body error, then close the connection: the unread body would otherwise be
        taken for the next request. A short lingering read lets a client that is still
        sending see the answer instead of a reset."""
        self.close_connection = True
        send(exc.status, self.error_body(exc.status, exc.message))
        try:
            self.wfile.flush()
            self.connection.settimeout(0.5)
            left = 1024 * 1024
            while left > 0 and (chunk := self.connection.recv(min(left, 65536))):
                left -= len(chunk)
        except (OSError, ValueError):
            pass

    def handle(self) -> None:
        try:
            super().handle()
        except HANGUPS as exc:  # the client went away mid-answer: nothing to tell anyone
            log.debug("client %s went away: %s", self.client_address, exc)
            self.close_connection = True

    def finish(self) -> None:
        with contextlib.suppress(HANGUPS):
            super().finish()

"""A small JSON-over-HTTP router on the standard library's ThreadingHTTPServer.

Errors are JSON ``{"message": ...}`` bodies, the form algod, KMD and indexer use and that
py-algorand-sdk turns into the text of its exceptions. Malformed requests are the client's
mistake and get a 4xx; a 500 means a bug in the devnet (logged with its traceback). The server's
hygiene (body limit, timeouts, quiet hang-ups) is httpguard's.
"""

from __future__ import annotations

import json
import logging
import re
import threading
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any
from urllib.parse import parse_qs, urlsplit

from .faults import ServiceError
from .httpguard import IDLE_TIMEOUT_S, BodyError, ClientGone, GuardedHandler, GuardedServer

log = logging.getLogger("devnet")

UINT64_MAX = 2**64 - 1
MAX_BODY = 10 * 1024 * 1024  # algod's own limit on a request body


class ApiError(Exception):
    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message


@dataclass
class Request:
    method: str
    path: str
    params: dict[str, str]
    query: dict[str, str]
    body: bytes
    headers: Any

    def json(self) -> dict[str, Any]:
        """KMD's clients send JSON with a form content type: parse it as JSON whatever it says."""
        if not self.body:
            return {}
        try:
            value = json.loads(self.body)
        except ValueError:
            raise ApiError(400, "request body is not valid JSON") from None
        if not isinstance(value, dict):
            raise ApiError(400, "request body must be a JSON object")
        return value

    def int_param(self, name: str) -> int:
        return uint64(name, self.params[name])

    def int_query(self, name: str, default: int | None = None) -> int | None:
        raw = self.query.get(name)
        if raw is None or raw == "":
            return default
        return uint64(name, raw)


def uint64(name: str, raw: str) -> int:
    """A path or query number as algod parses it: an unsigned 64-bit integer, else a 400."""
    shown = raw if len(raw) <= 40 else raw[:40] + "..."
    if not (raw.isascii() and raw.isdigit()) or len(raw) > 20 or int(raw) > UINT64_MAX:
        raise ApiError(400, f"invalid {name}: {shown!r} is not an unsigned 64-bit integer")
    return int(raw)


def text_field(body: dict[str, Any], name: str, default: str = "") -> str:
    """A string field of a JSON request body, else a 400 naming it."""
    value = body.get(name, default)
    if value is None:
        return default
    if not isinstance(value, str):
        raise ApiError(400, f"{name} must be a string, not {type(value).__name__}")
    return value


@dataclass
class Response:
    body: Any = None  # a JSON-able object, or bytes sent as they are
    status: int = 200
    content_type: str = "application/json"


Handler = Callable[[Request], Any]


class Router:
    """Routes by method and path pattern, and counts the requests each route answered (what a
    load benchmark reads to give requests per agent per round)."""

    def __init__(self) -> None:
        self._routes: list[tuple[str, re.Pattern[str], Handler, str]] = []
        self._counts: Counter[str] = Counter()
        self._count_lock = threading.Lock()

    def add(self, method: str, pattern: str, handler: Handler) -> None:
        regex = re.sub(r"\{(\w+)\}", r"(?P<\1>[^/]+)", pattern)
        self._routes.append((method, re.compile(f"^{regex}/?$"), handler, f"{method} {pattern}"))

    def counts(self) -> dict[str, int]:
        """Requests answered so far, by route (``"GET /v2/status"``)."""
        with self._count_lock:
            return dict(self._counts)

    def find(self, method: str, path: str) -> tuple[Handler, dict[str, str]]:
        path_matched = False
        for route_method, regex, handler, name in self._routes:
            match = regex.match(path)
            if match:
                path_matched = True
                if route_method == method:
                    with self._count_lock:
                        self._counts[name] += 1
                    return handler, match.groupdict()
        if path_matched:
            raise ApiError(405, f"method {method} not allowed on {path}")
        raise ApiError(404, f"no such endpoint on the embedded devnet: {method} {path}")


def make_server(
    host: str,
    port: int,
    router: Router,
    token: str,
    token_headers: tuple[str, ...],
    name: str,
    idle_timeout_s: float = IDLE_TIMEOUT_S,
) -> GuardedServer:
    class _Handler(GuardedHandler):
        server_version = f"algojig-devnet-{name}"
        timeout = idle_timeout_s
        max_body = MAX_BODY

        def log_message(self, format: str, *args: Any) -> None:  # noqa: A002
            log.debug("%s %s", name, format % args)

        def do_GET(self) -> None:
            self._dispatch("GET")

        def do_POST(self) -> None:
            self._dispatch("POST")

        def do_DELETE(self) -> None:
            self._dispatch("DELETE")

        def do_PUT(self) -> None:
            self._dispatch("PUT")

        def do_PATCH(self) -> None:
            self._dispatch("PATCH")

        def do_HEAD(self) -> None:
            self._dispatch("HEAD")

        def do_OPTIONS(self) -> None:
            self._dispatch("OPTIONS")

        def _dispatch(self, method: str) -> None:
            try:
                body = self.read_body()
            except ClientGone:
                self.close_connection = True
                return
            except BodyError as exc:
                return self.refuse_body(
                    exc, lambda status, data: self._send(Response(data, status))
                )
            url = urlsplit(self.path)
            try:
                query = {k: v[-1] for k, v in parse_qs(url.query, keep_blank_values=True).items()}
                self._check_token()
                handler, params = router.find("GET" if method == "HEAD" else method, url.path)
                result = handler(Request(method, url.path, params, query, body, self.headers))
                response = result if isinstance(result, Response) else Response(result)
            except ApiError as exc:
                response = Response({"message": exc.message}, exc.status)
            except ServiceError as exc:  # full disk, damaged ledger, stuck evaluator
                response = Response({"message": str(exc)}, exc.status)
            except Exception as exc:  # a bug: say so, keep serving
                log.exception("%s %s %s failed", name, method, url.path)
                response = Response({"message": f"devnet internal error: {exc}"}, 500)
            self._send(response)

        def _check_token(self) -> None:
            if not token:
                return
            sent = [self.headers.get(h) for h in token_headers]
            if token not in sent:
                raise ApiError(401, "Invalid API Token")

        def _send(self, response: Response) -> None:
            if isinstance(response.body, bytes):
                data = response.body
            else:
                data = json.dumps(response.body, default=_jsonable).encode()
            self.send_response(response.status)
            self.send_header("Content-Type", response.content_type)
            self.send_header("Content-Length", str(len(data)))
            if self.close_connection:
                self.send_header("Connection", "close")
            self.end_headers()
            if self.command != "HEAD":
                self.wfile.write(data)

    return GuardedServer((host, port), _Handler)


def _jsonable(value: Any) -> Any:
    """Whatever a hostile request managed to get echoed back (say, msgpack extension types in
    a simulate request) is shown as text rather than failing the answer."""
    if isinstance(value, bytes):
        import base64

        return base64.b64encode(value).decode()
    return repr(value)


def serve_in_thread(server: GuardedServer) -> threading.Thread:
    thread = threading.Thread(
        target=server.serve_forever, kwargs={"poll_interval": 0.2}, daemon=True
    )
    thread.start()
    return thread

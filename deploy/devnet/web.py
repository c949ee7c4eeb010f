"""A small JSON-over-HTTP router on the standard library's ThreadingHTTPServer.

Errors are JSON ``{"message": ...}`` bodies, the form algod, KMD and indexer use and that
py-algorand-sdk turns into the text of its exceptions.
"""

from __future__ import annotations

import json
import logging
import re
import threading
from collections.abc import Callable
from dataclasses import dataclass
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any
from urllib.parse import parse_qs, urlsplit

log = logging.getLogger("deploy.devnet")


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
        try:
            return int(self.params[name])
        except ValueError:
            raise ApiError(
                400, f"invalid {name}: {self.params[name]!r} is not an integer"
            ) from None

    def int_query(self, name: str, default: int | None = None) -> int | None:
        raw = self.query.get(name)
        if raw is None or raw == "":
            return default
        try:
            return int(raw)
        except ValueError:
            raise ApiError(400, f"invalid {name}: {raw!r} is not an integer") from None


@dataclass
class Response:
    body: Any = None  # a JSON-able object, or bytes sent as they are
    status: int = 200
    content_type: str = "application/json"


Handler = Callable[[Request], Any]


class Router:
    def __init__(self) -> None:
        self._routes: list[tuple[str, re.Pattern[str], Handler]] = []

    def add(self, method: str, pattern: str, handler: Handler) -> None:
        regex = re.sub(r"\{(\w+)\}", r"(?P<\1>[^/]+)", pattern)
        self._routes.append((method, re.compile(f"^{regex}/?$"), handler))

    def find(self, method: str, path: str) -> tuple[Handler, dict[str, str]]:
        path_matched = False
        for route_method, regex, handler in self._routes:
            match = regex.match(path)
            if match:
                path_matched = True
                if route_method == method:
                    return handler, match.groupdict()
        if path_matched:
            raise ApiError(405, f"method {method} not allowed on {path}")
        raise ApiError(404, f"no such endpoint on the embedded devnet: {method} {path}")


def make_server(
    host: str, port: int, router: Router, token: str, token_headers: tuple[str, ...], name: str
) -> ThreadingHTTPServer:
    class _Handler(BaseHTTPRequestHandler):
        protocol_version = "HTTP/1.1"
        server_version = f"algojig-devnet-{name}"

        def log_message(self, format: str, *args: Any) -> None:  # noqa: A002
            log.debug("%s %s", name, format % args)

        def do_GET(self) -> None:
            self._dispatch("GET")

        def do_POST(self) -> None:
            self._dispatch("POST")

        def do_DELETE(self) -> None:
            self._dispatch("DELETE")

        def _dispatch(self, method: str) -> None:
            length = int(self.headers.get("Content-Length") or 0)
            body = self.rfile.read(length) if length else b""
            url = urlsplit(self.path)
            query = {k: v[-1] for k, v in parse_qs(url.query, keep_blank_values=True).items()}
            try:
                self._check_token()
                handler, params = router.find(method, url.path)
                result = handler(Request(method, url.path, params, query, body, self.headers))
                response = result if isinstance(result, Response) else Response(result)
            except ApiError as exc:
                response = Response({"message": exc.message}, exc.status)
            except Exception as exc:  # a bug or a crashed binary: say so, keep serving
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
                data = json.dumps(response.body).encode()
            self.send_response(response.status)
            self.send_header("Content-Type", response.content_type)
            self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            self.wfile.write(data)

    server = ThreadingHTTPServer((host, port), _Handler)
    server.daemon_threads = True
    return server


def serve_in_thread(server: ThreadingHTTPServer) -> threading.Thread:
    thread = threading.Thread(
        target=server.serve_forever, kwargs={"poll_interval": 0.2}, daemon=True
    )
    thread.start()
    return thread

"""The web server: the static front end and the JSON API, on Python's ThreadingHTTPServer.

Local by design: it binds 127.0.0.1 by default and, because it signs with the orderer's key,
it accepts only requests that a page it served itself could make: the Host header must name this
server (no DNS rebinding), a POST must carry JSON (`application/json` forces a browser to ask
before sending it cross-site, and this server never says yes) and must not come from another
origin. Errors are JSON objects with one line: `{"error": "..."}`, malformed requests included.
The connection hygiene (body limit, timeouts, quiet hang-ups) is the devnet's httpguard, shared.
"""

from __future__ import annotations

import json
import logging
import re
import socket
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlsplit

from agents.errors import UserError
from devnet.httpguard import (
    IDLE_TIMEOUT_S,
    BodyError,
    ClientGone,
    GuardedHandler,
    GuardedServer,
)
from ui.api import ROUTES, ApiError, Binary
from ui.dashboard import ActionError, Dashboard

log = logging.getLogger("ui.http")

STATIC_DIR = Path(__file__).resolve().parent / "static"
STATIC_TYPES = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".svg": "image/svg+xml",
    ".png": "image/png",
}
MAX_BODY = 64 * 1024
MAX_QUERY_VALUE = 256  # the API's query values are cell ids, "LAT,LON" and ring counts
SECURITY_HEADERS = {
    "Content-Security-Policy": "default-src 'self'; img-src 'self' data:; "
    "style-src 'self'; script-src 'self'; connect-src 'self'; frame-ancestors 'none'; "
    "base-uri 'none'; form-action 'self'",
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
    "X-Frame-Options": "DENY",
}
LOOPBACK = {"127.0.0.1", "localhost", "::1"}


def _compile(pattern: str) -> re.Pattern[str]:
    return re.compile("^" + re.sub(r"\{(\w+)\}", r"(?P<\1>[^/]+)", pattern) + "$")


COMPILED = [(method, _compile(path), handler) for method, path, handler in ROUTES]


class DashboardServer(GuardedServer):
    allow_reuse_address = True

    def __init__(
        self,
        address: tuple[str, int],
        dashboard: Dashboard,
        idle_timeout_s: float = IDLE_TIMEOUT_S,
    ) -> None:
        self.dashboard = dashboard
        family = socket.AF_INET6 if ":" in address[0] else socket.AF_INET
        self.address_family = family
        handler = type("TimedHandler", (Handler,), {"timeout": idle_timeout_s})
        super().__init__(address, handler)

    @property
    def port(self) -> int:
        return int(self.server_address[1])

    @property
    def url(self) -> str:
        host = self.server_address[0]
        host = f"[{host}]" if ":" in host else host
        return f"http://{host}:{self.port}/"

    def allowed_host(self, header: str | None) -> bool:
        """Loopback servers answer only to loopback names (a rebinding page's Host is another
        name); a server bound elsewhere was asked for by its operator and takes any name."""
        if self.server_address[0] not in LOOPBACK | {"::1", "0:0:0:0:0:0:0:1"}:
            return True
        if not header:
            return False
        host = urlsplit(f"//{header}").hostname or ""
        return host in LOOPBACK


class Handler(GuardedHandler):
    server: DashboardServer
    server_version = "market-ui"
    sys_version = ""
    max_body = MAX_BODY

    # ---- plumbing

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 (the base's name)
        log.debug("%s %s", self.address_string(), format % args)

    def error_body(self, status: int, message: str) -> dict[str, Any]:
        return {"error": message}

    def _send(self, status: int, body: bytes, content_type: str, cache: bool = False) -> None:
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-cache" if cache else "no-store")
        for k, v in SECURITY_HEADERS.items():
            self.send_header(k, v)
        if status == 405:
            self.send_header("Allow", ", ".join(self._allowed))
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _json(self, status: int, data: Any) -> None:
        self._send(status, json.dumps(data, separators=(",", ":")).encode(), "application/json")

    def _error(
        self,
        status: int,
        message: str,
        details: list[str] | None = None,
        extra: dict[str, Any] | None = None,
    ) -> None:
        if self.command == "POST":
            self.close_connection = True  # its body may be unread
        data: dict[str, Any] = {**(extra or {}), "error": message}
        if details:
            data["details"] = details
        self._json(status, data)

    def do_GET(self) -> None:
        self._dispatch("GET")

    def do_HEAD(self) -> None:
        self._dispatch("GET")

    def do_POST(self) -> None:
        self._dispatch("POST")

    def do_PUT(self) -> None:
        self._dispatch("PUT")

    def do_DELETE(self) -> None:
        self._dispatch("DELETE")

    def do_PATCH(self) -> None:
        self._dispatch("PATCH")

    # ---- one request

    def _dispatch(self, method: str) -> None:
        self._allowed: list[str] = []
        if method != "POST" and self.headers.get("Content-Length") not in (None, "0"):
            self.close_connection = True  # a body nobody reads must not become the next request
        try:
            if not self.server.allowed_host(self.headers.get("Host")):
                return self._error(403, "this server answers to 127.0.0.1 or localhost only")
            url = urlsplit(self.path)
            long = [k for k, v in parse_qs(url.query).items() if len(v[-1]) > MAX_QUERY_VALUE]
            if long:
                return self._error(400, f"query parameter '{long[0][:40]}' is too long")
            if not url.path.startswith("/api/"):
                return self._static(method, url.path)
            for route_method, pattern, handler in COMPILED:
                match = pattern.match(url.path)
                if match is None:
                    continue
                if route_method != method:
                    self._allowed.append(route_method)
                    continue
                body = self._body() if method == "POST" else None
                query = parse_qs(url.query, keep_blank_values=True)
                result = handler(
                    self.server.dashboard, params=match.groupdict(), query=query, body=body
                )
                if isinstance(result, Binary):
                    return self._send(200, result.data, result.content_type, cache=True)
                return self._json(200, result)
            if self._allowed:
                return self._error(405, f"{method} is not allowed on {url.path}")
            return self._error(404, f"no API endpoint {url.path}")
        except (ApiError, ActionError) as exc:
            return self._error(exc.status, str(exc), exc.details, exc.extra)
        except ClientGone:
            self.close_connection = True
            return None
        except BodyError as exc:
            return self.refuse_body(exc, lambda status, data: self._json(status, data))
        except UserError as exc:  # an agent refusing an order, say: the person's to fix
            return self._error(400, str(exc))
        except (ConnectionError, TimeoutError, OSError) as exc:
            return self._error(503, f"the chain or the content store is unreachable: {exc}")
        except Exception as exc:  # a bug: log it in full, answer one line
            log.exception("%s %s failed", method, self.path)
            first = (str(exc).strip().splitlines() or [""])[0][:300]
            return self._error(500, f"internal error: {type(exc).__name__}: {first}")

    def _body(self) -> Any:
        if self.headers.get("Origin") not in (None, f"http://{self.headers.get('Host')}"):
            raise ApiError(403, "requests from other origins are refused")
        ctype = (self.headers.get("Content-Type") or "").split(";")[0].strip().lower()
        if ctype != "application/json":
            raise ApiError(415, "send the request body as JSON (Content-Type: application/json)")
        if self.headers.get("Content-Length") is None:
            raise ApiError(411, "a Content-Length header is required")
        raw = self.read_body()  # BodyError: malformed length (400), over MAX_BODY (413)
        if not raw.strip():
            return None
        try:
            return json.loads(raw)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ApiError(400, f"the request body is not valid JSON: {exc}") from None

    def _static(self, method: str, path: str) -> None:
        if method != "GET":
            self._allowed = ["GET"]
            return self._error(405, f"{method} is not allowed on {path}")
        name = "index.html" if path in ("/", "/index.html") else None
        if path.startswith("/static/"):
            name = path[len("/static/") :]
        files = {p.name: p for p in STATIC_DIR.iterdir() if p.is_file()}
        if name is None or name not in files:  # only files that are there: no path tricks
            return self._error(404, f"no page {path}")
        file = files[name]
        self._send(200, file.read_bytes(), STATIC_TYPES.get(file.suffix, "text/plain"), cache=True)


def make_server(
    dashboard: Dashboard,
    host: str = "127.0.0.1",
    port: int = 8000,
    idle_timeout_s: float = IDLE_TIMEOUT_S,
) -> DashboardServer:
    return DashboardServer((host, port), dashboard, idle_timeout_s)

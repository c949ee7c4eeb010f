"""An IPFS node as content store, through the Kubo RPC API (`/api/v0/add`, `/api/v0/cat`).

The node adds files as plain `ipfs add` does (CIDv0, dag-pb leaves, 256 KiB chunks), which is how
`content_cid` computes CIDs, so the node's answer is checked against the local computation on
every put, and every read is hashed here: a node (or a gateway in front of it) is never trusted
to return the right bytes. A node that says which peers served a read (the company node host,
`market.content.node`, sends `X-Served-By`) has that recorded in `fetches`.
"""

from __future__ import annotations

import collections
import json
import os
import secrets
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Mapping

from multiformats import CID

from market.content.cid import ContentIntegrityError, content_cid, parse_cid, verify_cid
from market.content.store import ContentNotFoundError, ContentStoreError, Fetch


class KuboContentStore:
    """Content on an IPFS node (Kubo RPC at `api_url`, e.g. http://127.0.0.1:5001)."""

    def __init__(
        self,
        api_url: str,
        *,
        timeout_s: float = 60.0,
        pin: bool = True,
        headers: Mapping[str, str] | None = None,
    ) -> None:
        parsed = urllib.parse.urlparse(api_url)
        if parsed.scheme not in ("http", "https") or not parsed.netloc:
            raise ValueError(f"IPFS API URL must be http(s)://host:port (got {api_url!r})")
        if timeout_s <= 0:
            raise ValueError(f"IPFS API timeout must be > 0 s (got {timeout_s!r})")
        self.api_url = api_url.rstrip("/")
        self.timeout_s = float(timeout_s)
        self.pin = pin
        self._headers = dict(headers or {})
        self.fetches: collections.deque[Fetch] = collections.deque(maxlen=100)  # the latest reads
        self.fetch_count = 0  # reads ever made: a caller takes the ones after its own count

    def __repr__(self) -> str:  # headers may hold a token: never shown
        return f"KuboContentStore({self.api_url!r})"

    def put(self, data: bytes) -> CID:
        expected = content_cid(data)
        boundary = "----lunar-map-" + secrets.token_hex(12)
        body = (
            (
                f"--{boundary}\r\n"
                'Content-Disposition: form-data; name="file"; filename="blob"\r\n'
                "Content-Type: application/octet-stream\r\n\r\n"
            ).encode()
            + data
            + f"\r\n--{boundary}--\r\n".encode()
        )
        params = {
            "cid-version": "0",
            "raw-leaves": "false",
            "hash": "sha2-256",
            "chunker": "size-262144",
            "pin": "true" if self.pin else "false",
        }
        reply = self._call("add", params, body, f"multipart/form-data; boundary={boundary}")
        try:  # one JSON object per line; the last one names the file's root
            added = [json.loads(line) for line in reply.decode().splitlines() if line.strip()]
            got = parse_cid(added[-1]["Hash"])
        except (ValueError, KeyError, IndexError, UnicodeDecodeError) as exc:
            raise ContentStoreError(
                f"IPFS node at {self.api_url} gave an unreadable add reply"
            ) from exc
        if got != expected:
            raise ContentIntegrityError(
                f"IPFS node at {self.api_url} stored the content as {got}, but its CID is "
                f"{expected} (the node must add with cid-version=0, no raw leaves, 256 KiB chunks)"
            )
        return expected

    def get(self, cid: CID | str) -> bytes:
        cid = parse_cid(cid)
        timeout = f"{max(1, int(self.timeout_s))}s"
        start = time.perf_counter()
        headers: dict[str, str] = {}
        data = self._call("cat", {"arg": str(cid), "timeout": timeout}, reply_headers=headers)
        verify_cid(cid, data)
        served_by = tuple(p for p in headers.get("x-served-by", "").split(",") if p)
        self.fetches.append(Fetch(str(cid), len(data), time.perf_counter() - start, served_by))
        self.fetch_count += 1
        return data

    def _call(
        self,
        command: str,
        params: Mapping[str, str],
        body: bytes = b"",
        content_type: str | None = None,
        reply_headers: dict[str, str] | None = None,
    ) -> bytes:
        url = f"{self.api_url}/api/v0/{command}?{urllib.parse.urlencode(params)}"
        headers = dict(self._headers)
        if content_type:
            headers["Content-Type"] = content_type
        request = urllib.request.Request(url, data=body, headers=headers, method="POST")
        try:
            # The node is told the deadline (cat's `timeout`); the socket waits a little longer,
            # so the caller hears the node's own answer rather than a bare socket timeout.
            with urllib.request.urlopen(request, timeout=self.timeout_s + 5) as response:
                if reply_headers is not None:
                    reply_headers.update({k.lower(): v for k, v in response.headers.items()})
                return response.read()
        except urllib.error.HTTPError as exc:
            message = _error_message(exc)
            if command == "cat" and "not found" in message.lower():
                raise ContentNotFoundError(f"IPFS node at {self.api_url}: {message}") from None
            raise ContentStoreError(
                f"IPFS node at {self.api_url} refused {command} (HTTP {exc.code}): {message}"
            ) from None
        except OSError as exc:  # URLError, refused connections, timeouts
            reason = getattr(exc, "reason", exc)
            raise ContentStoreError(f"cannot reach IPFS node at {self.api_url}: {reason}") from None


def _error_message(exc: urllib.error.HTTPError) -> str:
    """Kubo reports errors as {"Message": ..., "Code": ..., "Type": "error"}."""
    try:
        raw = exc.read().decode(errors="replace")
    except OSError:
        return exc.reason or ""
    try:
        return str(json.loads(raw).get("Message", raw)).strip()
    except (ValueError, AttributeError):
        return raw.strip() or str(exc.reason)


def bearer_headers(token_env: str | None) -> dict[str, str]:
    """An Authorization header from the environment variable `token_env` (for pinning services)."""
    if not token_env:
        return {}
    token = os.environ.get(token_env)
    if not token:
        raise ValueError(f"environment variable {token_env} (the IPFS API token) is not set")
    return {"Authorization": f"Bearer {token}"}

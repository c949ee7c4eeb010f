"""A company's IPFS node as a process of its own, serving the Kubo RPC API on a loopback port.

All of a company's agents (its robots, its orderer) publish and fetch through it with the same
`KuboContentStore` a user points at a Kubo daemon or a pinning service: the agents' code path is
the real one, and the node behind it is real go-kubo (`libkubo`, in this process). Only the part
of the API the stores use is served: add, cat, pin/add, pin/ls, id, swarm/peers, swarm/connect.
`add` makes CIDv0 (plain `ipfs add`) and refuses any other form rather than answer with a CID
the caller did not ask for. `cat` answers `X-Served-By: <peer ids>`, the peers that sent its
blocks (empty when the node had them).

The host keeps dialing the peers it is given (`--peer`, every second while one is not
connected), so a company whose node restarts is reached again without anyone's help.

    python -m market.content.node --repo DIR --api-port N [--peer /ip4/127.0.0.1/tcp/P/p2p/ID]
"""

from __future__ import annotations

import argparse
import email.parser
import email.policy
import json
import os
import signal
import sys
import threading
import time
import urllib.parse
import urllib.request
from collections.abc import Sequence
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

from market.content import libkubo
from market.content.cid import ContentIntegrityError
from market.content.ipfs_repo import NodeAddress, NodeIdentity, write_repo
from market.content.node_store import NodeContentStore
from market.content.store import ContentNotFoundError, ContentStoreError

BITSWAP_LOG = "bitswap.log"
RECONNECT_S = 1.0


@dataclass(frozen=True)
class NodePlan:
    """Everything needed to start a node before it exists: repo, identity, both ports."""

    name: str
    repo: Path
    identity: NodeIdentity
    swarm_port: int
    api_port: int
    peers: tuple[NodeAddress, ...] = field(default_factory=tuple)

    @property
    def address(self) -> NodeAddress:
        return NodeAddress(self.identity.peer_id, self.swarm_port)

    @property
    def api_url(self) -> str:
        return f"http://127.0.0.1:{self.api_port}"

    def write(self) -> Path:
        return write_repo(self.repo, self.identity, swarm_port=self.swarm_port)

    def command(self) -> list[str]:
        peers = [a for p in self.peers for a in ("--peer", p.multiaddr)]
        return [sys.executable, "-m", "market.content.node", "--repo", str(self.repo),
                "--api-port", str(self.api_port), *peers]  # fmt: skip

    def environment(self, base: dict[str, str] | None = None) -> dict[str, str]:
        env = dict(os.environ if base is None else base)
        env.update(libkubo.golog_environment(self.repo / BITSWAP_LOG))
        env["PYTHONUNBUFFERED"] = "1"
        return env


def wait_ready(api_url: str, timeout_s: float = 30.0) -> str:
    """Wait until the node host at `api_url` answers; its peer id. ContentStoreError if not."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            request = urllib.request.Request(f"{api_url}/api/v0/id", data=b"", method="POST")
            with urllib.request.urlopen(request, timeout=2) as response:
                return json.loads(response.read())["ID"]
        except (OSError, ValueError, KeyError) as exc:
            if time.monotonic() > deadline:
                raise ContentStoreError(
                    f"the IPFS node at {api_url} did not start: {exc}"
                ) from None
            time.sleep(0.1)


def mesh(plans: Sequence[NodePlan]) -> list[NodePlan]:
    """The same nodes, each told to keep connected to every other one."""
    return [
        NodePlan(
            p.name,
            p.repo,
            p.identity,
            p.swarm_port,
            p.api_port,
            tuple(q.address for q in plans if q is not p),
        )  # fmt: skip
        for p in plans
    ]


# ---------------------------------------------------------------------- the host


class _Handler(BaseHTTPRequestHandler):
    server: _Server

    def log_message(self, format: str, *args: object) -> None:  # quiet: the agents log reads
        pass

    def do_POST(self) -> None:
        url = urllib.parse.urlparse(self.path)
        query = dict(urllib.parse.parse_qsl(url.query))
        command = url.path.removeprefix("/api/v0/")
        body = self.rfile.read(int(self.headers.get("Content-Length") or 0))
        handler = getattr(self.server.host, "api_" + command.replace("/", "_"), None)
        if not url.path.startswith("/api/v0/") or handler is None:
            return self._error(404, f"unknown command {command!r}")
        try:
            handler(self, query, body)
        except ContentNotFoundError as exc:
            self._error(500, str(exc))
        except (ContentStoreError, ContentIntegrityError, ValueError) as exc:
            self._error(500 if isinstance(exc, ContentStoreError) else 400, str(exc))

    def reply(self, data: bytes | dict, headers: dict[str, str] | None = None) -> None:
        raw = data if isinstance(data, bytes) else (json.dumps(data) + "\n").encode()
        self.send_response(200)
        kind = "application/octet-stream" if isinstance(data, bytes) else "application/json"
        self.send_header("Content-Type", kind)
        self.send_header("Content-Length", str(len(raw)))
        for key, value in (headers or {}).items():
            self.send_header(key, value)
        self.end_headers()
        self.wfile.write(raw)

    def _error(self, status: int, message: str) -> None:
        raw = json.dumps({"Message": message, "Code": 0, "Type": "error"}).encode()
        self.send_response(status)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(raw)))
        self.end_headers()
        self.wfile.write(raw)


class _Server(ThreadingHTTPServer):
    daemon_threads = True

    def __init__(self, port: int, host: NodeHost) -> None:
        self.host = host
        super().__init__(("127.0.0.1", port), _Handler)


def _multipart_file(content_type: str, body: bytes) -> bytes:
    message = email.parser.BytesParser(policy=email.policy.HTTP).parsebytes(
        f"Content-Type: {content_type}\r\n\r\n".encode() + body
    )
    parts = [p for p in message.iter_parts()] if message.is_multipart() else []
    if len(parts) != 1:
        raise ValueError("add takes exactly one file (multipart/form-data)")
    return parts[0].get_payload(decode=True) or b""


def _duration_s(text: str | None, default: float) -> float:
    if not text:
        return default
    units = {"ms": 0.001, "s": 1.0, "m": 60.0, "h": 3600.0}
    for unit in ("ms", "s", "m", "h"):
        if text.endswith(unit) and text[: -len(unit)].replace(".", "", 1).isdigit():
            return float(text[: -len(unit)]) * units[unit]
    raise ValueError(f"timeout {text!r} is not a duration like 30s")


@dataclass
class NodeHost:
    """The running node, its store, and the peers it keeps dialing."""

    node: libkubo.Libkubo
    store: NodeContentStore
    peers: tuple[str, ...]
    stop: threading.Event = field(default_factory=threading.Event)

    def api_add(self, request: _Handler, query: dict, body: bytes) -> None:
        if query.get("cid-version", "0") != "0" or query.get("raw-leaves", "false") != "false":
            raise ValueError(
                "this node adds files as plain `ipfs add` does (cid-version=0, no raw leaves)"
            )
        data = _multipart_file(request.headers.get("Content-Type", ""), body)
        cid = self.store.put(data)
        request.reply({"Name": "blob", "Hash": str(cid), "Size": str(len(data))})

    def api_cat(self, request: _Handler, query: dict, body: bytes) -> None:
        timeout = _duration_s(query.get("timeout"), self.store.timeout_s)
        data, record = self.store.fetch(query.get("arg", ""), timeout)
        request.reply(data, {"X-Served-By": ",".join(record.served_by)})

    def api_pin_add(self, request: _Handler, query: dict, body: bytes) -> None:
        cid = query.get("arg", "")
        self.store.get(cid)  # fetched (and pinned) first: a pin of nothing holds nothing
        request.reply({"Pins": [cid]})

    def api_pin_ls(self, request: _Handler, query: dict, body: bytes) -> None:
        request.reply({"Keys": {cid: {"Type": "recursive"} for cid in self.node.pins()}})

    def api_id(self, request: _Handler, query: dict, body: bytes) -> None:
        peer = self.node.peer_id()
        addresses = [f"{a}/p2p/{peer}" for a in self.node.addresses()]
        request.reply({"ID": peer, "Addresses": addresses, "AgentVersion": "kubo/0.22.0/libkubo"})

    def api_swarm_peers(self, request: _Handler, query: dict, body: bytes) -> None:
        peers = [p.rsplit("/", 1) for p in self.node.peers()]
        request.reply({"Peers": [{"Addr": a, "Peer": p} for a, p in peers]})

    def api_swarm_connect(self, request: _Handler, query: dict, body: bytes) -> None:
        address = query.get("arg", "")
        if not self.node.connect(address):
            raise ContentStoreError(f"cannot connect to {address}")
        request.reply({"Strings": [f"connect {address} success"]})

    def keep_connected(self) -> None:
        """Dial every configured peer that is not connected, until the host stops."""
        while not self.stop.is_set():
            connected = {p.rsplit("/", 1)[-1] for p in self.node.peers()}
            for address in self.peers:
                if address.rsplit("/", 1)[-1] not in connected and not self.stop.is_set():
                    self.node.connect(address)
            self.stop.wait(RECONNECT_S)


def serve(repo: Path, *, api_port: int, peers: Sequence[str], timeout_s: float) -> int:
    start = time.perf_counter()
    bitswap_log = repo / BITSWAP_LOG
    node = libkubo.load(repo, bitswap_log=bitswap_log)
    node.run()
    host = NodeHost(node, NodeContentStore(node, bitswap_log=bitswap_log, timeout_s=timeout_s),
                    tuple(peers))  # fmt: skip
    server = _Server(api_port, host)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    threading.Thread(target=host.keep_connected, daemon=True).start()
    print(
        f"ipfs node {node.peer_id()} on {', '.join(node.addresses())}, API "
        f"http://127.0.0.1:{api_port}, ready in {time.perf_counter() - start:.2f} s",
        flush=True,
    )
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: host.stop.set())
    host.stop.wait()
    server.shutdown()
    node.close()
    print("ipfs node stopped", flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m market.content.node", description=__doc__)
    parser.add_argument("--repo", type=Path, required=True, help="the node's repository")
    parser.add_argument("--api-port", type=int, required=True, help="loopback port of the API")
    parser.add_argument("--peer", action="append", default=[], help="a peer's multiaddr to keep")
    parser.add_argument("--swarm-port", type=int, help="write a fresh repository on this port")
    parser.add_argument("--timeout", type=float, default=30.0, help="cat's default wait, seconds")
    args = parser.parse_args(argv)
    repo = args.repo.resolve()
    if args.swarm_port is not None and not (repo / "config").exists():
        try:
            write_repo(repo, NodeIdentity.new(), swarm_port=args.swarm_port)
        except ValueError as exc:
            parser.error(str(exc))
    if not (repo / "config").is_file():
        parser.error(f"no IPFS repository at {repo} (give --swarm-port to create one)")
    wanted = libkubo.golog_environment(repo / BITSWAP_LOG)
    if any(os.environ.get(k) != v for k, v in wanted.items()):  # Go reads the first environment
        os.execve(sys.executable, [sys.executable, "-m", "market.content.node", *sys.argv[1:]],
                  {**os.environ, **wanted})  # fmt: skip
    try:
        return serve(repo, api_port=args.api_port, peers=args.peer, timeout_s=args.timeout)
    except (libkubo.LibkuboError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())

"""A content store on a Kubo node running in this process (`libkubo`): put adds and pins, get
fetches by CID from the node or, over bitswap, from the peers it is connected to.

Every read is checked against its CID, and says which peers sent its blocks: the bitswap
client logs each received block with its sender, and the blocks of a file are known from its
bytes (`unixfs_dag`), so the attribution is what the node saw, not a guess. What a node fetched
it pins (`pin=True`): the buyer's node then keeps a bought map available after the seller's
node is gone.
"""

from __future__ import annotations

import collections
import json
import re
import tempfile
import threading
import time
from pathlib import Path

from multiformats import CID

from market.content.cid import ContentIntegrityError, content_cid, parse_cid, unixfs_dag, verify_cid
from market.content.libkubo import Libkubo, LibkuboError
from market.content.store import ContentNotFoundError, ContentStoreError, Fetch

_RECV = re.compile(r"\[recv\] block; cid=(\w+), peer=(\w+)")


class _Download:
    """One fetch of a CID in a thread of its own: the library's Download never gives up."""

    def __init__(self, node: Libkubo, cid: str, dest: Path, log_offset: int) -> None:
        self.dest = dest
        self.log_offset = log_offset  # the bitswap log's end when the fetch began
        self.done = threading.Event()
        self.code: int | None = None
        self._thread = threading.Thread(target=self._run, args=(node, cid), daemon=True)
        self._thread.start()

    def _run(self, node: Libkubo, cid: str) -> None:
        try:
            self.code = node.download(cid, self.dest)
        finally:
            self.done.set()


class NodeContentStore:
    """Content on the in-process IPFS node `node` (see `market.content.libkubo`)."""

    def __init__(
        self, node: Libkubo, *, bitswap_log: Path, timeout_s: float = 30.0, pin: bool = True
    ) -> None:
        if timeout_s <= 0:
            raise ValueError(f"IPFS fetch timeout must be > 0 s (got {timeout_s!r})")
        self.node = node
        self.bitswap_log = Path(bitswap_log)
        self.timeout_s = float(timeout_s)
        self.pin = pin
        self.fetches: collections.deque[Fetch] = collections.deque(maxlen=100)  # the latest reads
        self.fetch_count = 0
        self._scratch = Path(tempfile.mkdtemp(prefix="scratch-", dir=node.repo))
        self._inflight: dict[str, _Download] = {}
        self._lock = threading.Lock()

    def __repr__(self) -> str:
        return f"NodeContentStore({str(self.node.repo)!r})"

    def put(self, data: bytes) -> CID:
        expected = content_cid(data)
        with tempfile.NamedTemporaryFile(dir=self._scratch, delete=False) as fh:
            fh.write(data)
        try:
            got = parse_cid(self.node.add_file(Path(fh.name)))
        except LibkuboError as exc:
            raise ContentStoreError(str(exc)) from None
        finally:
            Path(fh.name).unlink(missing_ok=True)
        if got != expected:
            raise ContentIntegrityError(
                f"the IPFS node stored the content as {got}, not {expected}"
            )
        return expected

    def get(self, cid: CID | str) -> bytes:
        return self.fetch(cid)[0]

    def fetch(self, cid: CID | str, timeout_s: float | None = None) -> tuple[bytes, Fetch]:
        """The bytes under `cid` and the record of where they came from."""
        cid = parse_cid(cid)
        key = str(cid)
        wait = self.timeout_s if timeout_s is None else timeout_s
        start = time.perf_counter()
        with self._lock:  # a retry waits on the download still under way, not on a new one
            download = self._inflight.get(key)
            if download is None:
                dest = self._scratch / f"{key}-{time.monotonic_ns()}"
                download = _Download(self.node, key, dest, self._log_size())
                self._inflight[key] = download
        if not download.done.wait(wait):
            peers = len(self.node.peers())
            raise ContentNotFoundError(
                f"no peer served {cid} within {wait:g} s ({peers} peer"
                f"{'' if peers == 1 else 's'} connected): the node holding it may be offline"
            )
        with self._lock:
            if self._inflight.get(key) is download:
                del self._inflight[key]
        try:
            if download.code != 0:
                raise ContentStoreError(
                    f"the IPFS node could not fetch {cid} (code {download.code})"
                )
            data = download.dest.read_bytes()
        except OSError as exc:
            raise ContentStoreError(f"cannot read what the IPFS node fetched: {exc}") from None
        finally:
            download.dest.unlink(missing_ok=True)
        verify_cid(cid, data)
        if self.pin:
            self.node.pin(key)
        record = Fetch(
            key, len(data), time.perf_counter() - start, self._senders(data, download.log_offset)
        )
        self.fetches.append(record)
        self.fetch_count += 1
        return data, record

    def _log_size(self) -> int:
        try:
            return self.bitswap_log.stat().st_size
        except OSError:
            return 0

    def _senders(self, data: bytes, offset: int) -> tuple[str, ...]:
        """Peers the bitswap log names as senders of this file's blocks since `offset`."""
        blocks = {str(c) for c in unixfs_dag(data, cid_version=0, raw_leaves=False).blocks}
        senders: list[str] = []
        try:
            with self.bitswap_log.open("rb") as fh:
                fh.seek(offset)
                lines = fh.read().decode(errors="replace").splitlines()
        except OSError:
            return ()
        for line in lines:
            try:
                message = json.loads(line).get("msg", "")
            except ValueError:
                continue
            match = _RECV.search(message)
            if match and match.group(1) in blocks and match.group(2) not in senders:
                senders.append(match.group(2))
        return tuple(senders)

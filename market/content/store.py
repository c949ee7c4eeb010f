"""Content stores: put bytes, get them back by CID, and never trust a read that fails its CID."""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, runtime_checkable

from multiformats import CID

from market.content.cid import ContentIntegrityError, content_cid, parse_cid, verify_cid


class ContentStoreError(RuntimeError):
    """The store could not do what was asked (unreachable node, HTTP error, disk error)."""


class ContentNotFoundError(ContentStoreError, KeyError):
    """No content under this CID in the store."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


@dataclass(frozen=True)
class Fetch:
    """One read from an IPFS node: what came, how long it took, and which peers sent the
    blocks (by peer id; empty when the node had them itself, or cannot tell)."""

    cid: str
    size: int
    seconds: float
    served_by: tuple[str, ...]

    def describe(self) -> str:
        source = ", ".join(self.served_by) if self.served_by else "the node itself"
        return f"{self.cid} ({self.size} bytes in {self.seconds * 1000:.0f} ms from {source})"


@runtime_checkable
class ContentStore(Protocol):
    """Where map files and NFT metadata live, addressed by CID."""

    def put(self, data: bytes) -> CID:
        """Store `data`; return its CID (`content_cid(data)`). Storing twice is harmless."""
        ...

    def get(self, cid: CID | str) -> bytes:
        """The bytes under `cid`, checked against it (ContentIntegrityError if they differ)."""
        ...


class LocalContentStore:
    """Files in one directory, each named by its CID; the default store."""

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory)

    def __repr__(self) -> str:
        return f"LocalContentStore({str(self.directory)!r})"

    def path_of(self, cid: CID | str) -> Path:
        cid = parse_cid(cid)
        name = str(cid) if cid.version == 0 else str(cid.set(base="base32"))
        return self.directory / name

    def has(self, cid: CID | str) -> bool:
        return self.path_of(cid).is_file()

    def put(self, data: bytes) -> CID:
        cid = content_cid(data)
        path = self.path_of(cid)
        if path.is_file():
            try:
                verify_cid(cid, path.read_bytes())
                return cid  # already there and intact
            except (ContentIntegrityError, OSError):
                pass  # damaged copy: write it again
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=self.directory, prefix=".put-")
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
            os.replace(tmp, path)  # atomic: a reader never sees half a file
        except OSError as exc:
            raise ContentStoreError(f"cannot write {path}: {exc.strerror or exc}") from exc
        return cid

    def get(self, cid: CID | str) -> bytes:
        cid = parse_cid(cid)
        path = self.path_of(cid)
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            raise ContentNotFoundError(f"no content {cid} in {self.directory}") from None
        except OSError as exc:
            raise ContentStoreError(f"cannot read {path}: {exc.strerror or exc}") from exc
        verify_cid(cid, data)
        return data

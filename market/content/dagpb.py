"""The protobuf bytes of UnixFS files in dag-pb, exactly as go-ipfs/Kubo writes them.

Only the few messages a file needs (from the dag-pb and UnixFS specs), encoded by hand:

    message PBLink { optional bytes Hash = 1; optional string Name = 2; optional uint64 Tsize = 3; }
    message PBNode { repeated PBLink Links = 2; optional bytes Data = 1; }
    message Data   { required DataType Type = 1; optional bytes Data = 2;
                     optional uint64 filesize = 3; repeated uint64 blocksizes = 4; }   (UnixFS)

dag-pb's canonical form writes a node's Links before its Data, and go-ipfs always writes a link's
Name, empty for file chunks. Byte-exactness matters: the CID is the hash of these bytes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from multiformats import varint

UNIXFS_FILE = 2  # UnixFS DataType.File

_VARINT, _BYTES = 0, 2  # protobuf wire types


def _key(field_number: int, wire_type: int) -> bytes:
    return varint.encode(field_number << 3 | wire_type)


def _uint(field_number: int, value: int) -> bytes:
    return _key(field_number, _VARINT) + varint.encode(value)


def _bytes(field_number: int, value: bytes) -> bytes:
    return _key(field_number, _BYTES) + varint.encode(len(value)) + value


@dataclass(frozen=True)
class PBLink:
    """A link to a child block: its binary CID, name and cumulative DAG size (Tsize)."""

    cid_bytes: bytes
    tsize: int
    name: str = ""


def encode_unixfs_file(data: bytes | None, filesize: int, blocksizes: Sequence[int] = ()) -> bytes:
    """UnixFS Data of a file node: a leaf carries `data`, an inner node lists its children's sizes."""
    out = _uint(1, UNIXFS_FILE)
    if data is not None:
        out += _bytes(2, data)
    out += _uint(3, filesize)
    for size in blocksizes:
        out += _uint(4, size)
    return out


def encode_pbnode(data: bytes, links: Sequence[PBLink] = ()) -> bytes:
    """A dag-pb node: its links (Hash, Name, Tsize) then its Data."""
    out = b""
    for link in links:
        body = _bytes(1, link.cid_bytes) + _bytes(2, link.name.encode()) + _uint(3, link.tsize)
        out += _bytes(2, body)
    return out + _bytes(1, data)

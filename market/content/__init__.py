"""Content-addressed storage of map files and NFT metadata, with the CIDs IPFS would give them.

`content_cid(data)` is the CID (plain `ipfs add`: CIDv0); stores put bytes and get them back by
CID, verifying every read. See `cid` for the CID forms; `store` (a local folder), `kubo` (any node
through the Kubo RPC API) and `node_store` (a Kubo node in this process) for the stores, and
`node` for a company's node as a process of its own.
"""

from market.content.cid import (
    CHUNK_SIZE,
    MAX_LINKS,
    ContentIntegrityError,
    UnixFSDag,
    content_cid,
    parse_cid,
    raw_cid,
    unixfs_cid,
    unixfs_dag,
    verify_cid,
)
from market.content.config import content_store_from_config
from market.content.kubo import KuboContentStore
from market.content.store import (
    ContentNotFoundError,
    ContentStore,
    ContentStoreError,
    Fetch,
    LocalContentStore,
)

__all__ = [
    "CHUNK_SIZE",
    "MAX_LINKS",
    "ContentIntegrityError",
    "ContentNotFoundError",
    "ContentStore",
    "ContentStoreError",
    "Fetch",
    "KuboContentStore",
    "LocalContentStore",
    "UnixFSDag",
    "content_cid",
    "content_store_from_config",
    "parse_cid",
    "raw_cid",
    "unixfs_cid",
    "unixfs_dag",
    "verify_cid",
]

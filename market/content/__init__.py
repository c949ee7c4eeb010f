"""Content-addressed storage of map files and NFT metadata, with the CIDs IPFS would give them.

`content_cid(data)` is the CID (`ipfs add --cid-version 1 --raw-leaves`); stores put bytes and get
them back by CID, verifying every read. See `cid` for the CID forms, `store`/`kubo` for the stores.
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
    LocalContentStore,
)

__all__ = [
    "CHUNK_SIZE",
    "MAX_LINKS",
    "ContentIntegrityError",
    "ContentNotFoundError",
    "ContentStore",
    "ContentStoreError",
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

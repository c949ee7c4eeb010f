"""Choosing the content store from configuration (a `[content]` table of an agent's config).

The local store is the default; an IPFS node or pinning service speaking the Kubo RPC API is
chosen by `store = "kubo"`. Keys:

    store = "local"   dir = "out/content"          (relative to base_dir)
    store = "kubo"    api_url = "http://127.0.0.1:5001"   timeout_s = 60   pin = true
                      token_env = "IPFS_API_TOKEN"  (bearer token read from that variable)
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from market.content.kubo import KuboContentStore, bearer_headers
from market.content.store import ContentStore, LocalContentStore

DEFAULT_LOCAL_DIR = "out/content"
_KEYS = {
    "local": {"store", "dir"},
    "kubo": {"store", "api_url", "timeout_s", "token_env", "pin"},
}


def content_store_from_config(
    config: Mapping[str, Any] | None = None, *, base_dir: str | Path = "."
) -> ContentStore:
    """The store a `[content]` table names; ValueError with one clear line if it is wrong."""
    config = dict(config or {})
    kind = config.get("store", "local")
    if kind not in _KEYS:
        raise ValueError(f"content store {kind!r} is unknown: use 'local' or 'kubo'")
    unknown = sorted(set(config) - _KEYS[kind])
    if unknown:
        raise ValueError(
            f"unknown key {unknown[0]!r} for the {kind} content store "
            f"(known: {', '.join(sorted(_KEYS[kind]))})"
        )
    if kind == "local":
        directory = config.get("dir", DEFAULT_LOCAL_DIR)
        if not isinstance(directory, str) or not directory:
            raise ValueError(f"content store 'dir' must be a path (got {directory!r})")
        return LocalContentStore(Path(base_dir) / directory)
    if "api_url" not in config:
        raise ValueError("the kubo content store needs 'api_url', e.g. http://127.0.0.1:5001")
    timeout = config.get("timeout_s", 60.0)
    if isinstance(timeout, bool) or not isinstance(timeout, int | float):
        raise ValueError(f"content store 'timeout_s' must be a number (got {timeout!r})")
    pin = config.get("pin", True)
    if not isinstance(pin, bool):
        raise ValueError(f"content store 'pin' must be true or false (got {pin!r})")
    return KuboContentStore(
        str(config["api_url"]),
        timeout_s=timeout,
        pin=pin,
        headers=bearer_headers(config.get("token_env")),
    )

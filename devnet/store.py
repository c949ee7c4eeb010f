"""The devnet's own index beside the ledger: transactions by id, account data, boxes, creators.

The ledger (the binary's SQLite files) is the truth; this index makes it quick to answer the REST
API. It is written in one SQLite transaction per block, after the ledger has the block, so a
crash can only leave it behind the ledger; ``Chain`` then re-indexes the missing blocks.
"""

from __future__ import annotations

import sqlite3
import threading
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import msgpack

from .jig import unpack_all

SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS blocks (rnd INTEGER PRIMARY KEY, data BLOB NOT NULL);
CREATE TABLE IF NOT EXISTS txns (
    txid TEXT PRIMARY KEY, rnd INTEGER NOT NULL, intra INTEGER NOT NULL,
    sender BLOB NOT NULL, type TEXT NOT NULL, app INTEGER NOT NULL, note BLOB);
CREATE INDEX IF NOT EXISTS txns_by_sender ON txns (sender, rnd);
CREATE INDEX IF NOT EXISTS txns_by_app ON txns (app, rnd);
CREATE TABLE IF NOT EXISTS accounts (addr BLOB PRIMARY KEY, data BLOB NOT NULL);
CREATE TABLE IF NOT EXISTS dirty (addr BLOB PRIMARY KEY);
CREATE TABLE IF NOT EXISTS boxes (app INTEGER NOT NULL, name BLOB NOT NULL, value BLOB NOT NULL,
    PRIMARY KEY (app, name));
CREATE TABLE IF NOT EXISTS creatables (id INTEGER PRIMARY KEY, kind TEXT NOT NULL,
    creator BLOB NOT NULL, created INTEGER NOT NULL, deleted INTEGER);
CREATE INDEX IF NOT EXISTS creatables_by_creator ON creatables (creator, kind);
CREATE TABLE IF NOT EXISTS kmd_wallets (id TEXT PRIMARY KEY, name TEXT UNIQUE NOT NULL);
CREATE TABLE IF NOT EXISTS kmd_keys (wallet TEXT NOT NULL, addr TEXT NOT NULL,
    private_key TEXT NOT NULL, PRIMARY KEY (wallet, addr));
"""


def _pack(obj: Any) -> bytes:
    return msgpack.packb(obj, use_bin_type=True, unicode_errors="surrogateescape")


def _unpack(data: bytes) -> Any:
    return unpack_all(data)[0]


def _i64(value: int | None) -> int | None:
    """SQLite integers are signed 64-bit: a uint64 query bound above that matches nothing
    more than the largest one does."""
    return None if value is None else max(-(2**63), min(value, 2**63 - 1))


class Store:
    def __init__(self, path: Path) -> None:
        self._db = sqlite3.connect(path, check_same_thread=False, isolation_level=None)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=NORMAL")
        self._db.executescript(SCHEMA)
        self._lock = threading.Lock()

    def close(self) -> None:
        with self._lock:
            self._db.close()

    # -- reads -------------------------------------------------------------------------------
    def meta(self, key: str, default: str | None = None) -> str | None:
        with self._lock:
            row = self._db.execute("SELECT value FROM meta WHERE key = ?", [key]).fetchone()
        return row[0] if row else default

    def load_accounts(self) -> dict[bytes, dict[str, Any]]:
        with self._lock:
            rows = self._db.execute("SELECT addr, data FROM accounts").fetchall()
        return {addr: _unpack(data) for addr, data in rows}

    def load_dirty(self) -> set[bytes]:
        with self._lock:
            return {row[0] for row in self._db.execute("SELECT addr FROM dirty")}

    def load_boxes(self) -> dict[tuple[int, bytes], bytes]:
        with self._lock:
            rows = self._db.execute("SELECT app, name, value FROM boxes").fetchall()
        return {(app, name): value for app, name, value in rows}

    def load_creatables(self) -> dict[int, tuple[str, bytes, int, int | None]]:
        with self._lock:
            rows = self._db.execute("SELECT id, kind, creator, created, deleted FROM creatables")
            return {row[0]: (row[1], row[2], row[3], row[4]) for row in rows.fetchall()}

    def block(self, rnd: int) -> bytes | None:
        with self._lock:
            row = self._db.execute("SELECT data FROM blocks WHERE rnd = ?", [rnd]).fetchone()
        return row[0] if row else None

    def txn_location(self, txid: str) -> tuple[int, int] | None:
        with self._lock:
            row = self._db.execute("SELECT rnd, intra FROM txns WHERE txid = ?", [txid]).fetchone()
        return (row[0], row[1]) if row else None

    def search_txns(
        self,
        sender: bytes | None = None,
        app: int | None = None,
        min_round: int | None = None,
        max_round: int | None = None,
        note_prefix: bytes | None = None,
        tx_type: str | None = None,
        limit: int = 1000,
        after: tuple[int, int] | None = None,
    ) -> list[tuple[str, int, int]]:
        where, args = [], []
        app, min_round, max_round = _i64(app), _i64(min_round), _i64(max_round)
        after = None if after is None else (_i64(after[0]), _i64(after[1]))
        if sender is not None:
            where.append("sender = ?")
            args.append(sender)
        if app is not None:
            where.append("app = ?")
            args.append(app)
        if min_round is not None:
            where.append("rnd >= ?")
            args.append(min_round)
        if max_round is not None:
            where.append("rnd <= ?")
            args.append(max_round)
        if tx_type is not None:
            where.append("type = ?")
            args.append(tx_type)
        if after is not None:
            where.append("(rnd > ? OR (rnd = ? AND intra > ?))")
            args += [after[0], after[0], after[1]]
        if note_prefix:
            where.append("substr(note, 1, ?) = ?")
            args += [len(note_prefix), note_prefix]
        sql = "SELECT txid, rnd, intra FROM txns"
        if where:
            sql += " WHERE " + " AND ".join(where)
        sql += " ORDER BY rnd, intra LIMIT ?"
        args.append(limit)
        with self._lock:
            return [tuple(row) for row in self._db.execute(sql, args).fetchall()]

    def kmd_wallets(self) -> list[tuple[str, str]]:
        with self._lock:
            return list(self._db.execute("SELECT id, name FROM kmd_wallets ORDER BY rowid"))

    def kmd_keys(self, wallet: str) -> list[tuple[str, str]]:
        with self._lock:
            rows = self._db.execute(
                "SELECT addr, private_key FROM kmd_keys WHERE wallet = ? ORDER BY rowid", [wallet]
            )
            return list(rows)

    # -- writes ------------------------------------------------------------------------------
    def add_wallet(self, wallet_id: str, name: str) -> None:
        with self._lock:
            self._db.execute("INSERT INTO kmd_wallets VALUES (?, ?)", [wallet_id, name])

    def add_key(self, wallet: str, addr: str, private_key: str) -> None:
        with self._lock:
            self._db.execute(
                "INSERT OR IGNORE INTO kmd_keys VALUES (?, ?, ?)", [wallet, addr, private_key]
            )

    def put_block(self, rnd: int, block: bytes) -> None:
        """A block older than the last round (the ones made before the index existed)."""
        with self._lock:
            self._db.execute("INSERT OR IGNORE INTO blocks VALUES (?, ?)", [rnd, block])

    def write_block(
        self,
        last_round: int,
        block: bytes | None,
        txns: Iterable[tuple[str, int, int, bytes, str, int, bytes | None]],
        accounts: dict[bytes, dict[str, Any]],
        dirty_added: Iterable[bytes],
        dirty_cleared: Iterable[bytes],
        boxes_set: dict[tuple[int, bytes], bytes],
        boxes_deleted: Iterable[tuple[int, bytes]],
        creatables: Iterable[tuple[int, str, bytes, int]],
        deleted_creatables: Iterable[tuple[int, int]],
    ) -> None:
        """Everything one block changes, in one transaction."""
        with self._lock:
            db = self._db
            db.execute("BEGIN")
            try:
                if block is not None:
                    db.execute("INSERT OR REPLACE INTO blocks VALUES (?, ?)", [last_round, block])
                db.executemany("INSERT OR REPLACE INTO txns VALUES (?, ?, ?, ?, ?, ?, ?)", txns)
                db.executemany(
                    "INSERT OR REPLACE INTO accounts VALUES (?, ?)",
                    [(addr, _pack(data)) for addr, data in accounts.items()],
                )
                db.executemany("DELETE FROM dirty WHERE addr = ?", [(a,) for a in dirty_cleared])
                db.executemany(
                    "INSERT OR IGNORE INTO dirty VALUES (?)", [(a,) for a in dirty_added]
                )
                db.executemany(
                    "INSERT OR REPLACE INTO boxes VALUES (?, ?, ?)",
                    [(app, name, value) for (app, name), value in boxes_set.items()],
                )
                db.executemany("DELETE FROM boxes WHERE app = ? AND name = ?", boxes_deleted)
                db.executemany(
                    "INSERT OR IGNORE INTO creatables VALUES (?, ?, ?, ?, NULL)", creatables
                )
                db.executemany(
                    "UPDATE creatables SET deleted = ? WHERE id = ?",
                    [(rnd, cid) for cid, rnd in deleted_creatables],
                )
                db.execute(
                    "INSERT OR REPLACE INTO meta VALUES ('last_round', ?)", [str(last_round)]
                )
                db.execute("COMMIT")
            except BaseException:
                db.execute("ROLLBACK")
                raise

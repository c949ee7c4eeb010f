"""The devnet's chain: blocks from the evaluator, the state the REST API reads, simulate.

Each accepted group becomes a block at once (dev mode), or groups gather for ``block_ms`` and go
into one block (batch mode), where a bad group is dropped and the others are evaluated again.

State the API serves comes from the evaluator's own output: after each block the binary prints
the latest data of the accounts its outer transactions name, and every box. Accounts that only
inner transactions touch (an app's account, an inner payment's receiver) are marked *dirty*, and
read again on demand by evaluating zero payments to them on a throw-away copy of the ledger.

One Chain owns its data directory (dirlock: a second one is refused at once). Damaged databases
are refused when the chain opens; a full disk, a crashed or stuck evaluator are answered as such
(faults) and leave the in-memory view, the index and the ledger agreeing: the index is written
before the view changes, and a block the ledger took while the index could not is indexed from
the ledger before the next one is made.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import re
import shutil
import sqlite3
import tempfile
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import msgpack

from . import faults, genesis, jig, views
from .boxes import AppBoxes, BoxIndex
from .codec import ZERO_ADDRESS, SignedTxn, address, app_address, pack, shape_problem, txid
from .dirlock import DataDirLock
from .faults import ServiceError
from .store import Store

MAX_TXN_LIFE = 1000
SPECULATION_S = 10.0
SPARE_IDLE_S = 60.0  # no spare evaluator is kept after this long without a block
BOXES = b"boxes"  # in the dirty set: the box view needs reading again
MIN_FEE = 1000
TXID_RE = re.compile(r"\b[A-Z2-7]{52}\b")
T = TypeVar("T")

log = logging.getLogger("devnet")


class RejectedError(Exception):
    """A transaction group the ledger refused; the text is go-algorand's."""


class NotFound(Exception):
    pass


@dataclass
class Pending:
    """A group waiting for its block (batch mode), or one that was refused."""

    stxns: list[SignedTxn]
    error: str | None = None


@dataclass
class Speculation:
    """A simulated block that sending the same signed group would make."""

    key: bytes
    generation: int
    ledger: Path
    output: jig.EvalOutput
    made: float = field(default_factory=time.time)


@dataclass
class ChainConfig:
    data_dir: Path
    block_ms: int = 0
    # With block_ms: a block every block_ms, empty or not, as a real network's rounds keep their
    # pace whatever the load (else a block only when groups wait, so that rounds run faster the
    # more is sent, and windows counted in rounds shrink in seconds under load).
    steady: bool = False
    n_accounts: int = 10
    algos_each: int = 1_000_000
    eval_timeout_s: float = jig.EVAL_TIMEOUT_S
    wait_for_block_s: float = 10.0  # status/wait-for-block-after answers by then at the latest


@dataclass
class _BlockEffects:
    rows: list[tuple[str, int, int, bytes, str, int, bytes | None]] = field(default_factory=list)
    touched: set[bytes] = field(default_factory=set)
    created: list[tuple[int, str, bytes, int]] = field(default_factory=list)
    deleted: list[tuple[int, int]] = field(default_factory=list)


def full_txn(txn: dict[str, Any], stxn_in_block: dict[str, Any], block: dict[str, Any]) -> dict:
    """A block's transaction with the genesis id and hash the block format strips."""
    restored = dict(txn)
    restored["gh"] = block.get("gh", genesis.GENESIS_HASH)
    if stxn_in_block.get("hgi"):
        restored["gen"] = block.get("gen", genesis.GENESIS_ID)
    return restored


def shown_signed_txn(stxn_in_block: dict[str, Any], block: dict[str, Any]) -> dict[str, Any]:
    out = {k: stxn_in_block[k] for k in views.SIGNED_TXN_FIELDS if k in stxn_in_block}
    out["txn"] = full_txn(stxn_in_block["txn"], stxn_in_block, block)
    return out


def group_txids(stxns: list[SignedTxn]) -> list[str]:
    return [s.txid for s in stxns]


def split_groups(stxns: list[SignedTxn]) -> list[list[SignedTxn]]:
    """Consecutive transactions with the same group id form a group (as the binary splits)."""
    groups: list[list[SignedTxn]] = []
    for st in stxns:
        grp = st.obj["txn"].get("grp")
        if groups and grp and groups[-1][0].obj["txn"].get("grp") == grp:
            groups[-1].append(st)
        else:
            groups.append([st])
    return groups


class Chain:
    """One devnet's ledger and everything the API reads from it. Thread-safe."""

    def __init__(self, config: ChainConfig) -> None:
        self.config = config
        self.data_dir = config.data_dir
        self.ledger_dir = self.data_dir / "ledger"
        self.data_dir.mkdir(parents=True, exist_ok=True)
        self._dir_lock = DataDirLock.acquire(self.data_dir)  # DataDirBusy: another devnet here
        self._ledger_ahead = False  # the ledger may hold a block the index has not taken yet
        self._write = threading.RLock()  # the ledger files: evals and scratch copies
        self._state = threading.Lock()  # the in-memory view below
        self._new_block = threading.Condition(self._state)
        self.internal = genesis.internal_key()
        self.accounts: dict[bytes, dict[str, Any]] = {}
        self.dirty: set[bytes] = set()
        self.boxes = BoxIndex()  # by app: reads do not grow with all boxes
        self.creatables: dict[int, tuple[str, bytes, int, int | None]] = {}
        self.last_round = 0
        self.last_header: dict[str, Any] = {}
        self.last_block_time = time.time()
        self._blocks: OrderedDict[int, dict[str, Any]] = OrderedDict()
        self._pool: OrderedDict[str, Pending] = OrderedDict()
        self._rejected: OrderedDict[str, Pending] = OrderedDict()
        self._queue: list[list[dict[str, Any]]] = []
        self._queue_event = threading.Event()
        self._stopping = threading.Event()
        self._block_thread: threading.Thread | None = None
        self._scratch_root = new_temp_dir("devnet-scratch-")
        self.speculation_root = self.data_dir / "scratch"  # beside the ledger: can replace it
        self._generation = 0  # counts changes of the real ledger
        self._speculation: Speculation | None = None
        self.stats = {
            "blocks_evaluated": 0,
            "blocks_promoted": 0,
            "scratch_evals": 0,
            "simulate_cache_hits": 0,
            "evaluator_runs": 0,  # runs of the binary on the real ledger
            "evaluator_s": 0.0,  # their wall time from the block's data to its output: its
            # floor grows with the ledger (devnet/README.md, "Speed"), which a load run shows
            "evaluator_starts": 0,  # spares started
            "spares_used": 0,
        }
        self._simulated: OrderedDict[tuple[int, bytes], dict[str, Any]] = OrderedDict()
        self.genesis_doc: dict[str, Any] = {}
        self._hold_fd: int | None = None
        self._spare: jig.Spare | None = None  # an evaluator waiting for the next block
        self._last_block_at = time.monotonic()
        self._spare_thread: threading.Thread | None = None
        try:
            jig.stop_orphan_spare(self.data_dir / jig.SPARE_FILE)
            wait = max(config.eval_timeout_s, jig.EVAL_TIMEOUT_S) + jig.LOCK_WAIT_MARGIN_S
            self._hold_fd = jig.ledger_hold(self.data_dir, wait)  # inherited by every run
            self._open()
        except BaseException:
            shutil.rmtree(self._scratch_root, ignore_errors=True)
            self._release_locks()
            raise
        if config.block_ms > 0:
            self._block_thread = threading.Thread(target=self._batch_loop, daemon=True)
            self._block_thread.start()
        if spares_wanted():
            with self._write:
                self._start_spare()
            self._spare_thread = threading.Thread(target=self._spare_loop, daemon=True)
            self._spare_thread.start()

    # -- life cycle ----------------------------------------------------------------------------
    def _open(self) -> None:
        self._finish_interrupted_swap()
        shutil.rmtree(self.speculation_root, ignore_errors=True)
        genesis_path = self.data_dir / "genesis.json"
        if not (self.ledger_dir / jig.BLOCK_DB).exists() or not genesis_path.exists():
            for name in ("index.sqlite", "index.sqlite-wal", "index.sqlite-shm"):
                (self.data_dir / name).unlink(missing_ok=True)
            self.store = Store(self.data_dir / "index.sqlite")
            self._create()
        else:
            self._check_databases(genesis_path)
            self.store = Store(self.data_dir / "index.sqlite")
        self.genesis_doc = json.loads(genesis_path.read_text())
        self.accounts = self.store.load_accounts()
        self.dirty = self.store.load_dirty()
        self.creatables = self.store.load_creatables()
        self.last_round = int(self.store.meta("last_round", "0") or 0)
        self.boxes = BoxIndex.from_items(self.store.load_boxes(), self.last_round)
        # The binary's own genesis accounts, which no transaction may have named yet.
        self.dirty |= {genesis.REWARDS_POOL, genesis.FEE_SINK} - set(self.accounts)
        self._recover()
        self._index_early_blocks()
        header = self.block(self.last_round) if self.last_round else {}
        self.last_header = {k: v for k, v in header.items() if k != "txns"}

    def _check_databases(self, genesis_path: Path) -> None:
        """Refuse to open damaged databases, naming the file and the way out: the evaluator
        would otherwise panic on every block. (A binary that a killed devnet left running on
        this ledger has finished: ``ledger_hold`` waited for it.)"""
        paths = [self.ledger_dir / jig.BLOCK_DB, self.ledger_dir / jig.TRACKER_DB]
        if (self.data_dir / "index.sqlite").exists():
            paths.append(self.data_dir / "index.sqlite")
        for path in paths:
            problem = faults.integrity_problem(path)
            if problem is not None:
                raise faults.LedgerDamaged(faults.damaged_message(path, self.data_dir, problem))
        try:
            json.loads(genesis_path.read_text())
        except (ValueError, UnicodeDecodeError) as exc:
            raise faults.LedgerDamaged(
                faults.damaged_message(genesis_path, self.data_dir, f"not JSON: {exc}")
            ) from None

    def _index_early_blocks(self) -> None:
        """The genesis block and round 1, which ``init`` makes before the index exists: algod
        serves them like any other round."""
        missing = [r for r in (0, 1) if r <= self.last_round and self.store.block(r) is None]
        if not missing:
            return
        db = sqlite3.connect(self.ledger_dir / jig.BLOCK_DB)
        try:
            for rnd in missing:
                row = db.execute("SELECT blkdata FROM blocks WHERE rnd = ?", [rnd]).fetchone()
                if row is not None:
                    block = jig.unpack_all(row[0])[0]
                    self.store.put_block(rnd, _packed(block))
        finally:
            db.close()

    def _create(self) -> None:
        accounts = genesis.genesis_accounts(self.config.n_accounts, self.config.algos_each)
        if self.ledger_dir.exists():
            shutil.rmtree(self.ledger_dir)
        output = genesis.create_ledger(self.ledger_dir, accounts, hold_fd=self._hold_fd)
        doc = genesis.genesis_document(accounts, int(output.block.get("ts", time.time())))
        seeded = {a.key.public: {"algo": a.microalgos} for a in accounts}
        seeded.update(output.accounts)
        self._apply(output.block, seeded, output.boxes)
        (self.data_dir / "genesis.json").write_text(json.dumps(doc, indent=1))

    def _recover(self) -> None:
        """Index blocks the ledger has but the index missed (a kill between the two writes, a
        full disk, an evaluator stopped at its time limit after it took the block)."""
        ledger_last = self._ledger_last_round()
        for rnd in range(self.last_round + 1, ledger_last + 1):
            self._apply(self._ledger_block(rnd), None, None)
        if ledger_last > self.last_round:
            raise RuntimeError("ledger recovery did not reach the ledger's last round")

    def _ledger_last_round(self) -> int:
        """Read only while no binary runs on the ledger: at start (``ledger_hold`` waited for
        any that a killed devnet left), later with ``_write`` held."""
        db = sqlite3.connect(self.ledger_dir / jig.BLOCK_DB)
        try:
            return int(db.execute("SELECT max(rnd) FROM blocks").fetchone()[0] or 0)
        finally:
            db.close()

    def _catch_up(self) -> None:
        """Must hold _write. Before a new block: index any block the ledger took while the
        index could not."""
        if not self._ledger_ahead:
            return
        try:
            self._recover()
        except ServiceError:
            raise
        except Exception as exc:
            raise self._fault(exc) from None
        self._ledger_ahead = False

    def _finish_interrupted_swap(self) -> None:
        """A kill during ``_promote`` can leave the new ledger as ``ledger.next`` (or the old
        one as ``ledger.prev``) with no ``ledger``: take the newest that is there."""
        nxt, prev = self.data_dir / "ledger.next", self.data_dir / "ledger.prev"
        if not self.ledger_dir.exists():
            for candidate in (nxt, prev):
                if (candidate / jig.BLOCK_DB).exists():
                    os.rename(candidate, self.ledger_dir)
                    break
        for leftover in (nxt, prev):
            shutil.rmtree(leftover, ignore_errors=True)

    def close(self) -> None:
        self._stopping.set()
        self._queue_event.set()
        if self._block_thread is not None:
            self._block_thread.join(timeout=30)
        if self._spare_thread is not None:
            self._spare_thread.join(timeout=30)
        with self._write:
            self._drop_spare()
            self.store.close()
            self._drop_speculation()
            shutil.rmtree(self._scratch_root, ignore_errors=True)
            shutil.rmtree(self.speculation_root, ignore_errors=True)
            self._release_locks()

    def _release_locks(self) -> None:
        if self._hold_fd is not None:
            os.close(self._hold_fd)
            self._hold_fd = None
        self._dir_lock.release()

    # -- blocks --------------------------------------------------------------------------------
    def block(self, rnd: int) -> dict[str, Any]:
        with self._state:
            cached = self._blocks.get(rnd)
        if cached is not None:
            return cached
        data = self.store.block(rnd) if 0 <= rnd <= self.last_round else None
        if data is None:
            raise NotFound(f"failed to retrieve information from the ledger: round {rnd} not found")
        block = jig.unpack_all(data)[0]
        self._cache_block(rnd, block)
        return block

    def _ledger_block(self, rnd: int) -> dict[str, Any]:
        """A block read from the ledger's own database (only while no binary runs: startup)."""
        db = sqlite3.connect(self.ledger_dir / jig.BLOCK_DB)
        try:
            row = db.execute("SELECT blkdata FROM blocks WHERE rnd = ?", [rnd]).fetchone()
        finally:
            db.close()
        if row is None:
            raise RuntimeError(f"the ledger has no block {rnd}")
        return jig.unpack_all(row[0])[0]

    def _cache_block(self, rnd: int, block: dict[str, Any]) -> None:
        """Keep recent decoded blocks (pending lookups read them), up to a transaction budget."""
        with self._state:
            self._blocks[rnd] = block
            while len(self._blocks) > 1 and (
                len(self._blocks) > 256
                or sum(len(b.get("txns") or []) for b in self._blocks.values()) > 20_000
            ):
                self._blocks.popitem(last=False)

    def _apply(
        self,
        block: dict[str, Any],
        reported: dict[bytes, dict[str, Any]] | None,
        boxes: dict[bytes, bytes] | None,
        txids: list[str] | None = None,
    ) -> None:
        """Take in a new block: index its transactions, refresh the view from the evaluator's
        output (``None`` when re-indexing after a crash: everything it touched is then dirty).
        ``txids``: the block's transaction ids when the caller knows them."""
        rnd = block.get("rnd", 0)
        effects = _BlockEffects()
        block_txns = block.get("txns") or []
        if txids is None or len(txids) != len(block_txns):
            txids = [txid(full_txn(st["txn"], st, block)) for st in block_txns]
        for intra, stxn in enumerate(block_txns):
            txn = stxn["txn"]
            tid = txids[intra]
            app = txn.get("apid") or stxn.get("apid") or 0
            note = txn.get("note")
            effects.rows.append((tid, rnd, intra, txn["snd"], txn["type"], app, note))
            self._walk(stxn, rnd, effects)
        if block.get("txns"):
            effects.touched.add(genesis.FEE_SINK)
        with self._state:
            changed_creatables = {
                cid: (kind, creator, created, None)
                for cid, kind, creator, created in effects.created
            }
            for cid, deleted_round in effects.deleted:
                entry = changed_creatables.get(cid) or self.creatables.get(cid)
                if entry is not None:
                    changed_creatables[cid] = (*entry[:3], deleted_round)
            fresh = dict(reported or {})
            boxes_set: dict[tuple[int, bytes], bytes] = {}
            boxes_deleted: list[tuple[int, bytes]] = []
            if boxes is None:
                effects.touched.add(BOXES)
            else:
                boxes_set, boxes_deleted = self.boxes.diff(boxes)
            fresh_keys = set(fresh) | (set() if boxes is None else {BOXES})
            newly_dirty = effects.touched - fresh_keys
            cleared = self.dirty & fresh_keys
            try:  # the index first: if it cannot take the block, the view stays as it was
                self.store.write_block(
                    rnd,
                    _packed(block),
                    effects.rows,
                    fresh,
                    newly_dirty,
                    cleared,
                    boxes_set,
                    boxes_deleted,
                    effects.created,
                    effects.deleted,
                )
            except Exception as exc:
                self._ledger_ahead = True  # the ledger has the block; the next one indexes it
                if faults.is_full_error(exc):
                    raise faults.StorageFull(faults.full_message(self.data_dir)) from None
                raise
            self.creatables.update(changed_creatables)
            self.boxes.apply(boxes_set, boxes_deleted, rnd)
            self.accounts.update(fresh)
            self.dirty = (self.dirty - cleared) | newly_dirty
            self.last_round = rnd
            self.last_header = {k: v for k, v in block.items() if k != "txns"}
            self.last_block_time = time.time()
            self._generation += 1
            self._new_block.notify_all()
        self._cache_block(rnd, block)

    def _walk(self, stxn: dict[str, Any], rnd: int, fx: _BlockEffects) -> None:
        """Collect what a transaction (and its inner ones) touched, created and deleted."""
        txn = stxn.get("txn", {})
        for key in views.ADDRESS_FIELDS:
            value = txn.get(key)
            if isinstance(value, bytes) and len(value) == 32:
                fx.touched.add(value)
        fx.touched.update(a for a in txn.get("apat") or [] if isinstance(a, bytes))
        sender = txn.get("snd", ZERO_ADDRESS)
        kind = txn.get("type")
        if kind == "appl":
            app = txn.get("apid") or stxn.get("apid") or 0
            if app:
                fx.touched.add(app_address(app))
                if app in self.creatables:  # its global state lives in the creator's account
                    fx.touched.add(self.creatables[app][1])
            if stxn.get("apid"):
                fx.created.append((stxn["apid"], "app", sender, rnd))
            if txn.get("apan") == 5 and txn.get("apid"):
                fx.deleted.append((txn["apid"], rnd))
        elif kind == "acfg":
            if stxn.get("caid"):
                fx.created.append((stxn["caid"], "asset", sender, rnd))
            asset_id = txn.get("caid")
            if asset_id:
                if asset_id in self.creatables:
                    fx.touched.add(self.creatables[asset_id][1])
                if not txn.get("apar"):
                    fx.deleted.append((asset_id, rnd))
        for inner_stxn in (stxn.get("dt") or {}).get("itx") or []:
            self._walk(inner_stxn, rnd, fx)

    # -- submitting ----------------------------------------------------------------------------
    def check_basics(self, stxns: list[SignedTxn]) -> None:
        """The checks whose go-algorand message names no transaction, done before the binary."""
        next_round = self.last_round + 1
        for st in stxns:
            txn = st.obj["txn"]
            tid = st.txid
            problem = shape_problem(st.obj)
            if problem:
                raise RejectedError(f"transaction {tid}: {problem}")
            gh = txn.get("gh")
            if gh != genesis.GENESIS_HASH:
                got = address(gh) if isinstance(gh, bytes) and len(gh) == 32 else "empty"
                raise RejectedError(
                    f"transaction {tid}: tx.GenesisHash <{got}> does not match expected "
                    f"<{address(genesis.GENESIS_HASH)}>"
                )
            gen = txn.get("gen")
            if gen and gen != genesis.GENESIS_ID:
                raise RejectedError(
                    f"transaction {tid}: tx.GenesisID <{gen}> does not match expected "
                    f"<{genesis.GENESIS_ID}>"
                )
            fv, lv = txn.get("fv", 0), txn.get("lv", 0)
            if lv < fv or lv - fv > MAX_TXN_LIFE:
                raise RejectedError(
                    f"transaction {tid}: transaction window size excessive: "
                    f"{lv - fv} > {MAX_TXN_LIFE}"
                    if lv >= fv
                    else f"transaction {tid}: transaction invalid range ({fv}--{lv})"
                )
            if not fv <= next_round <= lv:
                raise RejectedError(
                    f"transaction {tid}: txn dead: round {next_round} outside of {fv}--{lv}"
                )

    def submit(self, stxns: list[SignedTxn]) -> str:
        """Accept a signed group (or several): returns the first transaction's id.

        Dev mode evaluates it as a block before returning and raises RejectedError with
        go-algorand's text; batch mode queues it (its fate shows in ``pending``)."""
        if not stxns:
            raise RejectedError("empty transaction list")
        try:
            self.check_basics(stxns)
        except RejectedError as exc:
            raise RejectedError(f"TransactionPool.Remember: {exc}") from None
        groups = split_groups(stxns)
        first = stxns[0].txid
        if self.config.block_ms <= 0:
            with self._write:
                speculation = self._take_speculation(stxns)
                if speculation is not None:
                    self._promote(speculation)
                    return first
                errors = self._make_block(groups)
            if errors:
                raise RejectedError("TransactionPool.Remember: " + next(iter(errors.values())))
            return first
        with self._state:
            for group in groups:
                pending = Pending(group)
                for tid in group_txids(group):
                    if tid in self._pool:
                        raise RejectedError(f"transaction already in pool: {tid}")
                for tid in group_txids(group):
                    self._pool[tid] = pending
            self._queue.extend(groups)
        self._queue_event.set()
        return first

    def _batch_loop(self) -> None:
        interval = self.config.block_ms / 1000
        next_block = time.monotonic() + interval
        while not self._stopping.is_set():
            if self.config.steady:
                if self._stopping.wait(max(next_block - time.monotonic(), 0.0)):
                    break
                # A block that took longer than the interval delays the next one, as a loaded
                # network's rounds slow down; the pace is never made up with a burst of blocks.
                next_block = max(next_block + interval, time.monotonic())
            else:
                self._queue_event.wait(timeout=0.5)
                if self._stopping.is_set():
                    break
                time.sleep(interval)
            with self._state:
                groups, self._queue = self._queue, []
                self._queue_event.clear()
            if not groups:
                if self.config.steady:
                    self.advance(1)
                continue
            with self._write:
                before = self.last_round
                try:
                    errors = self._make_block(groups)
                except Exception as exc:  # the binary crashed: refuse the batch, keep serving
                    errors = {
                        i: f"devnet could not evaluate the block: {exc}" for i in range(len(groups))
                    }
            if self.config.steady and self.last_round == before:
                self.advance(1)  # every group failed: the round still comes
            with self._state:
                for i, group in enumerate(groups):
                    ids = group_txids(group)
                    pending = self._pool.get(ids[0])
                    for tid in ids:
                        self._pool.pop(tid, None)
                    if i in errors and pending is not None:
                        pending.error = errors[i]
                        for tid in ids:
                            self._remember_rejected(tid, pending)

    def _remember_rejected(self, tid: str, pending: Pending) -> None:
        self._rejected[tid] = pending
        while len(self._rejected) > 10_000:
            self._rejected.popitem(last=False)

    def _make_block(self, groups: list[list[SignedTxn]]) -> dict[int, str]:
        """Must hold _write. Evaluate the groups as one block, dropping any that fail;
        returns {group index: go-algorand error} for the dropped ones."""
        errors: dict[int, str] = {}
        remaining = list(range(len(groups)))
        ids = {i: group_txids(groups[i]) for i in remaining}
        while remaining:
            data = b"".join(st.raw for i in remaining for st in groups[i])
            try:
                output = self._evaluate_block(data)
            except jig.JigError as exc:
                message = str(exc)
                named = set(TXID_RE.findall(message))
                bad = next((i for i in remaining if named & set(ids[i])), None)
                if bad is None:
                    if len(remaining) == 1:
                        bad = remaining[0]
                    else:  # the message names no transaction: one block per group
                        for i in list(remaining):
                            alone = self._make_block([groups[i]])
                            if alone:
                                errors[i] = alone[0]
                        return errors
                errors[bad] = self.go_error(message, groups[bad])
                remaining.remove(bad)
                continue
            if output is not None:  # None: the block went in, and was indexed from the ledger
                known = [st.txid for i in remaining for st in groups[i]]
                self._apply(output.block, output.accounts, output.boxes, known)
            self.stats["blocks_evaluated"] += 1
            break
        return errors

    def _evaluate_block(self, data: bytes) -> jig.EvalOutput | None:
        """Must hold _write. The next block of the real ledger, or JigError (the ledger's
        verdict), or a ServiceError. None when the run failed after the block went in (it is
        then indexed from the ledger itself)."""
        self._catch_up()
        faults.check_room(self.data_dir)
        before = self.last_round
        spare = self._take_spare()
        self.stats["evaluator_runs"] += 1
        started = time.perf_counter()
        try:
            return jig.evaluate(
                self.ledger_dir,
                data,
                timeout=self.config.eval_timeout_s,
                hold_fd=self._hold_fd,
                spare=spare,
            )
        except jig.JigError:
            raise
        except Exception as exc:
            self._ledger_ahead = True
            fault = self._fault(exc)
        finally:
            self.stats["evaluator_s"] += time.perf_counter() - started
            self._last_block_at = time.monotonic()
            self._start_spare()
        with contextlib.suppress(ServiceError):
            self._catch_up()
        if self.last_round > before:
            return None
        raise fault

    # -- the spare evaluator -------------------------------------------------------------------
    # Go's start-up and the ledger's open are most of a small block: a spare evaluator does them
    # before the next group arrives (jig.Spare). Only the real ledger has one, and anything else
    # that changes the ledger's files (a promoted simulate, closing) discards it first.
    def _take_spare(self) -> jig.Spare | None:
        """Must hold _write. The waiting spare if it can make the next block."""
        spare, self._spare = self._spare, None
        if spare is not None and not spare.fresh():
            spare.discard()
            return None
        if spare is not None:
            self.stats["spares_used"] += 1
        return spare

    def _start_spare(self) -> None:
        """Must hold _write."""
        if self._spare is not None or self._stopping.is_set() or not spares_wanted():
            return
        if not (self.ledger_dir / jig.BLOCK_DB).exists():
            return
        try:
            self._spare = jig.Spare(
                self.ledger_dir,
                self.config.eval_timeout_s,
                self._hold_fd,
                self.data_dir / jig.SPARE_FILE,
            )
            self.stats["evaluator_starts"] += 1
        except Exception as exc:  # only an optimisation: the next block starts its own
            log.debug("no spare evaluator: %s", exc)

    def _drop_spare(self) -> None:
        """Must hold _write."""
        spare, self._spare = self._spare, None
        if spare is not None:
            spare.discard()

    def _spare_loop(self) -> None:
        """Keep the spare young (its block's timestamp is its start) while blocks come, and
        let it go after a minute without any: an idle devnet then costs nothing."""
        period = jig.SPARE_MAX_AGE_S / 2
        while not self._stopping.wait(period):
            if not self._write.acquire(blocking=False):
                continue  # a block is being made: it starts the next spare itself
            try:
                spare = self._spare
                if spare is not None and not spare.fresh():
                    self._drop_spare()
                recent = time.monotonic() - self._last_block_at < SPARE_IDLE_S
                if recent and not self._stopping.is_set():
                    self._start_spare()
            finally:
                self._write.release()

    def _fault(self, exc: BaseException) -> ServiceError:
        """What a failed evaluation or index write is, for the client: a full disk, a damaged
        ledger, a stuck evaluator, or a crash of the evaluator. Never the client's fault."""
        if isinstance(exc, ServiceError):
            return exc
        text = str(exc)
        room = faults.MIN_FREE_BYTES
        with contextlib.suppress(OSError):
            room = faults.free_bytes(self.data_dir)
        if faults.is_full_error(exc) or faults.looks_full(text) or room < faults.MIN_FREE_BYTES:
            return faults.StorageFull(faults.full_message(self.data_dir))
        if faults.looks_damaged(text):
            detail = text.splitlines()[0].rsplit("panic: ", 1)[-1][:200]
            return faults.LedgerDamaged(faults.damaged_while_running(self.data_dir, detail))
        if isinstance(exc, jig.JigTimeout):
            return faults.EvaluatorStuck(f"{text}; the devnet carries on")
        return ServiceError(
            f"the evaluator failed ({text.splitlines()[0][:200] if text else exc!r})"
        )

    def evaluate_scratch(self, ledger: Path, data: bytes) -> jig.EvalOutput:
        """A block on a throw-away copy of the ledger: JigError, or a ServiceError."""
        try:
            return jig.evaluate(ledger, data, timeout=self.config.eval_timeout_s)
        except jig.JigError:
            raise
        except Exception as exc:
            raise self._fault(exc) from None

    def go_error(self, message: str, group: list[SignedTxn]) -> str:
        """go-algorand names the app in a logic error's details (``app=<id>, pc=<n>``), which
        algokit-utils uses to find the failing app; this build of the evaluator does not."""
        if "Details: " not in message or "app=" in message:
            return message
        named = TXID_RE.findall(message)
        for pos, st in enumerate(group):
            if named and st.txid == named[0]:
                txn = st.obj["txn"]
                app = txn.get("apid") or (self.last_header.get("tc", 0) + 1 + pos)
                return message.replace("Details: ", f"Details: app={app}, ", 1)
        return message

    def advance(self, n: int) -> int:
        """Make ``n`` empty blocks; returns the new last round."""
        with self._write:
            for _ in range(n):
                output = self._evaluate_block(b"")
                if output is not None:
                    self._apply(output.block, output.accounts, output.boxes)
        return self.last_round

    # -- reads ---------------------------------------------------------------------------------
    def wait_for_block_after(self, rnd: int, timeout: float) -> int:
        """Wait until the chain is past ``rnd``, or until any new block: blocks come only when
        transactions do, and py-algorand-sdk's confirmation loop asks for one round more than
        the block its transaction is in."""
        deadline = time.time() + timeout
        with self._new_block:
            start = self.last_round
            while self.last_round <= rnd and self.last_round == start:
                left = deadline - time.time()
                if left <= 0:
                    break
                self._new_block.wait(left)
            return self.last_round

    def account_data(self, addr: bytes) -> tuple[dict[str, Any], int]:
        with self._state:
            stale = addr in self.dirty
        if stale:
            self.refresh()
        with self._state:
            return dict(self.accounts.get(addr, {})), self.last_round

    def app(self, app_id: int) -> tuple[bytes, dict[str, Any]]:
        entry = self.creatables.get(app_id)
        if entry is None or entry[0] != "app":
            raise NotFound("application does not exist")
        data, _ = self.account_data(entry[1])
        params = (data.get("appp") or {}).get(app_id)
        if params is None:
            raise NotFound("application does not exist")
        return entry[1], params

    def asset(self, asset_id: int) -> tuple[bytes, dict[str, Any]]:
        entry = self.creatables.get(asset_id)
        if entry is None or entry[0] != "asset":
            raise NotFound("asset does not exist")
        data, _ = self.account_data(entry[1])
        params = (data.get("apar") or {}).get(asset_id)
        if params is None:
            raise NotFound("asset does not exist")
        return entry[1], params

    def _fresh_boxes(self) -> None:
        with self._state:
            stale = BOXES in self.dirty
        if stale:
            self.refresh()

    def read_app_boxes(self, app_id: int, read: Callable[[AppBoxes, int], T]) -> T:
        """``read(one app's boxes, the round)``, run while no block changes them: a page of
        names costs its own size, not the app's, let alone the ledger's."""
        self._fresh_boxes()
        with self._state:
            return read(self.boxes.app(app_id), self.last_round)

    def box(self, app_id: int, name: bytes) -> tuple[bytes | None, int]:
        """One box's value (None: no such box) and the round, in time independent of how many
        boxes the ledger holds."""
        self._fresh_boxes()
        with self._state:
            return self.boxes.get(app_id, name), self.last_round

    def pool(self, limit: int = 0) -> tuple[list[dict[str, Any]], int]:
        """The signed transactions waiting for their block, in the order they came (algod's
        `GET /v2/transactions/pending`: at most `limit` of them, 0 for all), and how many wait."""
        with self._state:
            groups, seen = [], set()
            for waiting in self._pool.values():  # a group is filed under each of its ids
                if id(waiting) not in seen and waiting.error is None:
                    seen.add(id(waiting))
                    groups.append(waiting)
        stxns = [views.json_value(s.obj) for waiting in groups for s in waiting.stxns]
        return (stxns[:limit] if limit > 0 else stxns), len(stxns)

    def pending(self, tid: str) -> dict[str, Any]:
        """The PendingTransactionResponse of a queued, refused or confirmed transaction."""
        with self._state:
            waiting = self._pool.get(tid) or self._rejected.get(tid)
        if waiting is not None:
            stxn = next(s for s in waiting.stxns if s.txid == tid)
            return {"pool-error": waiting.error or "", "txn": views.json_value(stxn.obj)}
        location = self.store.txn_location(tid)
        if location is None:
            raise NotFound("txn does not exist")
        rnd, intra = location
        block = self.block(rnd)
        stxn = block["txns"][intra]
        return views.txn_result(stxn, shown_signed_txn(stxn, block), confirmed_round=rnd)

    def confirmed_txn(self, rnd: int, intra: int) -> tuple[dict[str, Any], dict[str, Any]]:
        block = self.block(rnd)
        return block["txns"][intra], block

    # -- scratch evaluations -------------------------------------------------------------------
    def scratch_copy(self, root: Path | None = None) -> tuple[Path, int]:
        """A throw-away copy of the ledger, and the ledger generation it was copied at."""
        root = root or self._scratch_root
        try:
            root.mkdir(parents=True, exist_ok=True)
            scratch = Path(tempfile.mkdtemp(dir=root))
            with self._write:
                try:
                    jig.copy_ledger(self.ledger_dir, scratch)
                except BaseException:
                    shutil.rmtree(scratch, ignore_errors=True)
                    raise
                return scratch, self._generation
        except OSError as exc:
            raise self._fault(exc) from None

    # A successful simulate of a fully signed group is the very block that sending the group
    # next would make. Kept for a few seconds, it replaces a second evaluation: algokit-utils
    # simulates before every app call and then sends the same signed bytes.
    def keep_speculation(self, speculation: Speculation) -> None:
        with self._write:
            self._drop_speculation()
            if speculation.generation == self._generation:
                self._speculation = speculation
            else:
                shutil.rmtree(speculation.ledger, ignore_errors=True)

    def _drop_speculation(self) -> None:
        if self._speculation is not None:
            shutil.rmtree(self._speculation.ledger, ignore_errors=True)
            self._speculation = None

    def _take_speculation(self, stxns: list[SignedTxn]) -> Speculation | None:
        """Must hold _write."""
        spec = self._speculation
        if spec is None:
            return None
        fresh = spec.generation == self._generation and time.time() - spec.made < SPECULATION_S
        if fresh and spec.key == b"".join(st.raw for st in stxns):
            self._speculation = None
            return spec
        if not fresh:
            self._drop_speculation()
        return None

    def _promote(self, spec: Speculation) -> None:
        """Must hold _write. Make the speculated ledger the real one, crash-safely: the swap
        is two renames, and ``_finish_interrupted_swap`` completes a half-done one."""
        self._catch_up()
        faults.check_room(self.data_dir)
        self._drop_spare()
        for name in os.listdir(spec.ledger):
            _fsync(spec.ledger / name)
        nxt, prev = self.data_dir / "ledger.next", self.data_dir / "ledger.prev"
        shutil.rmtree(nxt, ignore_errors=True)
        shutil.rmtree(prev, ignore_errors=True)
        os.rename(spec.ledger, nxt)
        os.rename(self.ledger_dir, prev)
        os.rename(nxt, self.ledger_dir)
        _fsync(self.data_dir)
        shutil.rmtree(prev, ignore_errors=True)
        output = spec.output
        self._apply(output.block, output.accounts, output.boxes)
        self.stats["blocks_promoted"] += 1
        self._last_block_at = time.monotonic()
        self._start_spare()

    def refresh(self) -> None:
        """Read the dirty accounts (and boxes) again, by evaluating a zero payment to each on a
        copy of the ledger."""
        with self._write:
            with self._state:
                targets = sorted(a for a in self.dirty if len(a) == 32)
                want_boxes = BOXES in self.dirty
            if not targets and not want_boxes:
                return
            scratch, _ = self.scratch_copy()
            try:
                fresh: dict[bytes, dict[str, Any]] = {}
                boxes: dict[bytes, bytes] | None = None
                for start in range(0, max(len(targets), 1), 4000):
                    chunk = targets[start : start + 4000]
                    output = self.evaluate_scratch(scratch, self._probe_txns(chunk))
                    for addr in chunk:
                        data = output.accounts.get(addr, {})
                        if addr == genesis.FEE_SINK:
                            data = dict(data, algo=data.get("algo", 0) - MIN_FEE * len(chunk))
                        fresh[addr] = data
                    boxes = output.boxes
            finally:
                shutil.rmtree(scratch, ignore_errors=True)
            with self._state:
                fresh.pop(self.internal.public, None)
                self.accounts.update(fresh)
                cleared = set(fresh) | ({BOXES} if boxes is not None else set())
                self.dirty -= cleared
                changed: dict[tuple[int, bytes], bytes] = {}
                deleted: list[tuple[int, bytes]] = []
                if boxes is not None:
                    changed, deleted = self.boxes.diff(boxes)
                    self.boxes.apply(changed, deleted, self.last_round)
                try:
                    self.store.write_block(
                        self.last_round, None, [], fresh, [], cleared, changed, deleted, [], []
                    )
                except Exception as exc:  # only a cache: the index keeps them dirty (read
                    if not faults.is_full_error(exc):  # again after a restart)
                        raise
                    log.warning("disk full: refreshed accounts kept in memory only")

    def _probe_txns(self, targets: Iterable[bytes]) -> bytes:
        nxt = self.last_round + 1
        out = []
        for i, addr in enumerate(targets):
            txn = {
                "fee": MIN_FEE,
                "fv": nxt,
                "gen": genesis.GENESIS_ID,
                "gh": genesis.GENESIS_HASH,
                "lv": nxt + 10,
                "note": f"devnet probe {time.time_ns()} {i}".encode(),
                "rcv": addr,
                "snd": self.internal.public,
                "type": "pay",
            }
            out.append(pack(self.internal.signed(txn)))
        return b"".join(out)


def spares_wanted() -> bool:
    """Spare evaluators need private mount namespaces; ``DEVNET_NO_SPARE=1`` turns them off
    (to measure what they save)."""
    return not os.environ.get("DEVNET_NO_SPARE") and jig.namespaces_work()


def _packed(block: dict[str, Any]) -> bytes:
    return msgpack.packb(block, use_bin_type=True, unicode_errors="surrogateescape")


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _shm_ok() -> bool:
    return os.path.isdir("/dev/shm") and os.access("/dev/shm", os.W_OK)


def new_temp_dir(prefix: str) -> Path:
    """A temporary directory in memory (/dev/shm) where there is one, named after this
    process; directories of processes that died without cleaning up are removed first."""
    base = Path("/dev/shm") if _shm_ok() else Path(tempfile.gettempdir())
    for old in base.glob(f"{prefix}*"):
        pid = old.name[len(prefix) :].split("-")[0]
        if pid.isdigit() and not _alive(int(pid)):
            shutil.rmtree(old, ignore_errors=True)
    return Path(tempfile.mkdtemp(prefix=f"{prefix}{os.getpid()}-", dir=base))


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        return Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0] != "Z"
    except OSError:
        return True

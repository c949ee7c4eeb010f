"""The dashboard's service: one orderer agent, the market's history, the robots' status files.

A background thread does what the `orderer follow` command does (the agent's `step`: open the
next job of a sequential order, close auctions, validate deliveries, reclaim) and reads the
market's new events from the chain into a `MarketHistory`. Web requests read snapshots of both
and never wait for the chain except when they act (quote, order, accept), which take the agent's
lock: the agent is one object with one state file, and only one thread works it at a time.

Everything shown comes from the chain (boxes, blocks, asset parameters), the content store
(fetched by CID and verified) or the robots' own status files.
"""

from __future__ import annotations

import contextlib
import copy
import logging
import threading
import time
from collections import deque
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents.make_or_buy import CellDecision, Decision, Order
from agents.market_view import MapInfo, fetch_map, verify_map_content
from agents.orderer.state import JobState, OrderRecord
from agents.site import Site
from market.client import Status, Windows
from market.content import ContentStoreError
from market.events import EventFollower
from sim.grid import GridError, LocalFrame
from ui import money, selling
from ui.area import Area, area_around, site_area, site_frame
from ui.cells import STATES, cell_states
from ui.disputes import DisputeReader, audit_spots, dispute_json, rejection_terms
from ui.history import MarketHistory, Outcome
from ui.orderer import DashboardOrderer
from ui.robots import STALE_S, read_robots
from ui.site_view import SiteView
from ui.standing import StandingBook

log = logging.getLogger("ui")

MICRO = 1_000_000


class ActionError(Exception):
    """An action the market or the orderer refused; `status` is the HTTP status to answer."""

    def __init__(
        self,
        status: int,
        message: str,
        details: list[str] | None = None,
        extra: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(message)
        self.status = status
        self.details = details or []
        self.extra = extra or {}  # more fields of the error's JSON (the cells nobody serves)


@dataclass(frozen=True)
class OrderRequest:
    order: Order
    mode: str
    windows: Windows
    auto_accept: bool
    anyway: bool = False  # also open jobs for cells nobody serves (the person confirmed it)


class Dashboard:
    def __init__(
        self,
        agent: DashboardOrderer,
        site: Site | None = None,
        robots_dir: Path | None = None,
        network: dict[str, Any] | None = None,
        history_rounds: int = 5000,
        poll_s: float = 0.3,
    ) -> None:
        self.agent = agent
        self.market = agent.market
        self.algorand = agent.algorand
        self.store = agent.store
        self.site = site
        self.robots_dir = robots_dir
        self.network = dict(network or {})
        self.poll_s = poll_s
        self.default_centre: int | None = None  # the area's centre when there is no site
        self.grid = self.market.goldberg_grid()
        self.site_cells = sorted(site.cell_ids) if site is not None else []
        self.site_frame: LocalFrame | None = (
            site_frame(self.grid, self.site_cells) if self.site_cells else None
        )
        self.lock = threading.RLock()  # the agent: one thread at a time
        self._view = threading.Lock()  # the snapshots below
        self.history = MarketHistory()
        self.followed = EventFollower(
            self.algorand, self.market.app_id, lookback_rounds=history_rounds
        )
        self.followed.max_blocks_per_poll = 100
        self.history_from = self.followed.next_round
        self.last_round = int(self.algorand.client.algod.status()["last-round"])
        self.activity: deque[dict[str, Any]] = deque(maxlen=200)
        self.last_error = ""
        self._orders: list[dict[str, Any]] = []
        self._queued: set[int] = set()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._balance: tuple[float, dict[str, int]] = (0.0, {})
        self._distances: dict[int, float | None] = {}  # map NFT -> metres its robot drove
        self.site_view = SiteView(self)
        self.dispute_reader = DisputeReader(self.algorand, self.market, self.store)
        self.standing = StandingBook(self.market)
        with self.lock:
            self._snapshot_orders()

    # ------------------------------------------------------------------ background work

    def start(self) -> Dashboard:
        self._thread = threading.Thread(target=self._run, name="dashboard-follow", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=10)

    def _run(self) -> None:
        while not self._stop.is_set():
            self.refresh()
            self._stop.wait(self.poll_s)

    def refresh(self) -> None:
        """One pass: new events into the history, then one step of the orderer agent."""
        try:
            self.read_events()
            with self.lock:
                for action in self.agent.step():
                    self.note(action)
                self._snapshot_orders()
            self.last_error = ""
        except Exception as exc:  # the chain unreachable, say: show it, keep trying
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:300]
            if first != self.last_error:
                log.warning("refresh failed: %s", first)
            self.last_error = first

    def read_events(self) -> int:
        """Read blocks up to the chain's last round, a hundred at a time, each batch applied
        as soon as it is read (a long history fills in while the page shows its progress)."""
        seen = 0
        while not self._stop.is_set():
            target = int(self.algorand.client.algod.status()["last-round"])
            events = self.followed.poll()
            with self._view:
                for ev in events:
                    self.history.apply(ev.round, ev.name, ev.args)
                self.last_round = max(self.last_round, self.followed.next_round - 1)
            seen += len(events)
            if self.followed.next_round > target:
                return seen
        return seen

    def caught_up(self) -> bool:
        """True once the history has been read up to the chain's last round."""
        return self.followed.next_round > int(self.algorand.client.algod.status()["last-round"])

    def note(self, text: str) -> None:
        if text:
            self.activity.appendleft({"time": time.time(), "text": text})

    # ------------------------------------------------------------------ snapshots

    def _snapshot_orders(self) -> None:
        """The agent's orders as JSON (caller holds `self.lock`)."""
        orders = [self._order_json(r) for r in reversed(self.agent.state.orders)]
        queued = set()
        for r in self.agent.state.orders:
            if not r.done:
                queued.update(r.to_make)
                queued.update(int(c) for c in r.creating)
        with self._view:
            self._orders, self._queued = orders, queued

    def _order_json(self, record: OrderRecord) -> dict[str, Any]:
        decisions = {d["cell_id"]: d for d in record.decisions}
        cells = []
        for cell in record.cells:
            key = str(cell)
            entry: dict[str, Any] = {"cell_id": cell, "decision": decisions.get(cell)}
            if key in record.purchases:
                p = record.purchases[key]
                entry.update(kind="bought", asset=p["asset"], price=p["price"])
                entry["tx"] = self.agent.txbook.of_asset(int(p["asset"]))
            elif key in record.jobs:
                job = self.agent.state.jobs[str(record.jobs[key])]
                entry.update(kind="job", job=self._job_json(job))
            elif cell in record.to_make or key in record.creating:
                entry.update(kind="queued")
            else:
                entry.update(kind=decisions.get(cell, {}).get("decision", "none"))
            cells.append(entry)
        return {
            "order_id": record.order_id,
            "mode": record.mode,
            "auto_accept": not self.agent.policy.is_manual(record.order_id),
            "resolution_m": record.resolution_m,
            "min_coverage_permille": record.min_coverage_permille,
            "max_price_microalgo": record.max_price_microalgo,
            "windows": dict(record.windows),
            "created_time": record.created_time,
            "done": record.done,
            "cells": cells,
        }

    def _job_json(self, job: Any) -> dict[str, Any]:
        data = asdict(job)
        data["awaiting_acceptance"] = self.agent.awaiting_acceptance(job)
        data["tx"] = self.agent.txbook.of_job(job.job_id)
        return data

    # ------------------------------------------------------------------ reading

    def area(self, centre: int | None = None, rings: int | None = None) -> Area:
        """The site and a ring around it by default; else the cells around `centre`."""
        if centre is None and self.site_cells:
            return site_area(self.grid, self.site_cells, 1 if rings is None else rings)
        centre = self.default_centre if centre is None else centre
        if centre is None:
            raise ActionError(400, "this dashboard has no site: name a cell (centre=ID)")
        return area_around(self.grid, centre, 3 if rings is None else rings, self.site_cells)

    def orders(self) -> list[dict[str, Any]]:
        """Our orders, newest first, each job with its auction phase from the chain."""
        with self._view:
            last = self.last_round
            orders = copy.deepcopy(self._orders)
            phases = {j.job_id: j.phase(last) for j in self.history.jobs.values()}
        for order in orders:
            for c in order["cells"]:
                if c.get("job"):
                    c["job"]["phase"] = phases.get(c["job"]["job_id"], c["job"]["state"])
        return orders

    def state(self, area: Area) -> dict[str, Any]:
        with self._view:
            last = self.last_round
            cells = cell_states(self.history, last, self._queued)
        spots = [s for s in (self._audit_spots(area, job) for job in self._disputed()) if s]
        return {
            "audit_spots": spots,
            "round": last,
            "cells": {
                str(k): {**v.to_json(), "mine": bool(v.asset and self.site_view.is_mine(v.asset))}
                for k, v in cells.items()
            },
            "robots": self.robots(area),
            "orders": self.orders(),
            "activity": list(self.activity)[:40],
            "error": self.last_error,
            "history": self.history_progress(),
        }

    # ------------------------------------------------------------------ disputes, reputation

    def _disputed(self) -> list[Any]:
        """Copies of the jobs with a dispute, newest first (read outside the view lock)."""
        with self._view:
            return [
                copy.deepcopy(j)
                for j in sorted(self.history.jobs.values(), key=lambda j: -j.job_id)
                if j.dispute is not None
            ]

    def _audit_spots(self, area: Area, job: Any) -> dict[str, Any] | None:
        rules = self.market.dispute_rules
        scores = self.dispute_reader.scores(job.dispute)
        try:
            return audit_spots(self.grid, area, job, int(rules.spots), int(rules.spot_pass), scores)
        except GridError:
            return None

    def disputes(self) -> list[dict[str, Any]]:
        """Every dispute of the market: stage and deadline from its box while it is live, the
        rest from its events, the evidence from the content store."""
        names, last = self.names(), self.last_round
        out = []
        for job in self._disputed():
            entry = dispute_json(self.dispute_reader, job, last, names)
            entry["orderer_reputation"] = self.orderer_standing(job.dispute.orderer)
            entry["winner_reputation"] = self.provider_standing(job.winner)
            out.append(entry)
        return out

    def dispute_document(self, job_id: int, which: str) -> bytes:
        """The orderer's evidence or the auditor's report, fetched by the CID the chain names
        and verified against it."""
        with self._view:
            job = self.history.jobs.get(job_id)
            dispute = copy.deepcopy(job.dispute) if job is not None else None
        if dispute is not None:
            digest = dispute.evidence if which == "evidence" else dispute.report
        else:  # the events not read yet (or before the history): the live box names both
            box = self.market.dispute(job_id)
            if box is None:
                raise ActionError(404, f"job {job_id} has no dispute (since round "
                                  f"{self.history_from})")  # fmt: skip
            raw = box.evidence if which == "evidence" else box.report
            digest = bytes(raw).hex() if which == "evidence" or box.reported else ""
        if not digest:
            raise ActionError(404, f"job {job_id}: no audit report yet")
        data, why = self.dispute_reader.document(digest)
        if data is None:
            raise ActionError(502, why)
        return data

    def provider_standing(self, address: str) -> dict[str, Any] | None:
        """A provider's reputation, read again from its box once new events were read."""
        return self.standing.provider(address, self.history.events_seen)

    def orderer_standing(self, address: str) -> dict[str, Any] | None:
        return self.standing.orderer(address, self.history.events_seen)

    def orderers(self) -> list[dict[str, Any]]:
        """Every orderer the market's jobs name, with its rejection record."""
        names = self.names()
        with self._view:
            seen = sorted({j.orderer for j in self.history.jobs.values() if j.orderer})
            jobs = {a: sum(1 for j in self.history.jobs.values() if j.orderer == a) for a in seen}
        return [
            {
                "address": a,
                "name": names.get(a, ""),
                "jobs": jobs[a],
                "reputation": self.orderer_standing(a),
            }
            for a in seen
        ]

    def history_progress(self) -> dict[str, int]:
        try:
            chain_round = int(self.algorand.client.algod.status()["last-round"])
        except Exception:
            chain_round = self.last_round
        return {
            "from_round": self.history_from,
            "read_to_round": self.followed.next_round - 1,
            "chain_round": chain_round,
            "events": self.history.events_seen,
        }

    def robots(self, area: Area) -> dict[str, Any]:
        report = read_robots(self.robots_dir, self.market.app_id)
        now = time.time()
        out = []
        for r in report.robots:
            entry: dict[str, Any] = {
                "name": r.name,
                "company": r.company,
                "address": r.address,
                "round": r.round,
                "age_s": round(r.age_s(now), 1),
                "stale": r.age_s(now) > STALE_S,
                "queue": r.queue,
                "heading_rad": r.heading_rad,
                "jobs": r.jobs,
                "visible": False,
            }
            if self.site_frame is not None:
                pts = area.project_from(self.site_frame, [[r.x, r.y], *r.last_path])
                if pts is not None:
                    entry["visible"] = True
                    entry["x"], entry["y"] = round(float(pts[0, 0]), 3), round(float(pts[0, 1]), 3)
                    entry["path"] = [[round(float(x), 3), round(float(y), 3)] for x, y in pts[1:]]
            out.append(entry)
        problems = list(report.problems)
        if self.robots_dir is None:
            problems.append("no robots' status folder given (market-ui --robots-dir DIR)")
        elif self.site_frame is None and report.robots:
            problems.append("no site in the orderer's config: robot positions cannot be placed")
        return {"robots": out, "problems": problems}

    def network_info(self) -> dict[str, Any]:
        now = time.time()
        if now - self._balance[0] > 1.0:
            with contextlib.suppress(Exception):  # the chain unreachable: the last figures
                self._balance = (now, self.holdings().to_json())
        held = self._balance[1]
        cfg = self.agent.config.order
        return {
            **self.network,
            "app_id": self.market.app_id,
            "app_address": self.market.address,
            "round": self.last_round,
            "grid": {"m": self.grid.m, "n": self.grid.n, "radius_m": self.grid.radius_m},
            "orderer": {
                "name": self.agent.config.name,
                "address": self.agent.address,
                "balance_microalgo": held.get("amount", 0),
                "holdings": held,
            },
            "defaults": {
                "resolution_m": cfg.resolution_m,
                "min_coverage_permille": cfg.min_coverage_permille,
                "max_price_algo": cfg.max_price_microalgo / MICRO,
                "mode": cfg.mode,
                "commit_rounds": cfg.commit_rounds,
                "reveal_rounds": cfg.reveal_rounds,
                "delivery_rounds": cfg.delivery_rounds,
                "accept_rounds": cfg.accept_rounds,
            },
            "site_cells": self.site_cells,
            "states": STATES,
            "robots_dir": str(self.robots_dir) if self.robots_dir else None,
        }

    def names(self) -> dict[str, str]:
        """Address -> a name a person knows (robot and company, the orderer, the market)."""
        with self._view:
            names = {a: p.name for a, p in self.history.providers.items()}
        for r in read_robots(self.robots_dir, self.market.app_id).robots:
            names[r.address] = f"{r.name} ({r.company})" if r.company else r.name
        names[self.agent.address] = f"{self.agent.config.name} (you)"
        names[self.market.address] = "the market"
        return names

    def job(self, job_id: int) -> dict[str, Any]:
        """One job of the market: its windows, its sealed then revealed bids, its outcome."""
        box = self.market.job(job_id)
        with self._view:
            record = self.history.jobs.get(job_id)
            last = self.last_round
        if record is None and box is None:
            raise ActionError(404, f"job {job_id} is not known (no box, no events since round "
                              f"{self.history_from})")  # fmt: skip
        live_bids = self.market.bids_of_job(job_id) if box is not None else {}
        names = self.names()
        bids = []
        bidders = list(record.bids) if record else []
        bidders += [b for b in live_bids if b not in bidders]
        for bidder in bidders:
            hist = record.bids.get(bidder) if record else None
            live = live_bids.get(bidder)
            revealed = (hist is not None and hist.revealed_round is not None) or bool(
                live and live.revealed
            )
            price = hist.price if hist and hist.price is not None else None
            if price is None and live is not None and live.revealed:
                price = int(live.price)
            bids.append(
                {
                    "bidder": bidder,
                    "name": names.get(bidder, ""),
                    "seq": hist.seq if hist else int(live.seq),
                    "committed_round": hist.committed_round if hist else None,
                    "commitment": bytes(live.commitment).hex() if live is not None else None,
                    "revealed": revealed,
                    "revealed_round": hist.revealed_round if hist else None,
                    "price": price if revealed else None,
                    "refunded": hist.refunded if hist else None,
                    "burned": hist.burned if hist else None,
                    "winner": bool(record and record.winner == bidder)
                    or bool(box and box.status != Status.OPEN and box.winner == bidder),
                }
            )
        ours = self.agent.state.jobs.get(str(job_id))
        out: dict[str, Any] = {
            "job_id": job_id,
            "round": last,
            "ours": ours is not None,
            "bids": sorted(bids, key=lambda b: b["seq"]),
            "tx": self.agent.txbook.of_job(job_id),
        }
        if record is not None:
            out.update({k: v for k, v in asdict(record).items() if k not in ("bids",)})
            out["phase"] = record.phase(last)
            out["orderer_name"] = names.get(record.orderer, "")
            out["winner_name"] = names.get(record.winner, "")
        if box is not None:
            out["chain"] = {
                "status": Status(box.status).name.lower(),
                "bids": int(box.bids),
                "reveals": int(box.reveals),
                "escrow": int(box.escrow),
                "accept_end": int(box.accept_end),
                "delivery_end": int(box.delivery_end),
                "commit_end": int(box.commit_end),
                "reveal_end": int(box.reveal_end),
                "min_coverage_permille": int(box.detail.min_coverage),
                "resolution_mm": int(box.detail.resolution_mm),
                "min_jobs": int(box.detail.min_jobs),  # the bidders' gate (0 and 0: none)
                "min_score_bps": int(box.detail.min_score_bps),
            }
            if record is None:
                out["cell_id"] = int(box.cell_id)
                out["phase"] = Status(box.status).name.lower()
        else:
            out["chain"] = None  # settled: the box is gone, the events remain
        if ours is not None:
            out["orderer_job"] = self._job_json(ours)
        for b in out["bids"]:
            b["reputation"] = self.provider_standing(b["bidder"])
        if record is not None and record.dispute is not None:
            out["dispute"] = dispute_json(self.dispute_reader, copy.deepcopy(record), last, names)
            # found bad or void: the market destroyed the NFT, there is no map to fetch
            out["asset_destroyed"] = record.outcome == Outcome.REFUNDED
        if ours is not None and box is not None and Status(box.status) == Status.DELIVERED:
            out["rejection"] = {
                **rejection_terms(self.market, self.agent.address, int(box.price)),
                "review_end": int(box.accept_end),
                "rounds_left": max(0, int(box.accept_end) - last),
            }
        return out

    def market_view(self) -> dict[str, Any]:
        names = self.names()
        with self._view:
            h = self.history
            last = self.last_round
            providers = [
                {**asdict(p), "display": names.get(p.address, p.name)} for p in h.providers.values()
            ]
            jobs = []
            bids = []
            for j in sorted(h.jobs.values(), key=lambda j: -j.job_id):
                jobs.append(
                    {
                        "job_id": j.job_id,
                        "cell_id": j.cell_id,
                        "orderer": j.orderer,
                        "orderer_name": names.get(j.orderer, ""),
                        "phase": j.phase(last),
                        "active": j.outcome.active,
                        "bids": len(j.bids),
                        "reveals": j.reveals,
                        "max_price": j.max_price,
                        "bond": j.bond,
                        "winner": j.winner,
                        "winner_name": names.get(j.winner, ""),
                        "price": j.price,
                        "asset": j.asset,
                        "created_round": j.created_round,
                    }
                )
                for b in j.bids.values():
                    bids.append(
                        {
                            "job_id": j.job_id,
                            "bidder": b.bidder,
                            "name": names.get(b.bidder, ""),
                            "committed_round": b.committed_round,
                            "revealed_round": b.revealed_round,
                            "price": b.price,
                            "winner": b.bidder == j.winner,
                            "settled": b.refunded is not None,
                        }
                    )
            nfts = [
                {
                    **asdict(a),
                    "maker_name": names.get(a.maker, ""),
                    "holder_name": names.get(a.holder, "") if a.holder else "the market",
                    "listing_price": h.listings[a.asset_id].price
                    if a.asset_id in h.listings
                    else None,
                }
                for a in sorted(h.assets.values(), key=lambda a: -a.asset_id)
            ]
            listings = [
                {**asdict(ls), "seller_name": names.get(ls.seller, "")}
                for ls in sorted(h.listings.values(), key=lambda ls: (ls.cell_id, ls.price))
            ]
            sales = [asdict(s) for s in h.sales]
        for p in providers:
            p["reputation"] = self.provider_standing(p["address"])
        for j in jobs:
            j["winner_reputation"] = self.provider_standing(j["winner"])
            j["orderer_reputation"] = self.orderer_standing(j["orderer"])
        for b in bids:
            b["reputation"] = self.provider_standing(b["bidder"])
        for ls in listings:
            ls["seller_reputation"] = self.provider_standing(ls["seller"])
        return {
            "round": last,
            "providers": providers,
            "orderers": self.orderers(),
            "disputes": self.disputes(),
            "jobs": jobs,
            "bids": bids,
            "nfts": nfts,
            "listings": listings,
            "sales": sales,
            "history": self.history_progress(),
        }

    def map_info(self, asset_id: int) -> tuple[MapInfo, list[str]]:
        info = fetch_map(self.algorand, self.market, self.store, asset_id)
        if info is None:
            raise ActionError(
                404, f"asset {asset_id} is not a map NFT of market {self.market.app_id}"
            )
        with self._view:
            job = self.history.jobs.get(info.metadata.job_id) if info.metadata else None
        digest = bytes.fromhex(job.content_hash) if job and job.content_hash else None
        problems = verify_map_content(self.store, info, digest) if info.metadata else []
        return info, problems

    def map_json(self, asset_id: int) -> dict[str, Any]:
        info, content_problems = self.map_info(asset_id)
        meta = info.metadata
        names = self.names()
        out: dict[str, Any] = {
            "asset_id": asset_id,
            "cell_id": info.cell_id,
            "ok": info.ok and not content_problems,
            "problems": list(info.problems) + content_problems,
            "url": info.params.get("url", ""),
            "reserve": info.params.get("reserve", ""),
            "metadata": None,
        }
        if meta is not None:
            out["metadata"] = {
                "job_id": meta.job_id,
                "app_id": meta.app_id,
                "company": meta.company,
                "robot_address": meta.robot_address,
                "robot_name": names.get(meta.robot_address, ""),
                "grid": asdict(meta.grid),
                "quality": asdict(meta.quality),
                "files": {
                    "pgm": str(meta.files.pgm),
                    "yaml": str(meta.files.yaml),
                    "png": str(meta.files.png),
                    "pgm_sha256": meta.files.pgm_sha256,
                },
            }
            out["preview"] = f"/api/maps/{asset_id}/preview.png"
        return out

    def map_png(self, asset_id: int) -> bytes:
        info, _ = self.map_info(asset_id)
        if info.metadata is None:
            raise ActionError(502, f"map NFT {asset_id}: {'; '.join(info.problems)}")
        try:
            return self.store.get(info.metadata.files.png)  # verified against its CID
        except ContentStoreError as exc:
            raise ActionError(502, f"map NFT {asset_id}: preview not available: {exc}") from None

    # ------------------------------------------------------------------ acting

    def holdings(self) -> money.Holdings:
        """The orderer's available and locked ALGO: algod's account record, and the escrow
        of its live jobs read from their boxes."""
        info = self.algorand.client.algod.account_info(self.agent.address)
        with self._view:  # the orders' snapshot: no wait for the agent's lock
            live = [
                c["job"]["job_id"]
                for o in self._orders
                for c in o["cells"]
                if c.get("job") and not JobState(c["job"]["state"]).final
            ]
        escrows = []
        for job_id in live:
            box = self.market.job(job_id)
            if box is not None and Status(box.status) != Status.SETTLED:
                escrows.append(int(box.escrow))
        return money.holdings(info, escrows)

    def quote(self, order: Order, anyway: bool = False) -> dict[str, Any]:
        """Make-or-buy per cell with its money, and the order's totals."""
        with self.lock:
            decisions = self.agent.quote(order)
        ours = {cell: (asset, ls) for asset, (cell, ls) in selling.listings(self).items()}
        out = self._decisions_json(decisions, order, anyway)
        for d in out["decisions"]:
            if d["cell_id"] in ours:
                asset, ls = ours[d["cell_id"]]
                d["notes"].append(
                    f"you have listed your map of this cell (NFT {asset} at "
                    f"{int(ls.price) / MICRO:g} ALGO): delist it in My maps to have it back"
                )
        return out

    def _decisions_json(
        self, decisions: list[CellDecision], order: Order, anyway: bool
    ) -> dict[str, Any]:
        budget = order.max_price_microalgo or self.agent.config.order.max_price_microalgo
        robots, deliveries = self._robots_at(), self._deliveries()
        out, costs = [], []
        for d in decisions:
            cost = money.cell_cost(
                d.cell_id, str(d.decision), budget=budget,
                buy_price=d.listing.price_microalgo if d.listing else None, anyway=anyway,
            )  # fmt: skip
            costs.append(cost)
            entry = self._decision_json(d)
            entry["cost"] = cost.to_json()
            guess = money.robot_guess(self._cell_polygon(d.cell_id), robots, deliveries)
            if guess is not None:
                entry["make_estimate"] = {
                    "price_microalgo": guess.price_microalgo,
                    "method": guess.method,
                    "source": guess.source,
                }
            elif entry["make_estimate"] is not None:
                entry["make_estimate"]["source"] = "market"
            out.append(entry)
        unserved = [d.cell_id for d in decisions if d.decision is Decision.UNSERVED]
        return {
            "decisions": out,
            "budget_microalgo": budget,
            "totals": money.totals(costs),
            "unserved": unserved,
            "anyway": anyway,
        }

    def _cell_polygon(self, cell: int) -> np.ndarray | None:
        if self.site_frame is None:
            return None
        try:
            return self.site_frame.polygons(np.asarray([cell], dtype=np.uint64))[0]
        except GridError:
            return None

    def _robots_at(self) -> list[money.RobotAt]:
        """Live robots where they say they are (site frame)."""
        now = time.time()
        return [
            money.RobotAt(r.name, r.address, r.x, r.y)
            for r in read_robots(self.robots_dir, self.market.app_id).robots
            if r.age_s(now) <= STALE_S
        ]

    def _deliveries(self) -> list[money.Delivery]:
        """The market's delivered maps with their prices and the metres their robots drove
        (from each NFT's metadata, fetched by CID once)."""
        with self._view:
            jobs = [
                (j.asset, j.winner, j.price)
                for j in self.history.jobs.values()
                if j.asset and j.winner and j.price and j.outcome != Outcome.REFUNDED
            ]
        out = []
        for asset, winner, price in jobs:
            if asset not in self._distances:
                try:
                    info, _ = self.map_info(asset)
                    meta = info.metadata
                    self._distances[asset] = float(meta.quality.distance_m) if meta else None
                except Exception:  # the content unreachable now: try again next quote
                    continue
            dist = self._distances[asset]
            if dist:
                out.append(money.Delivery(winner, int(price), dist))
        return out

    def _decision_json(self, d: CellDecision) -> dict[str, Any]:
        notes = []
        if self.site_cells and d.cell_id not in self.site_cells:
            notes.append("outside the robots' site: no robot known to this dashboard works there")
        return {
            "cell_id": d.cell_id,
            "decision": str(d.decision),
            "reasons": list(d.reasons),
            "expected_microalgo": d.expected_cost_microalgo,
            "listing": None
            if d.listing is None
            else {
                "asset_id": d.listing.asset_id,
                "seller": d.listing.seller,
                "seller_reputation": self.provider_standing(d.listing.seller),
                "price_microalgo": d.listing.price_microalgo,
                "resolution_m": d.listing.resolution_m,
                "coverage_permille": d.listing.coverage_permille,
            },
            "make_estimate": None
            if d.make_estimate is None
            else {
                "price_microalgo": d.make_estimate.price_microalgo,
                "method": d.make_estimate.method,
            },
            "owned_asset": d.owned.asset_id if d.owned else None,
            "notes": notes,
        }

    def place_order(self, req: OrderRequest) -> dict[str, Any]:
        """Place the order; cells nobody serves are refused (409 naming them, nothing placed)
        unless the person confirmed them (`anyway`)."""
        with self.lock:
            # the site file says which cells no robot serves (cheap); only then is the order
            # quoted first, to find those of them that would be made
            if not req.anyway and any(self.agent.unserved(c) for c in req.order.cells):
                unserved = [
                    d.cell_id
                    for d in self.agent.quote(req.order)
                    if d.decision is Decision.UNSERVED
                ]
                if unserved:
                    raise ActionError(
                        409,
                        f"no robot serves cell{'s' if len(unserved) > 1 else ''} "
                        f"{', '.join(map(str, unserved))}: confirm to order anyway (the escrow "
                        "is refunded if no robot bids)",
                        extra={"unserved": unserved},
                    )
            record, decisions = self.agent.place_order(
                req.order, req.mode, req.windows, anyway=req.anyway
            )
            if not req.auto_accept:
                self.agent.policy.hold(record.order_id)
            self.note(
                f"order {record.order_id}: {len(record.cells)} cell(s), {len(record.purchases)} "
                f"bought, {len(record.to_make)} to have made ({req.mode}, "
                f"{'auto-accept' if req.auto_accept else 'you accept each map'})"
            )
            try:
                for action in self.agent.step():  # open the first job now
                    self.note(action)
            except Exception as exc:  # the background thread retries
                self.note(f"order {record.order_id}: opening its jobs will be retried ({exc})")
            self._snapshot_orders()
            order = self._order_json(record)
        return {"order": order, **self._decisions_json(decisions, req.order, req.anyway)}

    def accept(self, job_id: int, force: bool = False) -> dict[str, Any]:
        with self.lock:
            job = self.agent.state.jobs.get(str(job_id))
            if job is None:
                raise ActionError(
                    404, f"job {job_id} is not one of {self.agent.config.name}'s jobs"
                )
            if job.state is JobState.ACCEPTED:
                raise ActionError(409, f"job {job_id} is already accepted (NFT {job.asset})")
            if job.state in (JobState.REJECTING, JobState.DISPUTED):
                raise ActionError(409, f"job {job_id} is rejected: its dispute decides")
            onchain = self.market.job(job_id)
            if onchain is None or onchain.status not in (Status.DELIVERED, Status.PAID):
                raise ActionError(409, f"job {job_id} has no delivery waiting for acceptance")
            if job.state not in (JobState.DELIVERED, JobState.REJECTED):
                raise ActionError(409, f"job {job_id} is {job.state}: the orderer has not seen "
                                  "its delivery yet, try again in a moment")  # fmt: skip
            job.asset = int(onchain.asset)
            problems = self.agent.validate(job, onchain)
            if problems and not force:
                raise ActionError(
                    409,
                    f"job {job_id} fails validation (accept with force to pay anyway)",
                    problems,
                )
            message = self.agent.accept_now(job)
            self.note(message)
            self._snapshot_orders()
            if job.state is not JobState.ACCEPTED:
                raise ActionError(502, message)
            return {
                "job_id": job_id,
                "state": job.state,
                "asset": job.asset,
                "message": message,
                "tx_id": self.agent.txbook.of_job(job_id).get("accept", ""),
            }

    def reject(self, job_id: int, reason: str) -> dict[str, Any]:
        """The person's Reject of a delivery held for acceptance: the agent's own rejection
        with the reason as its evidence; refused with one line when it cannot be sent."""
        with self.lock:
            job = self.agent.state.jobs.get(str(job_id))
            if job is None:
                raise ActionError(
                    404, f"job {job_id} is not one of {self.agent.config.name}'s jobs"
                )
            if job.state in (JobState.ACCEPTED, JobState.COLLECTED):
                raise ActionError(409, f"job {job_id} is already accepted (NFT {job.asset})")
            if job.state in (JobState.REJECTING, JobState.DISPUTED):
                raise ActionError(409, f"job {job_id} is already rejected: its dispute is open")
            onchain = self.market.job(job_id)
            if onchain is None or Status(onchain.status) != Status.DELIVERED:
                raise ActionError(409, f"job {job_id} has no delivery waiting for acceptance")
            if job.state is not JobState.DELIVERED:
                raise ActionError(409, f"job {job_id} is {job.state}: the orderer has not seen "
                                  "its delivery yet, try again in a moment")  # fmt: skip
            current = int(self.algorand.client.algod.status()["last-round"])
            if current >= int(onchain.accept_end):
                raise ActionError(409, f"job {job_id}: the review window closed at round "
                                  f"{onchain.accept_end}: too late to reject")  # fmt: skip
            terms = rejection_terms(self.market, self.agent.address, int(onchain.price))
            info = self.algorand.client.algod.account_info(self.agent.address)
            spendable = int(info["amount"]) - int(info.get("min-balance", 0))
            if spendable < int(terms["payment"]) + 2_000:
                raise ActionError(409, f"not enough funds: rejecting job {job_id} pays "
                                  f"{int(terms['payment']) / MICRO:.6f} ALGO, "
                                  f"{self.agent.config.name} can spend "
                                  f"{spendable / MICRO:.6f} ALGO")  # fmt: skip
            message = self.agent.reject_now(job, reason)
            self.note(message)
            self._snapshot_orders()
            if job.state is not JobState.DISPUTED:
                raise ActionError(409, message)
            box = self.market.dispute(job_id)
            return {
                "job_id": job_id,
                "state": job.state,
                "evidence_cid": job.evidence_cid,
                "bond": int(box.bond) if box is not None else int(terms["bond"]),
                "message": message,
                "tx_id": self.agent.txbook.of_job(job_id).get("reject", ""),
            }

"""The robot agent's loop: watch the market, price, commit, reveal, map, deliver, get paid.

Each tick reads the chain (the job boxes and the round) and the robot's own ledger, and takes the
one step each job needs next; nothing is kept only in memory. A job's phases:

    (new job) --price ok--> committing --commit lands--> committed --reveal--> revealed
    revealed --auction closed, we won--> won --mapped + deliver--> delivered --paid--> done
    revealed --another bid won--> lost (bond settled back)      committed --too late--> forfeited

The salt and price are saved before the commit is sent, the delivery's files before the deliver
call, so a robot killed at any point and restarted carries on: it reveals what it committed,
re-sends a commit or delivery that did not land, and maps again a job whose map was lost.
"""

from __future__ import annotations

import hashlib
import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from algokit_utils import AlgorandClient, SigningAccount

from agents.content import ContentStore
from agents.market import Market, Status, new_salt
from agents.nft_metadata import GoldbergGrid, MapFiles, MapQuality, build_metadata
from agents.pricing import RobotPlanner
from agents.robot import state as st
from agents.robot.config import RobotConfig
from agents.robot.state import JobEntry, RobotState, StateStore
from agents.site import Site, robot_world
from sim.geometry import Pose
from sim.jobs import map_hexagon
from sim.outputs import write_outputs

log = logging.getLogger("robot")

ZERO_ADDRESS = "AAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAY5HFKQ"


def _short(exc: BaseException) -> str:
    """One line of an exception (algod and algokit errors can span many)."""
    text = str(exc).strip().splitlines()
    line = text[0] if text else type(exc).__name__
    for candidate in text:
        if "logic eval error" in candidate or "assert failed" in candidate:
            line = candidate
            break
    return line[:300]


@dataclass
class Tick:
    """What one pass of the loop saw (for logs and the status file)."""

    round: int
    actions: list[str]


class RobotAgent:
    def __init__(
        self,
        config: RobotConfig,
        algorand: AlgorandClient,
        account: SigningAccount,
        market: Market,
        store: ContentStore,
        site: Site,
    ) -> None:
        self.config = config
        self.algorand = algorand
        self.account = account
        self.address = account.address
        self.market = market
        self.store = store
        self.site = site
        self.ledger = StateStore(config.state_dir / "state.json")
        self.state: RobotState = self.ledger.load(config.name, self.address, market.app_id)
        pose = Pose(*self.state.pose) if self.state.pose else None
        self.world = robot_world(site, config.name, pose)
        self.planner = RobotPlanner(self.world, config.name, config.cost, config.mode)
        for job_id in self.state.queue:  # where the robot will be after the jobs it has won
            entry = self.state.entry(job_id)
            hexagon = site.hexagon_of(entry.cell_id) if entry else None
            if hexagon:
                self.planner.won(hexagon)
        self.last_path: list[list[float]] = []
        grid = market.grid
        self.grid = GoldbergGrid(int(grid.m), int(grid.n), float(grid.radius_m))

    # ------------------------------------------------------------------ the loop

    def save(self) -> None:
        self.ledger.save(self.state)

    def run(self, until: float | None = None) -> None:
        """Tick forever (or until the wall-clock time `until`), riding out network outages."""
        outage_since: float | None = None
        while until is None or time.time() < until:
            try:
                tick = self.tick()
                if outage_since is not None:
                    log.info("chain reachable again after %.1f s", time.time() - outage_since)
                    outage_since = None
                for action in tick.actions:
                    log.info("round %d: %s", tick.round, action)
            except (OSError, ConnectionError, TimeoutError) as exc:
                if outage_since is None:
                    outage_since = time.time()
                    log.warning("chain unreachable (%s); retrying", _short(exc))
                time.sleep(min(2.0, self.config.poll_s * 4))
                continue
            time.sleep(self.config.poll_s)

    def tick(self) -> Tick:
        actions: list[str] = []
        current = self._round()
        if not self.state.registered:
            actions.append(self._register())
        job_count = self.market.job_count()
        for job_id in range(self.state.scan_from, job_count + 1):
            action = self._step_job(job_id, current)
            if action:
                actions.append(action)
        action = self._map_next(current)
        if action:
            actions.append(action)
        self._advance_scan(job_count)
        self._write_status(current)
        return Tick(current, [a for a in actions if a])

    def _round(self) -> int:
        return int(self.algorand.client.algod.status()["last-round"])

    # ------------------------------------------------------------------ registration

    def _register(self) -> str:
        if self.market.provider(self.address) is None:
            try:
                self.market.register_provider(self.address, self.config.company)
            except Exception as exc:
                return f"registration failed: {_short(exc)}"
            action = f"registered as a provider of {self.config.company}"
        else:
            action = "already registered as a provider"
        self.state.registered = True
        self.save()
        return action

    # ------------------------------------------------------------------ one job

    def _step_job(self, job_id: int, current: int) -> str | None:
        entry = self.state.entry(job_id)
        if entry is not None and entry.phase in st.TERMINAL:
            return None
        job = self.market.job(job_id)
        if entry is None:
            return self._consider(job_id, job, current)
        if job is None:  # the box is gone: the job and every bid on it are settled
            return self._finished(job_id, entry)
        phase = entry.phase
        if phase == st.COMMITTING:
            return self._commit(job_id, job, entry, current)
        if phase == st.COMMITTED:
            return self._reveal(job_id, job, entry, current)
        if phase == st.REVEALED:
            return self._await_award(job_id, job, entry, current)
        if phase == st.DELIVERED:
            return self._await_payment(job_id, job, entry, current)
        if (
            phase == st.WON
            and job.winner == self.address
            and job.status
            in (
                Status.DELIVERED,
                Status.PAID,
                Status.SETTLED,
            )
        ):  # the delivery landed but the robot stopped before it could write that down
            entry.phase = st.DELIVERED
            entry.asset = int(job.asset)
            self._unqueue(job_id)
            self.save()
            return f"job {job_id}: delivery found on chain (NFT {entry.asset})"
        if phase == st.WON and job.status != Status.AWARDED:
            entry.phase = st.FAILED
            entry.reason = f"job is {Status(job.status).name} before delivery"
            self._unqueue(job_id)
            self.save()
            return f"job {job_id}: {entry.reason}"
        return None

    def _consider(self, job_id: int, job: Any, current: int) -> str | None:
        if job is None:
            return None
        if job.status != Status.OPEN or current + 1 > job.commit_end:
            return None  # not biddable any more; nothing to remember
        hexagon = self.site.hexagon_of(int(job.cell_id))
        reason = ""
        if job.orderer == self.address:
            reason = "our own order"
        elif hexagon is None:
            reason = f"cell {job.cell_id} is outside the site"
        elif len(self.state.queue) >= self.config.max_queue:
            return None  # busy: look again next tick while the window is open
        if reason:
            self.state.set(
                job_id, JobEntry(cell_id=int(job.cell_id), phase=st.PASSED, reason=reason)
            )
            self.save()
            return f"job {job_id}: pass ({reason})"
        quote = self.planner.quote(hexagon)
        price = quote.price_microalgo
        if not quote.reachable:
            reason = "the planner finds no way through the hexagon"
        elif price > job.max_price:
            reason = f"price {price} above the orderer's max {job.max_price}"
        if reason:
            entry = JobEntry(cell_id=int(job.cell_id), phase=st.PASSED, reason=reason)
            entry.quote = quote.as_dict()
            self.state.set(job_id, entry)
            self.save()
            return f"job {job_id}: pass ({reason})"
        entry = JobEntry(
            cell_id=int(job.cell_id),
            phase=st.COMMITTING,
            price=price,
            salt=new_salt().hex(),
            quote=quote.as_dict(),
        )
        self.state.set(job_id, entry)
        self.save()  # the salt is on disk before the commitment is on chain
        return self._commit(job_id, job, entry, current)

    def _commit(self, job_id: int, job: Any, entry: JobEntry, current: int) -> str:
        if self.market.bid(job_id, self.address) is not None:
            entry.phase = st.COMMITTED
            self.save()
            return f"job {job_id}: commitment found on chain"
        if current + 1 > job.commit_end or job.status != Status.OPEN:
            entry.phase = st.PASSED
            entry.reason = "commit window closed before the commitment landed"
            self.save()
            return f"job {job_id}: {entry.reason}"
        try:
            self.market.commit_bid(self.address, job_id, entry.price, bytes.fromhex(entry.salt))
        except Exception as exc:
            return f"job {job_id}: commit failed, will retry ({_short(exc)})"
        entry.phase = st.COMMITTED
        self.save()
        return f"job {job_id}: committed a sealed bid for cell {entry.cell_id}"

    def _reveal(self, job_id: int, job: Any, entry: JobEntry, current: int) -> str | None:
        if job.status != Status.OPEN or current + 1 > job.reveal_end:
            bid = self.market.bid(job_id, self.address)
            if bid is not None and bid.revealed:
                entry.phase = st.REVEALED
                self.save()
                return None
            entry.phase = st.FORFEITED
            entry.reason = "reveal window missed: the bond goes to the orderer"
            self.save()
            self._settle_own_bid(job_id, entry)
            return f"job {job_id}: {entry.reason}"
        if current < job.commit_end:
            return None  # the reveal window opens after commit_end
        bid = self.market.bid(job_id, self.address)
        if bid is not None and bid.revealed:
            entry.phase = st.REVEALED
            self.save()
            return None
        try:
            self.market.reveal_bid(self.address, job_id, entry.price, bytes.fromhex(entry.salt))
        except Exception as exc:
            return f"job {job_id}: reveal failed, will retry ({_short(exc)})"
        entry.phase = st.REVEALED
        self.save()
        return f"job {job_id}: revealed {entry.price} microalgo"

    def _await_award(self, job_id: int, job: Any, entry: JobEntry, current: int) -> str | None:
        if job.status == Status.OPEN:
            if current < job.reveal_end:
                return None
            try:  # anyone may close an auction whose reveal window is over
                self.market.close_auction(self.address, job_id)
            except Exception as exc:
                if "already closed" not in str(exc):
                    return f"job {job_id}: close failed, will retry ({_short(exc)})"
            job = self.market.job(job_id)
            if job is None or job.status == Status.OPEN:
                return None
        if job.winner == self.address and job.status == Status.AWARDED:
            entry.phase = st.WON
            entry.paid = int(job.price)
            hexagon = self.site.hexagon_of(entry.cell_id)
            self.planner.won(hexagon)
            self.state.queue.append(job_id)
            self.save()
            return f"job {job_id}: WON cell {entry.cell_id} at {job.price} microalgo"
        entry.phase = st.LOST
        entry.reason = "another bid won" if job.status != Status.EXPIRED else "job expired"
        self.save()
        self._settle_own_bid(job_id, entry)
        return f"job {job_id}: lost ({entry.reason})"

    def _settle_own_bid(self, job_id: int, entry: JobEntry) -> None:
        """Get back the bid box's deposit (and the bond, if the bid was revealed)."""
        if entry.bid_settled or self.market.bid(job_id, self.address) is None:
            entry.bid_settled = True
            self.save()
            return
        try:
            self.market.settle_bid(self.address, job_id, self.address)
        except Exception as exc:
            log.info("job %d: settling our bid failed, will retry (%s)", job_id, _short(exc))
            return
        entry.bid_settled = True
        self.save()

    def _await_payment(self, job_id: int, job: Any, entry: JobEntry, current: int) -> str | None:
        if job.status in (Status.SETTLED, Status.PAID):
            return self._finished(job_id, entry)
        if job.status == Status.DELIVERED and current >= job.accept_end:
            try:
                self.market.claim_payment(self.address, job_id)
            except Exception as exc:
                return f"job {job_id}: claim failed, will retry ({_short(exc)})"
            entry.phase = st.DONE
            entry.reason = "claimed: the orderer did not accept in time"
            self.save()
            return f"job {job_id}: claimed {entry.paid} microalgo after the acceptance deadline"
        return None

    def _finished(self, job_id: int, entry: JobEntry) -> str | None:
        if entry.phase == st.DELIVERED:
            entry.phase = st.DONE
            entry.reason = entry.reason or "accepted and paid"
            self.save()
            return f"job {job_id}: paid {entry.paid} microalgo ({entry.reason})"
        if entry.phase in (st.COMMITTED, st.REVEALED, st.COMMITTING):
            entry.phase = st.LOST
            entry.reason = entry.reason or "job finished without us"
            entry.bid_settled = True
            self.save()
            return f"job {job_id}: {entry.reason}"
        if entry.phase == st.WON:
            entry.phase = st.FAILED
            entry.reason = "job finished before delivery"
            self._unqueue(job_id)
            self.save()
            return f"job {job_id}: {entry.reason}"
        return None

    # ------------------------------------------------------------------ mapping and delivery

    def _unqueue(self, job_id: int) -> None:
        if job_id in self.state.queue:
            self.state.queue.remove(job_id)
            entry = self.state.entry(job_id)
            if entry is not None:
                hexagon = self.site.hexagon_of(entry.cell_id)
                if hexagon:
                    self.planner.mapped(hexagon)

    def _map_next(self, current: int) -> str | None:
        if not self.state.queue:
            return None
        job_id = self.state.queue[0]
        entry = self.state.entry(job_id)
        job = self.market.job(job_id)
        if entry is None or job is None or job.status != Status.AWARDED:
            return None  # _step_job settles what became of it
        if current + 1 > job.delivery_end:
            entry.phase = st.FAILED
            entry.reason = "delivery deadline passed before the map was made"
            self._unqueue(job_id)
            self.save()
            return f"job {job_id}: {entry.reason}"
        hexagon = self.site.hexagon_of(entry.cell_id)
        resolution_m = int(job.detail.resolution_mm) / 1000.0
        min_coverage = int(job.detail.min_coverage)
        map_dir = self.config.out_dir / f"job-{job_id}-cell-{entry.cell_id}"
        started = time.time()
        result = map_hexagon(self.world, self.config.name, hexagon, resolution_m, self.config.mode)
        if result.quality.coverage_permille < min_coverage:  # one more pass, exploring frontiers
            again = map_hexagon(self.world, self.config.name, hexagon, resolution_m, "frontier")
            result = (
                again
                if again.quality.coverage_permille > result.quality.coverage_permille
                else result
            )
        wall = time.time() - started
        coverage = int(result.quality.coverage_permille)
        self.state.pose = self.world.robots[self.config.name].pose.as_list()
        self.last_path = [
            [round(float(x), 3), round(float(y), 3)] for _, x, y, _ in result.trajectory[::10]
        ]
        paths = write_outputs(result, map_dir)
        entry.map_dir = str(map_dir)
        entry.result = {
            "distance_m": round(result.distance_m, 3),
            "time_s": round(result.time_s, 2),
            "energy_j": round(result.energy_j, 2),
            "coverage_permille": coverage,
            "accuracy": round(float(result.quality.accuracy), 4),
            "odometry_error_m": round(float(result.odometry_error_m), 4),
            "path": self.last_path,
            "wall_s": round(wall, 3),
            "real_cost_microalgo": self.config.cost.real_cost(
                result.energy_j, result.time_s
            ).cost_microalgo,
        }
        if coverage < min_coverage:
            entry.phase = st.FAILED
            entry.reason = f"coverage {coverage} per mille below the ordered {min_coverage}"
            self._unqueue(job_id)
            self.save()
            return f"job {job_id}: {entry.reason}"
        self.save()
        return self._deliver(job_id, entry, paths, coverage, int(job.detail.resolution_mm))

    def _deliver(
        self,
        job_id: int,
        entry: JobEntry,
        paths: dict[str, Path],
        coverage: int,
        resolution_mm: int,
    ) -> str:
        pgm, yaml, png = (paths[k].read_bytes() for k in ("pgm", "yaml", "png"))
        for data in (pgm, yaml, png):
            self.store.put(data)
        files = MapFiles.from_bytes(pgm, yaml, png)
        quality = MapQuality(
            coverage_permille=coverage,
            resolution_m=resolution_mm / 1000.0,
            accuracy_m=float(entry.result.get("odometry_error_m", 0.0)),
            distance_m=float(entry.result["distance_m"]),
            energy_j=float(entry.result["energy_j"]),
        )
        metadata = build_metadata(
            grid=self.grid,
            cell_id=entry.cell_id,
            files=files,
            robot_address=self.address,
            company=self.config.company,
            job_id=job_id,
            app_id=self.market.app_id,
            quality=quality,
        )
        cid = self.store.put(metadata)
        entry.metadata_cid = str(cid)
        self.save()
        try:
            result = self.market.deliver(
                self.address,
                job_id,
                hashlib.sha256(metadata).digest(),
                hashlib.sha256(pgm).digest(),
                coverage,
                resolution_mm,
            )
        except Exception as exc:
            return f"job {job_id}: deliver failed, will retry ({_short(exc)})"
        entry.asset = int(result.value)
        entry.phase = st.DELIVERED
        self._unqueue(job_id)
        self.save()
        return (
            f"job {job_id}: delivered cell {entry.cell_id} as NFT {entry.asset} "
            f"({coverage} per mille, metadata {cid})"
        )

    # ------------------------------------------------------------------ bookkeeping

    def _advance_scan(self, job_count: int) -> None:
        """Move the scan start past jobs that need nothing more from this robot."""
        moved = False
        while self.state.scan_from <= job_count:
            entry = self.state.entry(self.state.scan_from)
            if entry is not None and entry.phase not in st.TERMINAL:
                break
            if entry is None:
                job = self.market.job(self.state.scan_from)
                if job is not None and job.status == Status.OPEN:
                    break
            self.state.scan_from += 1
            moved = True
        if moved:
            self.save()

    def _write_status(self, current: int) -> None:
        """A read-only status the robot publishes about itself (for people and the web UI)."""
        robot = self.world.robots[self.config.name]
        status = {
            "robot": self.config.name,
            "company": self.config.company,
            "address": self.address,
            "app_id": self.market.app_id,
            "round": current,
            "updated": time.time(),
            "pose": robot.pose.as_list(),
            "queue": list(self.state.queue),
            "last_path": self.last_path,
            "jobs": {
                k: {"cell_id": v.cell_id, "phase": v.phase, "price": v.price, "asset": v.asset}
                for k, v in self.state.jobs.items()
                if v.phase != st.PASSED
            },
        }
        path = self.config.state_dir / "status.json"
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(status, indent=1))
        tmp.replace(path)

"""The service orderer's agent: make-or-buy per cell, jobs with escrow, validation, acceptance.

An order names cells. For each, the paper's adapted make-or-buy steps decide (agents.make_or_buy):
a map the orderer already holds, a listed map to buy, or a job to have one made. Jobs open either
one after another, each when the previous one is awarded (sequential single-item auctions: robots
then price the marginal cost of adding the cell to what they have won), or all at once.

Then the agent follows its jobs to the end, from the chain: it closes auctions whose reveal window
is over, settles the bids left sealed (their bonds are burned, and the job box's deposit comes
back once no bid is left), validates each delivery (metadata and map fetched by CID and hashed,
coverage and resolution as ordered) and accepts it, or rejects it inside the review window with
its reasons as evidence and follows the dispute (its seed revealed, the auditor drawn, the
deadlines that favour it advanced); it reclaims the escrow of expired jobs and of jobs whose
winner did not deliver in time.

Who does what is fixed so that two agents never race for one step: the orderer closes its
auctions (a winner closes only when the orderer is late) and settles sealed bids; each robot
settles its own revealed bid (the orderer does it for a robot that is late). A step somebody else
took meanwhile is not a failure: the agent reads the chain again and moves on.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import asdict
from typing import Any

from algokit_utils import AlgorandClient, SigningAccount

from agents.cost import format_algo, short_algo
from agents.durable import load_state, write_json_atomic
from agents.errors import UserError
from agents.in_flight import clear_sent, mark_sent, may_still_land
from agents.ledger_key import bind_ledger, ledger_key
from agents.make_or_buy import (
    CellDecision,
    Decision,
    MakeEvidence,
    Order,
    decide_cell,
)
from agents.market_view import fetch_map, listings_for_cell, owned_maps, verify_map_content
from agents.orderer.config import OrdererConfig
from agents.orderer.funds import check_order_funds
from agents.orderer.state import JobState, OrderedJob, OrdererState, OrderRecord
from agents.runtime import learn_award_prices, short_error
from market.client import (
    Detail,
    DisputeStage,
    Market,
    Status,
    Windows,
    new_salt,
    windows_problem,
)
from market.content import ContentStore, ContentStoreError
from market.content.cid import parse_cid
from market.events import EventFollower

log = logging.getLogger("orderer")

# Rounds after the auction closes before the orderer settles a revealed losing bid itself (each
# robot settles its own; this only frees the job box when a robot has gone quiet).
SETTLE_GRACE_ROUNDS = 8
ZERO_ADDRESS = "AAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAY5HFKQ"
# Seconds without news after which `follow` says what it is waiting for.
HEARTBEAT_S = 10.0


class OrderError(UserError):
    """An order the market or the orderer's balance cannot take (one line for the user)."""


class OrdererAgent:
    def __init__(
        self,
        config: OrdererConfig,
        algorand: AlgorandClient,
        account: SigningAccount,
        market: Market,
        store: ContentStore,
    ) -> None:
        self.config = config
        self.algorand = algorand
        self.account = account
        self.address = account.address
        self.market = market
        self.stepped_round: int | None = None  # the round the last step saw
        self.store = store
        self.path = config.state_dir / "state.json"
        self._site_cells: frozenset[int] | None = None
        saved = load_state(self.path, OrdererState.from_json)
        mine = saved is not None and saved.address == self.address
        self.state = saved if mine else OrdererState(self.address, market.app_id)
        adopted = bind_ledger(
            self.state, ledger_key(algorand, market.app_id), self.path, existed=mine
        )
        self.events = EventFollower(algorand, market.app_id, self.state.events_round)
        self._auctions: dict[int, Any] = {}  # job id -> its box, read while it was open
        if adopted:
            log.warning(adopted)
            self.save()

    def save(self) -> None:
        self.state.events_round = self.events.next_round
        write_json_atomic(self.path, self.state.to_json())

    def round(self) -> int:
        return self.market.last_round()

    def _round_now(self) -> int:
        """The chain's round now, even inside a step (whose own round may be old by now)."""
        return int(self.algorand.client.algod.status()["last-round"])

    # ------------------------------------------------------------------ make or buy

    def learn_prices(self) -> None:
        """Winning prices of the market's auctions, from its Awarded events (anyone's jobs)."""
        self.state.award_prices = learn_award_prices(
            self.state.award_prices, self.events.poll(last_round=self.round())
        )

    def quote(self, order: Order) -> list[CellDecision]:
        """Steps 2-5 of make-or-buy for every cell of the order, from the chain and the store."""
        self.learn_prices()
        owned = owned_maps(self.algorand, self.market, self.store, self.address)
        evidence = MakeEvidence(recent_prices_microalgo=tuple(self.state.award_prices))
        under_way = self.cells_in_progress()
        decisions = []
        for cell in order.cells:
            offers = listings_for_cell(self.algorand, self.market, self.store, cell)
            offers = [o for o in offers if o.seller != self.address]
            decisions.append(
                decide_cell(
                    order, cell, owned, offers, evidence, under_way.get(cell), self.unserved(cell)
                )
            )
        return decisions

    def unserved(self, cell: int) -> str | None:
        """Why no robot works in `cell`, or None. The chain does not say where robots serve;
        the site file the robots share (the orderer's `site`) does: a robot passes every job
        outside it. Without a site the orderer cannot tell, and assumes the cell is served."""
        if self.config.site_path is None:
            return None
        if self._site_cells is None:
            from agents.site import load_site

            self._site_cells = frozenset(load_site(self.config.site_path).cell_ids)
        if cell in self._site_cells:
            return None
        return (
            f"it is outside the robots' site ({self.config.site_path}, "
            f"{len(self._site_cells)} cells)"
        )

    def cells_in_progress(self) -> dict[int, str]:
        """Cells this orderer already has under way, with what: a job whose map may still come
        (open, awarded, delivered), or a cell an unfinished order will open a job for. Ordering
        them again would escrow a second budget for one map."""
        out: dict[int, str] = {}
        for job in self.state.jobs.values():
            if job.state in (
                JobState.OPEN,
                JobState.AWARDED,
                JobState.DELIVERED,
                JobState.REJECTING,
                JobState.DISPUTED,
            ):
                out[job.cell_id] = f"your job {job.job_id} for this cell is {job.state}"
        for record in self.state.orders:
            if record.done:
                continue
            for cell in [*record.to_make, *(int(c) for c in record.creating)]:
                out.setdefault(cell, f"your order {record.order_id} will open a job for it")
        return out

    def check_windows(self, windows: Windows) -> None:
        """Refuse windows the market's protocol would refuse, before any money moves."""
        problem = windows_problem(self.market.rules, windows)
        if problem:
            raise OrderError(f"{problem} (set them in the [order] table)")

    def place_order(
        self, order: Order, mode: str, windows: Windows, *, anyway: bool = False
    ) -> tuple[OrderRecord, list[CellDecision]]:
        """Record the order and its decisions; buy the listed maps now. Jobs open in `step`.
        Windows the market refuses, or an order the account cannot pay for, are refused
        (UserError) before anything happens. Cells nobody serves are made only `anyway`."""
        self.check_windows(windows)
        decisions = self.quote(order)
        max_price = order.max_price_microalgo or self.config.order.max_price_microalgo
        waiting = sum(len(o.to_make) + len(o.creating) for o in self.state.orders if not o.done)
        check_order_funds(
            self.algorand, self.config.name, self.address, decisions, max_price, waiting,
            _made(anyway=anyway),
        )  # fmt: skip
        record = OrderRecord(
            order_id=len(self.state.orders) + 1,
            cells=list(order.cells),
            mode=mode,
            resolution_m=order.resolution_m,
            min_coverage_permille=order.min_coverage_permille,
            max_price_microalgo=order.max_price_microalgo or self.config.order.max_price_microalgo,
            windows=asdict(windows),
            created_time=time.time(),
            decisions=[_decision_dict(d) for d in decisions],
            to_make=[d.cell_id for d in decisions if d.decision in _made(anyway=anyway)],
        )
        self.state.orders.append(record)
        self.save()
        for d in decisions:
            if d.decision is Decision.BUY and d.listing is not None:
                self._buy(record, d)
        return record, decisions

    def _buy(self, record: OrderRecord, decision: CellDecision) -> None:
        listing = decision.listing
        try:
            self.market.buy_map(self.address, listing.asset_id)
        except Exception as exc:  # sold meanwhile, or delisted: have it made instead
            log.info(
                "cell %d: buying NFT %d failed (%s); making it",
                decision.cell_id,
                listing.asset_id,
                short_error(exc),
            )
            record.to_make.append(decision.cell_id)
            self.save()
            return
        record.purchases[str(decision.cell_id)] = {
            "asset": listing.asset_id,
            "price": listing.price_microalgo,
            "seller": listing.seller,
        }
        self.save()
        log.info(
            "cell %d: bought map NFT %d for %s",
            decision.cell_id,
            listing.asset_id,
            format_algo(listing.price_microalgo),
        )

    # ------------------------------------------------------------------ following the jobs

    def step(self) -> list[str]:
        """One pass over every open order and job, on one read of the round and the app's
        global state (Market.tick); returns what it did."""
        with self.market.tick():
            return self._step()

    def _step(self) -> list[str]:
        actions: list[str] = []
        current = self.stepped_round = self.round()
        self.learn_prices()
        for record in self.state.orders:
            if not record.done:
                actions.extend(self._open_jobs(record, current))
        for job in self.state.jobs.values():
            if not job.state.final or not job.bids_settled:
                action = self._step_job(job, current)
                if action:
                    actions.append(action)
        for record in self.state.orders:
            if not record.done and self._order_finished(record):
                record.done = True
                actions.append(f"order {record.order_id} finished")
        self.save()
        return actions

    def _order_finished(self, record: OrderRecord) -> bool:
        if record.to_make or record.creating:
            return False
        return all(
            self.state.jobs[str(job_id)].state.final and self.state.jobs[str(job_id)].bids_settled
            for job_id in record.jobs.values()
        )

    def _open_jobs(self, record: OrderRecord, current: int) -> list[str]:
        actions = []
        for cell_key, since in list(record.creating.items()):  # a create sent before a restart?
            job_id = self._find_created(int(cell_key), since)
            if job_id is not None:
                self._track(record, int(cell_key), job_id, current)
                actions.append(f"cell {cell_key}: found job {job_id} created before a restart")
            del record.creating[cell_key]
            if job_id is None:
                record.to_make.insert(0, int(cell_key))
        # All at once: every robot has to commit (then reveal) a bid on every job within the
        # windows, so they grow with the number of jobs opened together (rounds also pass with
        # each transaction on a dev-mode chain), up to the market's maximum.
        scale = len(record.to_make) if record.mode == "parallel" else 1
        rules = self.market.rules
        while record.to_make:
            if record.mode == "sequential" and any(
                self.state.jobs[str(j)].state == JobState.OPEN for j in record.jobs.values()
            ):
                break  # the next job opens once the previous one is awarded
            cell = record.to_make.pop(0)
            record.creating[str(cell)] = current
            self.save()
            w = record.windows
            windows = Windows(
                commit=min(w["commit"] * scale, int(rules.commit.max_rounds)),
                reveal=min(w["reveal"] * scale, int(rules.reveal.max_rounds)),
                delivery=w["delivery"],
                accept=w["accept"],
            )
            try:
                result = self.market.create_job(
                    self.address,
                    cell,
                    max_price=record.max_price_microalgo,
                    detail=Detail(
                        resolution_mm=round(record.resolution_m * 1000),
                        min_coverage=record.min_coverage_permille,
                        min_jobs=self.config.order.min_provider_jobs,
                        min_score_bps=self.config.order.min_provider_score_bps,
                    ),
                    windows=windows,
                )
            except Exception as exc:
                del record.creating[str(cell)]
                record.to_make.insert(0, cell)
                self.save()
                actions.append(f"cell {cell}: create_job failed, will retry ({short_error(exc)})")
                break
            del record.creating[str(cell)]
            self._track(record, cell, int(result.value), current)
            actions.append(
                f"cell {_nth(record, cell)}: job {result.value} open, "
                f"{format_algo(record.max_price_microalgo)} escrowed (each bid bonds "
                f"{format_algo(self.market.bond_for(record.max_price_microalgo))}"
                f"{self._gate_text()})"
            )
            if record.mode == "sequential":
                break
        return actions

    def _gate_text(self) -> str:
        """The bidders' gate of the jobs this orderer opens, for its job lines ("" for none)."""
        jobs = self.config.order.min_provider_jobs
        score = self.config.order.min_provider_score_bps
        if jobs == 0 and score == 0:
            return ""
        return f"; bidders need {jobs} paid job(s) and a score of {score / 10_000:.4g}"

    def _track(self, record: OrderRecord, cell: int, job_id: int, current: int) -> None:
        record.jobs[str(cell)] = job_id
        self.state.jobs[str(job_id)] = OrderedJob(
            job_id=job_id,
            cell_id=cell,
            order_id=record.order_id,
            max_price=record.max_price_microalgo,
            created_round=current,
            created_time=time.time(),
        )
        self.save()

    def _find_created(self, cell: int, since_round: int) -> int | None:
        known = {int(k) for k in self.state.jobs}
        for job_id in range(self.market.job_count(), 0, -1):
            if job_id in known:
                continue
            job = self.market.job(job_id)
            if job is None:
                continue
            if job.created_round < since_round:
                break
            if job.orderer == self.address and int(job.cell_id) == cell:
                return job_id
        return None

    def _job_in_auction(self, job_id: int, current: int) -> Any:
        """The job's box, or the copy read in an earlier round while it provably holds: an open
        job stays open with the same windows until its reveal window has ended (close_auction
        needs a later round), and before that the orderer only waits. Only the bid counters
        move meanwhile; they are taken from the read after the window (the award's line)."""
        known = self._auctions.get(job_id)
        if known is not None and current < int(known.reveal_end):
            return known
        onchain = self.market.job(job_id)
        if (
            onchain is not None
            and onchain.status == Status.OPEN
            and current < int(onchain.reveal_end)
        ):
            self._auctions[job_id] = onchain
        else:
            self._auctions.pop(job_id, None)
        return onchain

    def _step_job(self, job: OrderedJob, current: int) -> str | None:
        onchain = self._job_in_auction(job.job_id, current)
        if job.state in (JobState.REJECTING, JobState.DISPUTED):
            return self._step_dispute(job, onchain, current)
        if onchain is None:  # box deleted: everything about the job is settled
            job.bids_settled = True
            if not job.state.final:
                job.state = JobState.ACCEPTED if job.asset else JobState.RECLAIMED
                job.finished_time = job.finished_time or time.time()
            return None
        job.bids, job.reveals = int(onchain.bids), int(onchain.reveals)
        status = Status(onchain.status)
        if status == Status.OPEN:
            if current >= onchain.reveal_end:
                return self._close_auction(job, current)
            return None
        if job.state == JobState.OPEN:
            clear_sent(job)  # closed: by our close in flight, or by the winner
            job.closed_round = job.closed_round or current
            self._settle_losing_bids(job, onchain, current)
            if status == Status.EXPIRED:
                job.state = JobState.EXPIRED
                if onchain.bids == 0:
                    job.notes.append("no bid")
                elif onchain.reveals == onchain.bids:
                    job.notes.append("no valid bid")
                else:
                    sealed = int(onchain.bids) - int(onchain.reveals)
                    job.notes.append(
                        f"void: {sealed} of {onchain.bids} bids left sealed (their bonds burned)"
                    )
            else:
                job.state = JobState.AWARDED
                job.winner = str(onchain.winner)
                job.price = int(onchain.price)
                job.awarded_round = current
                return (
                    f"job {job.job_id}: cell {job.cell_id} awarded to {job.winner[:8]}... at "
                    f"{format_algo(job.price)} ({job.reveals} of {job.bids} bids revealed)"
                )
        if status == Status.EXPIRED or (
            status == Status.AWARDED and current >= onchain.delivery_end
        ):
            if status == Status.AWARDED:
                job.notes.append("the winner did not deliver in time (its bond is burned)")
            try:
                self.market.reclaim(self.address, job.job_id)
            except Exception as exc:
                again = self.market.job(job.job_id)
                if again is not None and again.status in (Status.EXPIRED, Status.AWARDED):
                    return f"job {job.job_id}: reclaim failed ({short_error(exc)})"
            job.state = JobState.RECLAIMED
            job.finished_time = time.time()
            job.refund_round = self.round()
            self._settle_losing_bids(job, None, current)
            return f"job {job.job_id} (cell {job.cell_id}): {ended_plainly(job)}"
        if status in (Status.DELIVERED, Status.PAID) and job.state in (
            JobState.AWARDED,
            JobState.OPEN,
        ):
            job.asset = int(onchain.asset)
            before, job.state = job.state, JobState.DELIVERED
            fetched = getattr(self.store, "fetch_count", 0)
            problems = self.validate(job, onchain)
            if problems and status == Status.DELIVERED:
                # A fetch that found no peer may have taken many rounds: judge the time left on
                # the chain's round now, not the one this step began with.
                now = self._round_now()
                if all(UNAVAILABLE in p for p in problems) and may_fetch_again(
                    began=current, now=now, patience_end=_patience_end(onchain)
                ):
                    job.state = before  # the seller's node may be back: fetch again next poll
                    return (
                        f"job {job.job_id}: map not fetched yet, will retry: {'; '.join(problems)}"
                    )
                current = now
            if problems:
                job.notes.extend(problems)
                if status == Status.DELIVERED and current <= int(onchain.accept_end):
                    return self.reject(job, problems)
                job.state = JobState.REJECTED
                return f"job {job.job_id}: delivery NOT accepted: {'; '.join(problems)}"
            return self.accept_delivery(job) + _fetched_from(self.store, fetched)
        if status == Status.PAID and job.state in (
            JobState.REJECTED,
            JobState.DELIVERED,
            JobState.DISPUTED,
        ):
            try:  # the winner was paid by its claim; collect the NFT so the job can close
                self.market.accept(self.address, job.job_id)
            except Exception as exc:
                return f"job {job.job_id}: collecting the NFT failed ({short_error(exc)})"
            job.state = JobState.COLLECTED
            job.finished_time = time.time()
            job.notes.append("the winner claimed payment after the acceptance deadline")
            return f"job {job.job_id}: {job.notes[-1]}; NFT {job.asset} collected"
        if status == Status.DELIVERED and job.state == JobState.DELIVERED:
            return self.accept_delivery(job)  # an earlier acceptance did not land
        if status == Status.SETTLED:
            job.state = job.state if job.state.final else JobState.ACCEPTED
            self._settle_losing_bids(job, onchain, current)
        return None

    def _close_auction(self, job: OrderedJob, current: int) -> str | None:
        """Close the auction, sent without waiting for its block: the auctions of an order end
        together, and each close that waited for its block held up the next (50 jobs, 50
        rounds). The next reads show the award; a close the node refused or forgot is sent
        again (agents.in_flight)."""
        landing, why = may_still_land(self.market, job, current)
        if landing:
            return None
        try:
            sent = self.market.submit(self.market.compose_close_auction(self.address, job.job_id))
        except Exception as exc:
            again = self.market.job(job.job_id)
            if again is not None and again.status == Status.OPEN:
                return f"job {job.job_id}: close failed ({short_error(exc)})"
            return None  # the winner closed it first: the next read shows its award
        mark_sent(job, sent, current)
        job.closed_round = current
        again = f" again (the last did not land: {why})" if why else ""
        return f"job {job.job_id}: auction closing{again}"

    # ------------------------------------------------------------------ disputes

    def reject(self, job: OrderedJob, problems: list[str]) -> str:
        """Refuse a delivery that failed validation: our reasons go to the content store (the
        evidence's CID digest goes on chain), a fresh secret seed to the ledger, both before
        the rejection is sent, so a restart re-sends the same rejection or finds it landed."""
        evidence = json.dumps(
            {
                "job_id": job.job_id,
                "cell_id": job.cell_id,
                "asset": job.asset,
                "orderer": self.address,
                "problems": problems,
            },
            sort_keys=True,
            separators=(",", ":"),
        ).encode()
        job.evidence_cid = str(self.store.put(evidence))
        job.seed = new_salt().hex()
        job.state = JobState.REJECTING
        self.save()
        return self._send_reject(job, f"delivery rejected: {'; '.join(problems)}")

    def _send_reject(self, job: OrderedJob, said: str) -> str:
        digest = bytes(parse_cid(job.evidence_cid).raw_digest)
        try:
            self.market.reject(
                self.address, job.job_id, evidence=digest, seed=bytes.fromhex(job.seed)
            )
        except Exception as exc:
            if self.market.dispute(job.job_id) is None:
                return f"job {job.job_id}: reject failed, will retry ({short_error(exc)})"
        job.state = JobState.DISPUTED
        self.save()
        bond = self.market.dispute(job.job_id)
        bonded = f" (bond {int(bond.bond)} microalgo)" if bond is not None else ""
        return f"job {job.job_id}: {said}{bonded}; evidence {job.evidence_cid}"

    def _step_dispute(self, job: OrderedJob, onchain: Any, current: int) -> str | None:
        """Follow our rejection to its end: reveal our seed once the winner defends (silence
        would lose), draw the auditor, apply the defaults that favour us once a deadline
        passed, and book the outcome."""
        if onchain is None:  # map bad or void: the job is closed and our money is back
            job.state, job.bids_settled = JobState.REFUNDED, True
            job.finished_time = time.time()
            job.notes.append("refunded: the disputed map was found bad (or the dispute void)")
            return f"job {job.job_id}: {job.notes[-1]}"
        dispute = self.market.dispute(job.job_id)
        if job.state == JobState.REJECTING:
            if dispute is None and Status(onchain.status) == Status.DELIVERED:
                if current > int(onchain.accept_end):
                    job.state = JobState.REJECTED
                    return f"job {job.job_id}: the review window closed before our rejection"
                return self._send_reject(job, "rejection sent again after a restart")
            job.state = JobState.DISPUTED
        if dispute is None:  # resolved: the map was found good (PAID), the NFT is ours to take
            try:
                self.market.accept(self.address, job.job_id)
            except Exception as exc:
                return f"job {job.job_id}: collecting the NFT failed ({short_error(exc)})"
            job.state, job.finished_time = JobState.COLLECTED, time.time()
            job.notes.append("the dispute found the map good: the winner was paid")
            return f"job {job.job_id}: {job.notes[-1]}; NFT {job.asset} collected"
        stage, stale = DisputeStage(dispute.stage), current > int(dispute.deadline)
        try:
            if stage == DisputeStage.DEFENDED and not stale:
                self.market.reveal_seed(self.address, job.job_id, bytes.fromhex(job.seed))
                return f"job {job.job_id}: the winner defends; our seed revealed"
            if stage == DisputeStage.DRAWING:
                result = self.market.draw_auditor(self.address, job.job_id)
                drawn = [e.args["auditor"] for e in result.events if e.name == "AuditorDrawn"]
                if not drawn:
                    return f"job {job.job_id}: no auditor to draw: the arbiter decides"
                if drawn[0] == ZERO_ADDRESS:
                    return f"job {job.job_id}: the auditor drawn is not independent; drawing again"
                return f"job {job.job_id}: auditor {drawn[0]} drawn"
            if stage == DisputeStage.REPORTED and dispute.passed and not stale:
                return self._appeal(job)
            ours = stage in (DisputeStage.REJECTED, DisputeStage.AUDIT) or (
                stage in (DisputeStage.REPORTED, DisputeStage.APPEALED) and not dispute.passed
            )
            if stale and ours:
                self.market.advance(self.address, job.job_id)
                return f"job {job.job_id}: dispute deadline passed at stage {stage.name}: advanced"
        except Exception as exc:
            return f"job {job.job_id}: dispute step {stage.name} failed ({short_error(exc)})"
        return None

    def _appeal(self, job: OrderedJob) -> str:
        """The auditor passed a map our own checks refused: the arbiter hears it. Our reasons
        are checks anyone can repeat from the chain and the content store, so a pass against
        them is a report to contest (a lazy auditor's, the experiments show: its record only
        shows it when it is overturned); the fee is the arbiter's if it rules, ours again if it
        stays silent, and winning gets back the escrow and the bond."""
        self.market.appeal(self.address, job.job_id)
        fee = int(self.market.dispute_rules.appeal_fee)
        job.notes.append(f"the auditor passed a map our checks refuse: appealed ({fee} microalgo)")
        return f"job {job.job_id}: {job.notes[-1]}"

    def accept_delivery(self, job: OrderedJob) -> str:
        try:
            self.market.accept(self.address, job.job_id)
        except Exception as exc:
            return f"job {job.job_id}: accept failed, will retry ({short_error(exc)})"
        job.state = JobState.ACCEPTED
        job.finished_time = time.time()
        return f"job {job.job_id}: delivery validated and accepted: NFT {job.asset} is ours"

    def validate(self, job: OrderedJob, onchain: Any) -> list[str]:
        """Check a delivery before paying for it: the NFT's ARC-19 metadata and the map itself,
        both fetched by CID, and the ordered detail."""
        info = fetch_map(self.algorand, self.market, self.store, int(onchain.asset))
        if info is None:
            return [f"asset {onchain.asset} is not a map NFT of this market"]
        problems = list(info.problems)
        if info.metadata is not None:
            meta = info.metadata
            problems += verify_map_content(self.store, info, bytes(onchain.content_hash))
            if meta.cell_id != job.cell_id:
                problems.append(f"the map is of cell {meta.cell_id}, not {job.cell_id}")
            if meta.job_id != job.job_id or meta.app_id != self.market.app_id:
                problems.append("the metadata names another job or market")
            need_mm = int(onchain.detail.resolution_mm)
            if round(meta.quality.resolution_m * 1000) > need_mm:
                problems.append(f"resolution {meta.quality.resolution_m} m is coarser than ordered")
            if meta.quality.coverage_permille < int(onchain.detail.min_coverage):
                problems.append(f"coverage {meta.quality.coverage_permille} per mille is too low")
            if not problems:
                problems += self.coverage_problems(meta, job.cell_id)
        return problems

    def coverage_problems(self, meta: Any, cell_id: int) -> list[str]:
        """The coverage measured from the delivered map file itself, against the coverage the
        robot declares (a map placed by its frame; one made before maps declared a frame
        cannot be placed, and is taken at its word)."""
        from agents.audit import AuditError, coverage_problem, measured_coverage
        from agents.auditor import delivered_map
        from sim.external_map import cell_polygon

        if meta.frame is None:
            return []
        try:
            delivered = delivered_map(self.store, meta, meta.frame.cell_centre_m)
        except (AuditError, ContentStoreError) as exc:
            return [f"the map file cannot be read: {exc}"]
        polygon = cell_polygon(self.market.goldberg_grid(), cell_id)
        measured = measured_coverage(delivered, polygon)
        problem = coverage_problem(declared=meta.quality.coverage_permille, measured=measured)
        return [problem] if problem else []

    def _settle_losing_bids(self, job: OrderedJob, onchain: Any, current: int) -> None:
        """Settle the bids left sealed once the auction is closed (their bonds are burned; the
        job box's deposit comes back once no bid is left); a revealed losing bid is its robot's
        to settle, and ours only once the robot is late. The winner's bid is settled with the
        job."""
        if job.bids_settled:
            return
        winner = str(onchain.winner) if onchain is not None else job.winner
        robots_late = current > job.closed_round + SETTLE_GRACE_ROUNDS
        remaining = 0
        for bidder, bid in self.market.bids_of_job(job.job_id).items():
            if bidder == winner and onchain is not None:
                continue  # the winner's bid is settled with the job
            if bid.revealed and not robots_late:
                remaining += 1
                continue
            try:
                self.market.settle_bid(self.address, job.job_id, bidder=bidder)
            except Exception as exc:
                if self.market.bid(job.job_id, bidder) is not None:
                    remaining += 1
                    log.info(
                        "job %d: settling %s's bid failed (%s)",
                        job.job_id,
                        bidder[:8],
                        short_error(exc),
                    )
        job.bids_settled = remaining == 0 and job.state.final

    # ------------------------------------------------------------------ running

    def waiting_for(self) -> str:
        """One line: the round, and what each unfinished job waits for."""
        open_jobs = [j for j in self.state.jobs.values() if not j.state.final]
        queued = sum(len(o.to_make) + len(o.creating) for o in self.state.orders if not o.done)
        parts = [f"job {j.job_id} (cell {j.cell_id}) {j.state}" for j in open_jobs[:4]]
        if len(open_jobs) > 4:
            parts.append(f"{len(open_jobs) - 4} more")
        if queued:
            parts.append(f"{queued} cell(s) queued")
        return f"round {self.round()}: waiting: {', '.join(parts) or 'nothing open'}"

    def follow(self, until_done: bool = True, timeout_s: float | None = None) -> bool:
        """Step until every order is finished (or the timeout); True if all finished."""
        deadline = None if timeout_s is None else time.time() + timeout_s
        said = time.time()
        while True:
            actions: list[str] = []
            try:
                actions = self.step()
                for action in actions:
                    log.info(action)
                if actions:
                    said = time.time()
                elif time.time() - said >= HEARTBEAT_S:  # a long wait is not a silent one
                    log.info(self.waiting_for())
                    said = time.time()
            except (OSError, ConnectionError, TimeoutError) as exc:
                self._auctions.clear()  # after an outage, read every job again
                log.warning("chain unreachable (%s); retrying", short_error(exc))
                time.sleep(1.0)
                continue
            if all(o.done for o in self.state.orders):
                return True
            if not until_done or (deadline is not None and time.time() > deadline):
                return False
            self._pause(busy=bool(actions), deadline=deadline)

    def _pause(self, *, busy: bool, deadline: float | None) -> None:
        """Wait for the chain to move rather than poll it: what the orderer waits for (bids,
        deliveries, deadlines in rounds) comes with a new block, so an idle step is followed by
        a long poll for the next round, at most `round_wait_s` and never past the deadline; a
        step that acted is followed by `poll_s`. A failed wait is the next step's to meet."""
        wait_s = self.config.round_wait_s
        if deadline is not None:
            wait_s = min(wait_s, max(0.0, deadline - time.time()))
        if busy or wait_s <= 0:
            time.sleep(self.config.poll_s)
            return
        try:
            seen = self.stepped_round if self.stepped_round is not None else self.round()
            self.market.wait_for_round_after(seen, max_wait_s=wait_s)
        except Exception:
            time.sleep(self.config.poll_s)


def _made(*, anyway: bool) -> tuple[Decision, ...]:
    return (Decision.MAKE, Decision.UNSERVED) if anyway else (Decision.MAKE,)


def _nth(record: OrderRecord, cell: int) -> str:
    """'2 of 7 (1149015056628)': where a cell stands in its order."""
    return f"{record.cells.index(cell) + 1} of {len(record.cells)} ({cell})"


def ended_plainly(job: OrderedJob) -> str:
    """How a job that ended without a map reads to a person."""
    refunded = f"{short_algo(job.max_price)} refunded" + (
        f" in round {job.refund_round}" if job.refund_round else ""
    )
    if "no bid" in job.notes:
        return f"no robot bid: {refunded}"
    return f"{job.notes[-1] if job.notes else 'no map'}: {refunded}"


def _decision_dict(d: CellDecision) -> dict[str, Any]:
    return {
        "cell_id": d.cell_id,
        "decision": str(d.decision),
        "reasons": list(d.reasons),
        "expected_microalgo": d.expected_cost_microalgo,
        "listing_price": d.listing.price_microalgo if d.listing else None,
        "make_estimate": d.make_estimate.price_microalgo if d.make_estimate else None,
    }


UNAVAILABLE = "not available"  # agents.market_view's word for content that could not be fetched


def may_fetch_again(*, began: int, now: int, patience_end: int) -> bool:
    """Whether content that could not be fetched may be tried once more: only if another
    attempt as long as this one (from round `began` to `now`) still ends before the patience
    round. Silence pays the winner, so the last attempt must leave time to reject: a junk
    delivery whose every fetch waits out a timeout is rejected, never paid by default."""
    return now + max(0, now - began) < patience_end


def _patience_end(onchain: Any) -> int:
    """The round until which content that cannot be fetched is tried again (the seller's node
    may be down): the first half of the review window; after it, a map nobody can fetch is
    rejected while there is still time to."""
    window = int(onchain.windows.accept)
    return int(onchain.accept_end) - window + window // 2


def _fetched_from(store: ContentStore, count_before: int) -> str:
    """Where the reads since `count_before` came from, for stores that record it (IPFS nodes)."""
    new = getattr(store, "fetch_count", 0) - count_before
    if new <= 0:
        return ""
    fetches = list(store.fetches)[-new:]  # type: ignore[attr-defined]
    peers = sorted({p for f in fetches for p in f.served_by})
    source = f"peer {', '.join(peers)}" if peers else "its own node"
    ms = sum(f.seconds for f in fetches) * 1000
    size = sum(f.size for f in fetches)
    return f" (fetched {len(fetches)} files, {size} bytes, over IPFS from {source} in {ms:.0f} ms)"

"""Disputes as the dashboard shows them: stage, deadline, evidence, auditor, report, outcome.

A dispute's story is in its events (`ui.history.DisputeRecord`); while it is live, its box
(`Market.dispute`) holds the stage and the deadline that count, so those are read from the box.
The per-spot scores are in no event and no box: they are the arguments of the auditor's
`report` call, read from the block that holds it. Both parties' evidence is content-addressed
(the chain holds the CID digest of a CIDv0), fetched from the content store and verified.

The auditor's sample spots are `agents.audit.sample_spots` of the dispute's mix in the cell's
own frame, the same function the auditor drives to and scores with, carried into the area's
frame for the map.
"""

from __future__ import annotations

import json
import threading
from dataclasses import dataclass
from typing import Any

import numpy as np
from algosdk import abi
from multiformats import CID, multihash

from agents.audit import sample_spots
from market.client import (
    DISPUTE_BOX_MBR,
    ORDERER_BOX_MBR,
    DisputeStage,
    challenge_bond,
    rejection_payment,
)
from market.events import fetch_block
from sim.external_map import cell_polygon
from sim.grid import local_frame
from ui.history import ZERO_ADDRESS, DisputeRecord, JobRecord

# The contract's DisputeStage, in the words of a person following the dispute.
STAGE_TEXT = {
    "rejected": "rejected: the provider concedes or defends",
    "defended": "defended: the orderer reveals its seed",
    "drawing": "drawing the auditor",
    "audit": "being audited: the auditor re-surveys the sample spots",
    "reported": "audit reported: either side may appeal",
    "appealed": "appealed: the arbiter rules",
    "resolved": "resolved",
}
OUTCOME_TEXT = {
    "map_bad": "map found bad: the orderer is refunded, the NFT destroyed",
    "map_good": "map found good: the provider is paid",
    "void": "void: everyone's money back, the NFT destroyed",
}
REASON_LIMIT = 200  # characters of a rejection's reason (one line)
REPORT_METHOD = abi.Method.from_signature("report(uint64,uint16[],byte[32])void")


def evidence_cid(digest_hex: str) -> str:
    """The CIDv0 a CID digest on chain names (the content stores' form: plain `ipfs add`)."""
    return str(CID("base58btc", 0, "dag-pb", multihash.wrap(bytes.fromhex(digest_hex), "sha2-256")))


def stage_of(record: DisputeRecord, box: Any | None) -> str:
    """The live box's stage while there is one, else what the events said."""
    if box is not None:
        return DisputeStage(int(box.stage)).name.lower()
    return record.stage


def rejection_terms(market: Any, orderer: str, price: int) -> dict[str, int | bool]:
    """What a rejection puts at stake (the contract's rule): the challenge bond, and what the
    call pays in all (the bond, the dispute box back at the end, the orderer's record box the
    first time, kept for good)."""
    rules = market.dispute_rules
    first = market.orderer_record(orderer) is None
    return {
        "bond": challenge_bond(rules, price),
        "payment": rejection_payment(rules, price, first),
        "dispute_deposit": DISPUTE_BOX_MBR,
        "record_deposit": ORDERER_BOX_MBR if first else 0,
        "first_rejection": first,
        "audit_fee": int(rules.audit_fee),
    }


def reason_problem(reason: Any) -> str | None:
    """Why a rejection's reason is refused (None: fine): required, one line, limited."""
    if not isinstance(reason, str) or not reason.strip():
        return "give a 'reason' for the rejection (one line)"
    if any(ch in reason for ch in "\r\n") or not reason.isprintable():
        return "the reason must be one line of printable text"
    if len(reason.strip()) > REASON_LIMIT:
        return f"the reason must be at most {REASON_LIMIT} characters, got {len(reason.strip())}"
    return None


def report_scores(algorand: Any, app_id: int, rnd: int, job_id: int) -> list[int] | None:
    """The per-spot scores of the auditor's `report` call for `job_id` in block `rnd` (None
    when the block holds no such call)."""
    selector = REPORT_METHOD.get_selector()
    types = [a.type for a in REPORT_METHOD.args]
    for stxn in fetch_block(algorand, rnd).get("txns", []) or []:
        txn = stxn.get("txn", {})
        args = txn.get("apaa") or []
        if txn.get("type") != b"appl" or int(txn.get("apid", 0) or 0) != app_id:
            continue
        ours = len(args) == 4 and bytes(args[0]) == selector
        if ours and types[0].decode(bytes(args[1])) == job_id:
            return [int(s) for s in types[1].decode(bytes(args[2]))]
    return None


@dataclass
class DisputeReader:
    """What the chain and the content store say of disputes, each immutable part read once
    (scores by job and round, evidence by CID)."""

    algorand: Any
    market: Any
    store: Any

    def __post_init__(self) -> None:
        self._scores: dict[tuple[int, int], list[int] | None] = {}
        self._documents: dict[str, dict[str, Any] | str] = {}
        self._lock = threading.Lock()

    def scores(self, record: DisputeRecord) -> list[int] | None:
        if record.reported_round is None:
            return None
        key = (record.job_id, record.reported_round)
        with self._lock:
            if key in self._scores:
                return self._scores[key]
        found = report_scores(
            self.algorand, self.market.app_id, record.reported_round, record.job_id
        )
        with self._lock:
            self._scores[key] = found
        return found

    def document(self, digest_hex: str) -> tuple[bytes | None, str]:
        """The evidence bytes a CID digest names, verified against their CID; else why not."""
        cid = evidence_cid(digest_hex)
        try:
            return self.store.get(cid), ""
        except Exception as exc:  # not in the store (yet), or bytes that fail their CID
            return None, f"evidence {cid} not available: {str(exc).splitlines()[0][:200]}"

    def summary(self, digest_hex: str) -> dict[str, Any] | str:
        """The evidence JSON parsed (cached once fetched), or why it could not be read."""
        with self._lock:
            if digest_hex in self._documents:
                return self._documents[digest_hex]
        data, why = self.document(digest_hex)
        if data is None:
            return why  # not cached: the store may have it later
        try:
            doc: dict[str, Any] | str = json.loads(data)
        except ValueError:
            doc = "the evidence is not JSON"
        with self._lock:
            self._documents[digest_hex] = doc
        return doc


def dispute_json(
    reader: DisputeReader, job: JobRecord, last_round: int, names: dict[str, str]
) -> dict[str, Any]:
    """One dispute as the panel shows it."""
    d = job.dispute
    assert d is not None
    box = reader.market.dispute(job.job_id) if d.stage != "resolved" else None
    stage = stage_of(d, box)
    rules = reader.market.dispute_rules
    deadline = int(box.deadline) if box is not None else None
    auditor = str(box.auditor) if box is not None and int(box.stage) >= 3 else d.auditor
    scores = reader.scores(d)
    evidence = reader.summary(d.evidence)
    out: dict[str, Any] = {
        "job_id": job.job_id,
        "cell_id": job.cell_id,
        "asset": job.asset,
        "price": job.price,
        "orderer": d.orderer,
        "orderer_name": names.get(d.orderer, ""),
        "winner": job.winner,
        "winner_name": names.get(job.winner, ""),
        "stage": stage,
        "stage_text": STAGE_TEXT[stage],
        "deadline": deadline,
        "rounds_left": None if deadline is None else max(0, deadline - last_round),
        "bond": d.bond,
        "rejected_round": d.rejected_round,
        "evidence": {
            "cid": evidence_cid(d.evidence),
            "url": f"/api/disputes/{job.job_id}/evidence.json",
            "problems": evidence.get("problems") if isinstance(evidence, dict) else None,
            "unavailable": evidence if isinstance(evidence, str) else "",
        },
        "auditor": auditor if auditor != ZERO_ADDRESS else "",
        "attempts": int(box.attempts) if box is not None else d.attempts,
        "missed": list(d.missed),
        "audit": None,
        "outcome": None,
    }
    out["auditor_name"] = names.get(out["auditor"], "")
    if d.reported_round is not None:
        spot_pass = int(rules.spot_pass)
        out["audit"] = {
            "spots": int(rules.spots),
            "spots_needed": int(rules.spots_needed),
            "spot_pass": spot_pass,
            "passes": d.passes,
            "passed": d.passed,
            "scores": scores,
            "spot_passed": None if scores is None else [s >= spot_pass for s in scores],
            "reported_round": d.reported_round,
            "report_cid": evidence_cid(d.report),
            "report_url": f"/api/disputes/{job.job_id}/report.json",
        }
    if d.appellant == ZERO_ADDRESS:  # no independent auditor could be drawn
        out["escalated"] = True
    elif d.appellant:
        out["appellant"], out["appellant_name"] = d.appellant, names.get(d.appellant, "")
    if d.outcome:
        out["outcome"] = {
            "outcome": d.outcome,
            "text": OUTCOME_TEXT[d.outcome],
            "round": d.resolved_round,
            "to_winner": d.to_winner,
            "to_orderer": d.to_orderer,
            "to_auditor": d.to_auditor,
            "burned": d.burned,
        }
    return out


def audit_spots(grid: Any, area: Any, job: JobRecord, count: int, spot_pass: int, scores):
    """The sample spots of a dispute whose mix is fixed, in the area's frame, each with its
    score and pass/fail once the auditor reported (None if the cell is not drawn here)."""
    d = job.dispute
    if d is None or not d.mix or job.cell_id not in {int(c) for c in area.cells}:
        return None
    spots = sample_spots(bytes.fromhex(d.mix), cell_polygon(grid, job.cell_id), count)
    points = area.project_from(local_frame(grid, job.cell_id), spots)
    if points is None:
        return None
    out = []
    for j, (x, y) in enumerate(np.asarray(points)):
        score = scores[j] if scores is not None and j < len(scores) else None
        out.append(
            {
                "x": round(float(x), 3),
                "y": round(float(y), 3),
                "score": score,
                "passed": None if score is None else score >= spot_pass,
            }
        )
    return {"job_id": job.job_id, "cell_id": job.cell_id, "stage": d.stage, "spots": out}

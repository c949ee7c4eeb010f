"""The contract's hand-made mutants: each breaks one rule that moves money, and names the devnet
tests that must catch it (`scripts/mutation.py --contract` rebuilds the TEAL with each one and
runs those tests on the devnet).

Why by hand: mutmut mutates Python that runs as Python; the contract runs as TEAL compiled by
puyapy, and a rebuild costs tens of seconds, so a few chosen mutants of the rules the market's
trust rests on (`../shared/DESIGN.md`, "Trust") are worth more than thousands of blind ones.

Each entry: a name, the rule it breaks, the exact source text (found once in
`contracts/mapping_market/contract.py`), its replacement, and the pytest node ids (files with
`-k` expressions) expected to fail.
"""

from __future__ import annotations

from dataclasses import dataclass

CONTRACT = "contracts/mapping_market/contract.py"
ONCHAIN = "tests/contracts/test_market_onchain.py"
ATTACKS = "tests/contracts/test_market_attacks.py"
DISPUTES = "tests/contracts/test_market_disputes.py"
GATE = "tests/contracts/test_market_gate.py"


@dataclass(frozen=True)
class ContractMutant:
    name: str
    rule: str
    old: str
    new: str
    tests: tuple[str, ...]  # pytest arguments: files and -k expressions


MUTANTS: tuple[ContractMutant, ...] = (
    ContractMutant(
        "tie-to-later-reveal",
        "a tie goes to the earliest commitment",
        "and seq < job.best_seq.as_uint64())",
        "and seq > job.best_seq.as_uint64())",
        (ONCHAIN, "-k", "tie_goes_to_the_earliest"),
    ),
    ContractMutant(
        "highest-bid-wins",
        "the lowest revealed price wins",
        "price < job.best_price.as_uint64()\n",
        "price > job.best_price.as_uint64()\n",
        (ONCHAIN, "-k", "displaces_the_old or full_job_first_price"),
    ),
    ContractMutant(
        "sealed-bid-does-not-void",
        "a commitment left sealed voids the auction",
        "if reveals > 0 and reveals == job.bids.as_uint64():",
        "if reveals > 0:",
        (ATTACKS, "-k", "test_6_ or test_7_"),
    ),
    ContractMutant(
        "unrevealed-bond-refunded",
        "an unrevealed bid's bond is burned, not refunded",
        "            burned = job.bond.as_uint64()\n            self.burned.value += burned\n",
        "            refunded = job.bond.as_uint64()\n",
        (ONCHAIN, "-k", "left_sealed_voids"),
    ),
    ContractMutant(
        "price-above-max",
        "a revealed price is at most max_price",
        '        assert price <= job.max_price.as_uint64(), "price above max_price"\n',
        "",
        (ONCHAIN, "-k", "above_max_price"),
    ),
    ContractMutant(
        "delivery-counts-from-creation",
        "the delivery deadline counts from the award",
        "delivery_end = Global.round + job.windows.delivery.as_uint64()",
        "delivery_end = job.reveal_end.as_uint64() + job.windows.delivery.as_uint64()",
        (ATTACKS, "-k", "test_2_"),
    ),
    ContractMutant(
        "claim-before-acceptance-ends",
        "the winner claims only once the acceptance window passed",
        '        assert Global.round > job.accept_end.as_uint64(), "acceptance window still open"\n',
        "",
        (ONCHAIN, "-k", "acceptance_timeout_and_claim"),
    ),
    ContractMutant(
        "worse-map-replaces",
        "a worse map cannot push a cell's map out of the registry",
        "flag(job.coverage.as_uint64() < current.coverage.as_uint64())",
        "flag(job.coverage.as_uint64() > current.coverage.as_uint64())",
        (ATTACKS, "-k", "test_8_"),  # both test_8 tests
    ),
    ContractMutant(
        "listing-without-floor",
        "a listing asks at least 0.1 ALGO",
        "assert price >= MIN_LISTING_PRICE,",
        "assert price >= 1,",
        (ATTACKS, "-k", "test_10_a_closed"),
    ),
    ContractMutant(
        "stake-back-with-open-bids",
        "a provider's stake is held while its bids are open",
        '        assert self.providers[Txn.sender].open_bids.as_uint64() == 0, "bids still open"\n',
        "",
        (ATTACKS, "-k", "test_11_"),
    ),
    ContractMutant(
        "audit-always-passes",
        "a map passes only when enough spots score spot_pass",
        "passed = passes >= rules.spots_needed.as_uint64()",
        "passed = passes >= 0",
        (DISPUTES, "-k", "random_bytes_delivery"),
    ),
    ContractMutant(
        "anyone-rejects",
        "only the orderer rejects a delivery",
        '        assert arc4.Address(Txn.sender) == job.orderer, "only the orderer rejects"\n',
        "",
        (DISPUTES, "-k", "only_the_parties_act"),
    ),
    ContractMutant(
        "good-map-bond-not-burned",
        "part of a losing challenge bond is burned",
        "burned = bps_of(rest, rules.burn_bps.as_uint64())",
        "burned = UInt64(0)",
        (DISPUTES, "-k", "honest_map_survives"),
    ),
    ContractMutant(
        "gate-jobs-unchecked",
        "a job's gate refuses a bidder with fewer paid jobs than it asks",
        "        assert paid_jobs >= job.detail.min_jobs.as_uint64(), "
        '"too few paid jobs for the job\'s gate"\n',
        "",
        (GATE, "-k", "fresh_sybil or farming"),
    ),
    ContractMutant(
        "gate-score-unchecked",
        "a job's gate refuses a bidder whose score is below the one it asks",
        '        assert score >= job.detail.min_score_bps.as_uint64(), "score below the job\'s gate"\n',
        "",
        (GATE, "-k", "fresh_sybil or sunk_record"),
    ),
    ContractMutant(
        "gate-score-off-by-one",
        "a bidder whose score equals the job's minimum may bid",
        "assert score >= job.detail.min_score_bps.as_uint64()",
        "assert score > job.detail.min_score_bps.as_uint64()",
        (GATE, "-k", "fresh_sybil or meets_the_gate"),
    ),
)

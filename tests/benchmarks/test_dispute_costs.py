"""benchmarks/dispute_costs.py at a quick size, on the session's chain: four paths (accepted,
conceded, audit passes, audit fails) with the figures a reader of its table would check."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from benchmarks import dispute_costs as dc  # noqa: E402
from deploy.market import DEFAULT_DISPUTE_TERMS  # noqa: E402
from market import client as mk  # noqa: E402

# One worker builds the four paths once (the module fixture) and every test reads them.
pytestmark = [pytest.mark.devnet, pytest.mark.xdist_group("dispute_costs")]

QUICK = ("accepted", "conceded", "audit-passes", "audit-fails")


@pytest.fixture(scope="module")
def costs(chain) -> dict[str, dc.PathCost]:
    bench = dc.new_bench(chain)
    return {p.key: dc.run_path(bench, p) for p in dc.parse_paths(",".join(QUICK))}


def net(cost: dc.PathCost, role: str) -> int:
    return cost.parties[role][2]


def test_every_path_conserves_money_to_the_microalgo(costs) -> None:
    for key, cost in costs.items():
        assert cost.imbalance == 0, key
        for role, figures in cost.parties.items():
            if role.startswith("pool"):  # the pool member nobody drew
                assert figures == (0, 0, 0), (key, role)


def test_a_dispute_costs_more_transactions_and_fees_than_acceptance(costs) -> None:
    baseline = costs["accepted"]
    assert (baseline.txns, baseline.fees) == (9, 13_000)  # 4n + 5 for one bidder
    for key in ("conceded", "audit-passes", "audit-fails"):
        assert costs[key].txns > baseline.txns and costs[key].fees > baseline.fees, key
    assert costs["audit-passes"].txns > costs["conceded"].txns  # an audit is the dearer way


def test_the_loser_pays_the_audit(costs) -> None:
    fee, challenge = int(dc.TERMS.audit_fee), mk.challenge_bond(dc.TERMS, dc.PRICE)
    bond = mk.job_bond(dc.RULES, dc.MAX_PRICE)
    failed, passed = costs["audit-fails"], costs["audit-passes"]
    # Map bad: the winner loses its bid bond (burned) and the audit fee it prepaid; the orderer
    # gets everything back but its first rejection's record box.
    assert net(failed, "winner") == -bond - fee
    assert net(failed, "auditor") == fee
    assert net(failed, "orderer") == -mk.ORDERER_BOX_MBR
    # Map good: the orderer pays as on acceptance plus its whole challenge bond, out of which
    # the auditor is paid and half the rest burned; the winner gets the other half on top.
    rest = challenge - fee
    burned = rest * int(dc.TERMS.burn_bps) // mk.BPS
    accepted = costs["accepted"]
    assert net(passed, "orderer") == net(accepted, "orderer") - challenge - mk.ORDERER_BOX_MBR
    assert net(passed, "winner") == net(accepted, "winner") + rest - burned
    assert net(passed, "auditor") == fee
    assert passed.burned == burned and failed.burned == bond


def test_rounds_count_the_default_windows_waited(costs) -> None:
    assert costs["accepted"].rounds == 1  # accepted in the round after delivery
    appeal = DEFAULT_DISPUTE_TERMS["appeal_rounds"]
    # reject, defend, reveal, draw, report, then the appeal window runs out
    assert costs["audit-fails"].rounds == 5 + appeal + 1
    assert costs["audit-fails"].mainnet_s == pytest.approx((6 + appeal) * 2.8)


def test_an_unknown_path_is_one_error(capsys) -> None:
    with pytest.raises(SystemExit) as exit_:
        dc.main(["--paths", "accepted,bribed"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "error: argument --paths: --paths takes some of accepted," in err
    assert "Traceback" not in err

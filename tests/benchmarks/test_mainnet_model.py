"""benchmarks/mainnet_model.py against the session's chain: the box sizes and deposits it takes
from the ARC-56 spec are those of a real job's boxes, the per-job law it composes from the
methods is the job measured whole, and its requests grow as the agents do."""

from __future__ import annotations

import base64
import json
import sys
from dataclasses import replace
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from benchmarks import mainnet_model as mm  # noqa: E402
from benchmarks import market_costs as mc  # noqa: E402
from market import client as mk  # noqa: E402

pytestmark = pytest.mark.xdist_group("mainnet_model")

NAME = "Selene Robotics."  # 16 bytes: the model's default company name length
SPEC = json.loads(mm.SPEC_PATH.read_text())
KINDS = {k.prefix.encode(): k for k in mm.box_kinds(SPEC, name_bytes=len(NAME))}


def app_boxes(market: mk.Market) -> dict[bytes, bytes]:
    algod = market.algorand.client.algod
    names = [base64.b64decode(b["name"]) for b in algod.application_boxes(market.app_id)["boxes"]]
    return {
        n: base64.b64decode(algod.application_box_by_name(market.app_id, n)["value"]) for n in names
    }


@pytest.fixture(scope="module")
def run(chain) -> dict:
    """A market with two registered robots, one open job with a sealed bid, one complete job
    with both bidding, a survey listed for sale, a delivery rejected and a robot in the audit
    pool: a box of every kind, each step's change of the app's minimum balance recorded."""
    meter = mc.metered_market(chain)
    market = meter.market
    orderer = chain.new_account(50)
    robots = [chain.new_account(10) for _ in range(2)]
    steps: dict[str, int] = {}

    def step(name: str, action) -> None:
        before = mc.min_balance(chain, market.address)
        action()
        steps[name] = mc.min_balance(chain, market.address) - before

    for r in robots:
        step("register_provider", lambda r=r: market.register_provider(r.address, NAME))
    windows = mk.Windows(commit=2, reveal=1, delivery=5, accept=5)
    created = {}
    step(
        "create_job",
        lambda: created.update(
            id=market.create_job(
                orderer.address,
                mc.cell(1),
                max_price=mc.MAX_PRICE,
                detail=mc.DETAIL,
                windows=windows,
            ).value
        ),
    )
    salt = mk.new_salt()
    step(
        "commit_bid",
        lambda: market.commit_bid(robots[0].address, created["id"], price=7, salt=salt),
    )
    job = mc.one_job(meter, orderer, robots, mc.cell(2))
    step(
        "publish_map",
        lambda: market.publish_map(
            robots[0].address,
            mc.cell(3),
            cid_digest=b"\x05" * 32,
            content_hash=b"\x06" * 32,
            coverage=950,
            resolution_mm=40,
            price=1_500_000,
        ),
    )
    # A delivery rejected (the dispute box, the orderer's record) and a robot in the audit pool.
    rejected = mc.awarded(meter, orderer, robots[1], mc.cell(4), windows)
    market.deliver(
        robots[1].address,
        rejected,
        cid_digest=b"\x07" * 32,
        content_hash=b"\x08" * 32,
        coverage=950,
        resolution_mm=40,
    )
    step(
        "reject",
        lambda: market.reject(orderer.address, rejected, evidence=b"\x09" * 32, seed=mk.new_salt()),
    )
    step("join_audit_pool", lambda: market.join_audit_pool(robots[0].address))
    return {"boxes": app_boxes(market), "steps": steps, "measured": mc.Measured([job], meter)}


@pytest.mark.devnet
def test_every_box_on_chain_has_the_size_the_spec_gives(run) -> None:
    seen = set()
    for name, value in run["boxes"].items():
        kind = KINDS[name[:1]]  # a box of a kind the model does not know fails here
        assert (len(name), len(value)) == (kind.name_bytes, kind.value_bytes), kind.map
        seen.add(kind.map)
    assert seen == {kind.map for kind in KINDS.values()}  # every kind the contract has


@pytest.mark.devnet
def test_each_deposit_is_the_apps_minimum_balance_change(run) -> None:
    steps, k = run["steps"], {kind.map: kind.mbr for kind in KINDS.values()}
    assert steps["register_provider"] == k["providers"] + k["reputation"]
    assert steps["create_job"] == k["jobs"] == 2_500 + 400 * (9 + 329)
    assert steps["commit_bid"] == k["bids"]
    assert steps["publish_map"] == k["listings"] + mk.ASSET_MBR
    assert steps["reject"] == k["disputes"] + k["orderer_records"]  # its first rejection
    assert steps["join_audit_pool"] == k["auditors"] + k["slots"]
    # A complete job leaves what the model counts as kept for good: the cell's registry box
    # and the NFT the app created; its job and bid boxes are gone.
    assert run["measured"].jobs[0].kept == k["registry"] + mk.ASSET_MBR
    never = {kind.map for kind in KINDS.values() if kind.life.deleted == "never"}
    assert never == {"registry", "reputation", "orderer_records"}


@pytest.mark.devnet
def test_the_job_composed_from_its_methods_is_the_job_measured_whole(run) -> None:
    market = run["measured"].to_json()
    job = market["jobs"][0]
    assert mm.check_composition(market) == []
    settled = mm.compose(mm.SETTLED, 2, market["methods"])
    assert (settled.txns, settled.fees) == (job["txns"], job["fees"]) == (13, 18_000)
    # every transaction of the job was found in its blocks, at a few hundred bytes each
    assert 200 < mm.bytes_per_txn(market) < 2_000


def scenario(**change) -> mm.Scenario:
    base = mm.Scenario(
        robots=1_000,
        companies=[8, 100],
        orderers=100,
        jobs=10_000,
        cells=10_000,
        bidders=8,
        days=30,
        dispute_share=0.0,
        requests_per_agent_round=4.21,
        round_s=2.8,
    )
    return replace(base, **change)


@pytest.mark.devnet
def test_requests_grow_with_the_agents_and_transactions_with_the_jobs(run) -> None:
    market = run["measured"].to_json()
    one = mm.model(scenario(), market, None, SPEC)
    two = mm.model(
        scenario(robots=2_000, orderers=200, jobs=20_000, cells=20_000), market, None, SPEC
    )
    assert one["requests"]["total_s"] == pytest.approx(1_100 * 4.21 / 2.8)
    assert two["requests"]["total_s"] == pytest.approx(2 * one["requests"]["total_s"])
    assert two["chain"]["txns_per_round"] == pytest.approx(2 * one["chain"]["txns_per_round"])
    # 8 bidders: 4n + 5 transactions, 5,000n + 8,000 microalgo a job
    assert one["chain"]["txns"] == 10_000 * 37 and one["chain"]["fees"] == 10_000 * 48_000
    kept = {r["what"].split(" (")[0]: r for r in one["companies"][0]["storage"]}
    assert kept["registry"]["count"] == 10_000 and kept["reputation"]["count"] == 1_000
    few_cells = mm.model(scenario(cells=500), market, None, SPEC)
    assert {r["what"]: r["count"] for r in few_cells["companies"][0]["storage"]}[
        "registry ('c')"
    ] == 500  # a cell mapped again keeps its one registry box


@pytest.mark.devnet
def test_the_figures_are_written_as_json_and_drawn(run, tmp_path) -> None:
    figures = mm.model(scenario(), run["measured"].to_json(), None, SPEC)
    json.loads(json.dumps(figures))
    mm.plot(figures, tmp_path / "model.png")
    assert (tmp_path / "model.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_default_requests_figure_is_the_one_agents_readme_gives() -> None:
    readme = (ROOT / "agents" / "README.md").read_text()
    assert f"{mm.REQUESTS_PER_AGENT_ROUND} waiting at MainNet's 2.8 s rounds" in readme
    assert mm.MAINNET_ROUND_S == 2.8


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--robots", "0"], "error: argument --robots: must be positive, got 0"),
        (["--companies", "8,x"], "error: argument --companies: integers like 8,20,100"),
        (["--dispute-share", "2"], "error: argument --dispute-share: a share between 0 and 1"),
        (["--bidders", "20", "--robots", "10"], "error: --bidders and every --companies"),
        (["--market-costs", "/nonexistent.json"], "error: cannot read /nonexistent.json"),
        (["--market-costs", str(mm.SPEC_PATH)], "is not what market_costs.py --json writes"),
    ],
)
def test_a_bad_option_is_one_error_line_and_exit_2(argv, message, capsys, tmp_path) -> None:
    with pytest.raises(SystemExit) as exit_:
        mm.main([*argv, "--dispute-costs", "/nonexistent.json", "--out", str(tmp_path)])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert len([line for line in err.splitlines() if line]) == 1

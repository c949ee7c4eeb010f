"""The market on MainNet, extrapolated from what the devnet measures (issue 19): 1,000 robots in
8 to 100 companies and 10,000 jobs. Prints four tables, writes a JSON and a PNG.

    python benchmarks/mainnet_model.py [--market-costs FILE] [--dispute-costs FILE]
        [--robots 1000] [--companies 8,20,50,100] [--orderers 100] [--jobs 10000]
        [--cells 10000] [--bidders 8] [--days 30] [--dispute-share 0.05]
        [--requests-per-agent-round 4.21] [--round-s 2.8] [--out out/mainnet_model]

1. Per job path, transactions, groups (one POST each) and fees: each method's figures as
   benchmarks/market_costs.py measures them, added up along the path, and checked against the
   whole jobs it ran (and their bytes in the blocks); what each dispute path adds, as
   benchmarks/dispute_costs.py measures it.
   Without --market-costs / --dispute-costs (JSON files those scripts write with --json) both
   are measured now on a private embedded devnet (about 40 s).
2. Every box the contract creates: its name and value sizes from the ARC-56 spec in
   contracts/artifacts/, its minimum balance (2,500 + 400 x (name + value bytes) microalgo),
   who pays it, when it is deleted; and their growth for the scenario: the boxes never deleted
   (reputation per robot, registry per cell, orderer record per orderer), the ones held while
   an account takes part, and the ones of the jobs in flight.
3. Algod requests per second: agents x the requests each sends per round (measured by
   benchmarks/market_scale.py; default the latest figure of agents/README.md) / the round
   time, against the free tier of Nodely (algonode.cloud: AlgoKit's default MainNet algod).
4. Transactions and bytes per round for the jobs settled over --days, against MainNet's block
   size limit.
"""

from __future__ import annotations

import argparse
import base64
import json
import math
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from algosdk import abi  # noqa: E402

from benchmarks import dispute_costs, market_costs  # noqa: E402
from market import client as mk  # noqa: E402

SPEC_PATH = ROOT / "contracts" / "artifacts" / "mapping_market" / "MappingMarket.arc56.json"
MAINNET_ROUND_S = dispute_costs.MAINNET_ROUND_S
# The figure agents/README.md gives for benchmarks/market_scale.py (4 robots, 2 orderers, 4 jobs)
# with agents long-polling the next round, as they do by default, at --round-s 2.8.
REQUESTS_PER_AGENT_ROUND = 4.21
REQUESTS_MEASURED_WITH = "4 robots, 2 orderers, 4 jobs"
REQUESTS_SOURCE = (
    "agents/README.md: benchmarks/market_scale.py --round-s 2.8, agents waiting on "
    f"status/wait-for-block-after ({REQUESTS_MEASURED_WITH})"
)


@dataclass(frozen=True)
class FreeTier:
    """Nodely's free algod tier, as https://nodely.io/docs/free/policy states it."""

    per_project_s: int = 1_000  # requests per second per project (site)
    per_ip_s: int = 60  # requests per second per IP address
    posts_per_ip_s: int = 18  # transaction POSTs per second per IP address
    per_day: int = 200_000  # requests per day per project (6 M a month)
    source: str = "https://nodely.io/docs/free/policy"


NODELY = FreeTier()
# go-algorand config/consensus.go: v33 sets MaxTxnBytesPerBlock = 5 * 1024 * 1024, and no later
# version (v34 to v41, future) changes it; what counts is each transaction as the block encodes
# it, ApplyData included.
MAX_TXN_BYTES_PER_BLOCK = 5 * 1024 * 1024
BLOCK_SOURCE = "go-algorand config/consensus.go, MaxTxnBytesPerBlock (5 MiB from v33 to v41)"

# ---- 1. transactions and fees per job path

# Each path as the methods it calls, in market_costs' labels; `n` stands for the bidders.
JOB_PATHS: dict[str, list[tuple[str, str]]] = {
    "settled: n bidders reveal, delivered, accepted": [
        ("create_job", "1"),
        ("commit_bid", "n"),
        ("reveal_bid", "n"),
        ("close_auction", "1"),
        ("deliver", "1"),
        ("settle_bid (revealed)", "n-1"),
        ("accept (with opt-in, last box)", "1"),
    ],
    "void: a bid left sealed, expired, bond burned": [
        ("create_job", "1"),
        ("commit_bid", "1"),
        ("close_auction", "1"),
        ("reclaim (expired)", "1"),
        ("settle_bid (sealed: burned, last box)", "1"),
    ],
    "missed delivery: n bidders, the winner silent": [
        ("create_job", "1"),
        ("commit_bid", "n"),
        ("reveal_bid", "n"),
        ("close_auction", "1"),
        ("settle_bid (revealed)", "n-1"),
        ("reclaim (missed delivery)", "1"),
    ],
    "claimed: n bidders, the orderer silent, NFT collected": [
        ("create_job", "1"),
        ("commit_bid", "n"),
        ("reveal_bid", "n"),
        ("close_auction", "1"),
        ("deliver", "1"),
        ("settle_bid (revealed)", "n-1"),
        ("claim_payment", "1"),
        ("accept (after claim, collect NFT)", "1"),
    ],
}
SETTLED = next(iter(JOB_PATHS))


def times(count: str, n: int) -> int:
    return {"1": 1, "n": n, "n-1": n - 1}[count]


@dataclass(frozen=True)
class PathFigures:
    path: str
    bidders: int
    txns: int
    groups: int
    fees: int


def compose(path: str, n: int, methods: dict[str, dict]) -> PathFigures:
    """A path's transactions, groups and fees: its methods' measured figures added up."""
    steps = [(methods[label], times(count, n)) for label, count in JOB_PATHS[path]]
    return PathFigures(
        path=path,
        bidders=n,
        txns=sum(m["txns"] * k for m, k in steps),
        groups=sum(k for _, k in steps),
        fees=sum(m["fee"] * k for m, k in steps),
    )


def check_composition(market: dict) -> list[str]:
    """Where the settled path composed from the methods differs from the jobs market_costs ran
    whole (empty when every figure agrees): the per-method figures are then the whole story."""
    problems = []
    for job in market["jobs"]:
        got = compose(SETTLED, job["bidders"], market["methods"])
        for name in ("txns", "groups", "fees"):
            if job.get(name) is not None and getattr(got, name) != job[name]:
                problems.append(
                    f"{job['bidders']} bidder(s): {name} composed {getattr(got, name)}, "
                    f"measured {job[name]}"
                )
    return problems


def bytes_per_txn(market: dict) -> float:
    """Mean encoded bytes of a transaction in its block, over the whole jobs measured."""
    jobs = market["jobs"]
    return sum(j["block_bytes"] for j in jobs) / sum(j["txns"] for j in jobs)


def dispute_extras(disputes: dict | None) -> list[tuple[str, int, int]]:
    """(path, transactions, fees) each dispute path adds to the accepted job (one bidder);
    none without the disputes' figures."""
    if disputes is None:
        return []
    paths = disputes["paths"]
    base = next(p for p in paths if p["name"] == dispute_costs.PATHS[0].title)
    return [(p["name"], p["txns"] - base["txns"], p["fees"] - base["fees"]) for p in paths]


# ---- 2. boxes


@dataclass(frozen=True)
class BoxLife:
    per: str  # one box per what
    paid_by: str
    deleted: str  # when, or "never"
    scope: str  # "kept" (never deleted), "held" (while the account takes part), "job"


# What the contract does with each box map of its ARC-56 spec (contracts/mapping_market/).
LIFECYCLES = {
    "providers": BoxLife("registered robot", "the robot", "unregister_provider", "held"),
    "jobs": BoxLife("job", "the orderer", "settled, no bid left", "job"),
    "bids": BoxLife("bid", "the bidder", "settle_bid, the winner's payment, reclaim", "job"),
    "registry": BoxLife("cell with a paid map", "the cell's first paid job", "never", "kept"),
    "listings": BoxLife("map for sale", "the seller", "buy_map, delist_map", "held"),
    "disputes": BoxLife("rejected delivery", "the orderer", "the dispute settled", "job"),
    "auditors": BoxLife("audit pool member", "the member", "leave, or silence", "held"),
    "slots": BoxLife("audit pool member", "the member", "leave, or silence", "held"),
    "reputation": BoxLife("robot identity ever registered", "its registration", "never", "kept"),
    "orderer_records": BoxLife("orderer that ever rejected", "its first reject", "never", "kept"),
}


@dataclass(frozen=True)
class BoxKind:
    map: str
    prefix: str
    name_bytes: int
    value_bytes: int
    life: BoxLife

    @property
    def mbr(self) -> int:
        return mk.box_mbr(self.name_bytes, self.value_bytes)


def abi_type(spec: dict, kind: str, string_bytes: int) -> abi.ABIType:
    """The ABI type of an ARC-56 type name, a string of `string_bytes` counted as the bytes it
    takes (2 of offset, 2 of length, the text): the box's size for a name that long."""
    if kind in spec["structs"]:
        fields = [abi_type(spec, f["type"], string_bytes) for f in spec["structs"][kind]]
        return abi.TupleType(fields)
    if kind == "string":
        return abi.ABIType.from_string(f"byte[{4 + string_bytes}]")
    return abi.ABIType.from_string(kind)


def box_kinds(spec: dict, name_bytes: int) -> list[BoxKind]:
    """Every box map of the spec, sized; a provider's company name taken `name_bytes` long."""
    maps = spec["state"]["maps"]["box"]
    unknown = sorted(set(maps) - set(LIFECYCLES))
    if unknown:
        raise SystemExit(f"error: the contract has boxes this model does not know: {unknown}")
    kinds = []
    for name, box in maps.items():
        prefix = base64.b64decode(box["prefix"])
        key = abi_type(spec, box["keyType"], name_bytes).byte_len()
        value = abi_type(spec, box["valueType"], name_bytes).byte_len()
        kinds.append(BoxKind(name, prefix.decode(), len(prefix) + key, value, LIFECYCLES[name]))
    return kinds


# ---- the scenario


@dataclass(frozen=True)
class Scenario:
    robots: int
    companies: list[int]
    orderers: int
    jobs: int
    cells: int
    bidders: int
    days: float
    dispute_share: float
    requests_per_agent_round: float
    round_s: float
    name_bytes: int = 16

    @property
    def agents(self) -> int:
        return self.robots + self.orderers

    @property
    def rounds(self) -> float:
        return self.days * 86_400 / self.round_s


def job_lifetime_rounds() -> int:
    """The longest a job of the orderer's default windows stays open: commit + reveal +
    delivery + acceptance (agents/orderer/config.py's defaults, read from a minimal config)."""
    import tempfile

    from agents.orderer.config import load_orderer_config

    with tempfile.TemporaryDirectory() as scratch:
        path = Path(scratch) / "so.toml"
        path.write_text('name = "so"\n[account]\nmnemonic_env = "SO_MNEMONIC"\n')
        order = load_orderer_config(path).order
    return order.commit_rounds + order.reveal_rounds + order.delivery_rounds + order.accept_rounds


@dataclass(frozen=True)
class StorageRow:
    what: str
    scope: str
    count: int
    bytes: int  # box names and values
    mbr: int  # microalgo


def storage(
    s: Scenario, kinds: list[BoxKind], companies: int, in_flight: float
) -> list[StorageRow]:
    """The app's storage for the scenario: boxes by kind (and the NFTs the app created), each
    count at its worst: every job paid, every disputed job another orderer's first rejection,
    `in_flight` jobs open at once with all their bids."""
    box = {k.map: k for k in kinds}
    disputed = s.jobs * s.dispute_share
    counts = {
        "reputation": s.robots,
        "registry": min(s.jobs, s.cells),  # a cell mapped again keeps its one entry
        "orderer_records": min(s.orderers, math.ceil(disputed)),
        "providers": s.robots,
        "auditors": companies,  # one pool member per company
        "slots": companies,
        "jobs": math.ceil(in_flight),
        "bids": math.ceil(in_flight * s.bidders),
        "disputes": math.ceil(in_flight * s.dispute_share),
    }
    rows = [
        StorageRow(
            f"{name} ({box[name].prefix!r})",
            box[name].life.scope,
            count,
            count * (box[name].name_bytes + box[name].value_bytes),
            count * box[name].mbr,
        )
        for name, count in counts.items()
    ]
    # The app creates every map NFT and keeps its 0.1 ALGO for good (a bad map's is destroyed:
    # counted here as kept, the worst case).
    rows.append(StorageRow("map NFTs the app created", "kept", s.jobs, 0, s.jobs * mk.ASSET_MBR))
    return rows


def holders_mbr(s: Scenario) -> int:
    """What the orderers' own accounts lock for the NFTs they hold (0.1 ALGO each)."""
    return s.jobs * mk.ASSET_MBR


def requests_per_second(agents: float, per_agent_round: float, round_s: float) -> float:
    return agents * per_agent_round / round_s


# ---- the run


def measured_figures(args: argparse.Namespace) -> tuple[dict, dict]:
    """The market's and the disputes' figures: read from the files given, else measured now."""
    market = disputes = None
    if args.market_costs:
        market = read_json(args.market_costs, "market_costs.py", ("jobs", "methods"))
    if args.dispute_costs:
        disputes = read_json(args.dispute_costs, "dispute_costs.py", ("paths",))
    if market is None or disputes is None:
        from fleet.chain import chain_session

        with chain_session() as chain:
            print(f"measuring on {chain.algorand.client.network().genesis_id} ...", flush=True)
            if market is None:
                market = market_costs.measure(chain, [1, 2, 4, 8]).to_json()
            if disputes is None:
                bench = dispute_costs.new_bench(chain)
                costs = []
                for path in dispute_costs.PATHS:
                    print(f"{path.title} ...", flush=True)
                    costs.append(dispute_costs.run_path(bench, path))
                disputes = dispute_costs.paths_json(costs)
    return market, disputes


def read_json(path: Path, script: str, keys: tuple[str, ...]) -> dict:
    """A JSON file `script --json` wrote; any other file is one error line and exit 2."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        problem = f"cannot read {path}: {exc}"
    else:
        missing = [k for k in keys if not isinstance(data, dict) or k not in data]
        if not missing:
            return data
        problem = f"{path} is not what {script} --json writes: no {', '.join(missing)}"
    print(f"error: {problem}", file=sys.stderr)
    raise SystemExit(2)


def model(s: Scenario, market: dict, disputes: dict | None, spec: dict) -> dict:
    """Every figure of the extrapolation, as plain data (the JSON). Without the disputes'
    figures a disputed job counts as an accepted one."""
    methods = market["methods"]
    measured = [p for p in JOB_PATHS if all(label in methods for label, _ in JOB_PATHS[p])]
    if SETTLED not in measured:
        raise SystemExit(f"error: the market's figures lack a method of {SETTLED!r}")
    paths = [compose(p, s.bidders, methods) for p in measured]  # settled first
    settled = paths[0]
    extras = dispute_extras(disputes)
    worst = max(extras, key=lambda e: e[1], default=("none measured", 0, 0))
    per_txn_bytes = bytes_per_txn(market)
    kinds = box_kinds(spec, s.name_bytes)
    lifetime = job_lifetime_rounds()
    in_flight = min(s.jobs, s.jobs / s.rounds * lifetime)  # jobs a round x rounds each

    txns = s.jobs * (settled.txns + s.dispute_share * worst[1])
    groups = s.jobs * settled.groups
    per_round = txns / s.rounds
    capacity = MAX_TXN_BYTES_PER_BLOCK / per_txn_bytes
    rps = requests_per_second(s.agents, s.requests_per_agent_round, s.round_s)
    per_agent_s = requests_per_second(1, s.requests_per_agent_round, s.round_s)
    companies = []
    for c in s.companies:
        robots = math.ceil(s.robots / c)
        companies.append(
            {
                "companies": c,
                "robots_per_company": robots,
                "requests_s_per_company": requests_per_second(
                    robots, s.requests_per_agent_round, s.round_s
                ),
                "requests_day_per_company": robots * per_agent_s * 86_400,
                "posts_s_per_company": groups / (s.days * 86_400) / c,
                "storage": [asdict(r) for r in storage(s, kinds, c, in_flight)],
            }
        )
    return {
        "scenario": asdict(s),
        "sources": {
            "market_costs": market.get("source"),
            "dispute_costs": disputes.get("source") if disputes else None,
            "requests_per_agent_round": REQUESTS_SOURCE
            if s.requests_per_agent_round == REQUESTS_PER_AGENT_ROUND
            else "--requests-per-agent-round",
            "free_tier": NODELY.source,
            "block_size": BLOCK_SOURCE,
            "round_s": "benchmarks/dispute_costs.py MAINNET_ROUND_S"
            if s.round_s == MAINNET_ROUND_S
            else "--round-s",
        },
        "composition_problems": check_composition(market),
        "paths": [asdict(p) for p in paths],
        "dispute_extras": [{"path": p, "txns": t, "fees": f} for p, t, f in extras],
        "boxes": [{**asdict(k), "mbr": k.mbr, "life": asdict(k.life)} for k in kinds],
        "job_lifetime_rounds": lifetime,
        "jobs_in_flight": in_flight,
        "orderers_nft_mbr": holders_mbr(s),
        "requests": {
            "per_agent_round": s.requests_per_agent_round,
            "per_agent_s": per_agent_s,
            "total_s": rps,
            "total_day": rps * 86_400,
            "free_tier": asdict(NODELY),
            "agents_per_project_s": math.floor(NODELY.per_project_s / per_agent_s),
            "agents_per_ip_s": math.floor(NODELY.per_ip_s / per_agent_s),
            "agents_per_project_day": math.floor(NODELY.per_day / (per_agent_s * 86_400)),
        },
        "companies": companies,
        "chain": {
            "txns": txns,
            "fees": s.jobs * (settled.fees + s.dispute_share * worst[2]),
            "worst_dispute": worst[0],
            "rounds": s.rounds,
            "txns_per_round": per_round,
            "bytes_per_txn": per_txn_bytes,
            "bytes_per_round": per_round * per_txn_bytes,
            "max_txn_bytes_per_block": MAX_TXN_BYTES_PER_BLOCK,
            "txns_per_block_capacity": capacity,
            "share_of_capacity": per_round / capacity,
            "fewest_rounds": txns * per_txn_bytes / MAX_TXN_BYTES_PER_BLOCK,
        },
    }


def table(head: tuple[str, ...], rows: list[tuple]) -> None:
    print(" | ".join(head))
    print(" | ".join("---" for _ in head))
    for row in rows:
        print(" | ".join(str(c) for c in row))
    print()


def algo(microalgo: float) -> str:
    return f"{microalgo / 1e6:,.2f}"


def print_model(m: dict) -> None:
    s = m["scenario"]
    print()
    print(
        f"MainNet extrapolation: {s['robots']:,} robots, {s['orderers']:,} orderers, "
        f"{s['jobs']:,} jobs over {s['cells']:,} cells in {s['days']:g} days, "
        f"{s['bidders']} bidders a job, {s['dispute_share']:.0%} disputed, "
        f"a round every {s['round_s']} s"
    )
    for key, source in m["sources"].items():
        print(f"  {key}: {source}")
    for problem in m["composition_problems"]:
        print(f"  COMPOSITION DIFFERS: {problem}")
    print()
    print("1. Per job (microalgo; each method's measured figures added up along the path)")
    table(
        ("path", "bidders", "txns", "groups (POSTs)", "fees"),
        [(p["path"], p["bidders"], p["txns"], p["groups"], f"{p['fees']:,}") for p in m["paths"]],
    )
    print("   A dispute adds (measured whole by benchmarks/dispute_costs.py, one bidder)")
    table(
        ("path", "txns", "fees"),
        [(d["path"], f"{d['txns']:+}", f"{d['fees']:+,}") for d in m["dispute_extras"]],
    )
    print(f"2. Boxes (sizes from the ARC-56 spec; a provider's name taken {s['name_bytes']} bytes)")
    table(
        ("box", "prefix", "name + value bytes", "deposit", "one per", "paid by", "deleted"),
        [
            (
                b["map"],
                repr(b["prefix"]),
                f"{b['name_bytes']} + {b['value_bytes']}",
                f"{b['mbr']:,}",
                b["life"]["per"],
                b["life"]["paid_by"],
                b["life"]["deleted"],
            )
            for b in m["boxes"]
        ],
    )
    print(
        f"   Storage (ALGO of minimum balance; jobs in flight {m['jobs_in_flight']:.1f}: the job "
        f"rate x the {m['job_lifetime_rounds']} rounds of the orderer's default windows)"
    )
    head = ("what", "scope", "count", "KiB")
    head += tuple(f"ALGO, {c['companies']} companies" for c in m["companies"])
    rows = []
    for i, row in enumerate(m["companies"][0]["storage"]):
        cells = [algo(c["storage"][i]["mbr"]) for c in m["companies"]]
        count = "/".join(sorted({str(c["storage"][i]["count"]) for c in m["companies"]}, key=int))
        rows.append((row["what"], row["scope"], count, f"{row['bytes'] / 1024:,.1f}", *cells))
    for scope in ("kept", "held", "job"):
        totals = [
            algo(sum(r["mbr"] for r in c["storage"] if r["scope"] == scope)) for c in m["companies"]
        ]
        rows.append((f"total {scope}", "", "", "", *totals))
    table(head, rows)
    print(
        "   kept: never deleted; held: while the robot is registered or in the audit pool (one "
        "member a company); job: the boxes of the jobs in flight, deleted at settlement. "
        f"Listings ('l', the seller's) are left out. The orderers' own accounts also lock "
        f"{algo(m['orderers_nft_mbr'])} ALGO for the NFTs they hold."
    )
    print()
    r = m["requests"]
    tier = r["free_tier"]
    print(
        f"3. Algod requests: {r['per_agent_round']} per agent per round = "
        f"{r['per_agent_s']:.2f}/s an agent; {s['robots'] + s['orderers']:,} agents: "
        f"{r['total_s']:,.0f}/s, {r['total_day'] / 1e6:,.1f} M a day"
    )
    print(
        f"   Nodely's free tier: {tier['per_project_s']:,}/s and {tier['per_day']:,} a day per "
        f"project, {tier['per_ip_s']}/s and {tier['posts_per_ip_s']} POSTs/s per IP: it carries "
        f"{r['agents_per_project_s']} agents per project, {r['agents_per_ip_s']} per IP, "
        f"and {r['agents_per_project_day']} for a whole day (the daily quota is "
        f"{tier['per_day'] / 86_400:.2f}/s)"
    )
    table(
        ("companies", "robots each", "requests/s (one IP)", "requests a day", "POSTs/s", "free?"),
        [
            (
                c["companies"],
                c["robots_per_company"],
                f"{c['requests_s_per_company']:,.1f}",
                f"{c['requests_day_per_company']:,.0f}",
                f"{c['posts_s_per_company']:.4f}",
                "yes"
                if c["requests_s_per_company"] <= tier["per_ip_s"]
                and c["requests_day_per_company"] <= tier["per_day"]
                else "no: run an algod",
            )
            for c in m["companies"]
        ],
    )
    print(
        "   So each company runs an algod of its own (a non-archival node following MainNet: the "
        "agents read only algod, the market's events from its blocks, no indexer) and points "
        f"its robots and orderers at it: one agent alone sends "
        f"{r['per_agent_s'] * 86_400:,.0f} requests a day of a project's {tier['per_day']:,}. "
        f"(The figure per agent was measured with {REQUESTS_MEASURED_WITH}; a robot reads the "
        "boxes of the jobs it takes part in, so it grows with the jobs each robot follows.)"
    )
    print()
    ch = m["chain"]
    print(
        f"4. Chain: {ch['txns']:,.0f} transactions ({algo(ch['fees'])} ALGO of fees; disputes "
        f"as the dearest path, {ch['worst_dispute']}) over {ch['rounds']:,.0f} rounds = "
        f"{ch['txns_per_round']:.2f} a round, {ch['bytes_per_round']:,.0f} bytes at "
        f"{ch['bytes_per_txn']:.0f} bytes a transaction (measured in the devnet's blocks)"
    )
    print(
        f"   MainNet's block: {ch['max_txn_bytes_per_block']:,} bytes of transactions = "
        f"{ch['txns_per_block_capacity']:,.0f} such transactions; the market uses "
        f"{ch['share_of_capacity']:.4%} of it. At full blocks all {s['jobs']:,} jobs would fit "
        f"in {ch['fewest_rounds']:.0f} rounds ({ch['fewest_rounds'] * s['round_s']:.0f} s)."
    )


def plot(m: dict, out: Path) -> None:
    """requests/s against robots (the free tier's limits drawn), storage against jobs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s, r = m["scenario"], m["requests"]
    fig, (left, right) = plt.subplots(1, 2, figsize=(9, 3.4), dpi=100)
    robots = list(range(0, s["robots"] + 1, max(1, s["robots"] // 50)))
    rps = [
        requests_per_second(n + s["orderers"], r["per_agent_round"], s["round_s"]) for n in robots
    ]
    left.plot(robots, rps, label=f"robots + {s['orderers']} orderers")
    tier = r["free_tier"]
    left.axhline(tier["per_project_s"], color="C3", ls="--", label="free tier: per project")
    left.axhline(tier["per_ip_s"], color="C1", ls="--", label="free tier: per IP")
    left.axhline(
        tier["per_day"] / 86_400, color="C4", ls=":", label="free tier: a day's quota, per s"
    )
    left.set_xlabel("robots")
    left.set_ylabel("algod requests / s")
    left.set_yscale("log")
    left.legend(fontsize=7)
    jobs = list(range(0, s["jobs"] + 1, max(1, s["jobs"] // 50)))
    first = m["companies"][0]["storage"]
    per_job = sum(row["mbr"] for row in first if row["what"].startswith(("registry", "map NFT")))
    fixed = sum(row["mbr"] for row in first if row["what"].startswith(("reputation", "providers")))
    right.plot(
        jobs,
        [(fixed + per_job * j / s["jobs"]) / 1e6 for j in jobs],
        label=f"+ {s['robots']:,} robots' provider and reputation boxes",
    )
    right.plot(jobs, [per_job * j / s["jobs"] / 1e6 for j in jobs], label="registry + NFTs")
    right.set_xlabel("jobs (each a new cell)")
    right.set_ylabel("app's minimum balance, ALGO")
    right.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)


class Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2 (argparse adds its usage)
        self.exit(2, f"error: {message}\n")


def positive(kind):
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        if value <= 0:
            raise argparse.ArgumentTypeError(f"must be positive, got {text}")
        return value

    return parse


def counts(text: str) -> list[int]:
    try:
        values = [int(x) for x in text.split(",") if x]
    except ValueError:
        raise argparse.ArgumentTypeError(f"integers like 8,20,100, got {text!r}") from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"integers of at least 1, got {text!r}")
    return values


def share(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0 <= value <= 1:
        raise argparse.ArgumentTypeError(f"a share between 0 and 1, got {text}")
    return value


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = Parser(
        prog="benchmarks/mainnet_model.py",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="example: python benchmarks/market_costs.py --json out/market_costs.json && "
        "python benchmarks/mainnet_model.py --market-costs out/market_costs.json --days 7",
    )
    p.add_argument("--market-costs", type=Path, metavar="FILE", help="market_costs.py --json")
    p.add_argument("--dispute-costs", type=Path, metavar="FILE", help="dispute_costs.py --json")
    p.add_argument("--robots", type=positive(int), default=1_000, help="default 1000")
    p.add_argument(
        "--companies",
        type=counts,
        default=[8, 20, 50, 100],
        help="the robots split among so many companies, one IP and one audit pool member "
        "each; comma-separated, a column each (default 8,20,50,100)",
    )
    p.add_argument("--orderers", type=positive(int), default=100, help="default 100")
    p.add_argument("--jobs", type=positive(int), default=10_000, help="default 10000")
    p.add_argument("--cells", type=positive(int), help="cells the jobs cover (default: --jobs)")
    p.add_argument("--bidders", type=positive(int), default=8, help="per job (default 8)")
    p.add_argument(
        "--days", type=positive(float), default=30.0, help="the jobs' period (default 30)"
    )
    p.add_argument(
        "--dispute-share",
        type=share,
        default=0.05,
        help="share of jobs disputed, each down the dearest measured path (default 0.05)",
    )
    p.add_argument(
        "--requests-per-agent-round",
        type=positive(float),
        default=REQUESTS_PER_AGENT_ROUND,
        help=f"algod requests per agent per round (default {REQUESTS_PER_AGENT_ROUND}: "
        f"{REQUESTS_SOURCE})",
    )
    p.add_argument(
        "--round-s",
        type=positive(float),
        default=MAINNET_ROUND_S,
        help=f"seconds a MainNet round (default {MAINNET_ROUND_S})",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=ROOT / "out" / "mainnet_model",
        help="folder of mainnet_model.json and .png (default out/mainnet_model)",
    )
    args = p.parse_args(argv)
    if args.bidders > args.robots or max(args.companies) > args.robots:
        p.error("--bidders and every --companies must be at most --robots")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    scenario = Scenario(
        robots=args.robots,
        companies=args.companies,
        orderers=args.orderers,
        jobs=args.jobs,
        cells=args.cells or args.jobs,
        bidders=args.bidders,
        days=args.days,
        dispute_share=args.dispute_share,
        requests_per_agent_round=args.requests_per_agent_round,
        round_s=args.round_s,
    )
    market, disputes = measured_figures(args)
    figures = model(scenario, market, disputes, json.loads(SPEC_PATH.read_text()))
    print_model(figures)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "mainnet_model.json").write_text(json.dumps(figures, indent=2) + "\n")
    plot(figures, args.out / "mainnet_model.png")
    print(f"wrote {args.out / 'mainnet_model.json'} and mainnet_model.png")
    return 1 if figures["composition_problems"] else 0


if __name__ == "__main__":
    sys.exit(main())

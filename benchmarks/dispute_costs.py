"""What a dispute adds to one MappingMarket job: transactions, fees and money per party, rounds
from delivery to settlement, and each dispute method's opcode headroom (issue 14).

    python benchmarks/dispute_costs.py [--paths accepted,conceded,...] [--json OUT]

Runs on the network the environment names (a private embedded devnet when ALGOD_SERVER is
unset): deploys a market with an arbiter and two auditors of third companies in its pool, then
runs one job (one bidder, max_price 5 ALGO, won at 4 ALGO) down each path of
contracts/mapping_market/README.md's "Disputes", and prints:

1. per path: transactions, fees, rounds from delivery to settlement at the market's default
   windows and that time on MainNet (2.8 s a round), wall time on this network, what was burned,
   what the app keeps for good, and the conservation check (every party's net, the burn and what
   is kept add up to zero, to the microalgo);
2. per path and party (orderer, winner, auditor, silent auditor, arbiter, anyone who advances a
   stale job): transactions, fees and net money moved (fees apart);
3. per method: transactions, fee, opcodes against the group's pooled budget (as
   benchmarks/market_costs.py measures them).

`--json OUT` also writes the first two tables' figures, for benchmarks/mainnet_model.py.

A dev-mode chain makes a block per transaction and the embedded devnet makes empty blocks at
about 10 a second, so the windows here are a few rounds; every window a path waits out is then
counted at its default length (the deadline is the stage's start plus the window, so the figure
is exact): the dispute windows of deploy/market.py and the orderer's default review window of
200 rounds (agents/orderer/config.py, `accept_rounds`). Parties act in the next round.
"""

from __future__ import annotations

import argparse
import json
import pathlib  # `Path` below is a dispute path: files are `pathlib.Path`
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchmarks.market_costs import (  # noqa: E402
    DETAIL,
    MAX_PRICE,
    RULES,
    Meter,
    cell,
    land_at,
    metered_market,
    min_balance,
    print_methods,
)
from deploy.market import DEFAULT_DISPUTE_TERMS, dispute_rules  # noqa: E402
from fleet.chain import ChainSession, chain_session  # noqa: E402
from market import client as mk  # noqa: E402

PRICE = 4_000_000
MAINNET_ROUND_S = 2.8
SHORT = 3  # rounds of every window on the test chain
JOB_WINDOWS = mk.Windows(commit=1, reveal=1, delivery=SHORT, accept=SHORT)
ORDERER_REVIEW_ROUNDS = 200  # agents/orderer/config.py: [order] accept_rounds
DEFAULT_WINDOWS = {
    "accept": ORDERER_REVIEW_ROUNDS,
    **{w: DEFAULT_DISPUTE_TERMS[f"{w}_rounds"] for w in ("answer", "seed", "audit", "appeal")},
    "arbiter": DEFAULT_DISPUTE_TERMS["arbiter_rounds"],
}
TERMS = dispute_rules(**{f"{w}_rounds": SHORT for w in DEFAULT_WINDOWS if w != "accept"})
SPOTS = int(TERMS.spots)
PASS, FAIL = [950] * SPOTS, [0] * SPOTS
EVIDENCE = b"\x0e" * 32
ROLES = ("orderer", "winner", "auditor", "silent auditor", "arbiter", "anyone")


def balance(chain: ChainSession, address: str) -> int:
    return int(chain.algorand.client.algod.account_info(address)["amount"])


@dataclass
class Party:
    address: str
    start: int
    txns: int = 0
    fees: int = 0


@dataclass
class PathBooks:
    """Every account a path touches: what each sent and paid, and what the app kept or burned."""

    chain: ChainSession
    market: mk.Market
    parties: dict[str, Party] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.app_start = balance(self.chain, self.market.address)
        self.app_min_start = min_balance(self.chain, self.market.address)
        self.burned_start = self.market.burned()

    def add(self, role: str, address: str) -> None:
        self.parties[role] = Party(address, balance(self.chain, address))

    def paid(self, role: str, result: mk.CallResult) -> mk.CallResult:
        party = self.parties[role]
        party.txns += len(result.tx_ids)
        party.fees += result.fees
        return result

    def net(self, role: str) -> int:
        """Money moved to (+) or from (-) the party, its fees apart."""
        party = self.parties[role]
        return balance(self.chain, party.address) - party.start + party.fees

    def burned(self) -> int:
        return self.market.burned() - self.burned_start

    def kept(self) -> int:
        """What the app now holds for good (minimum balance: boxes kept, NFTs)."""
        return min_balance(self.chain, self.market.address) - self.app_min_start

    def imbalance(self) -> int:
        """Every party's net + burned + kept: zero when no microalgo is unaccounted for. The
        parties' nets and the app's growth add up to zero when no other account took money;
        the app's growth is the burn and what it keeps when nothing was stranded in it."""
        return sum(self.net(r) for r in self.parties) + self.burned() + self.kept()


@dataclass
class PathCost:
    name: str
    txns: int
    fees: int
    rounds: int  # delivery to settlement at the default windows
    wall_s: float
    burned: int
    kept: int
    imbalance: int
    parties: dict[str, tuple[int, int, int]]  # role: (txns, fees, net)

    @property
    def mainnet_s(self) -> float:
        return self.rounds * MAINNET_ROUND_S


@dataclass
class Bench:
    """The market, its meter, and the accounts that play each role."""

    meter: Meter
    winner: object
    pool: list
    arbiter: object
    anyone: object
    cells: object

    @property
    def chain(self) -> ChainSession:
        return self.meter.chain

    @property
    def market(self) -> mk.Market:
        return self.meter.market


class Run:
    """One job down one path: sends each step as its role and keeps the path's books."""

    def __init__(self, bench: Bench, orderer) -> None:
        self.bench, self.market, self.chain = bench, bench.market, bench.chain
        self.books = PathBooks(self.chain, self.market)
        self.roles = {"orderer": orderer, "winner": bench.winner, "arbiter": bench.arbiter}
        self.roles["anyone"] = bench.anyone
        for role, account in self.roles.items():
            self.books.add(role, account.address)
        for i, member in enumerate(bench.pool):
            self.books.add(f"pool {i}", member.address)
        self.waited: list[str] = []
        self.delivered_round = self.settled_round = 0
        self.job_id = 0

    def address(self, role: str) -> str:
        return self.roles[role].address

    def act(self, role: str, label: str, action: Callable[[], mk.CallResult]) -> mk.CallResult:
        return self.books.paid(role, self.bench.meter.call(label, action))

    def wait(self, window: str, deadline: int) -> None:
        """Let the stage's window run out (counted at its default length)."""
        land_at(self.chain, deadline + 1)
        self.waited.append(window)

    def settle(self, result: mk.CallResult) -> mk.CallResult:
        self.settled_round = result.round
        return result

    def as_auditor(self, address: str, role: str = "auditor") -> None:
        """The pool member at `address` plays `role` in this path's table."""
        for key, party in list(self.books.parties.items()):
            if key.startswith("pool") and party.address == address:
                self.books.parties[role] = self.books.parties.pop(key)
                self.roles[role] = next(a for a in self.bench.pool if a.address == address)

    # ---- the common steps

    def delivered(self) -> int:
        """A job won by the winner at PRICE (one bidder) and delivered."""
        m, orderer, winner = self.market, self.address("orderer"), self.address("winner")
        created = self.act(
            "orderer",
            "create_job",
            lambda: m.send(
                m.compose_create_job(
                    orderer,
                    next(self.bench.cells),
                    max_price=MAX_PRICE,
                    detail=DETAIL,
                    windows=JOB_WINDOWS,
                )
            ),
        )
        job_id = self.job_id = created.value
        salt = mk.new_salt()
        self.act(
            "winner",
            "commit_bid",
            lambda: m.send(m.compose_commit_bid(winner, job_id, price=PRICE, salt=salt)),
        )
        land_at(self.chain, m.job(job_id).commit_end + 1)
        self.act(
            "winner",
            "reveal_bid",
            lambda: m.send(m.compose_reveal_bid(winner, job_id, price=PRICE, salt=salt)),
        )
        land_at(self.chain, m.job(job_id).reveal_end + 1)
        self.act(
            "orderer",
            "close_auction",
            lambda: m.send(m.compose_close_auction(orderer, job_id)),
        )
        result = self.act(
            "winner",
            "deliver",
            lambda: m.send(
                m.compose_deliver(
                    winner,
                    job_id,
                    cid_digest=b"\x01" * 32,
                    content_hash=b"\x02" * 32,
                    coverage=950,
                    resolution_mm=40,
                )
            ),
        )
        self.delivered_round = result.round
        return job_id

    def collect(self, label: str = "accept (after a won dispute, collect NFT)") -> None:
        """The orderer takes the NFT of a map that was paid."""
        m, orderer = self.market, self.address("orderer")
        self.act("orderer", label, lambda: m.send(m.compose_accept(orderer, self.job_id)))

    def reject(self) -> bytes:
        seed = mk.new_salt()
        m, job_id = self.market, self.job_id
        self.act(
            "orderer",
            "reject (first: orderer record box)",
            lambda: m.reject(self.address("orderer"), job_id, evidence=EVIDENCE, seed=seed),
        )
        return seed

    def defend(self, seed: bytes) -> str:
        """Defend, reveal the orderer's seed, draw: returns the drawn auditor."""
        m, job_id = self.market, self.job_id
        self.act("winner", "defend", lambda: m.defend(self.address("winner"), job_id))
        self.act(
            "orderer", "reveal_seed", lambda: m.reveal_seed(self.address("orderer"), job_id, seed)
        )
        return self.draw()

    def draw(self) -> str:
        m, job_id = self.market, self.job_id
        drawn = self.act(
            "anyone", "draw_auditor", lambda: m.draw_auditor(self.address("anyone"), job_id)
        )
        chosen = drawn.event("AuditorDrawn").args["auditor"]
        if chosen == mk.encoding.encode_address(bytes(32)):
            raise RuntimeError("an ineligible draw: the pool should hold only third companies")
        return chosen

    def report(self, role: str, scores: list[int]) -> None:
        m, job_id, auditor = self.market, self.job_id, self.address(role)
        self.act(role, "report", lambda: m.report(auditor, job_id, scores, EVIDENCE))

    def advance(self, label: str, window: str) -> mk.CallResult:
        m, job_id = self.market, self.job_id
        self.wait(window, m.dispute(job_id).deadline)
        return self.act("anyone", label, lambda: m.advance(self.address("anyone"), job_id))

    def appeal(self, role: str) -> None:
        m, job_id = self.market, self.job_id
        self.act(role, "appeal", lambda: m.appeal(self.address(role), job_id))

    def rule(self, map_good: bool) -> None:
        m, job_id, arbiter = self.market, self.job_id, self.address("arbiter")
        label = f"rule (map {'good' if map_good else 'bad'})"
        self.settle(self.act("arbiter", label, lambda: m.rule(arbiter, job_id, map_good)))


# ---- the paths: each takes a Run whose job is delivered, and settles it


def accepted(run: Run) -> None:
    m, orderer = run.market, run.address("orderer")
    label = "accept (with opt-in, last box)"
    run.settle(run.act("orderer", label, lambda: m.send(m.compose_accept(orderer, run.job_id))))


def accepted_by_timeout(run: Run) -> None:
    m, job_id, winner = run.market, run.job_id, run.address("winner")
    run.wait("accept", m.job(job_id).accept_end)
    run.settle(
        run.act("winner", "claim_payment", lambda: m.send(m.compose_claim_payment(winner, job_id)))
    )
    run.collect("accept (after claim, collect NFT)")


def conceded(run: Run) -> None:
    run.reject()
    m, job_id = run.market, run.job_id
    run.settle(run.act("winner", "concede", lambda: m.concede(run.address("winner"), job_id)))


def winner_silent(run: Run) -> None:
    run.reject()
    run.settle(run.advance("advance (winner silent: concedes)", "answer"))


def seed_unrevealed(run: Run) -> None:
    run.reject()
    m, job_id = run.market, run.job_id
    run.act("winner", "defend", lambda: m.defend(run.address("winner"), job_id))
    run.settle(run.advance("advance (seed unrevealed: map good)", "seed"))
    run.collect()


def audited(run: Run, scores: list[int]) -> None:
    run.as_auditor(run.defend(run.reject()))
    run.report("auditor", scores)


def audit_passes(run: Run) -> None:
    audited(run, PASS)
    run.settle(run.advance("advance (no appeal: a passed report stands)", "appeal"))
    run.collect()


def audit_fails(run: Run) -> None:
    audited(run, FAIL)
    run.settle(run.advance("advance (no appeal: a failed report stands)", "appeal"))


def appeal_upheld(run: Run) -> None:
    audited(run, PASS)
    run.appeal("orderer")
    run.rule(map_good=True)
    run.collect()


def appeal_overturned(run: Run) -> None:
    audited(run, PASS)
    run.appeal("orderer")
    run.rule(map_good=False)


def winner_appeal_overturned(run: Run) -> None:
    audited(run, FAIL)
    run.appeal("winner")
    run.rule(map_good=True)
    run.collect()


def arbiter_silent(run: Run) -> None:
    audited(run, FAIL)
    run.appeal("winner")
    run.settle(run.advance("advance (arbiter silent: the report stands)", "arbiter"))


def auditor_silent(run: Run) -> None:
    """The drawn auditor never reports: its stake is burned and another is drawn. Both auditors
    join the pool inside this path (so the burned stake is on its books) and the one that
    reported leaves at the end (its stake back)."""
    m, meter = run.market, run.bench.meter
    for i, member in enumerate(run.bench.pool):  # the pool was emptied (`Path.empty_pool`)
        joined = meter.call("join_audit_pool", lambda a=member.address: m.join_audit_pool(a))
        run.books.paid(f"pool {i}", joined)
    run.as_auditor(run.defend(run.reject()), role="silent auditor")
    run.advance("advance (auditor silent: stake burned, redraw)", "audit")
    run.as_auditor(run.draw())
    run.report("auditor", PASS)
    run.settle(run.advance("advance (no appeal: a passed report stands)", "appeal"))
    run.collect()
    auditor = run.address("auditor")
    run.act("auditor", "leave_audit_pool", lambda: m.leave_audit_pool(auditor))


@dataclass(frozen=True)
class Path:
    key: str
    title: str
    settle: Callable[[Run], None]
    empty_pool: bool = False  # the pool's members leave before the path's books open


PATHS = [
    Path("accepted", "accepted (baseline)", accepted),
    Path("timeout", "accepted by timeout (winner claims)", accepted_by_timeout),
    Path("conceded", "rejected, conceded", conceded),
    Path("winner-silent", "rejected, winner silent (= concede)", winner_silent),
    Path("seed-unrevealed", "defended, orderer's seed unrevealed (map good)", seed_unrevealed),
    Path("audit-passes", "defended, audit passes", audit_passes),
    Path("audit-fails", "defended, audit fails", audit_fails),
    Path("appeal-upheld", "audit passes, orderer appeals, arbiter upholds", appeal_upheld),
    Path(
        "appeal-overturned", "audit passes, orderer appeals, arbiter overturns", appeal_overturned
    ),
    Path(
        "winner-appeal",
        "audit fails, winner appeals, arbiter overturns",
        winner_appeal_overturned,
    ),
    Path("arbiter-silent", "audit fails, winner appeals, arbiter silent", arbiter_silent),
    Path("auditor-silent", "auditor silent, stake burned, redrawn, passes", auditor_silent, True),
]


def new_bench(chain: ChainSession) -> Bench:
    """A market with short windows, a winner, an arbiter, a passer-by and two auditors of two
    companies that are neither the winner's nor any orderer's."""
    arbiter = chain.new_account(5)
    meter = metered_market(chain, disputes=TERMS, arbiter=arbiter.address)
    market = meter.market
    winner = chain.new_account(30)
    market.register_provider(winner.address, "Alpha Robotics")
    pool = []
    for name in ("Mare Works", "Crater Survey"):
        member = chain.new_account(10)
        market.register_provider(member.address, name)
        market.join_audit_pool(member.address)
        pool.append(member)
    cells = (cell(20_000 + i) for i in range(1_000_000))
    return Bench(meter, winner, pool, arbiter, chain.new_account(5), cells)


def run_path(bench: Bench, path: Path) -> PathCost:
    """One job down `path`, from its creation to its settlement (the NFT collected)."""
    if path.empty_pool:
        while bench.market.pool_size():
            bench.market.leave_audit_pool(bench.market.pool_member(0))
    orderer = bench.chain.new_account(20)
    start = time.perf_counter()
    run = Run(bench, orderer)
    run.delivered()
    path.settle(run)
    wall = time.perf_counter() - start
    extra = sum(DEFAULT_WINDOWS[w] - SHORT for w in run.waited)
    books = run.books
    roles = [r for r in books.parties if not r.startswith("pool")]
    return PathCost(
        name=path.title,
        txns=sum(p.txns for p in books.parties.values()),
        fees=sum(p.fees for p in books.parties.values()),
        rounds=run.settled_round - run.delivered_round + extra,
        wall_s=wall,
        burned=books.burned(),
        kept=books.kept(),
        imbalance=books.imbalance(),
        parties={
            r: (books.parties[r].txns, books.parties[r].fees, books.net(r))
            for r in [*roles, *(r for r in books.parties if r.startswith("pool"))]
        },
    )


def duration(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5_400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3_600:.1f} h"


def print_paths(costs: list[PathCost]) -> None:
    print(
        f"One job per path: one bidder, max_price {MAX_PRICE:,}, price {PRICE:,}, bid bond "
        f"{mk.job_bond(RULES, MAX_PRICE):,}, challenge bond "
        f"{mk.challenge_bond(TERMS, PRICE):,}, audit fee {int(TERMS.audit_fee):,}, appeal fee "
        f"{int(TERMS.appeal_fee):,} (microalgo)"
    )
    head = (
        "path",
        "txns",
        "fees",
        "rounds, delivery to settlement",
        "on MainNet",
        "devnet wall",
        "burned",
        "kept",
        "sum of nets + burned + kept",
    )
    print(" | ".join(head))
    print(" | ".join("---" for _ in head))
    for c in costs:
        print(
            f"{c.name} | {c.txns} | {c.fees:,} | {c.rounds:,} | {duration(c.mainnet_s)} | "
            f"{c.wall_s:.1f} s | {c.burned:,} | {c.kept:,} | {c.imbalance}"
        )
    print()
    print("Per party: transactions / fees / net money moved, fees apart (microalgo)")
    head = ("path", *ROLES)
    print(" | ".join(head))
    print(" | ".join("---" for _ in head))
    for c in costs:
        cells = []
        for role in ROLES:
            txns, fees, net = c.parties.get(role, (0, 0, 0))
            cells.append("" if (txns, fees, net) == (0, 0, 0) else f"{txns} / {fees:,} / {net:+,}")
        print(" | ".join([c.name, *cells]))
    strays = [
        f"{c.name}: {r} {v}"
        for c in costs
        for r, v in c.parties.items()
        if r.startswith("pool") and v != (0, 0, 0)
    ]
    if strays:
        print("an undrawn pool member moved money:", "; ".join(strays))


def paths_json(costs: list[PathCost]) -> dict:
    """The per-path figures as `--json` writes them."""
    return {
        "source": "benchmarks/dispute_costs.py",
        "mainnet_round_s": MAINNET_ROUND_S,
        "paths": [{**asdict(c), "mainnet_s": c.mainnet_s} for c in costs],
    }


def parse_paths(text: str) -> list[Path]:
    keys = [k for k in text.split(",") if k]
    known = {p.key: p for p in PATHS}
    unknown = [k for k in keys if k not in known]
    if unknown or not keys:
        raise argparse.ArgumentTypeError(f"--paths takes some of {','.join(known)}; got {text!r}")
    return [p for p in PATHS if p.key in keys]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="benchmarks/dispute_costs.py", description=__doc__)
    parser.add_argument("--paths", type=parse_paths, default=PATHS, help="comma-separated")
    parser.add_argument(
        "--json", type=pathlib.Path, metavar="OUT", help="also write the figures to this JSON file"
    )
    args = parser.parse_args(argv)
    with chain_session() as chain:
        print(f"network: {chain.algorand.client.network().genesis_id}", flush=True)
        bench = new_bench(chain)
        costs = []
        for path in args.paths:
            print(f"{path.title} ...", flush=True)
            costs.append(run_path(bench, path))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(paths_json(costs), indent=2) + "\n")
    print()
    print_paths(costs)
    print()
    print_methods(bench.meter, "Per method (the first call of each kind measured)")
    return 0 if all(c.imbalance == 0 for c in costs) else 1


if __name__ == "__main__":
    sys.exit(main())

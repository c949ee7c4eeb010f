"""What one MappingMarket job costs, for n bidders, and each method's opcode budget headroom.

    python benchmarks/market_costs.py [--bidders 1,2,4,8] [--json OUT]

Runs on the network the environment names (a private embedded devnet when ALGOD_SERVER is
unset): deploys a market, runs one complete job per n (every bidder commits and reveals, the
winner delivers, the orderer accepts, the losers' bonds are settled) plus the other paths
(expiry, missed delivery, claim, listings), and prints two tables:

1. per job: transactions, fees, what the orderer and the bidders pay in (escrow, bonds, box
   deposits) and what the app keeps for good (the NFT's and the registry entry's minimum balance);
2. per method: transactions in its group, fee, opcodes used and headroom against the 700-opcode
   budget of its one app call.

`--json OUT` also writes both tables' figures, and each job's block bytes (the encoded length
of its transactions as the blocks hold them, which MainNet's block size limit counts), for
benchmarks/mainnet_model.py.

Opcodes come from simulate's `app-budget-consumed` where the network reports it. The embedded
devnet's simulate does not, so there the figure is measured by exhaustion: a burner app call that
loops until the group's pooled budget runs out is appended to the group, and the method's cost is
the pool minus the burner's cost at failure, which go-algorand reports ("local program cost was
N"); the burner's own cost is exact by construction, so the figure is exact too.
"""

from __future__ import annotations

import argparse
import json
import re
import secrets
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from algokit_utils import AppCallParams, AppCreateParams  # noqa: E402
from algosdk.transaction import OnComplete  # noqa: E402
from msgpack import Unpacker  # noqa: E402

from deploy.market import (  # noqa: E402
    APP_NAME,
    DEFAULT_DISPUTE_RULES,
    DEFAULT_RULES,
    MarketConfig,
    deploy_market,
)
from fleet.chain import ChainSession, chain_session  # noqa: E402
from market import client as mk  # noqa: E402

BUDGET_PER_APP_CALL = 700
BURNER = """#pragma version 10
txn ApplicationID
bz done
txna ApplicationArgs 0
btoi
loop:
dup
bz done
pushint 1
-
b loop
done:
pushint 1
return
"""
DETAIL = mk.Detail(resolution_mm=50, min_coverage=900)
MAX_PRICE = 5_000_000
# The default rules with windows down to one round: the costs do not depend on the windows, and
# on a dev-mode chain each round is a block to wait for.
RULES = mk.Rules(
    **{
        **DEFAULT_RULES.__dict__,
        **{w: mk.Bounds(1, 1_000) for w in ("commit", "reveal", "delivery", "accept")},
    }
)
MOON_BITS = 19  # bit_length(302078): cells of the Moon grid are tile | i | j in 19-bit fields


def cell(i: int) -> int:
    """A cell of the Moon grid (tile 1, lattice point (i, 0))."""
    return (1 << (2 * MOON_BITS)) | (i << MOON_BITS)


@dataclass
class MethodCost:
    txns: int
    fee: int
    opcodes: int  # of every app call in the group (a `noop` carrying references included)
    budget: int  # 700 per app call of the group: the pool those opcodes draw on

    @property
    def headroom(self) -> int:
        return self.budget - self.opcodes


class _Caught(Exception):
    """Carries the group a client method was about to send (see `caught_group`)."""

    def __init__(self, group: mk.MappingMarketComposer) -> None:
        self.group = group


def caught_group(market: mk.Market, action: Callable[[], object]) -> mk.MappingMarketComposer:
    """The group `action` would send, not sent: the client's dispute methods build and send in
    one step (no `compose_` twin), so `market.send` is shadowed for the call to catch it."""

    def catch(group: mk.MappingMarketComposer, populate: bool = False) -> mk.CallResult:
        raise _Caught(group)

    market.send = catch  # type: ignore[method-assign]
    try:
        action()
    except _Caught as caught:
        return caught.group
    finally:
        del market.send
    raise RuntimeError("the action sent no group")


@dataclass
class Meter:
    """Sends market groups, measuring each kind of call (once) on the way."""

    chain: ChainSession
    market: mk.Market
    burner: int
    methods: dict[str, MethodCost] = field(default_factory=dict)

    def send(self, label: str, compose: Callable[[], mk.MappingMarketComposer]) -> mk.CallResult:
        return self.call(label, lambda: self.market.send(compose()), compose)

    def call(
        self,
        label: str,
        action: Callable[[], mk.CallResult],
        compose: Callable[[], mk.MappingMarketComposer] | None = None,
    ) -> mk.CallResult:
        """Runs `action` (a client call that sends one group); the first call of each label is
        measured first, on the group `compose` builds (by default: the one `action` would send)."""
        if label in self.methods:
            return action()
        opcodes, budget = self.opcodes(compose or (lambda: caught_group(self.market, action)))
        result = action()
        self.methods[label] = MethodCost(len(result.tx_ids), result.fees, opcodes, budget)
        return result

    def opcodes(self, compose: Callable[[], mk.MappingMarketComposer]) -> tuple[int, int]:
        """(opcodes used by the group's app calls, their pooled budget)."""
        group = compose()
        built = group.composer().build_transactions().transactions
        sender = built[-1].sender
        budget = BUDGET_PER_APP_CALL * sum(1 for t in built if t.type == "appl")
        group.add_transaction(
            self.market.algorand.create_transaction.app_call(
                AppCallParams(
                    sender=sender,
                    app_id=self.burner,
                    args=[(10**6).to_bytes(8, "big")],
                    on_complete=OnComplete.NoOpOC,
                )
            )
        )
        try:
            response = group.simulate(allow_more_logs=True).simulate_response
        except Exception as exc:  # the burner always exhausts the pool
            found = re.search(r"local program cost was (\d+)", str(exc))
            if found is None:
                raise
            return budget + BUDGET_PER_APP_CALL - int(found.group(1)), budget
        results = response["txn-groups"][0]["txn-results"]
        consumed = [r.get("app-budget-consumed") for r in results[:-1]]
        if all(c is None for c in consumed):
            raise RuntimeError("simulate reported neither a budget failure nor the cost")
        return sum(int(c or 0) for c in consumed), budget


@dataclass
class JobCost:
    bidders: int
    txns: int
    rounds: int
    fees: int
    orderer_in: int
    bidders_in: int
    kept: int
    seconds: float
    groups: int = 0  # groups sent: one POST /v2/transactions each
    block_bytes: int = 0  # the job's transactions as its blocks encode them (`block_txn_sizes`)


def block_txn_sizes(chain: ChainSession, rnd: int) -> list[int]:
    """The encoded length of each transaction of block `rnd`, ApplyData included: what
    go-algorand adds up against the consensus' MaxTxnBytesPerBlock. Read off algod's msgpack
    block as it is, without decoding and encoding it again (which could change its bytes)."""
    raw = chain.algorand.client.algod.block_info(rnd, response_format="msgpack")
    reader = Unpacker(raw=True, strict_map_key=False)
    reader.feed(raw)
    for _ in range(reader.read_map_header()):
        if reader.unpack() != b"block":
            reader.skip()
            continue
        for _ in range(reader.read_map_header()):
            if reader.unpack() != b"txns":
                reader.skip()
                continue
            sizes = []
            for _ in range(reader.read_array_header()):
                start = reader.tell()
                reader.skip()
                sizes.append(reader.tell() - start)
            return sizes
        return []  # a block with no transactions has no "txns" key
    raise RuntimeError(f"algod's block {rnd} has no block")


def rounds_bytes(chain: ChainSession, first: int, last: int) -> tuple[int, int]:
    """(transactions, their encoded bytes) in the blocks first..last."""
    sizes = [n for rnd in range(first, last + 1) for n in block_txn_sizes(chain, rnd)]
    return len(sizes), sum(sizes)


def min_balance(chain: ChainSession, address: str) -> int:
    return int(chain.algorand.client.algod.account_info(address)["min-balance"])


def land_at(chain: ChainSession, target: int) -> None:
    gap = target - 1 - chain.last_round()
    if gap > 0:
        chain.advance_rounds(gap)


def one_job(meter: Meter, orderer, robots, cell: int) -> JobCost:
    chain, market = meter.chain, meter.market
    start, first_round = time.perf_counter(), chain.last_round()
    kept_before = min_balance(chain, market.address)
    n = len(robots)
    results = []
    windows = mk.Windows(commit=max(1, n), reveal=max(1, n), delivery=3, accept=3)
    created = meter.send(
        "create_job",
        lambda: market.compose_create_job(
            orderer.address, cell, max_price=MAX_PRICE, detail=DETAIL, windows=windows
        ),
    )
    results.append(created)
    job_id = created.value
    salts = {r.address: mk.new_salt() for r in robots}
    prices = {r.address: 1_000_000 + 10_000 * i for i, r in enumerate(robots)}

    def every_bid(step: str, compose) -> None:
        """Each robot's commit (or reveal) of its own price and salt, metered as `step`."""
        for r in robots:
            a = r.address
            results.append(
                meter.send(step, lambda a=a: compose(a, job_id, price=prices[a], salt=salts[a]))
            )

    every_bid("commit_bid", market.compose_commit_bid)
    job = market.job(job_id)
    land_at(chain, job.commit_end + 1)
    every_bid("reveal_bid", market.compose_reveal_bid)
    land_at(chain, job.reveal_end + 1)
    results.append(
        meter.send("close_auction", lambda: market.compose_close_auction(orderer.address, job_id))
    )
    winner = market.job(job_id).winner
    results.append(
        meter.send(
            "deliver",
            lambda: market.compose_deliver(
                winner,
                job_id,
                cid_digest=b"\x01" * 32,
                content_hash=b"\x02" * 32,
                coverage=950,
                resolution_mm=40,
            ),
        )
    )
    for r in robots:
        if r.address != winner:
            results.append(
                meter.send(
                    "settle_bid (revealed)",
                    lambda r=r: market.compose_settle_bid(r.address, job_id, bidder=r.address),
                )
            )
    results.append(
        meter.send(
            "accept (with opt-in, last box)",
            lambda: market.compose_accept(orderer.address, job_id),
        )
    )
    return JobCost(
        bidders=n,
        txns=sum(len(r.tx_ids) for r in results),
        rounds=chain.last_round() - first_round,
        fees=sum(r.fees for r in results),
        orderer_in=mk.job_payment(MAX_PRICE),
        bidders_in=n * mk.bid_payment(market.bond_for(MAX_PRICE)),
        kept=min_balance(chain, market.address) - kept_before,
        seconds=time.perf_counter() - start,
        groups=len(results),
        block_bytes=job_block_bytes(chain, first_round + 1, results),
    )


def job_block_bytes(chain: ChainSession, first: int, results: list[mk.CallResult]) -> int:
    """The job's block bytes; on this benchmark's private chain nothing else sends, so the
    blocks since the job began hold its transactions and none other (checked by their count)."""
    txns, size = rounds_bytes(chain, first, chain.last_round())
    sent = sum(len(r.tx_ids) for r in results)
    if txns != sent:
        raise RuntimeError(f"the job's blocks hold {txns} transactions, the job sent {sent}")
    return size


def awarded(meter: Meter, orderer, robot, cell: int, windows: mk.Windows) -> int:
    """A job with one revealed bid, awarded."""
    chain, market = meter.chain, meter.market
    job_id = market.create_job(
        orderer.address, cell, max_price=MAX_PRICE, detail=DETAIL, windows=windows
    ).value
    salt = mk.new_salt()
    market.commit_bid(robot.address, job_id, price=7, salt=salt)
    land_at(chain, market.job(job_id).commit_end + 1)
    market.reveal_bid(robot.address, job_id, price=7, salt=salt)
    land_at(chain, market.job(job_id).reveal_end + 1)
    market.close_auction(orderer.address, job_id)
    return job_id


def other_paths(meter: Meter, orderer, robots) -> None:
    """Expiry, unrevealed bonds, missed delivery, claim, listings, a survey, unregistering."""
    chain, market = meter.chain, meter.market
    robot, other = robots[0], robots[1]
    w = mk.Windows(commit=2, reveal=1, delivery=2, accept=2)
    # Void: a bid left sealed (its bond burned).
    job_id = market.create_job(
        orderer.address, cell(1), max_price=MAX_PRICE, detail=DETAIL, windows=w
    ).value
    market.commit_bid(other.address, job_id, price=5, salt=mk.new_salt())
    land_at(chain, market.job(job_id).reveal_end + 1)
    market.close_auction(orderer.address, job_id)
    meter.send("reclaim (expired)", lambda: market.compose_reclaim(orderer.address, job_id))
    meter.send(
        "settle_bid (sealed: burned, last box)",
        lambda: market.compose_settle_bid(orderer.address, job_id, bidder=other.address),
    )
    # A missed delivery.
    job_id = awarded(meter, orderer, robot, cell=cell(2), windows=w)
    land_at(chain, market.job(job_id).delivery_end + 1)
    meter.send("reclaim (missed delivery)", lambda: market.compose_reclaim(orderer.address, job_id))
    # A payment claimed after the acceptance deadline; the NFT collected later.
    job_id = awarded(meter, orderer, robot, cell=cell(3), windows=w)
    asset = market.deliver(
        robot.address,
        job_id,
        cid_digest=b"\x03" * 32,
        content_hash=b"\x04" * 32,
        coverage=950,
        resolution_mm=40,
    ).value
    land_at(chain, market.job(job_id).accept_end + 1)
    meter.send("claim_payment", lambda: market.compose_claim_payment(robot.address, job_id))
    meter.send(
        "accept (after claim, collect NFT)",
        lambda: market.compose_accept(orderer.address, job_id),
    )
    # Listings.
    meter.send("list_map", lambda: market.compose_list_map(orderer.address, asset, price=2_000_000))
    meter.send("buy_map (with opt-in)", lambda: market.compose_buy_map(robot.address, asset))
    market.list_map(robot.address, asset, price=3_000_000)
    meter.send("delist_map", lambda: market.compose_delist_map(robot.address, asset))
    # A provider's own survey of a cell nobody ordered: minted and listed in one call.
    meter.send(
        "publish_map (mint and list)",
        lambda: market.compose_publish_map(
            robot.address,
            cell(9),
            cid_digest=b"\x05" * 32,
            content_hash=b"\x06" * 32,
            coverage=950,
            resolution_mm=40,
            price=1_500_000,
        ),
    )
    # Providers.
    fresh = chain.new_account(2)
    meter.send(
        "register_provider",
        lambda: market.compose_register_provider(fresh.address, "Selene Robotics"),
    )
    meter.send("unregister_provider", lambda: market.compose_unregister_provider(fresh.address))


def metered_market(
    chain: ChainSession,
    rules: mk.Rules = RULES,
    disputes: mk.DisputeRules = DEFAULT_DISPUTE_RULES,
    arbiter: str | None = None,
) -> Meter:
    """A new market under `rules` (and dispute rules, arbiter), with the burner app to meter it.
    Its name is its own: deployment is idempotent by name, and a second benchmark on the same
    chain (the model's, a test's) would otherwise be handed the first one's market."""
    name = f"{APP_NAME}-metered-{secrets.token_hex(4)}"
    config = MarketConfig(rules=rules, disputes=disputes, arbiter=arbiter, name=name)
    deployed = deploy_market(
        chain.algorand,
        chain.dispenser,
        config,
        path=Path(tempfile.mkdtemp()) / "deployments.json",
    )
    market = mk.Market(chain.algorand, deployed.deployment.app_id)
    burner = chain.algorand.send.app_create(
        AppCreateParams(
            sender=chain.dispenser.address,
            approval_program=BURNER,
            clear_state_program="#pragma version 10\npushint 1\n",
        )
    ).app_id
    return Meter(chain, market, burner)


def print_methods(meter: Meter, title: str) -> None:
    print(title)
    head = ("method", "txns", "fee", "opcodes", "budget", "headroom")
    print(" | ".join(head))
    print(" | ".join("---" for _ in head))
    for name, cost in sorted(meter.methods.items()):
        print(
            f"{name} | {cost.txns} | {cost.fee:,} | {cost.opcodes} | {cost.budget} | "
            f"{cost.headroom}"
        )


@dataclass
class Measured:
    """What `measure` ran: the jobs, one per number of bidders, and every method's figures."""

    jobs: list[JobCost]
    meter: Meter

    def to_json(self) -> dict:
        market = self.meter.market
        return {
            "source": "benchmarks/market_costs.py",
            "network": market.algorand.client.network().genesis_id,
            "max_price": MAX_PRICE,
            "bond": market.bond_for(MAX_PRICE),
            "jobs": [asdict(j) for j in self.jobs],
            "methods": {name: asdict(cost) for name, cost in sorted(self.meter.methods.items())},
        }


def measure(chain: ChainSession, bidders: list[int]) -> Measured:
    """A new market on `chain`: one complete job per n of `bidders`, then the other paths."""
    meter = metered_market(chain)
    market = meter.market
    orderer = chain.new_account(200)
    robots = [chain.new_account(20) for _ in range(max(bidders))]
    for i, r in enumerate(robots):
        meter.send(
            "register_provider",
            lambda r=r, i=i: market.compose_register_provider(r.address, f"Company {i}"),
        )
    jobs = []
    for k, n in enumerate(bidders):
        print(f"job with {n} bidder(s) ...", flush=True)
        jobs.append(one_job(meter, orderer, robots[:n], cell(10_000 + k)))
    print("other paths ...", flush=True)
    other_paths(meter, orderer, robots)
    return Measured(jobs, meter)


def parse_bidders(text: str) -> list[int]:
    try:
        values = [int(x) for x in text.split(",") if x]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--bidders wants integers like 1,2,4, got {text!r}"
        ) from None
    if not values or min(values) < 1 or max(values) > 12:
        raise argparse.ArgumentTypeError("--bidders: each n must be between 1 and 12")
    return values


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="benchmarks/market_costs.py", description=__doc__)
    parser.add_argument("--bidders", type=parse_bidders, default=[1, 2, 4, 8])
    parser.add_argument(
        "--json", type=Path, metavar="OUT", help="also write the figures to this JSON file"
    )
    args = parser.parse_args(argv)
    with chain_session() as chain:
        print(f"network: {chain.algorand.client.network().genesis_id}", flush=True)
        measured = measure(chain, args.bidders)
        meter, market, jobs = measured.meter, measured.meter.market, measured.jobs
        figures = measured.to_json()
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(figures, indent=2) + "\n")

    print()
    print(
        f"One job (all reveal, delivered, accepted, bonds settled); "
        f"max_price {MAX_PRICE}, bond {market.bond_for(MAX_PRICE)} microalgo"
    )
    head = ("bidders", "txns", "rounds", "fees", "SO pays in", "bidders pay in", "kept", "secs")
    print(" | ".join(head))
    print(" | ".join("---" for _ in head))
    for j in jobs:
        print(
            f"{j.bidders} | {j.txns} | {j.rounds} | {j.fees} | {j.orderer_in} | {j.bidders_in} | "
            f"{j.kept} | {j.seconds:.1f}"
        )
    print(
        "(microalgo; pay-ins come back except the price, the fees, and `kept`: the NFT's "
        f"{mk.ASSET_MBR} and a new cell's registry entry {mk.REGISTRY_BOX_MBR}; box deposits: "
        f"job {mk.JOB_BOX_MBR}, bid {mk.BID_BOX_MBR}, listing {mk.LISTING_BOX_MBR})"
    )
    print()
    print_methods(meter, "Per method (worst case measured: the fullest path)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

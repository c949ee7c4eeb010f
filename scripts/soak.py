"""Soak: random `kill -9` of the devnet and of the agents during live orders, with every
account's balance checked against the chain's own block history after each kill.

    python scripts/soak.py --kills 20 [--seed 15] [--out DIR] [--keep]

A devnet (its own process, as `devnet start` runs it), a market, two robots and an orderer (their
own processes) and a stream of payments run together while a block clock makes rounds pass. At
random moments one of them is killed with SIGKILL and started again: the devnet (the agents ride
out the outage), a robot (it resumes from its ledger), or the orderer (`orderer follow` takes up
its open orders). After each kill the world is paused (agents SIGSTOPped, clock and stream
held), and every account involved is compared with the balance its blocks give it, counted from a
snapshot taken before the first kill (devnet.audit); every payment the devnet confirmed
must still be there, and no robot may have given up (exited by itself). Prints its figures at
the end; exit status 1 if anything was off.

Not part of `make test`: it takes minutes. The processes it starts are its own and are ended
however it ends.
"""

from __future__ import annotations

import argparse
import os
import random
import shutil
import signal
import sys
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from algosdk import transaction  # noqa: E402

from agents.orderer.state import OrdererState  # noqa: E402
from deploy.market import MarketConfig, deploy_market  # noqa: E402
from deploy.network import advance_rounds, algorand_client, dispenser  # noqa: E402
from devnet import dirlock  # noqa: E402
from devnet.audit import Audit  # noqa: E402
from fleet.chain import scratch_dir  # noqa: E402
from fleet.folder import RobotSpecEntry, SiteSpec, prepare  # noqa: E402
from fleet.processes import AgentProcess, DevnetProcess, orderer_process, robot_process  # noqa: E402
from market.client import Market  # noqa: E402
from sim.grid import seven_hexagons  # noqa: E402

ROBOTS = (
    RobotSpecEntry("west", "West Robotics", (-11.0, 0.0, 0.0)),
    RobotSpecEntry("east", "East Mapping", (11.0, 0.0, 180.0)),
)
ORDER = {"commit_rounds": 8, "reveal_rounds": 8, "delivery_rounds": 400, "accept_rounds": 200}


def say(text: str) -> None:
    print(f"[soak {time.strftime('%H:%M:%S')}] {text}", flush=True)


class Pausable:
    """A background loop that can be held (for a quiet chain during a check)."""

    def __init__(self, step, interval_s: float) -> None:
        self.step = step
        self.interval_s = interval_s
        self.running = threading.Event()
        self.running.set()
        self.idle = threading.Event()
        self.stopped = threading.Event()
        self.errors = 0
        self.thread = threading.Thread(target=self._loop, daemon=True)

    def _loop(self) -> None:
        while not self.stopped.is_set():
            if not self.running.is_set():
                self.idle.set()
                self.running.wait(0.2)
                continue
            self.idle.clear()
            try:
                self.step()
            except Exception:  # the devnet is down: keep trying
                self.errors += 1
                time.sleep(0.5)
            time.sleep(self.interval_s)

    def hold(self) -> None:
        self.running.clear()
        self.idle.wait(30)

    def go(self) -> None:
        self.running.set()


@dataclass
class PaymentStream:
    """Small payments from the dispenser; remembers those the devnet confirmed."""

    algorand: object
    sender: object
    receiver: str
    confirmed: list[str] = field(default_factory=list)
    tried: int = 0

    def step(self) -> None:
        algod = self.algorand.client.algod
        sp = algod.suggested_params()
        self.tried += 1
        amount = 1000 + self.tried if self.tried > 1 else 1_000_000  # the first one opens it
        txn = transaction.PaymentTxn(self.sender.address, sp, self.receiver, amount)
        algod.send_transaction(self.sender.signer.sign_transactions([txn], [0])[0])
        self.confirmed.append(txn.get_txid())  # dev mode: sent means in a block


@dataclass
class Soak:
    root: Path
    rng: random.Random
    devnet: DevnetProcess
    env: dict = field(default_factory=dict)
    agents: dict[str, AgentProcess] = field(default_factory=dict)
    kills: Counter = field(default_factory=Counter)
    audits: int = 0
    accounts_checked: int = 0
    orders: int = 0
    restarts: int = 0
    problems: list[str] = field(default_factory=list)  # money off, or a robot gave up: a failure
    notes: list[str] = field(default_factory=list)  # what else happened (agent exit codes)

    # ---- the world

    def setup(self) -> None:
        self.env = self.devnet.start()
        self.algorand = algorand_client(self.env)
        funder = dispenser(self.algorand, self.env)
        deployed = deploy_market(
            self.algorand, funder, MarketConfig(), self.root / "deployments.json"
        )
        self.market = Market(self.algorand, deployed.deployment.app_id)

        grid = self.market.goldberg_grid()
        centre = int(seven_hexagons(grid, -5.0, 33.0).cells[0])
        self.cells = [int(c) for c in grid.disk(centre, 2)]
        self.folder = prepare(
            self.root / "market", self.algorand, self.market.app_id, SiteSpec(self.cells, seed=5),
            ROBOTS, ("so-1",), orderer_funds_microalgo=200_000_000, order_defaults=ORDER,
            poll_s=0.15,
        )  # fmt: skip
        receiver = self.algorand.account.random().address
        self.stream = PaymentStream(self.algorand, funder, receiver)
        self.stream.step()  # the receiver exists before the snapshot
        self.clock = Pausable(lambda: advance_rounds(self.algorand, 1), 0.25)
        self.payments = Pausable(self.stream.step, 0.3)
        self.to_order = list(self.cells)
        self.rng.shuffle(self.to_order)
        people = [p.account.address for p in self.folder.robots + self.folder.orderers]
        fee_sink = self.algorand.client.algod.block_info(1)["block"]["fees"]
        self.tracked = [funder.address, receiver, self.market.address, fee_sink, *people]
        self.audit = Audit.snapshot(self.algorand, self.tracked)
        self.first_round = self.audit.next_round
        for robot in ROBOTS:
            self.start_agent(robot.name)
        self.clock.thread.start()
        self.payments.thread.start()
        self.next_order()

    def start_agent(self, name: str) -> None:
        if name == "orderer":  # take up the order under way, or place it if it is not recorded
            recorded = len(self.orderer_state().orders)
            args = (
                ["follow"] if recorded >= self.orders else ["order", "--cells", self.current_cells]
            )
            proc = orderer_process(self.folder, "so-1", args, self.env)
        else:
            proc = robot_process(self.folder, name, self.env)
        self.agents[name] = proc.start()

    def next_order(self) -> None:
        """A new order of two cells not ordered yet, once the orderer has nothing open."""
        if not self.to_order:
            return
        picked, self.to_order = self.to_order[:2], self.to_order[2:]
        self.current_cells = ",".join(map(str, picked))
        self.orders += 1
        self.start_agent("orderer")

    def orderer_state(self) -> OrdererState:
        return self.folder.orderer_state("so-1")

    def keep_orders_live(self) -> None:
        proc = self.agents.get("orderer")
        if proc is not None and not proc.alive:
            code = proc.proc.returncode
            proc.stop()
            if code == 0:
                self.next_order()
            else:  # the chain was down when it started, say: start it again
                self.notes.append(f"the orderer exited with status {code}; started again")
                self.start_agent("orderer")

    def alive_victims(self) -> list[str]:
        agents = [
            n for n in ("west", "east", "orderer") if n in self.agents and self.agents[n].alive
        ]
        return ["devnet", "devnet", *agents]  # the devnet as often as all agents together

    # ---- faults

    def kill(self, victim: str) -> None:
        self.kills[victim] += 1
        if victim == "devnet":
            for pid in dirlock.holders(self.devnet.data_dir):
                os.kill(pid, signal.SIGKILL)
            time.sleep(self.rng.uniform(0.2, 2.0))
            self.env = self.devnet.start()  # same data dir, same ports
        else:
            proc = self.agents[victim]
            proc.kill()
            proc.stop()
            time.sleep(self.rng.uniform(0.2, 2.0))
            self.start_agent(victim)
        self.restarts += 1

    # ---- checks

    def quiet(self) -> None:
        """Hold everything that makes blocks, then wait for the chain to settle."""
        self.clock.hold()
        self.payments.hold()
        for proc in self.agents.values():
            if proc.alive:
                proc.proc.send_signal(signal.SIGSTOP)
        algod = self.algorand.client.algod
        last, since = -1, time.time()
        while time.time() - since < 1.5:
            now = int(algod.status()["last-round"])
            if now != last:
                last, since = now, time.time()
            time.sleep(0.1)

    def resume(self) -> None:
        for proc in self.agents.values():
            if proc.alive:
                proc.proc.send_signal(signal.SIGCONT)
        self.clock.go()
        self.payments.go()

    def check(self, label: str) -> None:
        self.quiet()
        try:
            last = self.audit.replay()
            wrong = self.audit.check()
            self.audits += 1
            self.accounts_checked += len(self.audit.balances)
            for m in wrong:
                self.problems.append(
                    f"{label}: {m.address} holds {m.served}, its blocks say {m.expected}"
                )
            lost = [t for t in self.stream.confirmed if not self._confirmed(t)]
            for txid in lost:
                self.problems.append(f"{label}: confirmed payment {txid} is gone")
            # a robot rides out every outage: one that ended by itself gave up (killed ones
            # were started again by `kill`)
            gave_up = [n for n in ("west", "east") if n in self.agents and not self.agents[n].alive]
            for name in gave_up:
                code = self.agents[name].proc.returncode
                self.problems.append(f"{label}: robot {name} exited by itself (status {code})")
                self.agents[name].stop()
                self.start_agent(name)
            bad = len(wrong) + len(lost) + len(gave_up)
            status = "ok" if not bad else f"{bad} PROBLEMS"
            say(
                f"{label}: round {last}, {len(self.audit.balances)} accounts match their blocks, "
                f"{len(self.stream.confirmed)} confirmed payments present: {status}"
            )
        finally:
            self.resume()

    def _confirmed(self, txid: str) -> bool:
        try:
            info = self.algorand.client.algod.pending_transaction_info(txid)
        except Exception:
            return False
        return int(info.get("confirmed-round", 0)) > 0

    # ---- the end

    def shutdown(self) -> None:
        for loop in (getattr(self, "clock", None), getattr(self, "payments", None)):
            if loop is not None:
                loop.stopped.set()
                loop.go()
        for proc in self.agents.values():
            if proc.alive:
                proc.proc.send_signal(signal.SIGCONT)
            proc.stop()
        self.devnet.stop()

    def figures(self, began: float, last_round: int) -> None:
        state = self.orderer_state()
        jobs = Counter(job.state.value for job in state.jobs.values())
        finished = sum(1 for order in state.orders if order.done)
        kills = ", ".join(f"{k} {v}" for k, v in sorted(self.kills.items()))
        print()
        print(f"soak figures ({time.time() - began:.0f} s)")
        print(f"  kills (kill -9):   {sum(self.kills.values())} ({kills}), each restarted")
        print(f"  orders:            {self.orders} placed, {finished} finished")
        print(
            f"  jobs:              {sum(jobs.values())} ({', '.join(f'{k} {v}' for k, v in sorted(jobs.items()))})"
        )  # noqa: E501
        print(
            f"  rounds:            {self.first_round} -> {last_round} "
            f"({last_round - self.first_round + 1} blocks, "
            f"{self.audit.transactions} transactions replayed incl. inner)"
        )
        print(
            f"  payments:          {len(self.stream.confirmed)} confirmed by the devnet, "
            f"{self.stream.tried} sent"
        )
        print(
            f"  checked:           {self.audits} audits after kills, "
            f"{self.accounts_checked} account balances compared with their block history"
        )
        newcomers = len(self.audit.newcomers)
        print(f"  accounts:          {len(self.audit.balances)} ({newcomers} first seen mid-run)")
        print(f"  problems:          {len(self.problems)}")
        for problem in self.problems[:20]:
            print(f"    {problem}")
        for note in self.notes[:10]:
            print(f"  note: {note}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--kills", type=int, default=20)
    parser.add_argument("--seed", type=int, default=15)
    parser.add_argument("--out", type=Path, default=None, help="work folder (default: temporary)")
    parser.add_argument("--keep", action="store_true", help="keep the work folder")
    parser.add_argument("--gap-s", type=float, nargs=2, default=(4.0, 12.0), metavar=("MIN", "MAX"))
    args = parser.parse_args(argv)
    if args.kills < 1:
        parser.error("--kills must be at least 1")
    root = args.out or scratch_dir("soak-")
    root.mkdir(parents=True, exist_ok=True)
    soak = Soak(root, random.Random(args.seed), DevnetProcess(root / "devnet"))
    began = time.time()
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    try:
        say(f"setting up in {root}")
        soak.setup()
        say(f"market {soak.market.app_id}, {len(soak.cells)} cells; {args.kills} kills to go")
        soak.check("before the first kill")
        for n in range(1, args.kills + 1):
            deadline = time.time() + soak.rng.uniform(*args.gap_s)
            while time.time() < deadline:
                soak.keep_orders_live()
                time.sleep(0.2)
            victim = soak.rng.choice(soak.alive_victims())
            say(f"kill {n}/{args.kills}: kill -9 the {victim}")
            soak.kill(victim)
            time.sleep(2.0)  # let the restarted one pick up again
            soak.check(f"after kill {n} ({victim})")
        deadline = time.time() + 90  # let the order under way finish
        while time.time() < deadline and soak.agents["orderer"].alive:
            time.sleep(0.5)
        soak.check("at the end")
        last_round = int(soak.algorand.client.algod.status()["last-round"])
        soak.figures(began, last_round)
        return 1 if soak.problems else 0
    except KeyboardInterrupt:
        say("interrupted")
        return 130
    finally:
        soak.shutdown()
        if not args.keep and args.out is None:
            shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())

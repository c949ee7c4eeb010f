"""The service orderer behind the dashboard: `agents.orderer.OrdererAgent`, plus one UI policy.

Every action of the dashboard (quote, order, follow the jobs, validate and accept deliveries)
goes through the orderer agent, so the make-or-buy logic exists once. What the dashboard adds is a
choice per order: accept validated deliveries automatically (the agent's own behaviour) or wait
for the person to look at the map and click Accept. `DashboardOrderer` overrides only
`accept_delivery`: for an order placed with auto-accept off, a delivery that passed validation is
held (the agent retries acceptance on each step, and the hold answers each time) until
`accept_now` (or `reject_now`, the agent's own rejection with the person's reason) is called.
The orders held this way are recorded beside the agent's own state file,
so a restarted dashboard keeps holding them.

The orderer's key is loaded here from its config file and stays in this process.
"""

from __future__ import annotations

from pathlib import Path

from algokit_utils import AlgorandClient

from agents.durable import read_json, write_json_atomic
from agents.orderer.__main__ import build_agent
from agents.orderer.agent import OrdererAgent
from agents.orderer.state import JobState, OrderedJob
from ui.txbook import TxBook, recording

POLICY_FILE = "dashboard.json"


class AcceptancePolicy:
    """Which orders wait for the person's click, and which of their deliveries are waiting."""

    def __init__(self, path: Path) -> None:
        self.path = path
        data = read_json(path) or {}
        self.manual_orders: set[int] = {int(o) for o in data.get("manual_orders", [])}
        self.waiting: set[int] = {int(j) for j in data.get("waiting_jobs", [])}

    def save(self) -> None:
        write_json_atomic(
            self.path,
            {"manual_orders": sorted(self.manual_orders), "waiting_jobs": sorted(self.waiting)},
        )

    def hold(self, order_id: int) -> None:
        self.manual_orders.add(order_id)
        self.save()

    def is_manual(self, order_id: int) -> bool:
        return order_id in self.manual_orders

    def mark_waiting(self, job_id: int) -> None:
        if job_id not in self.waiting:
            self.waiting.add(job_id)
            self.save()

    def release(self, job_id: int) -> None:
        if job_id in self.waiting:
            self.waiting.discard(job_id)
            self.save()


class DashboardOrderer(OrdererAgent):
    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.policy = AcceptancePolicy(self.config.state_dir / POLICY_FILE)
        self.txbook = TxBook()  # the ids of what this dashboard sends, for explorer links
        recording(self.market, self.txbook)

    def accept_delivery(self, job: OrderedJob) -> str:
        """Called by the agent's step once a delivery has passed validation."""
        if self.policy.is_manual(job.order_id):
            self.policy.mark_waiting(job.job_id)
            return ""  # nothing done: the person decides
        return super().accept_delivery(job)

    def accept_now(self, job: OrderedJob) -> str:
        """The person's click: accept (the agent's own acceptance, with its retries)."""
        message = super().accept_delivery(job)
        if job.state is JobState.ACCEPTED:
            self.policy.release(job.job_id)
        self.save()
        return message

    def reject_now(self, job: OrderedJob, reason: str) -> str:
        """The person's Reject: the agent's own rejection (the reason as the evidence JSON in
        the content store, a secret seed in the ledger, then `Market.reject`), so that the
        agent then follows the dispute as it follows its own rejections."""
        job.notes.append(f"rejected by hand: {reason}")
        message = self.reject(job, [reason])
        if job.state is JobState.DISPUTED:
            self.policy.release(job.job_id)
        self.save()
        return message

    def awaiting_acceptance(self, job: OrderedJob) -> bool:
        return job.job_id in self.policy.waiting and job.state is JobState.DELIVERED


def load_orderer(
    config_path: str | Path, algorand: AlgorandClient, cls: type[OrdererAgent] | None = None
) -> DashboardOrderer:
    """The orderer of a config file on the network `algorand` talks to, built as the `orderer`
    CLI builds it, with the dashboard's acceptance policy."""
    return build_agent(config_path, algorand, cls or DashboardOrderer)

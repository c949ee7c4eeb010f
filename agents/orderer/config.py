"""The orderer's configuration file.

name = "so-1"
site = "site.toml"               # optional: names cells near a place; the grid is the market's

[account]
mnemonic_file = "so-1.mnemonic"  # or mnemonic_env = "SO_MNEMONIC"

[market]
app_id = 1002                    # optional: else the deployment recorded for the network

[content]
dir = "content"

[order]                          # defaults of every order (the CLI can override them)
resolution_m = 0.05              # detail: metres per map cell, at most
min_coverage_permille = 950
max_price_algo = 1.0             # budget per cell, escrowed per job
mode = "sequential"              # or "parallel": every job opened at once
commit_rounds = 8                # each window within the market's bounds (its rules, on chain)
reveal_rounds = 8
delivery_rounds = 600            # counted from the award
accept_rounds = 200
min_seller_score = 0.0           # buy no listing whose seller's record scores below this
                                 # (agents.reputation; a new seller scores 0.5)
min_provider_jobs = 0            # the jobs' gate, checked on chain by commit_bid: a robot bids
                                 # only with at least this many paid jobs on its record
min_provider_score = 0.0         # ... and a score (0 to 1, market.client.score_bps) at least
                                 # this; a new robot scores 0.5. 0 and 0: any robot bids

[agent]
state_dir = "state/so-1"
poll_s = 0.25                    # between steps while the orderer has work of its own
round_wait_s = 3.0               # idle: long-poll the next round this long at most (0: poll)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents.config import MAX_UINT64, REQUIRED, Table, root_table
from agents.errors import ConfigError
from market.client import BPS

MODES = ("sequential", "parallel")


@dataclass(frozen=True)
class OrderDefaults:
    resolution_m: float
    min_coverage_permille: int
    max_price_microalgo: int
    mode: str
    commit_rounds: int
    reveal_rounds: int
    delivery_rounds: int
    accept_rounds: int
    min_seller_score: float = 0.0
    min_provider_jobs: int = 0  # the bidders' gate of every job (Detail.min_jobs)
    min_provider_score_bps: int = 0  # and its least score (Detail.min_score_bps)


@dataclass(frozen=True)
class OrdererConfig:
    path: Path
    name: str
    site_path: Path | None
    account: Table
    app_id: int | None
    content: dict[str, Any]
    content_base: Path
    order: OrderDefaults
    state_dir: Path
    poll_s: float
    round_wait_s: float = 3.0  # the longest an idle orderer long-polls for the next round


def score(table: Table, key: str) -> float:
    """A reputation score from 0 to 1 (default 0: no minimum)."""
    value = table.number(key, 0.0, minimum=0.0)
    if value > 1:
        raise ConfigError(f"{table.where}: '{key}' is a score from 0 to 1, got {value:g}")
    return value


def load_orderer_config(path: str | Path) -> OrdererConfig:
    root = root_table(path).only("name", "site", "account", "market", "content", "order", "agent")
    market = root.sub("market").only("app_id")
    agent = root.sub("agent").only("state_dir", "poll_s", "round_wait_s")
    order = root.sub("order").only(
        "resolution_m",
        "min_coverage_permille",
        "max_price_algo",
        "mode",
        "commit_rounds",
        "reveal_rounds",
        "delivery_rounds",
        "accept_rounds",
        "min_seller_score",
        "min_provider_jobs",
        "min_provider_score",
    )
    name = root.text("name", REQUIRED)
    defaults = OrderDefaults(
        resolution_m=order.number("resolution_m", 0.05, minimum=0.001),
        min_coverage_permille=order.integer("min_coverage_permille", 950, minimum=0),
        max_price_microalgo=round(order.number("max_price_algo", 1.0, minimum=0.000001) * 1e6),
        mode=order.choice("mode", MODES, "sequential"),
        commit_rounds=order.integer("commit_rounds", 8, minimum=1),
        reveal_rounds=order.integer("reveal_rounds", 8, minimum=1),
        delivery_rounds=order.integer("delivery_rounds", 600, minimum=1),
        accept_rounds=order.integer("accept_rounds", 200, minimum=1),
        min_seller_score=score(order, "min_seller_score"),
        min_provider_jobs=order.integer("min_provider_jobs", 0, minimum=0, maximum=MAX_UINT64),
        min_provider_score_bps=round(score(order, "min_provider_score") * BPS),
    )
    return OrdererConfig(
        path=Path(path),
        name=name,
        site_path=root.path("site", None),
        account=root.sub("account"),
        app_id=market.integer("app_id", None, minimum=1, maximum=MAX_UINT64),
        content=dict(root.data.get("content", {})),
        content_base=root.base_dir,
        order=defaults,
        state_dir=agent.path("state_dir", f"state/{name}"),
        poll_s=agent.number("poll_s", 0.25, minimum=0.01),
        round_wait_s=agent.number("round_wait_s", 3.0, minimum=0.0),
    )

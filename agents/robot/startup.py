"""What a robot says when it starts: who it is, what it holds, whether it is registered (the same
lines for a robot process and for each robot a company process hosts)."""

from __future__ import annotations

import logging
from typing import Any

from agents.cost import format_algo
from agents.funds import spendable


def say_started(agent: Any, log: logging.Logger) -> None:
    log.info(
        "%s of %s starting: account %s (%s spendable), market app %d, %d jobs in its ledger",
        agent.config.name,
        agent.config.company,
        agent.address,
        format_algo(spendable(agent.algorand, agent.address)),
        agent.market.app_id,
        len(agent.state.jobs),
    )
    if agent.market.provider(agent.address) is None:
        stake = int(agent.market.rules.provider_stake)
        log.info("not registered yet: registering as a provider (stake %s)", format_algo(stake))
    else:
        log.info("registered as a provider of %s; watching for jobs", agent.config.company)

"""What a robot needs and says when it starts: its content store and state folder, then who it is,
what it holds, whether it is registered (the same for a robot process and for each robot a
company process hosts)."""

from __future__ import annotations

import logging
from typing import Any

from agents.cost import format_algo
from agents.errors import ConfigError
from agents.funds import spendable
from agents.robot.config import RobotConfig
from market.content import ContentStore, content_store_from_config


def open_store_and_state_dir(config: RobotConfig) -> ContentStore:
    """The robot's content store, and its state folder made: each failure one config error
    naming the setting (for a robot process and for each robot a company process hosts)."""
    try:
        store = content_store_from_config(config.content, base_dir=config.content_base)
    except ValueError as exc:
        raise ConfigError(f"{config.path} [content]: {exc}") from None
    try:
        config.state_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(
            f"{config.path} [agent] state_dir: cannot create {config.state_dir}: {exc.strerror}"
        ) from None
    return store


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

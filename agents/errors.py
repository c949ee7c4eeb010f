"""Errors a person can fix, and how command-line tools report them.

Anything raised as `UserError` (or one of the library errors that carry a one-line message for a
person: bad scenario, bad cost parameter, unreachable network) is printed as a single
``error: ...`` line with a non-zero exit; a real bug still shows its traceback when
``AGENTS_DEBUG=1`` is set.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from urllib.error import URLError


class UserError(Exception):
    """A mistake in input, configuration or environment, worded for the person who made it."""


class ConfigError(UserError):
    """A configuration file that cannot be used; the message names the file and key."""


def _user_facing() -> tuple[type[BaseException], ...]:
    from deploy.network import NetworkError
    from market.content import ContentStoreError
    from sim.scenario import ScenarioError

    return (UserError, ScenarioError, NetworkError, ContentStoreError)


def _algod_url() -> str:
    from deploy.network import network_env

    env = network_env()
    port = env.get("ALGOD_PORT")
    return f"{env.get('ALGOD_SERVER', '?')}{':' + port if port else ''}"


def _reason(exc: BaseException) -> str:
    reason = getattr(exc, "reason", exc)
    return getattr(reason, "strerror", None) or str(reason)


def run_cli(main: Callable[[list[str] | None], int], argv: list[str] | None = None) -> int:
    """Run a CLI entry point; turn user errors into one line and exit code 2."""
    try:
        return main(argv)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except _user_facing() as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except (URLError, ConnectionError, TimeoutError) as exc:
        print(
            f"error: cannot reach the Algorand node at {_algod_url()}: {_reason(exc)}",
            file=sys.stderr,
        )
        return 2
    except Exception as exc:
        if os.environ.get("AGENTS_DEBUG"):
            raise
        print(
            f"error: {type(exc).__name__}: {exc} (set AGENTS_DEBUG=1 for the traceback)",
            file=sys.stderr,
        )
        return 1

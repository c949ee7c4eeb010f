"""An agent's own Algorand account, from a mnemonic file or an environment variable.

The mnemonic is a company's key: it is read, turned into a signer, and never printed, logged or
echoed in an error message.
"""

from __future__ import annotations

import os
from pathlib import Path

from algokit_utils import AlgorandClient, SigningAccount
from algosdk import mnemonic as algo_mnemonic

from agents.config import Table
from agents.errors import ConfigError


def read_mnemonic(table: Table) -> str:
    """The 25-word phrase an `[account]` table points at (`mnemonic_file` or `mnemonic_env`)."""
    table.only("mnemonic_file", "mnemonic_env")
    file, env = table.path("mnemonic_file"), table.text("mnemonic_env")
    if (file is None) == (env is None):
        raise ConfigError(f"{table.where}: give exactly one of 'mnemonic_file' or 'mnemonic_env'")
    if file is not None:
        try:
            phrase = Path(file).read_text()
        except FileNotFoundError:
            raise ConfigError(f"{table.where}: mnemonic file {file} does not exist") from None
        source = f"mnemonic file {file}"
    else:
        phrase = os.environ.get(env, "")
        if not phrase:
            raise ConfigError(f"{table.where}: environment variable {env} is not set")
        source = f"environment variable {env}"
    phrase = " ".join(phrase.split())
    try:
        algo_mnemonic.to_private_key(phrase)
    except Exception:
        raise ConfigError(
            f"{table.where}: {source} does not hold a valid 25-word mnemonic"
        ) from None
    return phrase


def load_account(table: Table, algorand: AlgorandClient) -> SigningAccount:
    """The signing account, registered with `algorand` so that its transactions get signed."""
    return algorand.account.from_mnemonic(mnemonic=read_mnemonic(table))


def write_mnemonic_file(path: Path, phrase: str) -> None:
    """Store a mnemonic readable by its owner only (mode 0600)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(phrase + "\n")

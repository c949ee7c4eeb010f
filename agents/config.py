"""Reading agent configuration files (TOML) with one clear error line per mistake.

Paths inside a config file are relative to the file's own folder, so a folder of configs can be
moved as a whole.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents.errors import ConfigError


def load_toml(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ConfigError(f"config file {path} does not exist") from None
    except OSError as exc:
        raise ConfigError(f"cannot read config file {path}: {exc.strerror}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None


@dataclass(frozen=True)
class Table:
    """One table of a config file, with typed getters whose errors name file and key."""

    data: Mapping[str, Any]
    where: str  # e.g. "robots/alpha.toml [cost]"
    base_dir: Path

    def sub(self, name: str) -> Table:
        value = self.data.get(name, {})
        if not isinstance(value, Mapping):
            raise ConfigError(f"{self.where}: '{name}' must be a table")
        return Table(value, f"{self.where.split(' [')[0]} [{name}]", self.base_dir)

    def has(self, key: str) -> bool:
        return key in self.data

    def only(self, *allowed: str) -> Table:
        unknown = sorted(set(self.data) - set(allowed))
        if unknown:
            raise ConfigError(
                f"{self.where}: unknown key '{unknown[0]}' (known: {', '.join(sorted(allowed))})"
            )
        return self

    def _get(self, key: str, default: Any, kinds: tuple[type, ...], what: str) -> Any:
        if key not in self.data:
            if default is _REQUIRED:
                raise ConfigError(f"{self.where}: '{key}' is missing ({what})")
            return default
        value = self.data[key]
        if isinstance(value, bool) and bool not in kinds or not isinstance(value, kinds):
            raise ConfigError(f"{self.where}: '{key}' must be {what}, got {value!r}")
        return value

    def text(self, key: str, default: Any = None) -> Any:
        value = self._get(key, default, (str,), "a string")
        if value is not None and isinstance(value, str) and not value.strip():
            raise ConfigError(f"{self.where}: '{key}' must not be empty")
        return value

    def integer(
        self, key: str, default: Any = None, minimum: int | None = None, maximum: int | None = None
    ) -> Any:
        value = self._get(key, default, (int,), "an integer")
        if value is not None and minimum is not None and value < minimum:
            raise ConfigError(f"{self.where}: '{key}' must be >= {minimum}, got {value}")
        if value is not None and maximum is not None and value > maximum:
            raise ConfigError(f"{self.where}: '{key}' must be <= {maximum}, got {value}")
        return value

    def number(self, key: str, default: Any = None, minimum: float | None = None) -> Any:
        value = self._get(key, default, (int, float), "a number")
        if value is not None and minimum is not None and value < minimum:
            raise ConfigError(f"{self.where}: '{key}' must be >= {minimum}, got {value}")
        return None if value is None else float(value)

    def flag(self, key: str, default: Any = None) -> Any:
        return self._get(key, default, (bool,), "true or false")

    def path(self, key: str, default: Any = None) -> Any:
        value = self.text(key, default)
        if value is None:
            return None
        p = Path(value).expanduser()
        return p if p.is_absolute() else (self.base_dir / p)

    def choice(self, key: str, options: tuple[str, ...], default: Any = None) -> Any:
        value = self.text(key, default)
        if value is not None and value not in options:
            raise ConfigError(
                f"{self.where}: '{key}' must be one of {', '.join(options)}, got {value!r}"
            )
        return value

    def numbers(self, key: str, n: int, default: Any = None) -> Any:
        value = self._get(key, default, (list,), f"a list of {n} numbers")
        if value is None:
            return None
        if len(value) != n or not all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in value
        ):
            raise ConfigError(f"{self.where}: '{key}' must be a list of {n} numbers")
        return [float(v) for v in value]


_REQUIRED = object()
REQUIRED = _REQUIRED
MAX_UINT64 = 2**64 - 1  # app, asset and job ids on Algorand


def root_table(path: str | Path) -> Table:
    path = Path(path)
    return Table(load_toml(path), str(path), path.resolve().parent)

"""The devnet's box view, indexed by app: a box read or one app's list costs the same whether the
ledger holds a hundred boxes or a million, and algod's paginated box list is a slice of one app's
sorted names.

The evaluator prints every box after each block; ``replace`` turns that list into the per-app
index and says what changed (for the store). Each app remembers the last round its boxes changed,
so a page pinned to an earlier round can still be served when nothing changed since.
"""

from __future__ import annotations

import bisect
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

BoxKey = tuple[int, bytes]


@dataclass
class AppBoxes:
    """One app's boxes, with its names sorted on demand (kept until they change)."""

    values: dict[bytes, bytes] = field(default_factory=dict)
    changed_round: int = 0
    _sorted: list[bytes] | None = None

    def names(self) -> list[bytes]:
        if self._sorted is None:
            self._sorted = sorted(self.values)
        return self._sorted

    def touch(self, rnd: int) -> None:
        self._sorted = None
        self.changed_round = rnd


@dataclass
class BoxIndex:
    """Every app's boxes. Not thread-safe: the Chain holds its state lock around it."""

    apps: dict[int, AppBoxes] = field(default_factory=dict)

    @classmethod
    def from_items(cls, items: dict[BoxKey, bytes], rnd: int = 0) -> BoxIndex:
        index = cls()
        for (app, name), value in items.items():
            index.apps.setdefault(app, AppBoxes(changed_round=rnd)).values[name] = value
        return index

    def __len__(self) -> int:
        return sum(len(a.values) for a in self.apps.values())

    def get(self, app: int, name: bytes) -> bytes | None:
        boxes = self.apps.get(app)
        return None if boxes is None else boxes.values.get(name)

    def app(self, app: int) -> AppBoxes:
        return self.apps.get(app) or AppBoxes()

    def diff(self, dump: dict[bytes, bytes]) -> tuple[dict[BoxKey, bytes], list[BoxKey]]:
        """What the evaluator's full dump (``bx:`` + app id + name -> value) changes and drops,
        against this view."""
        changed: dict[BoxKey, bytes] = {}
        seen: set[BoxKey] = set()
        for raw, value in dump.items():
            key = (int.from_bytes(raw[3:11], "big"), raw[11:])
            seen.add(key)
            if self.get(*key) != value:
                changed[key] = value
        deleted = [
            (app, name)
            for app, boxes in self.apps.items()
            for name in boxes.values
            if (app, name) not in seen
        ]
        return changed, deleted

    def apply(self, changed: dict[BoxKey, bytes], deleted: Iterable[BoxKey], rnd: int) -> None:
        for (app, name), value in changed.items():
            boxes = self.apps.setdefault(app, AppBoxes())
            boxes.values[name] = value
            boxes.touch(rnd)
        for app, name in deleted:
            boxes = self.apps.get(app)
            if boxes is not None and boxes.values.pop(name, None) is not None:
                boxes.touch(rnd)
                if not boxes.values:
                    del self.apps[app]


@dataclass(frozen=True)
class Page:
    names: list[bytes]
    next_name: bytes | None  # the first name left out, when the page is full


def page(
    names: list[bytes],
    *,
    start: bytes | None,
    prefix: bytes,
    limit: int,
    budget: int,
    cost: Callable[[bytes], int] = len,
) -> Page:
    """Names from ``start`` on (inclusive, as algod's ``next`` is), those with ``prefix`` only,
    at most ``limit`` of them and ``budget`` bytes (each name costing ``cost(name)``); always
    at least one, so that a page never stalls."""
    first = max(start or b"", prefix)
    i = bisect.bisect_left(names, first)
    out: list[bytes] = []
    used = 0
    while i < len(names):
        name = names[i]
        if not name.startswith(prefix):
            return Page(out, None)
        size = cost(name)
        if len(out) >= limit or (out and used + size > budget):
            return Page(out, name)
        out.append(name)
        used += size
        i += 1
    return Page(out, None)

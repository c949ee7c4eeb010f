"""The devnet's box index (devnet/boxes.py), offline: what a block's box dump changes, and the
pages algod's paginated box list is cut into."""

from __future__ import annotations

from devnet.boxes import BoxIndex, page


def dump(items: dict[tuple[int, bytes], bytes]) -> dict[bytes, bytes]:
    """The evaluator's form: b"bx:" + app id (8 bytes) + name."""
    return {b"bx:" + app.to_bytes(8, "big") + name: v for (app, name), v in items.items()}


def test_a_dump_changes_only_what_changed_and_each_app_remembers_when() -> None:
    index = BoxIndex.from_items({(7, b"a"): b"1", (7, b"b"): b"2", (9, b"a"): b"3"}, rnd=5)
    changed, deleted = index.diff(dump({(7, b"a"): b"1", (7, b"b"): b"22", (8, b"c"): b"4"}))
    assert changed == {(7, b"b"): b"22", (8, b"c"): b"4"}
    assert deleted == [(9, b"a")]
    index.apply(changed, deleted, rnd=6)
    assert index.get(7, b"b") == b"22" and index.get(9, b"a") is None and len(index) == 3
    assert index.app(7).changed_round == 6 and index.app(7).names() == [b"a", b"b"]
    assert 9 not in index.apps  # an app whose last box went is gone from the index


def test_pages_start_where_asked_keep_to_the_prefix_and_the_budget() -> None:
    names = sorted([b"ja", b"jb", b"jc", b"jd", b"ka", b"kb"])
    first = page(names, start=None, prefix=b"j", limit=3, budget=100)
    assert first.names == [b"ja", b"jb", b"jc"] and first.next_name == b"jd"
    rest = page(names, start=first.next_name, prefix=b"j", limit=3, budget=100)
    assert rest.names == [b"jd"] and rest.next_name is None  # the prefix ends there
    small = page(names, start=None, prefix=b"", limit=10, budget=5)
    assert small.names == [b"ja", b"jb"] and small.next_name == b"jc"
    huge = page(names, start=b"k", prefix=b"", limit=10, budget=1, cost=lambda n: 1000)
    assert huge.names == [b"ka"] and huge.next_name == b"kb"  # never an empty page that stalls
    assert page(names, start=b"zz", prefix=b"", limit=10, budget=100).names == []

"""The explicit caches (idapbc/_cache.py): Memo's keys and bounds, and Pieces' view of a scenario's built parts."""

from __future__ import annotations

import dataclasses

import pytest

from idapbc._cache import Memo


def test_memo_computes_once_per_key_and_drops_the_oldest_when_full() -> None:
    calls: list[str] = []
    memo: Memo[int] = Memo(maxsize=2)

    def make(key: str, value: int):  # noqa: ANN202
        return lambda: calls.append(key) or value

    assert memo.get_or_compute("a", make("a", 1)) == 1
    assert memo.get_or_compute("a", make("a", 9)) == 1
    memo.get_or_compute("b", make("b", 2))
    memo.get_or_compute("c", make("c", 3))
    assert calls == ["a", "b", "c"] and len(memo) == 2
    assert not memo.has("a") and memo.has("b") and memo.get("c") == 3 and memo.get("a") is None
    memo.clear()
    assert len(memo) == 0 and list(memo) == []
    with pytest.raises(ValueError, match="maxsize"):
        Memo(maxsize=0)


def test_a_declared_memo_is_not_compared_not_shown_and_starts_empty_in_a_copy() -> None:
    @dataclasses.dataclass(frozen=True)
    class Owner:
        x: int
        _memo: Memo = dataclasses.field(default_factory=Memo, init=False, repr=False, compare=False)

    a = Owner(1)
    a._memo.get_or_compute("k", lambda: 5)
    b = dataclasses.replace(a)
    assert a == b and hash(a) == hash(b) and repr(a).endswith("Owner(x=1)")
    assert len(a._memo) == 1 and len(b._memo) == 0


def test_scenario_pieces_say_what_is_built_without_building_it() -> None:
    from idapbc.scenarios import load_scenario as load

    sc = load("planar-ucdr")
    assert sc.built("design") is None and sc.built("certificate") is None
    assert "certificate=" not in repr(sc)
    design = sc.design
    assert sc.built("design") is design and sc.built("certificate") is None
    with pytest.raises(ValueError, match="no piece 'nonsense'"):
        sc.built("nonsense")
    other = load("planar-ucdr")
    other.preset(design=design)
    assert other.design is design
    with pytest.raises(ValueError, match="already built"):
        other.preset(design=design)

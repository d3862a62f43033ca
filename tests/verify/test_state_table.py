"""The explorer's compact visited set (:class:`StateTable`) answers as a
dictionary from key tuples to insertion indices would: through its growth,
with keys that collide in their low bits, and once vehicle ids outgrow 16 bits."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from picc.verify.explore import StateTable


def _check(width: int, keys: list[tuple[int, ...]], vehicles: list[object],
           start: int = 1 << 15) -> StateTable:
    table = StateTable(width, vehicles, start)
    ref: dict[tuple[int, ...], int] = {}
    for key in keys:
        if key in ref:
            assert table.find(key) == ref[key]
            continue
        assert table.find(key) == -1
        ref[key] = table.add(key)
        assert ref[key] == len(ref) - 1
    assert len(table) == len(ref)
    for key, j in ref.items():
        assert table.find(key) == j
        assert table.key(j) == key
    return table


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 6).flatmap(lambda w: st.tuples(
    st.just(w), st.lists(st.tuples(*[st.integers(0, 40)] * w), max_size=3000))))
def test_it_answers_as_a_dictionary(case: tuple[int, list[tuple[int, ...]]]) -> None:
    width, keys = case
    _check(width, keys, [None] * 41, start=1 << 4)


def test_it_grows_and_tells_apart_keys_that_differ_late() -> None:
    # 5,000 keys alike but for their last number: many probes, several
    # growths from a table of 1,024 slots
    keys = [(1, 1, 1, 1, k) for k in range(5000)] + [(1, 1, 1, 1, 7), (2, 1, 1, 1, 7)]
    table = _check(5, keys, [None] * 5000, start=1 << 10)
    assert len(table) == 5001 and table.mask + 1 >= 1 << 14      # grew four times
    assert table.find((1, 1, 1, 2, 7)) == -1


def test_ids_beyond_16_bits_widen_the_store_and_keep_the_keys() -> None:
    vehicles: list[object] = [None] * 10
    table = StateTable(2, vehicles)
    table.add((3, 4))
    vehicles.extend([None] * 70_000)          # ids up to 70,009 may now occur
    table.add((70_009, 65_536))
    assert table.wide
    assert table.key(0) == (3, 4) and table.key(1) == (70_009, 65_536)
    assert table.find((70_009, 65_536)) == 1 and table.find((4, 3)) == -1


def test_a_key_of_another_width_is_refused() -> None:
    table = StateTable(3, [None] * 4)
    with pytest.raises(ValueError, match="2 vehicles in a table of 3"):
        table.add((1, 2))

"""picc.lower's output for examples/platoon/platoon.pi follows the same
conventions as the runtime's hand-lowered tables (state names, slots,
successors, definitions, automata), so both run the same way."""

from __future__ import annotations

from .lowered import lowered_platoon
from .tables import platoon


def test_lowered_behaviors_equal_the_hand_lowered_ones():
    hand, low = platoon(), lowered_platoon()
    assert list(low.behaviors) == list(hand.behaviors)
    for name, h in hand.behaviors.items():
        b = low.behaviors[name]
        assert b.states == h.states, name
        assert dict(b.definitions) == dict(h.definitions), name
        assert (b.signals_out, b.signals_in) == (h.signals_out, h.signals_in), name


def test_lowered_automata_equal_the_hand_lowered_ones_but_for_guard_objects():
    hand, low = platoon(), lowered_platoon()
    assert dict(low.roles) == dict(hand.roles)
    assert dict(low.interface) == dict(hand.interface)
    for name, h in hand.automata.items():
        a = low.automata[name]
        assert (a.variables, a.initial, a.initial_resets, dict(a.params), a.inputs, a.outputs) \
            == (h.variables, h.initial, h.initial_resets, dict(h.params), h.inputs, h.outputs)
        assert list(a.modes) == list(h.modes)
        for m, hm in h.modes.items():
            lm = a.modes[m]
            assert (lm.longitudinal, lm.lateral) == (hm.longitudinal, hm.lateral)
            strip = [(t.line, t.signal, t.guard is None, t.guard_text, t.resets, t.emits,
                      t.target, t.become, t.priority) for t in lm.transitions]
            assert strip == [(t.line, t.signal, t.guard is None, t.guard_text, t.resets,
                              t.emits, t.target, t.become, t.priority) for t in hm.transitions]

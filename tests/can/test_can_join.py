"""The paper's join between runtime Vehicles over python-can's ``virtual`` bus
and over the simulated-time bus, with 30 % frame loss: it completes and no π
message is duplicated or reordered."""

from __future__ import annotations

import itertools

import can
from can_harness import Join, platoon

from picc.can.codegen import load_interface
from picc.can.endpoint import CanEndpoint
from picc.can.simbus import Faults, SimBus
from picc.runtime.transport import Broadcast, Offer, Taken

_names = itertools.count()


def _same_messages(sent, delivered) -> None:
    """``delivered`` is exactly ``sent`` (as π messages: same kind, channel,
    values, and in the same order) — none lost, duplicated or reordered."""
    def key(m):
        if isinstance(m, Offer):
            return ("offer", m.src, m.dst, m.chan, m.values)
        if isinstance(m, Taken):
            return ("taken", m.src, m.dst)
        return ("bcast", m.src, m.values)
    assert [key(m) for m in delivered] == [key(m) for m in sent]


def _check_streams(join: Join) -> None:
    streams = join.pair_streams()
    assert streams, "no point-to-point message at all"
    for sent, delivered in streams.values():
        _same_messages(sent, delivered)
        # each Taken the offerer sees names one of its own offers, once
        takens = [m.seq for m in delivered if isinstance(m, Taken)]
        assert len(takens) == len(set(takens))
    offered = {(m.src, m.seq) for ep in join.eps.values() for m in ep.sent
               if isinstance(m, Offer)}
    taken = {(m.dst, m.seq) for ep in join.eps.values() for m in ep.delivered
             if isinstance(m, Taken)}
    assert taken <= offered


def test_join_over_python_can_virtual_bus() -> None:
    codec = load_interface(platoon(), "platoon")
    channel = f"picc-test-{next(_names)}"
    buses = []

    def endpoint(a: int) -> CanEndpoint:
        bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
        buses.append(bus)
        return CanEndpoint(bus, a, codec)

    join = Join(endpoint)
    try:
        join.run(200)
        assert join.done, "the join did not complete over the virtual bus"
        _check_streams(join)
        bcasts = [m for m in join.eps[3].sent if isinstance(m, Broadcast)]
        assert len(bcasts) == 1
        for a in (1, 2, 3):
            st = join.eps[a].inner.stats
            assert st.retransmissions == 0 and st.duplicates == 0 and not st.dropped
    finally:
        for b in buses:
            b.shutdown()


def test_generated_package_joins_over_python_can_virtual_bus(tmp_path, monkeypatch) -> None:
    """``picc compile``'s package, unchanged: its VehicleController and its
    can_interface on python-can's virtual bus."""
    import importlib

    from can_harness import SPEC

    from picc.driver import compile_file

    compiled = compile_file(SPEC, package="platoon_can_test")
    assert compiled.ok
    for name, text in compiled.files.items():
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    assert (tmp_path / "platoon_can_test" / "platoon_can_test.dbc").exists()
    monkeypatch.syspath_prepend(str(tmp_path))
    pkg = importlib.import_module("platoon_can_test")
    codec = importlib.import_module("platoon_can_test.can_interface")
    channel = f"picc-test-{next(_names)}"
    buses = []

    def endpoint(a: int) -> CanEndpoint:
        bus = can.Bus(interface="virtual", channel=channel)
        buses.append(bus)
        return CanEndpoint(bus, a, codec)

    join = Join(endpoint, vehicle=lambda a, role, ep, **kw: pkg.VehicleController(a, role, ep,
                                                                                 **kw))
    try:
        join.run(200)
        assert join.done
        _check_streams(join)
    finally:
        for b in buses:
            b.shutdown()


def _simbus_join(loss: float, seed: int) -> tuple[Join, SimBus]:
    codec = load_interface(platoon(), "platoon")
    bus = SimBus(500_000, seed=seed, faults=Faults(loss=loss))
    join = Join(lambda a: bus.endpoint(a, codec), bus.advance)
    join.run(2000)
    bus.close()
    return join, bus


def test_join_over_simulated_bus_without_loss() -> None:
    join, bus = _simbus_join(0.0, 1)
    assert join.done
    _check_streams(join)
    assert bus.stats().lost == 0
    assert all(ep.inner.stats.retransmissions == 0 for ep in join.eps.values())


def test_join_over_simulated_bus_with_30_percent_loss() -> None:
    for seed in (1, 2, 3):
        join, bus = _simbus_join(0.30, seed)
        # the premise: the joiner's one broadcast got through (it is not
        # acknowledged -- a spec that must survive its loss repeats it)
        assert any(isinstance(m, Broadcast) for m in join.eps[2].delivered)
        assert join.done, f"seed {seed}: the join did not complete"
        _check_streams(join)
        st = bus.stats()
        assert st.lost > 0
        stats = [ep.inner.stats for ep in join.eps.values()]
        assert sum(s.retransmissions for s in stats) > 0     # loss was repaired...
        assert sum(s.duplicates for s in stats) > 0          # ...and lost ACKs made duplicates
        assert not any(ep.gave_up for ep in join.eps.values())

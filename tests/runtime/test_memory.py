"""The in-memory transport: one period of latency, order, range, failures."""

from __future__ import annotations

import pytest

from picc.runtime import Broadcast, MemoryTransport, Offer, Taken
from picc.runtime.values import Chan


def test_delivered_on_the_next_poll_in_order_whatever_the_step_order():
    net = MemoryTransport()
    a, b = net.endpoint(1), net.endpoint(2)
    m1 = Offer(1, 2, 1, Chan(1, 1), (True,))
    m2 = Taken(1, 2, 7)
    a.send(m1, 0.1)
    assert b.poll(0.1) == ()               # same period: not yet
    a.send(m2, 0.1)
    assert list(b.poll(0.2)) == [m1, m2]
    assert b.poll(0.2) == () and a.poll(0.2) == ()


def test_broadcast_to_all_others_never_to_self():
    net = MemoryTransport()
    eps = [net.endpoint(k) for k in (1, 2, 3)]
    m = Broadcast(1, (Chan(1, 1),))
    eps[0].send(m, 0.0)
    assert [list(e.poll(1.0)) for e in eps] == [[], [m], [m]]


def test_broadcast_within_radio_range_only():
    pos = {1: 0.0, 2: 99.0, 3: -100.0, 4: 101.0}
    net = MemoryTransport(radio_range_m=100.0, position=pos.__getitem__)
    eps = {k: net.endpoint(k) for k in pos}
    eps[1].send(Broadcast(1, ()), 0.0)
    assert {k: len(e.poll(1.0)) for k, e in eps.items()} == {1: 0, 2: 1, 3: 1, 4: 0}


def test_point_to_point_goes_to_dst_only_and_unknown_dst_fails():
    net = MemoryTransport()
    a, b, c = net.endpoint(1), net.endpoint(2), net.endpoint(3)
    m = Offer(1, 3, 1, Chan(1, 1), ())
    a.send(m, 0.0)
    lost = Offer(1, 9, 2, Chan(1, 1), ())
    a.send(lost, 0.0)
    assert b.poll(1.0) == () and list(c.poll(1.0)) == [m]
    assert list(a.failed()) == [lost] and a.failed() == ()
    assert [msg for _, msg in net.log] == [m, lost]


def test_an_address_attaches_once():
    net = MemoryTransport()
    net.endpoint(1)
    with pytest.raises(ValueError, match="already attached"):
        net.endpoint(1)


def test_same_period_messages_arrive_by_sender_address_each_in_send_order():
    net = MemoryTransport()
    eps = {k: net.endpoint(k) for k in (1, 5, 3)}
    m5a, m5b = Broadcast(5, (True,)), Broadcast(5, (False,))
    m3 = Broadcast(3, ())
    eps[5].send(m5a, 0.1)
    eps[3].send(m3, 0.1)
    eps[5].send(m5b, 0.1)
    early = Broadcast(5, (Chan(5, 1),))
    assert list(eps[1].poll(0.2)) == [m3, m5a, m5b]
    eps[5].send(early, 0.2)
    eps[3].send(m3, 0.3)
    assert list(eps[1].poll(0.4)) == [early, m3]      # earlier periods first

"""A controller on its own vehicle bus: targets, commands and a service round
trip with the low-level layer, over the simulated bus."""

from __future__ import annotations

import can
import pytest
from can_harness import platoon

from picc.can.codegen import load_interface
from picc.can.simbus import SimBus
from picc.can.vehicle import ControllerPort, PlantPort
from picc.runtime import MemoryTransport, StaticObservations, Vehicle, Vid

CODEC = load_interface(platoon(), "platoon")


def test_controller_and_plant_exchange_frames() -> None:
    bus = SimBus(500_000, name="veh3")
    ctrl, plant = ControllerPort(bus.channel(0x80), CODEC), PlantPort(bus.channel(0), CODEC)
    net = MemoryTransport()
    joiner = Vehicle(platoon(), 3, "Joiner", net.endpoint(3))
    follower = Vehicle(platoon(), 2, "Follower", net.endpoint(2), leader=Vid(1))
    obs = StaticObservations({"dist_x": 30.0, "dist_y": 3.5})
    requests = []
    commands = []
    for k in range(1, 30):
        now = 0.05 * k
        follower.step(now, obs)
        out = joiner.step(now, obs)
        ctrl.send(out, accel_mps2=0.75, lateral_m=-0.25)
        plant.send_sensors(now, 25.0, 0.5, 0.01, -0.02, 31.5, -0.3, 0.1, 1)
        bus.advance(now + 0.01)
        got = plant.poll()
        assert got.target is not None
        assert got.target[:2] == pytest.approx((0.75, -0.25))
        assert CODEC.MODES[int(got.target[2])] == f"{out.automaton}.{out.mode}"
        assert CODEC.ROLES[int(got.target[3])] == "Joiner"
        commands += got.commands
        for name, token, args in got.requests:
            requests.append((name, token, args))
            plant.answer(now, token, (args[0] == Vid(2),))
        bus.advance(now + 0.02)
        sensors = ctrl.poll()
        assert sensors.motion == pytest.approx((25.0, 0.5, 0.01, -0.02))
        assert sensors.range == pytest.approx((31.5, -0.3, 0.1, 1, 1))
        for token, values in sensors.answers:
            joiner.answer(token, values)
        sensors.answers.clear()
    assert requests and requests[0][0] == "join_ok" and requests[0][2] == (Vid(2),)
    # the answer reached the behavior: it went on to set its leader and align
    assert ("set_ldr", (Vid(1),)) in commands
    assert joiner.mode == "InitiateJoin"
    assert not ctrl.stats and not plant.stats
    # a frame from the wrong source, and garbage, are counted, not fatal
    bus.channel(0x33).send(can.Message(arbitration_id=CODEC.VEH_MOTION_ID | 0x33,
                                       data=bytes(8)))
    bus.channel(0x34).send(can.Message(arbitration_id=0x123, is_extended_id=False, data=b"x"))
    bus.advance(bus.now + 0.1)
    ctrl.poll()
    assert ctrl.stats == {"wrong_source": 1, "unknown_id": 1}
    bus.close()

"""A generated controller as a node on its vehicle's own bus, and the other
side (the vehicle's low-level layer), over any python-can bus.

:class:`ControllerPort` (source address ``CONTROLLER_SA``) sends, each control
period, ``CTRL_TARGET`` (the longitudinal/lateral targets the laws computed,
the automaton mode and the role), one ``CTRL_COMMAND`` per interface command
of the period's :class:`~picc.runtime.io.StepOutput` and one
``CTRL_SERVICE_REQ`` per service request; it takes in ``VEH_MOTION``,
``VEH_RANGE`` and ``VEH_SERVICE_ANS``.  :class:`PlantPort` (``PLANT_SA``) is
the mirror image, for a simulated car or a test bench.  Service tokens travel
mod 256; the controller port maps an answer back to the request's token.

Bad frames are counted in ``stats`` by reason and dropped, as on the V2V medium.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from types import ModuleType

import can

from picc.can.ids import CONTROLLER_SA, PLANT_SA
from picc.runtime.io import StepOutput
from picc.runtime.values import Value


@dataclass
class Sensors:
    """The latest sensor frames (physical values) and the answers received."""

    motion: tuple[float, ...] | None = None      # speed, acceleration, yaw rate, steering
    range: tuple[float, ...] | None = None       # gap, range rate, lateral offset, lane, valid
    answers: list[tuple[int, tuple[Value, ...]]] = field(default_factory=list)


@dataclass
class Commands:
    """What the plant received since its last poll."""

    target: tuple[float, ...] | None = None      # accel, lateral, mode index, role index
    commands: list[tuple[str, tuple[Value, ...]]] = field(default_factory=list)
    requests: list[tuple[str, int, tuple[Value, ...]]] = field(default_factory=list)


def _send(bus: can.BusABC, frame: tuple[int, bytes], now: float) -> bool:
    can_id, data = frame
    try:
        bus.send(can.Message(timestamp=now, arbitration_id=can_id, is_extended_id=True,
                             data=data, is_fd=len(data) > 8, bitrate_switch=len(data) > 8))
    except (can.CanError, OSError, ValueError):
        return False
    return True


def _frames(bus: can.BusABC, codec: ModuleType, stats: Counter[str], expect_sa: int):
    while True:
        try:
            msg = bus.recv(0.0)
        except (can.CanError, OSError, ValueError):
            stats["bus_error"] += 1
            return
        if msg is None:
            return
        if not msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame:
            stats["unknown_id"] += 1
            continue
        try:
            kind, sa, _, _, payload = codec.decode_frame(msg.arbitration_id, bytes(msg.data))
        except codec.DecodeError as e:
            stats[e.reason] += 1
            continue
        if sa != expect_sa:
            stats["wrong_source"] += 1
            continue
        yield kind, payload


class ControllerPort:
    """The controller's node on its vehicle bus."""

    def __init__(self, bus: can.BusABC, codec: ModuleType) -> None:
        self.bus = bus
        self.codec = codec
        self.stats: Counter[str] = Counter()
        self._tokens: dict[int, int] = {}
        self.sensors = Sensors()

    def send(self, out: StepOutput, accel_mps2: float, lateral_m: float) -> None:
        """The period's frames: targets, mode and role, commands, service requests."""
        c = self.codec
        now = out.time
        mode = f"{out.automaton}.{out.mode}"
        mode_i = c.MODES.index(mode) if mode in c.MODES else 255
        role_i = c.ROLES.index(out.role) if out.role in c.ROLES else c.ROLE_NONE
        _send(self.bus, (c.CTRL_TARGET_ID | CONTROLLER_SA,
                         c.encode_ctrl_target(accel_mps2, lateral_m, mode_i, role_i)), now)
        for name, values in out.commands:
            if name in c.COMMANDS:
                _send(self.bus, c.encode_ctrl_command(CONTROLLER_SA, name, values), now)
        for r in out.requests:
            self._tokens[r.token & 0xFF] = r.token
            _send(self.bus, c.encode_ctrl_service_req(CONTROLLER_SA, r.name, r.token, r.args),
                  now)

    def poll(self) -> Sensors:
        """Take in the sensor frames; answers are drained into ``sensors.answers``
        with the full request token."""
        for kind, payload in _frames(self.bus, self.codec, self.stats, PLANT_SA):
            if kind == "veh_motion":
                self.sensors.motion = payload
            elif kind == "veh_range":
                self.sensors.range = payload
            elif kind == "veh_service_ans":
                low, values = payload
                token = self._tokens.pop(low, None)
                if token is None:
                    self.stats["stale_answer"] += 1
                else:
                    self.sensors.answers.append((token, values))
            else:
                self.stats["not_for_controller"] += 1
        return self.sensors


class PlantPort:
    """The vehicle's low-level layer on its own bus."""

    def __init__(self, bus: can.BusABC, codec: ModuleType) -> None:
        self.bus = bus
        self.codec = codec
        self.stats: Counter[str] = Counter()

    def send_sensors(self, now: float, speed_mps: float, accel_mps2: float,
                     yaw_rate_radps: float, steering_rad: float, gap_m: float | None,
                     range_rate_mps: float, lateral_offset_m: float, lane: int) -> None:
        c = self.codec
        _send(self.bus, (c.VEH_MOTION_ID | PLANT_SA, c.encode_veh_motion(
            speed_mps, accel_mps2, yaw_rate_radps, steering_rad)), now)
        _send(self.bus, (c.VEH_RANGE_ID | PLANT_SA, c.encode_veh_range(
            gap_m or 0.0, range_rate_mps, lateral_offset_m, lane, 0 if gap_m is None else 1)),
            now)

    def answer(self, now: float, token: int, values: tuple[Value, ...]) -> None:
        _send(self.bus, self.codec.encode_veh_service_ans(PLANT_SA, token, values), now)

    def poll(self) -> Commands:
        got = Commands()
        for kind, payload in _frames(self.bus, self.codec, self.stats, CONTROLLER_SA):
            if kind == "ctrl_target":
                got.target = payload
            elif kind == "ctrl_command":
                got.commands.append(payload)
            elif kind == "ctrl_service_req":
                got.requests.append(payload)
            else:
                self.stats["not_for_plant"] += 1
        return got

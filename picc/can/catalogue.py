"""The message catalogue of a compiled spec: every frame a generated
controller sends or receives, with its identifier rule and bit layout.

Three families (docs/can.md):

* **π protocol** (V2V medium, addressed): ``PI_ACK`` (link acknowledgement),
  ``PI_TAKEN``, ``PI_WITHDRAW``, ``PI_OFFER_<n>`` for each arity ``n`` the spec's outputs and
  inputs use, ``PI_BCAST_<n>`` for each broadcast arity;
* **beacons** (V2V medium, broadcast, 10 Hz): ``PI_BEACON_KIN`` and
  ``PI_BEACON_POSE``, scaled integer fields after ETSI CAM / SAE J2735 BSM /
  Plexe's ``PlatooningBeacon`` (``docs/sources.md``, "Vehicle-to-vehicle message sets");
* **in-vehicle** (the vehicle's own bus): sensor frames from the car
  (``VEH_MOTION``, ``VEH_RANGE``, ``VEH_SERVICE_ANS``) and command frames from
  the controller (``CTRL_TARGET``, ``CTRL_COMMAND``, ``CTRL_SERVICE_REQ``).

Every layout is little-endian (Intel) from bit 0.  A π value takes a fixed
26-bit slot: a 2-bit type tag (0 bool, 1 vehicle id, 2 channel), an 8-bit
address (the bool's 0/1, the vehicle's address, the channel owner's address)
and a 16-bit serial (the channel's serial, else 0).  Protocol frames start
with an 8-bit CRC (SAE J1850 CRC-8 over the identifier and the rest of the
frame, as AUTOSAR E2E profile 1 does) and a 4-bit link counter.  A frame over
8 bytes is sent as CAN FD (12..64 bytes); one over 64 bytes is a compile-time
error (E0501).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import PurePath

from picc.can import ids
from picc.can.frames import fd_length
from picc.diagnostics import Diagnostics, Span
from picc.runtime import ir

CRC_BITS, SEQ_BITS = 8, 4
TAG_BITS, ADDR_BITS, SERIAL_BITS = 2, 8, 16
SLOT_BITS = TAG_BITS + ADDR_BITS + SERIAL_BITS           # 26
TAG_BOOL, TAG_VID, TAG_CHAN = 0, 1, 2
TAG_CHOICES = ((TAG_BOOL, "BOOL"), (TAG_VID, "VID"), (TAG_CHAN, "CHAN"))
MAX_FRAME_BYTES = 64

NODE_CONTROLLER = "PICC_CONTROLLER"
NODE_VEHICLE = "VEHICLE_PLATFORM"
BUS_V2V, BUS_VEHICLE = "v2v", "vehicle"


@dataclass(frozen=True, slots=True)
class Field:
    """One signal: bits ``start .. start+length-1`` (little-endian), raw integer
    scaled by ``scale`` and ``offset`` to the physical value."""

    name: str
    start: int
    length: int
    signed: bool = False
    scale: float = 1.0
    offset: float = 0.0
    unit: str = ""
    choices: tuple[tuple[int, str], ...] = ()
    comment: str = ""

    @property
    def raw_min(self) -> int:
        return -(1 << (self.length - 1)) if self.signed else 0

    @property
    def raw_max(self) -> int:
        return (1 << (self.length - 1)) - 1 if self.signed else (1 << self.length) - 1

    @property
    def minimum(self) -> float:
        return self.raw_min * self.scale + self.offset

    @property
    def maximum(self) -> float:
        return self.raw_max * self.scale + self.offset


@dataclass(frozen=True, slots=True)
class MessageType:
    """One frame type: its identifier rule, layout and timing."""

    name: str
    kind: str                   # ack taken offer bcast beacon_kin beacon_pose veh_motion ...
    arity: int                  # π values carried (offers, broadcasts, commands...)
    priority: int
    pf: int
    bus: str                    # v2v | vehicle
    length: int                 # payload bytes (a valid CAN / CAN FD length)
    fields: tuple[Field, ...]
    senders: tuple[str, ...]
    receivers: tuple[str, ...]
    cycle_time_ms: int | None = None
    comment: str = ""
    source: str = ""            # where the spec first needs it (path:line), for comments

    @property
    def fd(self) -> bool:
        return self.length > 8

    @property
    def base_id(self) -> int:
        """The identifier with PS and SA zero (the DBC adds the source address)."""
        return ids.pack(self.priority, self.pf, 0, 0)

    @property
    def addressed(self) -> bool:
        return self.pf < 240

    def frame_id(self, sa: int, da: int = ids.GLOBAL_ADDRESS) -> int:
        """The identifier a sender with address ``sa`` uses (to ``da`` if addressed)."""
        return ids.pack(self.priority, self.pf, da if self.addressed else 0, sa)

    @property
    def bits_used(self) -> int:
        return max((f.start + f.length for f in self.fields), default=0)


@dataclass(frozen=True, slots=True)
class Catalogue:
    """All message types of a spec, sorted by base identifier."""

    messages: tuple[MessageType, ...]
    spec_hash: str
    modes: tuple[str, ...]          # value table of CTRL_TARGET.Mode ("Automaton.Mode")
    roles: tuple[str, ...]          # value table of roles (behavior names)
    commands: tuple[str, ...]
    services: tuple[str, ...]
    notes: tuple[str, ...] = field(default=())

    def by_name(self, name: str) -> MessageType:
        for m in self.messages:
            if m.name == name:
                return m
        raise KeyError(name)

    def by_pf(self) -> dict[int, MessageType]:
        return {m.pf: m for m in self.messages}


# ---------------------------------------------------------------- layouts

def _slots(prefix: str, start: int, n: int) -> list[Field]:
    out: list[Field] = []
    for i in range(1, n + 1):
        base = start + (i - 1) * SLOT_BITS
        out += [
            Field(f"{prefix}{i}_TAG", base, TAG_BITS, choices=TAG_CHOICES,
                  comment=f"type of value {i}: 0 bool, 1 vehicle id, 2 channel"),
            Field(f"{prefix}{i}_ADDR", base + TAG_BITS, ADDR_BITS,
                  comment=f"value {i}: the bool (0/1), the vehicle address, or the channel owner"),
            Field(f"{prefix}{i}_SERIAL", base + TAG_BITS + ADDR_BITS, SERIAL_BITS,
                  comment=f"value {i}: the channel's serial (0 otherwise)"),
        ]
    return out


def _head() -> list[Field]:
    return [Field("CRC", 0, CRC_BITS, comment="CRC-8 SAE J1850 over the 29-bit ID (4 bytes, "
                  "big-endian) and payload bytes 1..; E2E protection"),
            Field("SEQ", CRC_BITS, SEQ_BITS, comment="link counter (mod 16) of the sender's "
                  "stream to the destination; for broadcasts, unused (0)")]


def _length(bits: int) -> int:
    n = (bits + 7) // 8
    return n if n <= 8 else fd_length(n)


def _msg(name: str, kind: str, arity: int, prio: int, pf: int, bus: str,
         fields: list[Field], senders: tuple[str, ...], receivers: tuple[str, ...],
         cycle: int | None, comment: str) -> MessageType:
    bits = max((f.start + f.length for f in fields), default=0)
    return MessageType(name, kind, arity, prio, pf, bus, _length(bits), tuple(fields),
                       senders, receivers, cycle, comment)


def fits(bits: int) -> bool:
    """Whether a layout of ``bits`` fits one (FD) frame."""
    return (bits + 7) // 8 <= MAX_FRAME_BYTES


def offer_bits(n: int) -> int:
    return CRC_BITS + SEQ_BITS + ADDR_BITS + SERIAL_BITS + n * SLOT_BITS


def bcast_bits(n: int) -> int:
    return CRC_BITS + SEQ_BITS + n * SLOT_BITS


def offer_type(n: int) -> MessageType:
    """``PI_OFFER_<n>``: an offer of ``n`` values on a channel."""
    head = _head()
    fields = head + [
        Field("CHAN_OWNER", 12, ADDR_BITS, comment="the channel: owner's address"),
        Field("CHAN_SERIAL", 20, SERIAL_BITS, comment="the channel: serial"),
    ] + _slots("V", 36, n)
    return _msg(f"PI_OFFER_{n}", "offer", n, ids.PRIO_PROTOCOL, ids.PF_OFFER + n, BUS_V2V,
                fields, (NODE_CONTROLLER,), (NODE_CONTROLLER,), None,
                f"π output of {n} value(s) on a channel, to the vehicle in PS; "
                "acknowledged by PI_ACK, answered by PI_TAKEN when a thread inputs")


def bcast_type(n: int) -> MessageType:
    """``PI_BCAST_<n>``: a broadcast of ``n`` values."""
    fields = _head() + _slots("V", 12, n)
    fields[1] = Field("SEQ", CRC_BITS, SEQ_BITS, comment="broadcast counter (mod 16) "
                      "of the sender, for duplicate detection")
    return _msg(f"PI_BCAST_{n}", "bcast", n, ids.PRIO_BCAST, ids.PF_BCAST + n, BUS_V2V,
                fields, (NODE_CONTROLLER,), (NODE_CONTROLLER,), None,
                f"π broadcast of {n} value(s); PS = 0xFF (global); not acknowledged")


def ack_type() -> MessageType:
    return _msg("PI_ACK", "ack", 0, ids.PRIO_ACK, ids.PF_ACK, BUS_V2V, _head(),
                (NODE_CONTROLLER,), (NODE_CONTROLLER,), None,
                "link acknowledgement of the frame with counter SEQ from the vehicle in PS")


def taken_type() -> MessageType:
    fields = _head() + [Field("OFFER_SEQ", 12, 16, comment="the offer taken: its number "
                              "in the offerer's stream to this vehicle (mod 65536)")]
    return _msg("PI_TAKEN", "taken", 0, ids.PRIO_PROTOCOL, ids.PF_TAKEN, BUS_V2V, fields,
                (NODE_CONTROLLER,), (NODE_CONTROLLER,), None,
                "π Taken: the receiver took the offer; the offering thread continues")


def withdraw_type() -> MessageType:
    fields = _head() + [Field("OFFER_SEQ", 12, 16, comment="the offer given up: its number "
                              "in the offerer's stream to this vehicle (mod 65536)")]
    return _msg("PI_WITHDRAW", "withdraw", 0, ids.PRIO_PROTOCOL, ids.PF_WITHDRAW, BUS_V2V,
                fields, (NODE_CONTROLLER,), (NODE_CONTROLLER,), None,
                "π Withdraw: the offerer took another branch (a timeout) and gives up "
                "the offer; the receiver drops it unless a thread took it already")


def beacon_types(roles: tuple[str, ...]) -> list[MessageType]:
    role_choices = tuple(enumerate(roles)) + ((15, "NONE"),)
    kin = [
        Field("GenDeltaTime_ms", 0, 16, unit="ms",
              comment="generation time mod 65536 ms (ETSI CAM generationDeltaTime)"),
        Field("PositionX_m", 16, 24, scale=0.01, unit="m", comment="longitudinal road position"),
        Field("Speed_mps", 40, 16, scale=0.01, unit="m/s"),
        Field("Acceleration_mps2", 56, 8, signed=True, scale=0.1, unit="m/s^2"),
    ]
    pose = [
        Field("GenDeltaTime_ms", 0, 16, unit="ms", comment="pairs with PI_BEACON_KIN"),
        Field("PositionY_m", 16, 16, signed=True, scale=0.01, unit="m",
              comment="lateral road position"),
        Field("Heading_deg", 32, 16, scale=0.01, unit="deg", comment="0..360, road frame"),
        Field("VehicleLength_m", 48, 8, scale=0.1, unit="m"),
        Field("Lane", 56, 4, comment="lane index, 15 = unknown"),
        Field("Role", 60, 4, choices=role_choices, comment="the vehicle's current role"),
    ]
    return [
        _msg("PI_BEACON_KIN", "beacon_kin", 0, ids.PRIO_BEACON, ids.PF_BEACON_KIN, BUS_V2V,
             kin, (NODE_CONTROLLER,), (NODE_CONTROLLER,), 100,
             "position/state beacon, part 1 (kinematics); vehicle id = source address"),
        _msg("PI_BEACON_POSE", "beacon_pose", 0, ids.PRIO_BEACON, ids.PF_BEACON_POSE, BUS_V2V,
             pose, (NODE_CONTROLLER,), (NODE_CONTROLLER,), 100,
             "position/state beacon, part 2 (pose, size, lane, role)"),
    ]


def vehicle_types(cat_modes: tuple[str, ...], roles: tuple[str, ...],
                  commands: tuple[str, ...], command_arity: int,
                  services: tuple[str, ...], service_arity: int,
                  answer_arity: int) -> list[MessageType]:
    role_choices = tuple(enumerate(roles)) + ((15, "NONE"),)
    out = [
        _msg("VEH_MOTION", "veh_motion", 0, ids.PRIO_SENSOR, ids.PF_VEH_MOTION, BUS_VEHICLE, [
            Field("Speed_mps", 0, 16, scale=0.01, unit="m/s"),
            Field("Acceleration_mps2", 16, 16, signed=True, scale=0.001, unit="m/s^2"),
            Field("YawRate_radps", 32, 16, signed=True, scale=0.0001, unit="rad/s"),
            Field("SteeringAngle_rad", 48, 16, signed=True, scale=0.0001, unit="rad"),
        ], (NODE_VEHICLE,), (NODE_CONTROLLER,), 10, "sensor readings: motion"),
        _msg("VEH_RANGE", "veh_range", 0, ids.PRIO_SENSOR, ids.PF_VEH_RANGE, BUS_VEHICLE, [
            Field("Gap_m", 0, 16, scale=0.01, unit="m", comment="range to the vehicle ahead"),
            Field("RangeRate_mps", 16, 16, signed=True, scale=0.01, unit="m/s"),
            Field("LateralOffset_m", 32, 16, signed=True, scale=0.001, unit="m",
                  comment="offset from the lane centre"),
            Field("Lane", 48, 4, comment="lane index, 15 = unknown"),
            Field("TargetValid", 52, 1, choices=((0, "NO_TARGET"), (1, "VALID"))),
        ], (NODE_VEHICLE,), (NODE_CONTROLLER,), 10, "sensor readings: range and lane"),
        _msg("CTRL_TARGET", "ctrl_target", 0, ids.PRIO_COMMAND, ids.PF_CTRL_TARGET, BUS_VEHICLE, [
            Field("LongitudinalAccelerationTarget_mps2", 0, 16, signed=True, scale=0.001,
                  unit="m/s^2", comment="longitudinal command"),
            Field("LateralOffsetTarget_m", 16, 16, signed=True, scale=0.001, unit="m",
                  comment="lateral command: target offset from the current lane centre"),
            Field("Mode", 32, 8, choices=tuple(enumerate(cat_modes)),
                  comment="the automaton mode, Automaton.Mode"),
            Field("Role", 40, 4, choices=role_choices),
        ], (NODE_CONTROLLER,), (NODE_VEHICLE,), 10, "commands out: targets, mode, role"),
    ]
    if commands:
        out.append(_msg("CTRL_COMMAND", "ctrl_command", command_arity, ids.PRIO_COMMAND,
                        ids.PF_CTRL_COMMAND, BUS_VEHICLE,
                        [Field("Command", 0, 8, choices=tuple(enumerate(commands)))]
                        + _slots("V", 8, command_arity),
                        (NODE_CONTROLLER,), (NODE_VEHICLE,), None,
                        "an interface command of the behavior ('drive, 'set_ldr<v>)"))
    if services:
        out.append(_msg("CTRL_SERVICE_REQ", "ctrl_service_req", service_arity,
                        ids.PRIO_SERVICE, ids.PF_CTRL_SERVICE_REQ, BUS_VEHICLE,
                        [Field("Service", 0, 8, choices=tuple(enumerate(services))),
                         Field("Token", 8, 8, comment="names the request in the answer")]
                        + _slots("V", 16, service_arity),
                        (NODE_CONTROLLER,), (NODE_VEHICLE,), None,
                        "a service request ('join_ok<z, id>); the reply channel stays inside"))
        out.append(_msg("VEH_SERVICE_ANS", "veh_service_ans", answer_arity, ids.PRIO_SERVICE,
                        ids.PF_VEH_SERVICE_ANS, BUS_VEHICLE,
                        [Field("Token", 0, 8, comment="the request answered")]
                        + _slots("V", 8, answer_arity),
                        (NODE_VEHICLE,), (NODE_CONTROLLER,), None,
                        "a service's answer, delivered on the request's reply channel"))
    return out


# ------------------------------------------------------------ derivation

def _span(program: ir.ProgramTable, beh: ir.BehaviorTable, line: int) -> Span:
    path = beh.path or program.spec_path
    return Span(path, max(line, 1), 1, max(line, 1), 2)


def build_catalogue(program: ir.ProgramTable, diags: Diagnostics) -> Catalogue | None:
    """The catalogue of ``program``; None (with E05xx diagnostics) if its
    messages cannot be given identifiers or do not fit a frame."""
    offers: dict[int, tuple[ir.BehaviorTable, int]] = {}
    bcasts: dict[int, tuple[ir.BehaviorTable, int]] = {}
    cmd_arity = svc_arity = 0
    ans_arity = 1
    commands: set[str] = set()
    services: set[str] = set()
    for bname in sorted(program.behaviors):
        beh = program.behaviors[bname]
        for st in beh.states:
            op = st.op
            if isinstance(op, ir.Send):
                offers.setdefault(len(op.args), (beh, st.line))
            elif isinstance(op, ir.Recv):
                offers.setdefault(len(op.binds), (beh, st.line))
            elif isinstance(op, ir.Bcast):
                bcasts.setdefault(len(op.args), (beh, st.line))
            elif isinstance(op, ir.BRecv):
                bcasts.setdefault(len(op.binds), (beh, st.line))
            elif isinstance(op, ir.Command):
                commands.add(op.name)
                cmd_arity = max(cmd_arity, len(op.args))
            elif isinstance(op, ir.Service):
                services.add(op.name)
                svc_arity = max(svc_arity, len(op.args))
                nxt = beh.states[op.next].op if 0 <= op.next < len(beh.states) else None
                if isinstance(nxt, ir.Recv) and nxt.chan == op.reply:
                    ans_arity = max(ans_arity, len(nxt.binds))
    for name, kind in program.interface.items():
        if kind == "command":
            commands.add(name)
        elif kind == "service":
            services.add(name)
    ok = True
    for table, what, bits_of in ((offers, "an output or input", offer_bits),
                                 (bcasts, "a broadcast", bcast_bits)):
        for n, (beh, line) in sorted(table.items()):
            if n > ids.MAX_ARITY_PF:
                diags.error("E0502", f"{what} of {n} values needs a message type beyond the "
                            f"PDU-format block picc reserves for it (arities 0..{ids.MAX_ARITY_PF})",
                            _span(program, beh, line))
                ok = False
            elif not fits(bits_of(n)):
                most = max(k for k in range(64) if fits(bits_of(k)))
                diags.error("E0501", f"{what} of {n} values needs {bits_of(n)} bits, more than "
                            f"one CAN FD frame of {MAX_FRAME_BYTES} bytes holds "
                            f"(at most {most} values)", _span(program, beh, line))
                ok = False
    modes = tuple(f"{a}.{m}" for a in sorted(program.automata)
                  for m in program.automata[a].modes)
    roles = tuple(sorted(program.behaviors))
    for what, names, limit in (("automaton modes", modes, 256), ("roles", roles, 15),
                               ("interface commands", tuple(commands), 256),
                               ("services", tuple(services), 256)):
        if len(names) > limit:
            diags.error("E0503", f"the spec has {len(names)} {what}; a CAN value table "
                        f"here holds at most {limit}", Span(program.spec_path, 1, 1, 1, 2))
            ok = False
    for what, n, bits in (("an interface command", cmd_arity, 8 + cmd_arity * SLOT_BITS),
                          ("a service request", svc_arity, 16 + svc_arity * SLOT_BITS)):
        if not fits(bits):
            diags.error("E0501", f"{what} of {n} values does not fit one CAN FD frame",
                        Span(program.spec_path, 1, 1, 1, 2))
            ok = False
    if not ok:
        return None
    messages = [ack_type(), taken_type(), withdraw_type()]

    def origin(beh: ir.BehaviorTable, line: int) -> str:
        # the file name only: generated output must not depend on where the spec is
        return f"{PurePath(beh.path or program.spec_path).name}:{line}"

    messages += [replace(offer_type(n), source=origin(*offers[n])) for n in sorted(offers)]
    messages += [replace(bcast_type(n), source=origin(*bcasts[n])) for n in sorted(bcasts)]
    messages += beacon_types(roles)
    messages += vehicle_types(modes, roles, tuple(sorted(commands)), cmd_arity,
                              tuple(sorted(services)), svc_arity, ans_arity)
    messages.sort(key=lambda m: m.base_id)
    return Catalogue(tuple(messages), program.spec_hash, modes, roles,
                     tuple(sorted(commands)), tuple(sorted(services)))


def check_addresses(addresses: list[int], diags: Diagnostics, span: Span | None = None) -> bool:
    """Whether a scenario's vehicle addresses can all be source addresses:
    at most 254 vehicles, each 0..253, no two equal (E0504, E0505)."""
    where = span or Span("<scenario>", 1, 1, 1, 2)
    ok = True
    if len(addresses) > ids.MAX_VEHICLES:
        diags.error("E0504", f"{len(addresses)} vehicles: a J1939-style source address "
                    f"names at most {ids.MAX_VEHICLES} (0..253)", where)
        ok = False
    bad = sorted({a for a in addresses if not ids.valid_vehicle_address(a)})
    if bad:
        diags.error("E0505", f"vehicle address(es) {bad} outside 0..253 (0xFE is null, "
                    "0xFF global)", where)
        ok = False
    dup = sorted({a for a in addresses if addresses.count(a) > 1})
    if dup:
        diags.error("E0505", f"vehicle address(es) {dup} used twice; two senders would "
                    "share identifiers", where)
        ok = False
    return ok


def describe(catalogue: Catalogue) -> str:
    """The catalogue as a plain-text table (golden files, ``docs/can.md``)."""
    lines = [f"# message catalogue, spec {catalogue.spec_hash[:16]}",
             "# name               base id     prio PF   bus      bytes cycle  fields"]
    for m in catalogue.messages:
        cycle = f"{m.cycle_time_ms}ms" if m.cycle_time_ms else "event"
        lines.append(f"{m.name:<20} {m.base_id:#010x}  {m.priority}   {m.pf:#04x} {m.bus:<8} "
                     f"{m.length:>3}{' FD' if m.fd else '   '} {cycle:<6} "
                     + " ".join(f"{f.name}@{f.start}:{f.length}{'s' if f.signed else ''}"
                                for f in m.fields))
    for title, names in (("modes", catalogue.modes), ("roles", catalogue.roles),
                         ("commands", catalogue.commands), ("services", catalogue.services)):
        lines.append(f"# {title}: {', '.join(names) if names else '-'}")
    return "\n".join(lines) + "\n"

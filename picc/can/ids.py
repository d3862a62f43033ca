"""J1939-style 29-bit identifiers, allocated by a fixed rule.

Layout (``docs/sources.md``, "J1939 identifiers")::

    bits 28-26  priority (0 = highest)
    bit  25     reserved (0)
    bit  24     data page (0)
    bits 23-16  PDU format PF
    bits 15-8   PDU specific PS: destination address if PF < 240, else group extension
    bits 7-0    source address SA = the sending vehicle's bus address

The rule picc follows (docs/can.md):

* π protocol frames are addressed (PDU1, PF < 240): ``PS`` is the destination
  vehicle, or 0xFF (global) for a π broadcast.  Their PF is a fixed function of
  the message kind and arity (``PF_OFFER + n`` for an offer of ``n`` values...),
  never of the order in which a spec happens to use them, so the allocation is
  stable across compiles and across specs.
* beacons and in-vehicle frames are PDU2 (PF >= 240, PS = 0): broadcast.
* priorities: link ACK 1, Taken 2, Offer 2, π broadcast 3, beacons 6,
  in-vehicle commands 3, sensor frames 4, service frames 5.  Because the
  priority bits are the most significant, every π protocol frame outranks
  (has a lower ID than) every beacon; and within a priority PF < 240 < PF(beacon).
* the source address is part of every ID, so no two vehicles ever send the
  same ID; within one vehicle each message type has its own PF.

Addresses 0-253 name vehicles; 0xFE is J1939's null address and 0xFF the
global one.
"""

from __future__ import annotations

from typing import NamedTuple

NULL_ADDRESS = 0xFE
GLOBAL_ADDRESS = 0xFF
MAX_VEHICLES = 254            # addresses 0..253

# PDU1 (addressed) PF blocks for the π protocol
PF_ACK = 0x10                 # link-level acknowledgement
PF_TAKEN = 0x11               # the π-level Taken
PF_WITHDRAW = 0x12            # the π-level Withdraw (an output branch gave up its offer)
PF_OFFER = 0x20               # PF_OFFER + n: an offer of n values   (0x20..0x3F)
PF_BCAST = 0x40               # PF_BCAST + n: a broadcast of n values (0x40..0x5F)
MAX_ARITY_PF = 0x1F           # arities 0..31 have a PF slot

# PDU2 (broadcast) PFs, PS = 0
PF_BEACON_KIN = 0xF0          # V2V beacon, kinematics
PF_BEACON_POSE = 0xF1         # V2V beacon, pose and static data
PF_VEH_MOTION = 0xF8          # in-vehicle: speed, acceleration, yaw rate (car -> controller)
PF_VEH_RANGE = 0xF9           # in-vehicle: gap, range rate, lateral offset, lane
PF_VEH_SERVICE_ANS = 0xFA     # in-vehicle: a service's answer
PF_CTRL_TARGET = 0xFC         # in-vehicle: acceleration / lateral targets, mode, role
PF_CTRL_COMMAND = 0xFD        # in-vehicle: an interface command ('drive, 'set_ldr<v>)
PF_CTRL_SERVICE_REQ = 0xFE    # in-vehicle: a service request ('join_ok<z, id>)

PRIO_ACK, PRIO_PROTOCOL, PRIO_BCAST, PRIO_BEACON = 1, 2, 3, 6
PRIO_COMMAND, PRIO_SENSOR, PRIO_SERVICE = 3, 4, 5

# Source addresses on a vehicle's own bus
PLANT_SA = 0x00               # the vehicle's low-level layer
CONTROLLER_SA = 0x80          # the generated controller

# cantools matches whole IDs: mask off PS (destination) and SA before matching.
FRAME_ID_MASK = 0x1FFF0000


class CanId(NamedTuple):
    """A 29-bit identifier taken apart."""

    priority: int
    pf: int
    ps: int
    sa: int

    @property
    def pgn(self) -> int:
        """The parameter group number (PS counts only for PDU2)."""
        return (self.pf << 8) | (self.ps if self.pf >= 240 else 0)

    @property
    def addressed(self) -> bool:
        return self.pf < 240


def pack(priority: int, pf: int, ps: int, sa: int) -> int:
    """The 29-bit identifier of the fields (each range-checked)."""
    if not (0 <= priority < 8 and 0 <= pf < 256 and 0 <= ps < 256 and 0 <= sa < 256):
        raise ValueError(f"identifier field out of range: {priority=} {pf=} {ps=} {sa=}")
    return (priority << 26) | (pf << 16) | (ps << 8) | sa


def unpack(can_id: int) -> CanId:
    """The fields of a 29-bit identifier."""
    return CanId((can_id >> 26) & 7, (can_id >> 16) & 0xFF, (can_id >> 8) & 0xFF, can_id & 0xFF)


def valid_vehicle_address(addr: int) -> bool:
    """Whether ``addr`` may be a vehicle's source address."""
    return 0 <= addr < MAX_VEHICLES

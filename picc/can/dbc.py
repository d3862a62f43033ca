"""The DBC of a message catalogue, built with cantools (``docs/sources.md``,
"cantools" and "J1939 identifiers").

Laid out as J1939 databases are: the database attributes ``ProtocolType =
"J1939"``, ``BusType`` (``"CAN"``, or ``"CAN FD"`` when a frame needs it, so
that ``is_fd`` survives the dump) and ``DBName``; every message has
``VFrameFormat = J1939PG`` (``ExtendedCAN_FD`` for a frame over 8 bytes,
since cantools knows no J1939 FD format) and a full 29-bit frame ID; a node's source
address is its ``NmStationAddress``.  Nodes are passed explicitly (else
``BU_`` stays empty), cycle times become ``GenMsgCycleTime``, choices value
tables; names over 32 characters are kept by cantools in long-name
attributes.

Two databases:

* :func:`build_database`, the spec's DBC (``picc compile``): one message per
  type.  In-vehicle frames carry their real source address (the car 0x00,
  the controller 0x80), so a vehicle bus log decodes as it is.  A V2V
  frame's sender is any vehicle: its ID has J1939's null address 0xFE as
  source and 0 as destination, as J1939 DBCs list a parameter group; tools
  that know J1939 match on the PGN, cantools with the mask
  ``picc.can.ids.FRAME_ID_MASK`` (``load_dbc`` sets it).
* :func:`build_run_database`, a run's DBC (``picc simulate --out`` writes
  it as ``can.dbc``): the V2V messages once for every sender and destination
  the run's vehicles can be, named after them (``PI_OFFER_1_J1_F1``), so that
  every frame of the run's log has its exact ID in the database and
  ``cantools decode can.dbc < can.log`` decodes them all without a mask.

With authenticated frames (``secured=(fv_bytes, mac_bytes)``, a scenario's
``[can] security``) every V2V message is listed as the CAN layer sends it
(:mod:`picc.can.secoc`): its own signals where they were, then
``SECOC_FV``, the low bytes of the freshness value, and ``SECOC_MAC``, the
truncated MAC (``SECOC_MAC_1``, ``SECOC_MAC_2`` ... of up to 8 bytes each
when it is longer), both little-endian unsigned, and the frame's length
grown to the CAN FD length that holds them (the zero padding after them is
no signal).  In-vehicle messages are not secured.
"""

from __future__ import annotations

import re
from collections import OrderedDict
from collections.abc import Sequence

import cantools
from cantools.database.can import Database, Message, Node, Signal
from cantools.database.can.formats.dbc import DbcSpecifics
from cantools.database.can.formats.dbc.dbc_attribute import DbcAttribute
from cantools.database.can.formats.dbc.dbc_attribute_definition import DbcAttributeDefinition
from cantools.database.conversion import BaseConversion

from picc.can import ids
from picc.can.catalogue import NODE_CONTROLLER, NODE_VEHICLE, Catalogue, Field, MessageType
from picc.can.frames import fd_length


def _signal(f: Field, receivers: tuple[str, ...]) -> Signal:
    choices: OrderedDict[int, object] | None = OrderedDict(f.choices) if f.choices else None
    return Signal(
        name=f.name, start=f.start, length=f.length, byte_order="little_endian",
        is_signed=f.signed,
        conversion=BaseConversion.factory(scale=f.scale, offset=f.offset,
                                          choices=choices),  # type: ignore[arg-type]
        minimum=f.minimum, maximum=f.maximum,
        unit=f.unit or None, comment=f.comment or None, receivers=list(receivers))


# Vector's VFrameFormat choices (J1939PG is index 3, the FD formats 14 and 15)
_VFRAME_FORMATS = ["StandardCAN", "ExtendedCAN", "reserved", "J1939PG", *["reserved"] * 10,
                   "StandardCAN_FD", "ExtendedCAN_FD"]


def secured_length(m: MessageType, secured: tuple[int, int] | None) -> int:
    """The length of ``m``'s frames on the bus: its own, or with the SecOC
    trailer (``secured = (fv_bytes, mac_bytes)``) padded to a CAN FD length."""
    if secured is None or m.bus != "v2v":
        return m.length
    end = m.length + secured[0] + secured[1]
    if end > 64:
        raise ValueError(f"{m.name} ({m.length} bytes) with {secured[0]} freshness and "
                         f"{secured[1]} MAC bytes needs {end}, more than a CAN FD frame's 64")
    return end if end <= 8 else fd_length(end)


def _secoc_signals(m: MessageType, fv_bytes: int, mac_bytes: int) -> list[Signal]:
    """The freshness value and the MAC after the PDU (:mod:`picc.can.secoc`)."""
    start = 8 * m.length
    out = [Signal(name="SECOC_FV", start=start, length=8 * fv_bytes,
                  byte_order="little_endian", is_signed=False, receivers=list(m.receivers),
                  comment=f"the low {fv_bytes} bytes of the sender's freshness value "
                          "(its clock in 1/16384 s)")]
    start += 8 * fv_bytes
    parts = [(i, min(8, mac_bytes - i)) for i in range(0, mac_bytes, 8)]
    for k, (at, n) in enumerate(parts, 1):
        name = "SECOC_MAC" if len(parts) == 1 else f"SECOC_MAC_{k}"
        what = "" if len(parts) == 1 else f", bytes {at + 1}..{at + n}"
        out.append(Signal(name=name, start=start + 8 * at, length=8 * n,
                          byte_order="little_endian", is_signed=False,
                          receivers=list(m.receivers),
                          comment=f"the first {mac_bytes} bytes of HMAC-SHA256 over ID, "
                                  f"PDU and freshness{what}"))
    return out


def _message(m: MessageType, frame_id: int | None = None, name: str | None = None,
             senders: Sequence[str] | None = None, comment: str = "",
             secured: tuple[int, int] | None = None) -> Message:
    signals = [_signal(f, m.receivers) for f in m.fields]
    length = secured_length(m, secured)
    if secured is not None and m.bus == "v2v":
        signals += _secoc_signals(m, *secured)
        comment += f" Secured: {m.length} bytes of PDU, then freshness and MAC."
    fd = length > 8
    return Message(
        frame_id=frame_id if frame_id is not None else _listed_id(m), name=name or m.name,
        length=length, signals=signals,
        comment=f"[{m.bus}] {m.comment}{comment}",
        senders=list(senders if senders is not None else m.senders),
        send_type="Cyclic" if m.cycle_time_ms else "Event",
        cycle_time=m.cycle_time_ms, is_extended_frame=True, is_fd=fd,
        # a frame over 8 bytes is ExtendedCAN_FD: cantools has no J1939 FD format
        protocol=None if fd else "j1939",
        strict=True)


def _listed_id(m: MessageType) -> int:
    """The ID the spec's DBC lists: the real source address on the vehicle bus,
    the null address for a V2V frame (any vehicle sends it)."""
    if m.bus == "v2v":
        return m.base_id | ids.NULL_ADDRESS
    sa = ids.PLANT_SA if NODE_VEHICLE in m.senders else ids.CONTROLLER_SA
    return m.base_id | sa


def _attr(name: str, kind: str | None, type_name: str, default: object,
          **kw: object) -> DbcAttributeDefinition:
    return DbcAttributeDefinition(name, default_value=default, kind=kind,
                                  type_name=type_name, **kw)  # type: ignore[arg-type]


_STATION = _attr("NmStationAddress", "BU_", "INT", 254, minimum=0, maximum=255)


def _specifics(catalogue: Catalogue, db_name: str,
               secured: tuple[int, int] | None = None) -> DbcSpecifics:
    defs = OrderedDict(
        ProtocolType=_attr("ProtocolType", None, "STRING", ""),
        BusType=_attr("BusType", None, "STRING", "CAN"),
        DBName=_attr("DBName", None, "STRING", ""),
        VFrameFormat=_attr("VFrameFormat", "BO_", "ENUM", "ExtendedCAN",
                           choices=_VFRAME_FORMATS),
        NmStationAddress=_STATION)
    fd = any(secured_length(m, secured) > 8 for m in catalogue.messages)
    attrs = OrderedDict(
        ProtocolType=DbcAttribute("J1939", defs["ProtocolType"]),
        BusType=DbcAttribute("CAN FD" if fd else "CAN", defs["BusType"]),
        DBName=DbcAttribute(_identifier(db_name)[:32], defs["DBName"]))
    return DbcSpecifics(attributes=attrs, attribute_definitions=defs)  # type: ignore[arg-type]


def _node(name: str, comment: str, address: int | None = None) -> Node:
    specifics = None
    if address is not None:
        specifics = DbcSpecifics(attributes=OrderedDict(  # type: ignore[arg-type]
            NmStationAddress=DbcAttribute(address, _STATION)))
    return Node(name, comment=comment, dbc_specifics=specifics)


def _platform_nodes() -> list[Node]:
    return [_node(NODE_CONTROLLER, "a picc-generated controller (one per vehicle; source "
                  f"address = the vehicle's address, {ids.CONTROLLER_SA:#04x} on its own bus)"),
            _node(NODE_VEHICLE, "a vehicle's low-level layer (source address "
                  f"{ids.PLANT_SA:#04x} on its own bus)", ids.PLANT_SA)]


def build_database(catalogue: Catalogue, db_name: str = "picc",
                   secured: tuple[int, int] | None = None) -> Database:
    """The spec's cantools database: one message per type of the catalogue
    (with ``secured = (fv_bytes, mac_bytes)``, the V2V ones as authenticated
    frames: for a deployment whose endpoints have ``security``)."""
    return Database(messages=[_message(m, secured=secured) for m in catalogue.messages],
                    nodes=_platform_nodes(), version=f"picc {catalogue.spec_hash[:16]}",
                    dbc_specifics=_specifics(catalogue, db_name, secured),
                    frame_id_mask=ids.FRAME_ID_MASK, strict=True)


def _identifier(text: str) -> str:
    name = re.sub(r"[^A-Za-z0-9_]", "_", text)
    return name if name and not name[0].isdigit() else "_" + name


def vehicle_node_names(vehicles: Sequence[tuple[str, int]]) -> dict[int, str]:
    """A DBC node name for each address: the vehicle's name made an identifier,
    or ``V<address>`` where two vehicles (of different groups) share it or
    names would clash."""
    by_addr: dict[int, list[str]] = {}
    for name, addr in vehicles:
        by_addr.setdefault(addr, []).append(name)
    names = {a: (_identifier(n[0]) if len(n) == 1 else f"V{a}") for a, n in by_addr.items()}
    taken = list(names.values())
    reserved = {NODE_CONTROLLER, NODE_VEHICLE}
    for a, n in names.items():
        if taken.count(n) > 1 or n in reserved:
            names[a] = f"V{a}"
    return names


def build_run_database(catalogue: Catalogue, vehicles: Sequence[tuple[str, int]],
                       db_name: str = "picc_run",
                       secured: tuple[int, int] | None = None) -> Database:
    """A run's database: every V2V message once for each sender among ``vehicles``
    (name, address) and, for an addressed one, each other vehicle as destination;
    with ``secured = (fv_bytes, mac_bytes)``, laid out as authenticated frames."""
    node_of = vehicle_node_names(vehicles)
    addrs = sorted(node_of)
    messages: list[Message] = []
    for m in catalogue.messages:
        if m.bus != "v2v":
            messages.append(_message(m))
            continue
        for sa in addrs:
            if m.pf >= 240:                                  # PDU2: broadcast, PS = 0
                dests: list[int | None] = [None]
            elif m.kind == "bcast":                         # π broadcast: global address
                dests = [ids.GLOBAL_ADDRESS]
            else:
                dests = [d for d in addrs if d != sa]
            for da in dests:
                dest = node_of.get(da) if da is not None else None   # None: to every vehicle
                to = f"_{dest}" if dest else ""
                where = f" From {node_of[sa]}" + (f" to {dest}." if dest else ".")
                messages.append(_message(
                    m, frame_id=m.base_id | ((da or 0) << 8) | sa,
                    name=f"{m.name}_{node_of[sa]}{to}", senders=[node_of[sa]], comment=where,
                    secured=secured))
    nodes = _platform_nodes() + [_node(node_of[a], f"vehicle at address {a}", a)
                                 for a in addrs]
    return Database(messages=messages, nodes=nodes, version=f"picc {catalogue.spec_hash[:16]}",
                    dbc_specifics=_specifics(catalogue, db_name, secured), strict=True)


def render_dbc(catalogue: Catalogue, spec_stem: str,
               secured: tuple[int, int] | None = None) -> str:
    """The spec's DBC text (deterministic: catalogue order, no timestamps)."""
    return dbc_text(build_database(catalogue, spec_stem, secured))


def dbc_text(db: Database) -> str:
    text = db.as_dbc_string().replace("\r\n", "\n")
    return text if text.endswith("\n") else text + "\n"


def load_dbc(path: str) -> Database:
    """A DBC picc wrote: a spec's (:func:`render_dbc`), with the frame-ID mask
    set so that one message matches every sender and destination; or a run's
    (:func:`build_run_database`), whose messages differ only in the bits the
    mask leaves out, read with exact IDs (masked, each sender's message would
    overwrite the others', and be named after the wrong pair)."""
    db = cantools.database.load_file(path)
    assert isinstance(db, Database)
    masked = [m.frame_id & ids.FRAME_ID_MASK for m in db.messages]
    if len(set(masked)) < len(masked):
        return db
    db = cantools.database.load_file(path, frame_id_mask=ids.FRAME_ID_MASK)
    assert isinstance(db, Database)
    return db

"""The DBC of a message catalogue, built with cantools (``docs/sources.md``,
"cantools"): nodes are passed explicitly (else ``BU_`` stays empty),
cycle times become ``GenMsgCycleTime``, choices become value tables, names
over 32 characters are kept by cantools in long-name attributes, and a
catalogue with CAN FD frames sets the database attribute ``BusType = "CAN FD"``
so that ``is_fd`` survives the dump.

Frame IDs are listed with PS and SA zero; match received IDs with
``picc.can.ids.FRAME_ID_MASK`` (``cantools decode -m 0x1FFF0000``).
"""

from __future__ import annotations

from collections import OrderedDict

import cantools
from cantools.database.can import Database, Message, Node, Signal
from cantools.database.can.formats.dbc import DbcSpecifics
from cantools.database.can.formats.dbc.dbc_attribute import DbcAttribute
from cantools.database.can.formats.dbc.dbc_attribute_definition import DbcAttributeDefinition
from cantools.database.conversion import BaseConversion

from picc.can import ids
from picc.can.catalogue import NODE_CONTROLLER, NODE_VEHICLE, Catalogue, Field, MessageType


def _signal(f: Field, receivers: tuple[str, ...]) -> Signal:
    choices: OrderedDict[int, object] | None = OrderedDict(f.choices) if f.choices else None
    return Signal(
        name=f.name, start=f.start, length=f.length, byte_order="little_endian",
        is_signed=f.signed,
        conversion=BaseConversion.factory(scale=f.scale, offset=f.offset,
                                          choices=choices),  # type: ignore[arg-type]
        minimum=f.minimum, maximum=f.maximum,
        unit=f.unit or None, comment=f.comment or None, receivers=list(receivers))


def _message(m: MessageType) -> Message:
    return Message(
        frame_id=m.base_id, name=m.name, length=m.length,
        signals=[_signal(f, m.receivers) for f in m.fields],
        comment=f"[{m.bus}] {m.comment}", senders=list(m.senders),
        send_type="Cyclic" if m.cycle_time_ms else "Event",
        cycle_time=m.cycle_time_ms, is_extended_frame=True, is_fd=m.fd, strict=True)


def build_database(catalogue: Catalogue) -> Database:
    """A cantools database of the catalogue."""
    nodes = [Node(NODE_CONTROLLER, comment="a picc-generated controller (one per vehicle; "
                  "source address = the vehicle's address)"),
             Node(NODE_VEHICLE, comment="a vehicle's low-level layer "
                  f"(source address {ids.PLANT_SA:#04x} on its own bus)")]
    specifics = None
    if any(m.fd for m in catalogue.messages):
        bus_type = DbcAttributeDefinition("BusType", default_value="CAN", kind=None,
                                          type_name="STRING")
        specifics = DbcSpecifics(
            attributes=OrderedDict(BusType=DbcAttribute("CAN FD", bus_type)),
            attribute_definitions=OrderedDict(BusType=bus_type))
    return Database(messages=[_message(m) for m in catalogue.messages], nodes=nodes,
                    version=f"picc {catalogue.spec_hash[:16]}", dbc_specifics=specifics,
                    frame_id_mask=ids.FRAME_ID_MASK, strict=True)


def render_dbc(catalogue: Catalogue, spec_stem: str) -> str:
    """The DBC text (deterministic: catalogue order, no timestamps)."""
    text = build_database(catalogue).as_dbc_string().replace("\r\n", "\n")
    return text if text.endswith("\n") else text + "\n"


def load_dbc(path: str) -> Database:
    """A DBC written by :func:`render_dbc`, with the frame-ID mask set."""
    db = cantools.database.load_file(path, frame_id_mask=ids.FRAME_ID_MASK)
    assert isinstance(db, Database)
    return db

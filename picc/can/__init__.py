"""The CAN interface layer (docs/can.md).

* :mod:`picc.can.frames` — bit lengths with exact stuffing, arbitration;
* :mod:`picc.can.ids` — J1939-style 29-bit identifiers;
* :mod:`picc.can.catalogue` — the message catalogue of a compiled spec;
* :mod:`picc.can.codegen` — renders ``can_interface.py`` and the DBC;
* :mod:`picc.can.dbc` — the DBC through cantools;
* :mod:`picc.can.endpoint` — the runtime's Endpoint over any python-can bus;
* :mod:`picc.can.simbus` — a simulated-time bus (also a python-can interface);
* :mod:`picc.can.logs` — candump / ASC / BLF logs, π events from logs;
* :mod:`picc.can.msc` — message sequence charts.
"""

from __future__ import annotations

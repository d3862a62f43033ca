"""Render the CAN layer of a compiled spec: the ``can_interface`` module
(encoders and decoders, from ``templates/can_interface.py.j2``) and the DBC.

The template only prints; every naming, ordering and layout decision is made
here, in :class:`MessageView` (view model) and in :mod:`picc.can.catalogue`.
The generated module imports only ``picc.runtime`` and the standard library;
spec names reach it only as ``repr``-quoted string literals in value tables.
"""

from __future__ import annotations

import textwrap
import types
from dataclasses import dataclass
from importlib import resources

import jinja2

from picc import __version__
from picc.can import catalogue as cat
from picc.can.catalogue import Catalogue, Field, MessageType, build_catalogue
from picc.can.dbc import render_dbc
from picc.diagnostics import Diagnostics
from picc.runtime.ir import ProgramTable


class CatalogueError(ValueError):
    """The spec's messages cannot be laid out (the E05xx diagnostics say why)."""

    def __init__(self, diags: Diagnostics) -> None:
        self.diags = diags
        super().__init__("; ".join(f"{d.code}: {d.message}" for d in diags.errors()))


@dataclass(frozen=True)
class FieldView:
    """A field as the template prints it."""

    name: str            # python identifier (lower case)
    signal: str          # DBC signal name
    start: int
    length: int
    mask: str            # hex
    signed: bool
    half: str            # hex, sign bit (signed fields)
    scale: str           # repr
    offset: str
    raw_min: int
    raw_max: int
    unit: str


@dataclass(frozen=True)
class MessageView:
    """A message as the template prints it."""

    name: str
    fn: str              # lower-case name for functions
    kind: str
    arity: int
    base_id: str
    priority: int
    pf: str
    length: int
    fd: bool
    fields: tuple[FieldView, ...]
    comment: str
    source: str                   # "first needed at path:line", or ""
    slots_at: tuple[int, ...]     # bit offsets of value slots
    used_mask: str                # hex mask of bits the layout uses
    choices: tuple[tuple[str, tuple[tuple[int, str], ...]], ...]


def _comment_safe(text: str) -> str:
    """Text for a ``#`` comment: printable, on one line (spec paths come from users)."""
    return "".join(ch if ch.isprintable() else "?" for ch in text)


def _field_view(f: Field) -> FieldView:
    return FieldView(f.name.lower(), f.name, f.start, f.length, hex((1 << f.length) - 1),
                     f.signed, hex(1 << (f.length - 1)), repr(f.scale), repr(f.offset),
                     f.raw_min, f.raw_max, f.unit)


def _message_view(m: MessageType) -> MessageView:
    slots = tuple(f.start for f in m.fields if f.name.startswith("V") and f.name.endswith("_TAG"))
    return MessageView(m.name, m.name.lower(), m.kind, m.arity, hex(m.base_id), m.priority,
                       hex(m.pf), m.length, m.fd, tuple(_field_view(f) for f in m.fields),
                       m.comment, _comment_safe(m.source), slots, hex((1 << m.bits_used) - 1),
                       tuple((f.name, f.choices) for f in m.fields
                             if f.choices and not f.name.endswith("_TAG")))


def _wrap(text: str, width: int) -> list[str]:
    """A comment's lines: printable text wrapped at ``width``."""
    return textwrap.wrap(_comment_safe(text), width) or [""]


def _wrapjoin(items: list[str], indent: int, width: int) -> list[str]:
    """``items`` as comma-terminated lines of at most ``width`` characters."""
    lines: list[str] = []
    cur = ""
    for item in items:
        piece = item + ","
        if cur and indent + len(cur) + 1 + len(piece) > width:
            lines.append(cur)
            cur = piece
        else:
            cur = f"{cur} {piece}" if cur else piece
    if cur:
        lines.append(cur)
    return lines


def _env() -> jinja2.Environment:
    loader = jinja2.FileSystemLoader(str(resources.files("picc.can").joinpath("templates")))
    env = jinja2.Environment(loader=loader, undefined=jinja2.StrictUndefined,
                             trim_blocks=True, lstrip_blocks=True,
                             keep_trailing_newline=True, autoescape=False)
    env.filters.update(wrap=_wrap, wrapjoin=_wrapjoin, pyrepr=repr)
    return env


def render_interface(catalogue: Catalogue, spec_stem: str) -> str:
    """The text of the generated ``can_interface`` module."""
    views = [_message_view(m) for m in catalogue.messages]
    tmpl = _env().get_template("can_interface.py.j2")
    return tmpl.render(
        version=__version__, spec_hash=catalogue.spec_hash, stem=repr(spec_stem),
        messages=views,
        by_kind={v.kind: v for v in views if v.kind not in ("offer", "bcast")},
        offers=[v for v in views if v.kind == "offer"],
        bcasts=[v for v in views if v.kind == "bcast"],
        modes=[repr(x) for x in catalogue.modes], roles=[repr(x) for x in catalogue.roles],
        commands=[repr(x) for x in catalogue.commands],
        services=[repr(x) for x in catalogue.services],
        tag_bool=cat.TAG_BOOL, tag_vid=cat.TAG_VID, tag_chan=cat.TAG_CHAN,
        frame_id_mask="0x1FFF0000", r=repr)


def catalogue_of(program: ProgramTable, diags: Diagnostics | None = None) -> Catalogue:
    """The catalogue, raising :class:`CatalogueError` if it cannot be built
    (the diagnostics also go to ``diags`` when given)."""
    local = Diagnostics()
    result = build_catalogue(program, local)
    if diags is not None:
        diags.extend(local.items)
    if result is None:
        raise CatalogueError(local)
    return result


def render(program: ProgramTable, spec_stem: str,
           diags: Diagnostics | None = None) -> dict[str, str]:
    """The CAN files of a compiled spec: ``can_interface.py`` (for the generated
    package) and ``<spec_stem>.dbc``.

    Raises :class:`CatalogueError` (with E05xx diagnostics) if the messages
    cannot be laid out; with ``diags`` given, the diagnostics are added there
    and an empty dict is returned instead.
    """
    try:
        catalogue = catalogue_of(program, diags)
    except CatalogueError:
        if diags is not None:
            return {}
        raise
    return {"can_interface.py": render_interface(catalogue, spec_stem),
            f"{spec_stem}.dbc": render_dbc(catalogue, spec_stem)}


def load_interface(program: ProgramTable | Catalogue, spec_stem: str = "spec") -> types.ModuleType:
    """The generated ``can_interface`` module of ``program``, rendered and
    executed in memory (for tests, the simulator and ``picc run``)."""
    catalogue = program if isinstance(program, Catalogue) else catalogue_of(program)
    source = render_interface(catalogue, spec_stem)
    module = types.ModuleType(f"picc_can_interface_{spec_stem}")
    filename = f"<can_interface of {spec_stem}>"
    module.__dict__["__file__"] = filename
    exec(compile(source, filename, "exec"), module.__dict__)  # noqa: S102 - our own output
    return module

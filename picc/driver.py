"""The compiler pipeline, read top to bottom: read → parse → gather → check.

Later stages (lower, generate) start from :class:`Checked`.  Nothing here
writes files; the command line does.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from picc.check import run_checks
from picc.check.model import Program, build_program
from picc.diagnostics import Diagnostics, SourceMap, Span, line_col
from picc.paths import path_problem
from picc.runtime.ir import ProgramTable
from picc.syntax import ast
from picc.syntax.parser import no_gc, parse

MAX_SPEC_BYTES = 16 * 1024 * 1024   # larger files are refused with F0005
PRELUDE_PATH = "<prelude>/vehicle.pi"


@dataclass
class Checked:
    """The outcome of reading and checking one spec."""

    program: Program | None
    diags: Diagnostics
    sources: SourceMap

    @property
    def ok(self) -> bool:
        return self.program is not None and not self.diags.has_errors


def _file_span(path: str) -> Span:
    return Span(path, 1, 1, 1, 1)


def read_text(path: str, diags: Diagnostics, *, limit: int = MAX_SPEC_BYTES,
              what: str = "a .pi spec") -> str | None:
    """The file's text, or None with a diagnostic saying why it cannot be read.
    At most ``limit`` bytes are read (a larger file is refused first)."""
    span = _file_span(path)
    problem = path_problem(path, what)
    if problem is not None:
        diags.error(problem[0], problem[1], span)
        return None
    p = Path(path)
    try:
        size = p.stat().st_size
        if size > limit:
            diags.error("F0005", f"file is {size / 1e6:.1f} MB; picc reads {what.split(' ', 1)[1]}s "
                        f"of at most {limit / (1024 * 1024):g} MiB", span)
            return None
        with p.open("rb") as f:
            data = f.read(limit + 1)          # bounded even if the file grows meanwhile
        if len(data) > limit:
            diags.error("F0005", f"file is over {limit / (1024 * 1024):g} MiB", span)
            return None
    except OSError as e:
        diags.error("F0003", f"cannot read the file: {e.strerror or e}", span)
        return None
    if b"\x00" in data:
        diags.error("F0004", f"this is a binary file, not {what} (it contains NUL bytes)", span)
        return None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        head = data[: e.start].decode("utf-8")
        line, col = line_col(head, len(head))
        diags.error("F0006", f"the file is not valid UTF-8 (byte 0x{data[e.start]:02x})",
                    Span(path, line, col, line, col + 1))
        return None
    return text.removeprefix("\ufeff")


def prelude_spec(diags: Diagnostics, sources: SourceMap) -> ast.Spec:
    text = resources.files("picc.prelude").joinpath("vehicle.pi").read_text(encoding="utf-8")
    sources.add(PRELUDE_PATH, text)
    return parse(text, PRELUDE_PATH, diags)


def load(path: str, diags: Diagnostics, sources: SourceMap) -> tuple[ast.Spec, tuple[ast.Spec, ...]] | None:
    """Parse the spec and, transitively, the files it imports."""
    text = read_text(path, diags)
    if text is None:
        return None
    sources.add(path, text)
    main = parse(text, path, diags)
    imported: list[ast.Spec] = []
    seen = {os.path.realpath(path)}
    queue = [main]
    while queue:
        spec = queue.pop(0)
        base = os.path.dirname(spec.path)
        for imp in spec.imports:
            target = os.path.normpath(os.path.join(base, imp.path))
            real = os.path.realpath(target)
            if real in seen:
                continue
            seen.add(real)
            sub = Diagnostics()
            t = read_text(target, sub)
            if t is None:
                for d in sub:
                    diags.error("E0010", f"cannot import \"{imp.path}\": {d.message}", imp.span)
                continue
            sources.add(target, t)
            s = parse(t, target, diags)
            imported.append(s)
            queue.append(s)
    return main, tuple(imported)


def check_file(path: str) -> Checked:
    """Read, parse and check one spec, collecting every diagnostic."""
    diags = Diagnostics()
    sources = SourceMap()
    with no_gc():   # millions of acyclic nodes: a full collection would walk them all
        loaded = load(path, diags, sources)
        if loaded is None:
            return Checked(None, diags, sources)
        main, imported = loaded
        prelude = prelude_spec(diags, sources)
        program = build_program(main, imported, prelude)
        run_checks(program, diags)
    return Checked(program, diags, sources)


@dataclass
class Compiled:
    """The outcome of compiling one spec: the generated files, in memory."""

    checked: Checked
    table: ProgramTable | None
    files: dict[str, str]

    @property
    def ok(self) -> bool:
        return self.table is not None and not self.checked.diags.has_errors


def compile_file(path: str, *, package: str | None = None,
                 templates: str | None = None) -> Compiled:
    """check → lower → generate: the controller package's files, ``{"pkg/mod.py": text}``."""
    from picc.can.codegen import render as render_can
    from picc.codegen import generate
    from picc.codegen.errors import TemplateProblem
    from picc.codegen.names import package_name
    from picc.lower import lower

    checked = check_file(path)
    if not checked.ok or checked.program is None:
        return Compiled(checked, None, {})
    diags = checked.diags
    text = read_text(path, diags)
    if text is None:
        return Compiled(checked, None, {})
    table = lower(checked.program, diags, spec_text=text)
    if table is None or diags.has_errors:
        return Compiled(checked, None, {})
    pkg = package or package_name(Path(path).stem)
    try:
        files = generate(table, spec_text=text, spec_path=path, package=pkg, templates=templates,
                         sources=checked.sources.line)
    except TemplateProblem as e:
        diags.error("E0420", f"template {e.name}: {e.message}", Span(e.name, e.line, 1, e.line, 2))
        return Compiled(checked, None, {})
    can_files = render_can(table, pkg, diags)       # can_interface.py and <package>.dbc
    if diags.has_errors:
        return Compiled(checked, None, {})
    files.update({f"{pkg}/{name}": body for name, body in can_files.items()})
    return Compiled(checked, table, dict(sorted(files.items())))

"""Code generation: a :class:`~picc.runtime.ir.ProgramTable` to the files of
a Python controller package, returned in memory (the command line writes them).

``generate`` builds view models (:mod:`picc.codegen.views`) and renders them
with the templates of :mod:`picc.codegen.env`:

* ``<package>/behavior_<name>.py`` — a behavior's state table;
* ``<package>/automaton_<name>.py`` — an automaton's mode table and guards;
* ``<package>/controller.py`` — ``PROGRAM`` and ``VehicleController``;
* ``<package>/__init__.py`` — the public names.

The output depends only on the table, the spec text and the package name.
"""

from __future__ import annotations

from collections.abc import Callable

import jinja2

from picc.codegen import views
from picc.codegen.env import environment
from picc.codegen.errors import TemplateProblem
from picc.codegen.names import valid_package
from picc.runtime.ir import ProgramTable


def generate(table: ProgramTable, *, spec_text: str, spec_path: str, package: str,
             templates: str | None = None,
             sources: Callable[[str, int], str | None] | None = None) -> dict[str, str]:
    """The generated package's files, ``{"<package>/<module>.py": text}``, sorted by path.

    ``sources(path, line)`` gives lines of the files the spec imports, for the
    comments of what they declare (``SourceMap.line`` does).

    Raises :class:`TemplateProblem` when a template fails to render.
    """
    if not valid_package(package):
        raise ValueError(f"{package!r} cannot name a generated package")
    try:
        return _generate(table, spec_text, spec_path, package, templates, sources)
    except jinja2.TemplateSyntaxError as e:
        raise TemplateProblem(e.filename or e.name or "<template>", e.lineno or 1,
                              e.message or "syntax error") from e
    except jinja2.TemplateError as e:
        raise TemplateProblem(_failing_template(e), _failing_line(e), str(e)) from e


def _failing_template(e: BaseException) -> str:
    tb = e.__traceback__
    name = "<template>"
    while tb is not None:
        fname = tb.tb_frame.f_code.co_filename
        if fname.endswith(".jinja"):
            name = fname
        tb = tb.tb_next
    return name


def _failing_line(e: BaseException) -> int:
    tb = e.__traceback__
    line = 1
    while tb is not None:
        if tb.tb_frame.f_code.co_filename.endswith(".jinja"):
            line = tb.tb_lineno
        tb = tb.tb_next
    return line


def _generate(table: ProgramTable, spec_text: str, spec_path: str, package: str,
              templates: str | None,
              sources: Callable[[str, int], str | None] | None) -> dict[str, str]:
    env = environment(templates)
    lines = views.SpecLines(spec_text, table.spec_path, sources)
    hdr = views.header(table, spec_path)
    bmods, amods = views.module_names(table)
    files: dict[str, str] = {}
    for name, b in table.behaviors.items():
        view = views.behavior_view(b, bmods[name], hdr, lines)
        files[f"{package}/{bmods[name]}.py"] = env.get_template("behavior.py.jinja").render(
            view=view, header=hdr)
    for name, a in table.automata.items():
        aview = views.automaton_view(a, amods[name], hdr, lines)
        files[f"{package}/{amods[name]}.py"] = env.get_template("automaton.py.jinja").render(
            view=aview, header=hdr)
    cview = views.controller_view(table, hdr, bmods, amods, spec_path)
    files[f"{package}/controller.py"] = env.get_template("controller.py.jinja").render(
        view=cview, header=hdr)
    files[f"{package}/__init__.py"] = env.get_template("__init__.py.jinja").render(
        view=views.init_view(hdr), header=hdr)
    return dict(sorted(files.items()))


__all__ = ["TemplateProblem", "generate"]

"""picc's one convention for machine output.

Every command that reports a result takes ``--json`` (``check`` also its older
``--format json``).  Under it standard output carries exactly one JSON
document, the result, and nothing else; progress bars are off; what a person
reads (an input that could not be read, a usage error) goes to standard error
as text; the exit code is the one the command gives without ``--json``.  The
commands that check a spec (check, graph, compile) put its diagnostics into
the document as a ``diagnostics`` list, each as ``picc check --format json``
prints it (``check``'s document is that list itself); the others, when their
input has errors, print ``{"ok": false, "diagnostics": [...]}`` (see
:func:`failed`) instead of their result.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterable
from typing import Any

from picc.diagnostics import Diagnostic

JSON_HELP = "print the result as one JSON document on standard output (and nothing else there)"


def add_json(p: argparse.ArgumentParser, help: str = JSON_HELP) -> None:
    p.add_argument("--json", action="store_true", help=help)


def diagnostics(diags: Iterable[Diagnostic]) -> list[dict[str, object]]:
    return [d.to_json() for d in diags]


def failed(key: str, path: str, diags: Iterable[Diagnostic]) -> None:
    """The document of a command whose input has errors: ``{key: path, "ok":
    false, "diagnostics": [...]}`` (simulate, verify, sweep, falsify)."""
    emit({key: path, "ok": False, "diagnostics": diagnostics(diags)})


def emit(doc: Any) -> None:
    """Print ``doc``, the command's one JSON document."""
    sys.stdout.write(json.dumps(doc, indent=2, ensure_ascii=False) + "\n")

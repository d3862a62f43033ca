"""The jinja2 environment the generator renders with.

Templates live in the top-level ``templates/`` folder of the source tree and
ship inside the wheel as ``picc/_templates`` (see ``pyproject.toml``).  A user
folder given with ``--templates DIR`` comes first in a ``ChoiceLoader``, so a
file there overrides the built-in template of the same name.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import jinja2

TEMPLATE_NAMES = ("_header.py.jinja", "behavior.py.jinja", "automaton.py.jinja",
                  "controller.py.jinja", "__init__.py.jinja")


def builtin_templates() -> Path:
    """The folder of picc's own templates: inside the installed package, else the
    ``templates/`` folder of a source checkout (an editable install)."""
    installed = Path(str(resources.files("picc"))) / "_templates"
    if (installed / "behavior.py.jinja").is_file():
        return installed
    checkout = Path(__file__).resolve().parent.parent.parent / "templates"
    if (checkout / "behavior.py.jinja").is_file():
        return checkout
    raise FileNotFoundError("picc's templates are missing from this installation "
                            f"(looked in {installed} and {checkout})")


def environment(user_templates: str | None = None) -> jinja2.Environment:
    loaders: list[jinja2.BaseLoader] = []
    if user_templates is not None:
        loaders.append(jinja2.FileSystemLoader(user_templates))
    loaders.append(jinja2.FileSystemLoader(str(builtin_templates())))
    return jinja2.Environment(
        loader=jinja2.ChoiceLoader(loaders),
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
        autoescape=False,
    )

"""What can go wrong while rendering: a template (usually a user's override
from ``--templates``) that does not parse or names something the view does
not have.  The driver turns it into diagnostic E0420."""

from __future__ import annotations


class TemplateProblem(Exception):
    """A template failed: its name, the line in it, and jinja2's message."""

    def __init__(self, name: str, line: int, message: str) -> None:
        super().__init__(f"{name}:{line}: {message}")
        self.name = name
        self.line = line
        self.message = message

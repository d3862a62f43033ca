"""``python -m picc`` runs the command line."""

from __future__ import annotations

from picc.cli.main import main_exit

main_exit()

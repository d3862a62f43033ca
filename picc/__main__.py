"""``python -m picc`` runs the command line."""

from __future__ import annotations

import sys

from picc.cli.main import main

sys.exit(main())

"""``picc verify`` with the verification's own CPU time measured in the process.

Usage: ``PYTHONPATH=CHECKOUT python bench/timed_verify.py OUT.json ARGS...`` runs
``picc ARGS...`` (e.g. ``verify SPEC --instance ... --json``) of the checkout
on ``PYTHONPATH`` exactly as ``python -m picc`` would, and writes to
``OUT.json`` the CPU seconds (``time.process_time``) spent in
``picc.verify.run.run_verify``: building the model's tables and the
successor function, the exploration with its per-exploration set-up and cold
caches, and the verdicts — not the interpreter's start-up, the imports or
reading and compiling the spec.  ``run_verify`` has the same signature and
role in every revision since the verifier existed (87e4b99 included), so
``bench_verify.py`` measures a baseline checkout and this one the same way.
The file is written as ``run_verify`` returns (the CLI may end with
``os._exit``).
"""

from __future__ import annotations

import json
import sys
import time
from typing import Any


def main() -> None:
    out, argv = sys.argv[1], sys.argv[2:]
    import picc.cli.verify as cli_verify

    inner = cli_verify.run_verify

    def timed(*args: Any, **kwargs: Any) -> Any:
        t0 = time.process_time()
        report = inner(*args, **kwargs)
        with open(out, "w", encoding="utf-8") as f:
            json.dump({"verify_cpu": time.process_time() - t0}, f)
        return report

    cli_verify.run_verify = timed       # the name picc verify calls
    from picc.cli.main import main_exit

    sys.argv = ["picc", *argv]
    main_exit()


if __name__ == "__main__":
    main()

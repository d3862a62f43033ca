"""What ``picc verify`` and ``picc export`` share: reading the instance and the
spec it runs, with their errors printed the same way (V0001, V0002, and the
spec's own diagnostics)."""

from __future__ import annotations

import argparse
import sys

from picc.diagnostics import Diagnostics, render_all
from picc.paths import USAGE_CODES
from picc.runtime.ir import ProgramTable
from picc.verify.instance import (
    Instance,
    InstanceError,
    assume_never,
    load_scenario,
    parse_instance,
)
from picc.verify.run import check_roles, load_table


def read_instance(args: argparse.Namespace, command: str) -> Instance | None:
    """The instance from ``--scenario`` or ``--instance``; None after printing V0001."""
    try:
        return load_scenario(args.scenario) if args.scenario else parse_instance(args.instance)
    except InstanceError as e:
        print(f"picc {command}: error[V0001]: {e}", file=sys.stderr)
        return None


def add_assume_never(p: argparse.ArgumentParser) -> None:
    p.add_argument("--assume-never", action="append", metavar="SIGNAL[,SIGNAL]",
                   help="an assumption about the environment: the automata's guarded "
                        "transitions that emit SIGNAL never fire (e.g. leave_wanted: nobody "
                        "wishes to leave); repeatable, stated in the report")


def with_assumptions(args: argparse.Namespace, instance: Instance, table: ProgramTable,
                     command: str) -> Instance | None:
    """``instance`` with the ``--assume-never`` signals; None after printing V0015."""
    for text in args.assume_never or ():
        try:
            instance = assume_never(instance, table, text)
        except InstanceError as e:
            print(f"picc {command}: error[V0015]: {e}", file=sys.stderr)
            return None
    return instance


def load_for(spec: str, instance: Instance, command: str,
             as_json: bool = False) -> ProgramTable | int:
    """The compiled spec, or the exit code after printing why it cannot run
    ``instance``: 2 no such file or a role the spec lacks (V0002), 1 spec errors."""
    diags = Diagnostics()
    table, sources = load_table(spec, diags)
    if table is None:
        if as_json:
            from picc.cli.jsonout import failed
            failed("spec", spec, diags.sorted())
        elif list(diags):
            print(render_all(diags.sorted(), sources), file=sys.stderr)
        return 2 if any(d.code in USAGE_CODES for d in diags) else 1
    problem = check_roles(table, instance)
    if problem:
        print(f"picc {command}: error[V0002]: {problem}", file=sys.stderr)
        return 2
    return table


FAULTS = ("loss", "crash")


def read_faults(text: str, command: str) -> frozenset[str] | None:
    """``--faults loss,crash``: the set, or None after printing the error (V0007)."""
    faults = frozenset(f.strip() for f in text.split(",") if f.strip())
    if faults - set(FAULTS):
        bad = ", ".join(sorted(faults - set(FAULTS)))
        print(f"picc {command}: error[V0007]: --faults takes loss, crash or loss,crash; "
              f"not {bad}", file=sys.stderr)
        return None
    return faults

"""Stopping a long-running command gracefully on SIGINT (Ctrl-C) or SIGTERM.

``picc`` runs each command on a worker thread (``picc.cli.main``), and Python
delivers signals to the main thread only.  A command that can stop cleanly —
``picc run``, ``picc hub`` — runs inside :func:`graceful` and watches the
event it yields; the main thread sets that event on the first SIGINT
(:func:`stop_gracefully`) or SIGTERM (:func:`install`'s handler); a second one
interrupts the command as any other (exit 130).  Every other command keeps
``picc.cli.main``'s behaviour: SIGINT interrupts it, SIGTERM terminates the
process.  The main thread waits on an event, never in ``Thread.join``: an
interrupted ``join`` can take a live thread for ended (Python 3.11).
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

STOP = threading.Event()
_graceful = threading.Event()


@contextmanager
def graceful() -> Iterator[threading.Event]:
    """While inside, a first SIGINT/SIGTERM sets the yielded event instead of
    interrupting the process."""
    STOP.clear()
    _graceful.set()
    try:
        yield STOP
    finally:
        _graceful.clear()


def _on_term(signum: int, frame: FrameType | None) -> None:
    if _graceful.is_set() and not STOP.is_set():
        STOP.set()
        return
    signal.signal(signum, signal.SIG_DFL)     # the default: terminate
    os.kill(os.getpid(), signum)


def install() -> None:
    """Take SIGTERM in the main thread (as Python already takes SIGINT)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _on_term)


def stop_gracefully(done: threading.Event) -> bool:
    """After a SIGINT in the main thread: if the command stops by itself, ask it
    to and wait until it has (True); False if it does not, or on a second SIGINT
    (the caller then interrupts it)."""
    if not _graceful.is_set():
        return False
    STOP.set()
    try:
        done.wait()
    except KeyboardInterrupt:
        return False
    return True

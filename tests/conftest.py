"""Settings for the whole suite.

Ctrl-C: a shell that starts a command in the background (``cmd &`` in a
script, ``nohup``, some CI runners) starts it with SIGINT ignored, and an
ignored signal stays ignored across ``exec``, in every process the tests
start.  The tests that send SIGINT to a picc command and expect its
interrupted exit (130) would then wait for a command that never sees the
signal.  A disposition set to a Python handler is not inherited (``exec``
resets it to the default), so the suite's process takes Python's own
handler back: the commands it starts see SIGINT as a user's Ctrl-C, however
the suite itself was started.
"""

from __future__ import annotations

import signal

if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

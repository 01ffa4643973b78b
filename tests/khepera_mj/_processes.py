"""Helpers for the tests that start the command line as a process and signal it."""

from __future__ import annotations

import signal


def terminal_signals() -> None:
    """``preexec_fn`` for a child that the test interrupts as a terminal's Ctrl-C would: a
    shell's background job (a test run started with ``&``) inherits SIGINT ignored, and so would
    the child; reset it to the default so that the child's own handling is what is tested."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)

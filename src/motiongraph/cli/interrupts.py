"""Ctrl-C on the command line: the first one stops the command, as KeyboardInterrupt, and
later ones are ignored, so they cannot interrupt its clean-up or the exit. (compose's own
workers never see it: compose/executor.py starts them with SIGINT ignored.)"""

from __future__ import annotations

import _thread
import signal
import sys
import threading


def stop_at_first() -> None:
    """From now on the first Ctrl-C raises KeyboardInterrupt and later ones do nothing
    (unless SIGINT was ignored when the process started, as in a background job)."""
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, _interrupt_once)
        sys.unraisablehook = _unraisable


def ignore() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _interrupt_once(signum, frame) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    raise KeyboardInterrupt


def load_usd() -> None:
    """Import USD with Ctrl-C held off until it is loaded, then raised: USD's own module
    loader prints a KeyboardInterrupt it meets as a warning, traceback and all, and goes on.
    (Only under stop_at_first: a library caller keeps its own handling.)"""
    if signal.getsignal(signal.SIGINT) is not _interrupt_once:
        return
    held = []
    signal.signal(signal.SIGINT, lambda signum, frame: held.append(signum))
    try:
        import motiongraph.usd.read  # noqa: F401  (the bulk of pxr)
    finally:
        signal.signal(signal.SIGINT, _interrupt_once)
    if held:
        _interrupt_once(signal.SIGINT, None)


def _unraisable(unraisable) -> None:
    """A Ctrl-C that landed in a finalizer, where Python would print it and go on: raised
    again in the main thread, from another one, once this one has left the finalizer."""
    if not issubclass(unraisable.exc_type, KeyboardInterrupt):
        sys.__unraisablehook__(unraisable)
        return
    signal.signal(signal.SIGINT, _interrupt_once)
    threading.Timer(0.01, _thread.interrupt_main).start()

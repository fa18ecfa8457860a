"""
The shutdown path of the node executables: one stop signal ends a node cleanly.

A terminal's Ctrl-C sends SIGINT to the whole process group, and ``ros2 launch``
(in that group) then forwards a second SIGINT to each node.  The first one ends
``rclpy.spin``; the second used to arrive while the node was being destroyed and
raised KeyboardInterrupt inside ``destroy_node`` (a traceback, exit status -2).
:func:`run_node` therefore ignores SIGINT and SIGTERM from the moment the node
starts shutting down: the shutdown is already under way, a repeated request adds
nothing.  (A process that really hangs is still ended by SIGKILL, which launch
sends after its timeouts.)  A second signal that lands before that moment
raises KeyboardInterrupt wherever Python is; inside a finalizer (rclpy's
``Future.__del__``) Python would print it as an ignored exception with a
traceback: :func:`run_node` installs a ``sys.unraisablehook`` that drops
exactly that case.
"""

from __future__ import annotations

import signal
import sys
from typing import Any, Callable, Optional


def ignore_stop_signals() -> None:
    """Ignore SIGINT and SIGTERM from now on (the shutdown is under way)."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            signal.signal(sig, signal.SIG_IGN)
        except ValueError:  # not the main thread: nothing to guard there
            return


def _quiet_stop_in_finalizers(unraisable: Any) -> None:
    """
    ``sys.unraisablehook``: drop a KeyboardInterrupt that landed in a finalizer.

    A second Ctrl-C right after the first (before :func:`ignore_stop_signals`
    ran) raises KeyboardInterrupt wherever Python is, also inside a ``__del__``
    (rclpy's ``Future.__del__``), where Python cannot propagate it and prints
    "Exception ignored in ... KeyboardInterrupt" with a traceback.  It is the
    stop already under way; any other unraisable exception is reported as usual.
    """
    if isinstance(unraisable.exc_value, KeyboardInterrupt):
        return
    sys.__unraisablehook__(unraisable)


def run_node(body: Callable[[], int], cleanup: Callable[[], None],
             shutdown: Callable[[], None]) -> int:
    """
    Run ``body()`` (create and spin the node); return its exit status.

    Whatever ends ``body`` (return, a stop signal, an error), stop signals
    are ignored first, then ``cleanup()`` (destroy the node) and
    ``shutdown()`` (``rclpy.try_shutdown``) run.  A KeyboardInterrupt that
    slips in before the signals are ignored (a second Ctrl-C in the few
    bytecodes between) still gets the cleanup and exit status 0, not a
    traceback.  Other exceptions propagate after the cleanup.
    """
    sys.unraisablehook = _quiet_stop_in_finalizers
    status: Optional[int] = 0
    shut = []
    try:
        try:
            status = body()
        finally:
            ignore_stop_signals()
            try:
                cleanup()
            finally:
                shutdown()
                shut.append(True)
    except KeyboardInterrupt:
        ignore_stop_signals()
        if not shut:
            shutdown()
        status = 0
    return int(status or 0)

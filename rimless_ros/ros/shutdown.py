"""
The entry point of the node executables (:func:`node_main`): one stop signal ends a node.

A terminal's Ctrl-C sends SIGINT to the whole process group, and ``ros2 launch``
(in that group) then forwards a second SIGINT to each node.  The first one ends
``rclpy.spin``; the second could arrive while the node is being destroyed and
raise KeyboardInterrupt inside ``destroy_node`` (a traceback, exit status -2).
:func:`run_node` therefore ignores SIGINT and SIGTERM from the moment the node
starts shutting down: the shutdown is already under way, a repeated request adds
nothing.  (A process that really hangs is still ended by SIGKILL, which launch
sends after its timeouts.)  A second signal that lands before that moment
raises KeyboardInterrupt wherever Python is; inside a finalizer (rclpy's
``Future.__del__``) Python would print it as an ignored exception with a
traceback: while the node runs, :func:`run_node` sets a ``sys.unraisablehook``
that drops exactly that case, and restores the previous hook once the stop
signals are ignored (no KeyboardInterrupt can arise after that).
"""

from __future__ import annotations

import signal
import sys
from typing import Any, Callable, List, Optional, Sequence, Tuple, Type

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rimless_ros.model.params import ParameterError
from rimless_ros.ros import dds_profile
from rimless_ros.ros.parameter_guard import guard_parameter_services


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
    previous_hook = sys.unraisablehook
    sys.unraisablehook = _quiet_stop_in_finalizers
    status: Optional[int] = 0
    shut = []
    try:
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
    finally:
        sys.unraisablehook = previous_hook
    return int(status or 0)


def spin(node: Node, executor: SingleThreadedExecutor) -> None:
    """Spin ``node`` in ``executor`` until shutdown (the default of :func:`node_main`)."""
    executor.add_node(node)
    executor.spin()


def node_main(make_node: Callable[[], Node], args: Optional[Sequence[str]], program: str,
              startup_errors: Tuple[Type[Exception], ...] = (ParameterError,),
              spin_node: Callable[[Node, SingleThreadedExecutor], None] = spin) -> int:
    """
    Be the ``main()`` of a node executable; return its exit status.

    ``rclpy.init(args)``, ``make_node()``, ``spin_node(node, executor)`` until
    SIGINT/SIGTERM or an external shutdown (exit 0), then ``destroy_node`` and
    ``rclpy.try_shutdown`` with further stop signals ignored (:func:`run_node`).
    One of ``startup_errors`` out of ``make_node`` (a bad start-up value) is one
    line ``PROGRAM: error: ...`` on stderr and exit status 2; so is a DDS profile
    variable that names a file Fast DDS cannot load (checked before ``rclpy.init``
    creates the participant, :func:`rimless_ros.ros.dds_profile.exit_if_unloadable`).
    The node's parameter services answer a malformed request with a reason
    (:func:`rimless_ros.ros.parameter_guard.guard_parameter_services`).
    """
    dds_profile.exit_if_unloadable(program)
    rclpy.init(args=args)
    nodes: List[Node] = []

    def body() -> int:
        try:
            # The executor before the node: rclpy.spin() would build one lazily, and
            # a signal that shuts the context down in between makes that constructor
            # fail (Jazzy then prints an 'Exception ignored in Executor.__del__').
            executor = SingleThreadedExecutor()
            nodes.append(make_node())
            guard_parameter_services(nodes[0])  # a malformed request is answered, not raised
            spin_node(nodes[0], executor)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        except startup_errors as exc:
            sys.stderr.write(f'{program}: error: {" ".join(str(exc).split())}\n')
            return 2
        except Exception:  # noqa: B902
            # A signal shuts the context down asynchronously; a callback running at
            # that moment fails to publish ("context is invalid").  That is the
            # requested shutdown, not an error.
            if rclpy.ok():
                raise
        return 0

    def cleanup() -> None:
        for node in nodes:
            node.destroy_node()

    return run_node(body, cleanup, rclpy.try_shutdown)

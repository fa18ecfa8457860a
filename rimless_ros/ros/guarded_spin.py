"""
Spin a node so that no callback exception from a received message ends it.

rclpy runs some subscriptions of its own inside the node: with
``use_sim_time`` the TimeSource's ``/clock`` callback converts every message
with ``Time.from_msg``, which raises ValueError for a negative ``sec``
(legal on the wire: builtin_interfaces/Time.sec is int32).  Any node may
publish such a ``/clock``, and the exception would propagate out of
``rclpy.spin`` and end the analyzer.  :func:`spin_guarded` spins like
``rclpy.spin`` but catches an exception raised by one callback, reports it
(``on_error(exc)``: the node counts it on ``/diagnostics`` as
``callback_errors`` and logs it, throttled) and goes on with the next one.
The message that caused it is thereby ignored (the TimeSource keeps the last
valid time).  Shutdown (KeyboardInterrupt, ExternalShutdownException, a
context no longer ok) still ends the spin as before.

The analyzer's ``main`` passes it to the nodes' one entry helper,
:func:`rimless_ros.ros.shutdown.node_main`.
"""

from __future__ import annotations

from typing import Any, Callable

import rclpy
from rclpy.executors import ExternalShutdownException, ShutdownException


def spin_guarded(node: Any, on_error: Callable[[Exception], None],
                 executor: Any = None) -> None:
    """Spin ``node`` until shutdown; a callback's exception goes to ``on_error``."""
    if executor is None:
        executor = rclpy.get_global_executor()
    executor.add_node(node)
    try:
        while node.context.ok():
            try:
                executor.spin_once()
            except (KeyboardInterrupt, ExternalShutdownException, ShutdownException):
                raise
            except Exception as exc:  # noqa: B902 - any message-driven failure is survivable
                if not node.context.ok():
                    raise  # the requested shutdown (see the nodes' main)
                on_error(exc)
    finally:
        try:
            executor.remove_node(node)
        except Exception:  # noqa: B902 - the context may be shut down already (a signal)
            pass


def logged(node: Any) -> Callable[[Exception], None]:
    """
    Return an ``on_error`` for :func:`spin_guarded` that logs the failure (throttled).

    For a node without counters of its own: a callback that still raises is
    then one warning on /rosout instead of the end of the node.  (A malformed
    parameter request no longer gets here: :mod:`.parameter_guard` answers it.)
    """
    def on_error(exc: Exception) -> None:
        node.get_logger().warning(f'ignoring a request or message whose callback failed: '
                                  f'{type(exc).__name__}: {" ".join(str(exc).split())}',
                                  throttle_duration_sec=5.0)
    return on_error

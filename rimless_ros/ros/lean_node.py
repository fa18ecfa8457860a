"""
An rclpy ``Node`` whose publishers carry no QoS event handlers (simulator, analyzer).

rclpy gives every publisher two default event handlers (a warning on an incompatible
QoS or message type).  Each is a waitable that rclpy's SingleThreadedExecutor adds to
the wait set it rebuilds, in Python, at every wake-up, and it wakes about twice per
callback (a callback triggers the executor's guard condition).  The simulator's ten
publishers made twenty of them: at 200 Hz real time its CPU was 1.9x that of a bare
rclpy timer publisher, 1.5x without them (``bench/bench_ros.py``, docs/ros.md).

An incompatible QoS or type is still reported, by the subscribing side (an rclpy node,
``ros2 topic echo``, RViz2) with its own default handlers.  Subscriptions are left as
rclpy makes them (the analyzer sets its own: docs/ros.md).
"""

from __future__ import annotations

from typing import Any

from rclpy.event_handler import PublisherEventCallbacks
from rclpy.node import Node


class LeanNode(Node):
    """A ``Node`` whose :meth:`create_publisher` defaults to no event handlers (module doc)."""

    def create_publisher(self, *args: Any, **kwargs: Any) -> Any:
        """Create a publisher as rclpy does, without the default QoS event handlers."""
        kwargs.setdefault('event_callbacks', PublisherEventCallbacks(use_default_callbacks=False))
        return super().create_publisher(*args, **kwargs)

"""
ros/lean_node.py: publishers without QoS event handlers; an incompatibility is still reported.

A plain rclpy publisher carries two event handlers (waitables the executor adds to
every wait set); a :class:`LeanNode` publisher none, the simulator's and the
analyzer's all none.  A subscription requesting a QoS that a lean publisher does
not offer still hears of it, through its own event handler (what RViz2 or
``ros2 topic echo`` log).
"""

import pytest
from ros_helpers import TestNode

pytestmark = pytest.mark.ros

TIMEOUT = 20.0


def test_lean_publishers_have_no_event_handlers_and_subscriptions_keep_theirs():
    """Two handlers on a plain Node's publisher, none on a LeanNode's; subscriptions as rclpy."""
    from rimless_ros.ros.lean_node import LeanNode
    from std_msgs.msg import Float64
    with TestNode() as t:
        lean = LeanNode('lean', context=t.context)
        try:
            assert len(t.node.create_publisher(Float64, 'plain', 1).event_handlers) == 2
            assert lean.create_publisher(Float64, 'lean', 1).event_handlers == []
            sub = lean.create_subscription(Float64, 'lean', lambda m: None, 1)
            assert len(sub.event_handlers) == len(
                t.node.create_subscription(Float64, 'plain', lambda m: None, 1).event_handlers)
        finally:
            lean.destroy_node()


def test_incompatible_qos_is_reported_by_the_subscriber():
    """A RELIABLE subscription to a lean BEST_EFFORT publisher gets the incompatible-QoS event."""
    from rclpy.event_handler import SubscriptionEventCallbacks
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rimless_ros.ros.lean_node import LeanNode
    from std_msgs.msg import Float64
    with TestNode() as t:
        lean = LeanNode('lean', context=t.context)
        t.executor.add_node(lean)
        try:
            lean.create_publisher(Float64, 'qos_check', QoSProfile(
                depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
            events = []
            t.node.create_subscription(
                Float64, 'qos_check', lambda m: None,
                QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE),
                event_callbacks=SubscriptionEventCallbacks(incompatible_qos=events.append))
            t.spin_until(lambda: events, TIMEOUT, 'the incompatible-QoS event')
            assert events[0].total_count >= 1
        finally:
            t.executor.remove_node(lean)
            lean.destroy_node()


def test_the_nodes_publish_without_event_handlers():
    """Every publisher of the simulator and the analyzer (markers included): no handlers."""
    from rimless_ros.ros.analyzer_node import AnalyzerNode
    from rimless_ros.ros.simulator_node import SimulatorNode
    with TestNode() as t:
        for cls in (SimulatorNode, AnalyzerNode):
            node = cls(context=t.context)
            try:
                pubs = list(node.publishers)
                assert len(pubs) >= 5, cls
                assert [p.topic_name for p in pubs if p.event_handlers] == [], cls
            finally:
                node.destroy_node()

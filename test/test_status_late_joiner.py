"""
A late joiner of ``/rimless/status`` loses nothing, also right after a reset and a burst.

``ros2 topic echo --once`` subscribes with the QoS of the publishers it finds on
top of its ``sensor_data`` default: reliable, transient_local, keep_last 5, and
prints "A message was lost!!!" on the subscription's message_lost event.  The
latched depth-1 writer that replaced its sample while such a reader was still
fetching it caused that event.  The simulator now replaces a status only once
every reader has acknowledged it (or after ``driver.STATUS_ACK_WAIT`` s), asked
once more after the message is serialized, right before the write (a reader
that matched in between is seen then: ``driver.StatusGate.send``); a change of
state or parameters then at once, plain step/time updates at most every
``driver.STATUS_PERIOD`` s of wall time.  The simulator runs as fast as it
can (real_time_factor 0: many impacts per wall second), and the burst goes on
while the reader joins: the phi change takes effect at the next impact, a few
milliseconds later (one more status change), so the joiner's match and that
status come within a millisecond or so of each other: the race the second ask
is for.
"""

import pytest
from rimless_ros.ros import topics
from rimless_ros.ros import wire
from ros_helpers import set_parameters, start_node, TestNode

pytestmark = pytest.mark.ros

TIMEOUT = 20.0
TRIALS = 10
ECHO_DEPTH = 5
"""keep_last depth of ``ros2 topic echo`` (its ``sensor_data`` default profile)."""


def test_late_joiner_after_reset_and_burst_loses_no_status():
    """Ten late joiners after a reset, a pause/resume and a phi change: none loses a message."""
    from diagnostic_msgs.msg import DiagnosticStatus
    from rclpy.event_handler import SubscriptionEventCallbacks
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_srvs.srv import SetBool, Trigger
    echo_qos = QoSProfile(depth=ECHO_DEPTH, history=HistoryPolicy.KEEP_LAST,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
    lost = []
    with start_node('rimless_simulator', {'real_time_factor': 0.0}) as sim, \
            TestNode() as t:
        reset = t.node.create_client(Trigger, '/simulator/reset')
        pause = t.node.create_client(SetBool, '/simulator/pause')
        for trial in range(TRIALS):
            # The burst: reset, pause, resume, a parameter change (each a status at once).
            response = t.call(reset, Trigger.Request())
            assert response.success
            assert t.call(pause, SetBool.Request(data=True)).success
            assert t.call(pause, SetBool.Request(data=False)).success
            [result] = set_parameters(t, 'simulator', {'phi': 0.1 + 0.001 * (trial % 2)})
            assert result.successful, result.reason
            got = []
            events = SubscriptionEventCallbacks(message_lost=lambda info, k=trial: lost.append(
                (k, info.total_count_change)))
            sub = t.node.create_subscription(
                DiagnosticStatus, topics.STATUS.name,
                lambda m: got.append(wire.parse_status(m)), echo_qos,
                event_callbacks=events)
            t.spin_until(lambda: got, TIMEOUT, f'the latched status (trial {trial})')
            # The joiner got the present: this run (the reset's run_id), walking.
            assert got[0]['run_id'] in response.message, (got[0], response.message)
            # Then the next throttled update, well after the catch-up.
            t.spin_until(lambda: len(got) >= 2, TIMEOUT, f'a status update (trial {trial})')
            t.node.destroy_subscription(sub)
        assert sim.poll() is None, sim.output()
    assert not lost, f'message_lost events (trial, count): {lost}'

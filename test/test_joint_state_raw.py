"""Raw (serialized) /joint_states samples decode exactly like the rclpy messages."""

import math
import random

import numpy as np
from rimless_ros.ros import wire
from rimless_ros.ros.joint_state_buffer import JointStateBuffer


def _messages(n: int):
    rng = random.Random(5)
    msgs = []
    for k in range(n):
        msg = wire.build_joint_state(k / 100.0 + rng.random() * 1e3, rng.gauss(0.0, 1.0),
                                     rng.gauss(0.0, 5.0), rng.gauss(0.0, 2.0))
        msg.header.frame_id = 'world'
        if k % 50 == 7:
            msg.header.frame_id = 'another_frame'  # other length: the slow path
        if k % 70 == 9:
            msg.name, msg.position, msg.velocity = ['stance_leg'], [0.5], [0.25]
        if k % 90 == 11:
            msg.position = [math.nan, 1.0]  # dropped and counted as malformed
        if k % 100 == 13:
            msg.name = ['foo', 'bar']  # not a stance sample: ignored
        msgs.append(msg)
    return msgs


def test_raw_batch_equals_message_path():
    """Every column, the order and the counters equal those of append(msg), bit for bit."""
    from rclpy.serialization import serialize_message
    msgs = _messages(600)
    decoded, raw = JointStateBuffer(), JointStateBuffer()
    for msg in msgs:
        decoded.append(msg)
    for data in (serialize_message(m) for m in msgs[:1]):
        raw.append_raw(data)  # the first batch learns the layout
    first = raw.take()
    for data in (serialize_message(m) for m in msgs[1:]):
        raw.append_raw(data)
    assert len(raw) == len(msgs) - 1
    rest = raw.take()
    want = decoded.take()
    assert raw._decoder._size > 0  # the fast path was used
    for field in ('t', 'theta', 'wheel', 'theta_dot'):
        got = np.concatenate([getattr(first, field), getattr(rest, field)])
        assert np.array_equal(got, getattr(want, field), equal_nan=True), field
    assert (raw.received, raw.malformed) == (decoded.received, decoded.malformed)
    assert raw.malformed > 0 and len(want) < len(msgs)

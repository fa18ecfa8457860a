"""Samples dropped before delivery, from the publication sequence numbers (sequence_gaps)."""

import pytest

from rimless_ros.ros import sequence_gaps
from rimless_ros.ros.sequence_gaps import SequenceGaps


def info(seq, gid=b'\x01' * 16):
    """Return rclpy's message_info of a sample (Kilted: with the publisher gid)."""
    out = {'source_timestamp': 0, 'received_timestamp': 0,
           'publication_sequence_number': seq, 'reception_sequence_number': None}
    if gid is not None:
        out['publisher_gid'] = {'implementation_identifier': 'rmw_fastrtps_cpp', 'data': gid}
    return out


def gid(k):
    """Return the gid of publisher ``k`` (16 bytes, as rmw_fastrtps_cpp gives)."""
    return k.to_bytes(16, 'big')


def test_a_jump_of_n_counts_n_minus_one():
    gaps = SequenceGaps()
    assert [gaps.take(info(s)) for s in (1, 2, 3, 7, 8, 20)] == [0, 0, 0, 3, 0, 11]
    assert gaps.dropped == 3 + 11 and gaps.unchecked == 0 and gaps.out_of_order == 0


@pytest.mark.parametrize('first', [1, 2, 501])
def test_the_first_sample_is_the_baseline(first):
    """A late joiner of a transient_local writer of depth D that sent N > D starts at N - D + 1."""
    gaps = SequenceGaps()
    assert gaps.take(info(first)) == 0  # what came before was never this reader's
    assert gaps.take(info(first + 1)) == 0 and gaps.dropped == 0
    assert gaps.take(info(first + 5)) == 3 and gaps.dropped == 3  # first + 2 .. first + 4


def test_publishers_are_counted_apart():
    """Two interleaved writers: each is contiguous, so nothing is dropped; then one jumps."""
    gaps = SequenceGaps()
    for s in range(1, 50):
        assert gaps.take(info(s, gid(1))) == 0
        assert gaps.take(info(1000 + s, gid(2))) == 0
    assert gaps.take(info(60, gid(1))) == 10 and gaps.take(info(1050, gid(2))) == 0
    assert gaps.dropped == 10


def test_duplicates_and_reordered_samples_are_no_gap():
    gaps = SequenceGaps()
    assert [gaps.take(info(s)) for s in (1, 2, 2, 1, 5, 4, 6)] == [0, 0, 0, 0, 2, 0, 0]
    assert gaps.out_of_order == 3  # 2 again, 1, and 4 after 5
    assert gaps.dropped == 2  # 3 and 4 when 5 came; 4 came late: the count stays (see docs)
    assert gaps.last[b'\x01' * 16] == 6


def test_the_publisher_cap_forgets_the_least_recently_seen():
    gaps = SequenceGaps(max_publishers=3)
    for k in (1, 2, 3):
        gaps.take(info(1, gid(k)))
    assert gaps.take(info(2, gid(1))) == 0  # 1 is now the most recently seen
    gaps.take(info(1, gid(4)))  # the cap: 2 is forgotten
    assert list(gaps.last) == [gid(3), gid(1), gid(4)] and gaps.forgotten == 1
    assert gaps.take(info(10, gid(2))) == 0  # a new baseline for 2 (3 forgotten now)
    assert gaps.forgotten == 2 and len(gaps.last) == 3
    assert gaps.take(info(5, gid(1))) == 2  # 1 is still tracked
    assert gaps.dropped == 2


def test_default_cap_bounds_the_memory():
    gaps = SequenceGaps()
    for k in range(10 * sequence_gaps.MAX_PUBLISHERS):
        gaps.take(info(1, gid(k)))
    assert len(gaps.last) == sequence_gaps.MAX_PUBLISHERS == 64
    assert gaps.forgotten == 9 * sequence_gaps.MAX_PUBLISHERS


@pytest.mark.parametrize('sample', [
    info(5, gid=None),  # rclpy 7 (Jazzy): no publisher_gid
    info(0), info(None), info(sequence_gaps.SEQUENCE_UNSUPPORTED),  # not numbered
    {'publisher_gid': {'data': b''}, 'publication_sequence_number': 3},
    {}])
def test_samples_that_cannot_be_checked_are_counted_as_such(sample):
    gaps = SequenceGaps()
    gaps.take(info(1))
    assert gaps.take(sample) == 0 and gaps.take(sample) == 0
    assert gaps.unchecked == 2 and gaps.dropped == 0
    assert gaps.take(info(3)) == 1  # the tracked publisher is unaffected


def test_without_gids_nothing_is_counted_so_the_count_is_a_lower_bound():
    """Jazzy: two writers' numbers interleave; keyed by nothing they would look like gaps."""
    gaps = SequenceGaps()
    for s in range(1, 20):
        gaps.take(info(s, gid=None))
        gaps.take(info(500 + 3 * s, gid=None))
    assert gaps.dropped == 0 and gaps.unchecked == 38


@pytest.mark.ros
def test_a_reader_history_overflow_is_seen_in_the_numbers_rmw_gives():
    """
    A reliable reader of depth 10 behind a burst of 100: DDS drops 90 without telling it.

    rmw_fastrtps_cpp numbers the samples 1, 2, ... (on Kilted and Jazzy); with the
    publisher gid (Kilted) the 90 are counted, without it (Jazzy) none is checked.
    """
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Int32

    import ros_helpers
    timeout = 20.0
    burst, depth = 100, 10
    with ros_helpers.TestNode('sequence_reader') as reader, \
            ros_helpers.TestNode('sequence_writer') as writer:
        got = []
        reader.node.create_subscription(
            Int32, '/rimless_test/sequence', lambda msg, i: got.append(i),
            QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE))
        pub = writer.node.create_publisher(
            Int32, '/rimless_test/sequence',
            QoSProfile(depth=burst, reliability=ReliabilityPolicy.RELIABLE))
        reader.spin_until(lambda: pub.get_subscription_count() >= 1, timeout, 'matched')
        pub.publish(Int32(data=0))
        reader.spin_until(lambda: len(got) == 1, timeout, 'the first sample')
        for k in range(burst):  # the reader does not take them meanwhile
            pub.publish(Int32(data=k + 1))
        assert pub.wait_for_all_acked(Duration(seconds=timeout))  # all in its history
        reader.spin_until(lambda: len(got) == 1 + depth, timeout, 'the newest 10')
    assert [i['publication_sequence_number'] for i in got] == \
        [1] + list(range(2 + burst - depth, 2 + burst))
    gaps = SequenceGaps()
    assert sum(gaps.take(i) for i in got) == gaps.dropped
    if 'publisher_gid' in got[0]:
        assert gaps.dropped == burst - depth and gaps.unchecked == 0
    else:
        assert gaps.dropped == 0 and gaps.unchecked == 1 + depth

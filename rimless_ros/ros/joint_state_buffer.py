"""
The analyzer's buffer of ``/joint_states`` samples between two vectorized batches.

Pure bookkeeping, used by :class:`rimless_ros.ros.analyzer_node.AnalyzerNode`
and unit-tested without DDS.  :meth:`JointStateBuffer.append` does the only
per-message work (four list appends for the simulator's layout);
:meth:`JointStateBuffer.append_raw` even less (one list append of the
serialized CDR bytes, decoded per batch by :class:`RawJointStates`: no
Python message object per sample); :meth:`JointStateBuffer.take` hands the
samples to the pipeline as arrays in arrival order, dropping (and counting)
non-finite ones in one vectorized test, and keeps the samples after a given
sim time for later (an impact first takes the samples of the stance it ends).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, List, Optional, Tuple

import numpy as np

from rimless_ros.ros import inputs


@dataclass(frozen=True)
class JointStateBatch:
    """
    Samples handed to the pipeline: equal-length float arrays in arrival order.

    ``t`` [s sim time], ``theta`` [rad], ``wheel`` [rad] (NaN if the message
    has no ``wheel`` joint), ``theta_dot`` [rad/s].
    """

    t: np.ndarray
    theta: np.ndarray
    wheel: np.ndarray
    theta_dot: np.ndarray

    def __len__(self) -> int:
        """Return the number of samples."""
        return int(self.t.size)


class RawJointStates:
    """
    Decoder of serialized (CDR) sensor_msgs/JointState samples, a whole batch at once.

    The simulator's messages all have one byte layout (its frame_id, the two
    joint names, two positions, two velocities, no effort): learnt from the
    first such message (rclpy's deserializer and serializer give the field
    offsets), a batch of them becomes one uint8 matrix whose stamp and value
    columns are read as int32/uint32/float64 views.  A message of another
    layout (or one whose fixed bytes differ) goes through rclpy's
    deserializer and :func:`rimless_ros.ros.inputs.joint_state_sample`, in arrival order.
    """

    def __init__(self) -> None:
        """Start without a learnt layout."""
        self._size = -1
        self._fixed: Optional[np.ndarray] = None  # column indices of the fixed bytes
        self._fixed_values: Optional[np.ndarray] = None
        self._offsets: Tuple[int, ...] = ()  # sec, nanosec, theta, wheel, theta_dot

    def _learn(self, msg: Any) -> None:
        """Learn the layout of ``msg`` (the simulator's) from sentinel values."""
        import struct

        from rclpy.serialization import serialize_message
        from sensor_msgs.msg import JointState
        probe = JointState()
        probe.header.frame_id = msg.header.frame_id
        probe.name = list(msg.name)
        sentinels = (0x5A17C0DE, 0x3B9AC9F7, 1.2345678901234567e-300,
                     2.3456789012345678e-300, 3.4567890123456789e-300,
                     4.5678901234567891e-300)
        probe.header.stamp.sec, probe.header.stamp.nanosec = sentinels[:2]
        probe.position = list(sentinels[2:4])
        probe.velocity = list(sentinels[4:6])
        data = serialize_message(probe)
        packed = [struct.pack('<i', sentinels[0]), struct.pack('<I', sentinels[1])] + [
            struct.pack('<d', v) for v in sentinels[2:]]
        offsets = [data.find(b) for b in packed]
        if min(offsets) < 0 or any(data.count(b) != 1 for b in packed):
            return  # not a little-endian layout we can read: the slow path stays
        # Compared per batch: the bytes that carry fixed data (padding, whose
        # value the serializer leaves arbitrary, is left out).
        fixed = _cdr_fixed_bytes(data, probe)
        if fixed is None:
            return
        self._size = len(data)
        self._fixed = fixed
        self._fixed_values = np.frombuffer(data, dtype=np.uint8)[fixed]
        self._offsets = (offsets[0], offsets[1], offsets[2], offsets[3], offsets[4])

    def decode(self, raw: List[bytes]) -> List[Optional[Tuple[float, float, float, float]]]:
        """Return (t, theta, wheel, theta_dot) per message (None: not a stance sample)."""
        from rclpy.serialization import deserialize_message
        from sensor_msgs.msg import JointState
        out: List[Optional[Tuple[float, float, float, float]]] = [None] * len(raw)
        fast = np.zeros(len(raw), dtype=bool)
        if self._fixed is not None:
            sized = [k for k, data in enumerate(raw) if len(data) == self._size]
            if sized:
                rows = np.frombuffer(b''.join(raw[k] for k in sized),
                                     dtype=np.uint8).reshape(len(sized), self._size)
                ok = (rows[:, self._fixed] == self._fixed_values).all(axis=1)
                rows = rows[ok]
                sec_at, ns_at, th_at, w_at, v_at = self._offsets

                def column(at: int, dtype: str) -> np.ndarray:
                    width = np.dtype(dtype).itemsize
                    return np.ascontiguousarray(rows[:, at:at + width]).view(dtype)[:, 0]
                t = (column(sec_at, '<i4').astype(float)
                     + column(ns_at, '<u4').astype(float) * 1e-9)
                values = zip(t.tolist(), column(th_at, '<f8').tolist(),
                             column(w_at, '<f8').tolist(), column(v_at, '<f8').tolist())
                for k, sample in zip(np.asarray(sized)[ok].tolist(), values):
                    out[k] = sample
                    fast[k] = True
        for k in np.flatnonzero(~fast).tolist():
            try:
                msg = deserialize_message(raw[k], JointState)
                # The rule replay applies too (the fast path above is its
                # simulator-layout case: stance_leg, wheel; 2 positions, 2 velocities).
                out[k] = inputs.joint_state_sample(msg)
            except Exception:  # noqa: B902 - InputError, or bytes that do not deserialize
                out[k] = None
                continue
            if (out[k] is not None and self._fixed is None and len(msg.name) == 2
                    and tuple(msg.name) == inputs.wire.JOINT_NAMES and len(msg.position) == 2
                    and len(msg.velocity) == 2 and not len(msg.effort)):
                self._learn(msg)
        return out


def _cdr_fixed_bytes(data: bytes, msg: Any) -> Optional[np.ndarray]:
    """
    Return the indices of the bytes of ``data`` (``msg`` serialized) that carry fixed data.

    XCDR1 little endian (encapsulation 0x0001): 4-byte encapsulation header,
    then the fields aligned to their size relative to the payload start.
    The stamp and the four doubles are variable; the encapsulation id, the
    string and sequence lengths and the string bytes are fixed; padding is
    neither (its value is arbitrary).  None if ``data`` is not that layout.
    """
    if data[:2] != b'\x00\x01':
        return None
    fixed: List[int] = [0, 1]
    pos = 0  # payload offset

    def align(n: int) -> None:
        nonlocal pos
        pos += (-pos) % n

    def take(n: int, keep: bool) -> None:
        nonlocal pos
        if keep:
            fixed.extend(range(4 + pos, 4 + pos + n))
        pos += n

    def string(text: str) -> None:
        align(4)
        take(4, True)
        take(len(text.encode()) + 1, True)

    take(8, False)  # stamp
    string(msg.header.frame_id)
    align(4)
    take(4, True)
    for name in msg.name:
        string(name)
    for values in (msg.position, msg.velocity):
        align(4)
        take(4, True)
        if len(values):
            align(8)
            take(8 * len(values), False)
    align(4)
    take(4, True)  # effort: empty
    if not 0 <= len(data) - (4 + pos) < 8:  # at most the trailing alignment
        return None
    return np.asarray(fixed, dtype=np.intp)


MAX_BUFFERED = 20_000
"""Most samples held between two batches (~3 MB raw).  The analyzer flushes every
1000; more pile up only while its analysis falls behind the receiver thread (a fast
simulator on a loaded machine): the excess is dropped and counted in ``overflow``, and
the grid loss detector reports those samples as missing like any other loss."""


class JointStateBuffer:
    """
    Samples (t, theta, wheel_rotation, theta_dot) received and not yet analysed.

    At most :data:`MAX_BUFFERED` of them: a sample that arrives when the buffer
    is full is dropped and counted in ``overflow``.
    Counters: ``received`` (well-formed layout, appended) and ``malformed``
    (dropped by :meth:`take` for a non-finite t, theta or theta_dot, or an
    infinite wheel rotation: :func:`rimless_ros.ros.inputs.sample_is_finite`).
    A JointState not of the documented layout (another publisher on the topic:
    no ``stance_leg`` joint, missing velocity, lengths that differ, empty) is
    ignored and counted in ``layout`` only.
    """

    def __init__(self) -> None:
        """Start empty with zero counters."""
        self.received = 0
        self.malformed = 0
        self.layout = 0
        self.overflow = 0
        self._raw: List[bytes] = []
        self._decoder = RawJointStates()
        self._clear()

    def __len__(self) -> int:
        """Return the number of buffered samples (raw ones not decoded yet included)."""
        return len(self._t) + len(self._raw)

    def append_raw(self, data: bytes) -> None:
        """Append one serialized JointState; decoded (and counted) by :meth:`take`."""
        if len(self) >= MAX_BUFFERED:
            self.overflow += 1
            return
        self._raw.append(data)

    def _decode_raw(self) -> None:
        raw, self._raw = self._raw, []
        for sample in self._decoder.decode(raw):
            if sample is None:
                self.layout += 1  # refused by inputs.joint_state_sample (or undecodable)
                continue
            for column, value in zip(self._columns(), sample):
                column.append(value)
            self.received += 1

    def append(self, msg: Any) -> None:
        """
        Append one JointState (rclpy or duck-typed) sample; no other per-message work.

        The layout is checked by :func:`rimless_ros.ros.inputs.joint_state_sample`
        (the rule ``rimless replay`` applies too); a refused message is counted
        in ``layout`` and ignored.
        """
        if len(self) >= MAX_BUFFERED:
            self.overflow += 1
            return
        try:
            sample = inputs.joint_state_sample(msg)
        except inputs.InputError:
            self.layout += 1
            return
        self._t.append(sample[0])
        self._theta.append(sample[1])
        self._wheel.append(sample[2])
        self._theta_dot.append(sample[3])
        self.received += 1

    def take(self, until: Optional[float] = None) -> Optional[JointStateBatch]:
        """
        Remove and return the finite buffered samples (at t <= ``until`` [s] if given).

        The samples after ``until`` stay buffered, in order.  Returns None when
        no sample is handed out.
        """
        if self._raw:
            self._decode_raw()
        if not self._t:
            return None
        t, theta, wheel, theta_dot = (np.array(c, dtype=float) for c in self._columns())
        self._clear()
        # A foreign publisher may send NaN/inf: such samples are counted and
        # dropped here, in one vectorized test, not per message.
        finite = inputs.sample_is_finite(t, theta, wheel, theta_dot)
        if not finite.all():
            self.malformed += int((~finite).sum())
            t, theta, wheel, theta_dot = (c[finite] for c in (t, theta, wheel, theta_dot))
        if until is not None:
            later = t > until
            if later.any():
                for column, values in zip(self._columns(), (t, theta, wheel, theta_dot)):
                    column.extend(values[later].tolist())
                now = ~later
                t, theta, wheel, theta_dot = t[now], theta[now], wheel[now], theta_dot[now]
        if not t.size:
            return None
        return JointStateBatch(t, theta, wheel, theta_dot)

    def _columns(self) -> Tuple[List[float], ...]:
        return self._t, self._theta, self._wheel, self._theta_dot

    def _clear(self) -> None:
        self._t: List[float] = []
        self._theta: List[float] = []
        self._wheel: List[float] = []
        self._theta_dot: List[float] = []

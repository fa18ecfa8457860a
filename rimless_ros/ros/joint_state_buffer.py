"""
The analyzer's buffer of ``/joint_states`` samples between two vectorized batches.

Pure bookkeeping, used by :class:`rimless_ros.ros.analyzer_node.AnalyzerNode`
and unit-tested without DDS.  :meth:`JointStateBuffer.append` does the only
per-message work (the layout check and four list appends);
:meth:`JointStateBuffer.take` hands the
samples to the pipeline as arrays in arrival order, dropping (and counting)
non-finite ones in one vectorized test, and keeps the samples after a given
sim time for later (an impact first takes the samples of the stance it ends).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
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


MAX_BUFFERED = 20_000
"""Most samples held between two batches.  The analyzer flushes every 1000, so this
bounds the buffer if its owner never takes them: the excess is dropped and counted in
``overflow``, and the grid loss detector reports those samples as missing like any
other loss."""


class JointStateBuffer:
    """
    Samples (t, theta, wheel_rotation, theta_dot) received and not yet analysed.

    At most :data:`MAX_BUFFERED` of them: a sample that arrives when the buffer
    is full is dropped and counted in ``overflow``.
    ``last_time`` is the stamp [s] of the latest sample appended (-inf before
    the first): every sample up to it reaches the analysis (the buffer is
    analysed before every impact and status, and at shutdown).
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
        self.last_time = -math.inf
        self._clear()

    def __len__(self) -> int:
        """Return the number of buffered samples."""
        return len(self._t)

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
        self.last_time = sample[0]
        self.received += 1

    def take(self, until: Optional[float] = None) -> Optional[JointStateBatch]:
        """
        Remove and return the finite buffered samples (at t <= ``until`` [s] if given).

        The samples after ``until`` stay buffered, in order.  Returns None when
        no sample is handed out.
        """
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

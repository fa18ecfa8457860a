"""
The analyzer's buffer of ``/joint_states`` samples between two vectorized batches.

Pure bookkeeping (no rclpy), used by
:class:`rimless_ros.ros.analyzer_node.AnalyzerNode` and unit-tested without DDS.
:meth:`JointStateBuffer.append` does the only per-message work (four list
appends for the simulator's layout); :meth:`JointStateBuffer.take` hands the
samples to the pipeline as arrays in arrival order, dropping (and counting)
non-finite ones in one vectorized test, and keeps the samples after a given
sim time for later (an impact first takes the samples of the stance it ends).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, List, Optional, Tuple

import numpy as np

from rimless_ros.ros import wire

STANCE, WHEEL = wire.JOINT_NAMES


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


class JointStateBuffer:
    """
    Samples (t, theta, wheel_rotation, theta_dot) received and not yet analysed.

    Counters: ``received`` (well-formed layout, appended) and ``malformed``
    (dropped by :meth:`take` for a non-finite t, theta or theta_dot).  A
    JointState without the ``stance_leg`` joint's position and velocity
    (another publisher on the topic) is ignored and counted in neither.
    """

    def __init__(self) -> None:
        """Start empty with zero counters."""
        self.received = 0
        self.malformed = 0
        self._clear()

    def __len__(self) -> int:
        """Return the number of buffered samples."""
        return len(self._t)

    def append(self, msg: Any) -> None:
        """Append one JointState (rclpy or duck-typed) sample; no other per-message work."""
        names = msg.name
        if (len(names) == 2 and names[0] == STANCE and len(msg.velocity) >= 1
                and len(msg.position) >= 2):
            # The simulator's layout (wire.build_joint_state): no list copies.
            pos = msg.position
            self._t.append(wire.stamp_to_seconds(msg.header.stamp))
            self._theta.append(pos[0])
            self._wheel.append(pos[1] if names[1] == WHEEL else math.nan)
            self._theta_dot.append(msg.velocity[0])
        else:
            sample = wire.parse_joint_state(msg)
            if sample is None:
                return
            for column, value in zip(self._columns(), sample):
                column.append(value)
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
        finite = np.isfinite(t) & np.isfinite(theta) & np.isfinite(theta_dot)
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

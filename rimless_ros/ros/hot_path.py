"""
The simulator's per-tick savings: what rclpy would otherwise cost at every wake-up.

At real_time_factor 0 the simulator's timer fires every millisecond and each
wake-up of rclpy's SingleThreadedExecutor rebuilds its wait set (twice per
tick: the callback triggers the executor's guard condition), in Python, over
every waitable of the node; at 200 Hz the wake-ups are most of the cost.
``bench/bench_ros.py`` measures the simulator's CPU per sample against a bare
rclpy publisher; these three helpers are what closed the gap:

* :data:`NO_EVENTS`: publishers without QoS event handlers (two waitables each);
* :func:`plain_callback`: a timer callback whose signature rclpy need not inspect;
* :func:`stamp_fields`: the stamps of a batch of samples converted at once.
"""

from __future__ import annotations

import inspect
from typing import Callable, List, Tuple

import numpy as np
from rclpy.event_handler import PublisherEventCallbacks
from rimless_ros.ros import wire

NO_EVENTS = PublisherEventCallbacks(use_default_callbacks=False)
"""Event callbacks of the simulator's publishers: none.  rclpy's defaults (a warning on an
incompatible QoS or type) add two waitables per publisher to the executor's wait set, rebuilt
at every wake-up (twice per tick); the subscribing node logs the same incompatibility."""


def plain_callback(callback: Callable[[], None]) -> Callable[[], None]:
    """
    Return ``callback`` wrapped in a function with a precomputed, empty signature.

    rclpy's executor calls ``inspect.signature`` on a timer's callback at every
    call (it passes a TimerInfo to a callback that asks for one): about 15 us
    for a bound method, a sizeable share of a 200 Hz tick.  A ``__signature__``
    attribute answers that at once (inspect's documented protocol); the empty
    signature says "no TimerInfo", as the bound method's would.
    """
    def call() -> None:
        callback()
    call.__signature__ = inspect.Signature()  # type: ignore[attr-defined]
    return call


SCALAR_STAMPS = 4
"""Up to this many samples per tick the stamps are converted one by one (cheaper)."""


def stamp_fields(times: np.ndarray) -> Tuple[List[int], List[int]]:
    """
    Return the (sec, nanosec) lists of the stamps ``times`` [s], all at once.

    Rounds to the nearest nanosecond like :func:`wire.seconds_to_stamp_fields`
    (the same float product, rounded half to even).
    """
    if times.size <= SCALAR_STAMPS:  # numpy's per-call overhead exceeds the loop's
        fields = [wire.seconds_to_stamp_fields(t) for t in times.tolist()]
        return [f[0] for f in fields], [f[1] for f in fields]
    total = np.rint(np.asarray(times, dtype=float) * 1e9).astype(np.int64)
    sec, nanosec = np.divmod(total, 1_000_000_000)
    return sec.tolist(), nanosec.tolist()

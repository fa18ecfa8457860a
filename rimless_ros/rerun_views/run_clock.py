"""
One forward ``sim_time`` per recording, whatever the simulator's clock does at a reset.

A reset starts a new run (a new ``run_id``; on rough terrain a new trial).
A simulator that keeps its clock running needs nothing; one that restarts
its clock at 0 would put every run on the same stretch of the time axis,
so that the viewer draws several wheels at one instant.  :class:`RunClock`
maps the simulator's (raw) time to the recording's time: within a run
``t + offset``, and a run whose clock went back starts at the latest time
already logged (the current sim time).  It numbers the runs too: the
``trial`` timeline (sequence 0, 1, ...) is logged next to ``sim_time`` and
``step`` on every entity.

A new run is seen by its ``run_id`` (impacts, status) or, for joint-state
samples that carry none, by their time going back by more than
:data:`RESTART_TOLERANCE`; the two signs of one reset count once.

Samples arrive on their own topic and are sent in batches, so the status
and the first impacts of a new run often come before the last samples of
the run before.  On a clock that runs on, those samples lie before the new
run's start: they keep their time and their trial (a run begins at its
start time, not at the latest time logged), and a sample is compared with
the sample before it, never with the new run's start.  Only a clock that
went back (a start before anything seen) moves the new run to the latest
time logged, once, whichever sign comes first.
"""

from __future__ import annotations

from typing import Any, List, Optional
import weakref

import numpy as np

RESTART_TOLERANCE = 1e-6
"""A joint-state time this far [s] before the previous one is a restarted clock."""

_CLOCKS: 'weakref.WeakKeyDictionary[Any, RunClock]' = weakref.WeakKeyDictionary()


class RunClock:
    """Map raw sim times [s] of successive runs onto one forward timeline; number the runs."""

    def __init__(self) -> None:
        """Start with run 0 at offset 0."""
        self.offset = 0.0
        self.trial = 0
        self.run_id: Optional[str] = None
        self.last_raw = -np.inf
        """Latest raw time seen (samples, impacts, status, events) [s]."""
        self.last_sample_raw = -np.inf
        """Raw time of the latest joint-state sample [s] (a restarted clock: samples go back)."""
        self.last_logged = 0.0
        self.starts: List[float] = [-np.inf]
        """Logged start time of each trial (the first is open)."""
        self._sign: Optional[str] = None  # 'id' or 'jump': the half-seen reset of a restart

    def register(self, rec: Any) -> None:
        """Make this the clock of the recording ``rec`` (:func:`clock_of`)."""
        _CLOCKS[rec] = self

    def _begin(self, t_raw: float) -> bool:
        """
        Start the next trial at raw time ``t_raw`` [s]; return whether the clock went back.

        On a clock that runs on the trial starts at its own time; one that went
        back restarts at the latest time logged.
        """
        self.trial += 1
        restarted = t_raw < self.last_raw - RESTART_TOLERANCE
        if restarted:
            self.offset = self.last_logged - t_raw
        self.starts.append(t_raw + self.offset)
        self.last_raw = max(self.last_raw, t_raw) if not restarted else t_raw
        return restarted

    def new_run(self, run_id: Any, t_raw: float) -> bool:
        """Note a ``run_id`` starting at raw time ``t_raw`` [s]; return whether it is a new run."""
        run_id = str(run_id)
        if run_id == self.run_id:
            return False
        first = self.run_id is None
        self.run_id = run_id
        if first:
            self.last_raw = max(self.last_raw, t_raw)
            return True
        if self._sign == 'jump':
            # The samples' clock already went back for this reset.
            self._sign = None
        else:
            # A restart waits for its samples' jump; a clock that runs on has none.
            self._sign = 'id' if self._begin(t_raw) else None
        return True

    def samples(self, t_raw: np.ndarray) -> np.ndarray:
        """Map time-ordered sample times [s] to the recording's (a run may begin among them)."""
        t_raw = np.asarray(t_raw, dtype=float)
        if len(t_raw) == 0:
            return t_raw
        prev = np.concatenate([[self.last_sample_raw], t_raw[:-1]])
        back = np.flatnonzero(t_raw < prev - RESTART_TOLERANCE)
        out = np.empty_like(t_raw)
        lo = 0
        for k in list(back) + [len(t_raw)]:
            if k > lo:
                out[lo:k] = t_raw[lo:k] + self.offset
                self.last_logged = max(self.last_logged, float(out[k - 1]))
                self.last_sample_raw = float(t_raw[k - 1])
                self.last_raw = max(self.last_raw, self.last_sample_raw)
            if k < len(t_raw):
                if self._sign == 'id':
                    self._sign = None  # the run_id of this reset came first: offset set
                    self.last_raw = float(t_raw[k])
                else:
                    self._sign = 'jump'
                    self._begin(float(t_raw[k]))
                self.last_sample_raw = float(t_raw[k])
            lo = k
        return out

    def at(self, t_raw: float) -> float:
        """Return the logged time [s] of an event of the current run (impact, status, text)."""
        t = float(t_raw) + self.offset
        self.last_logged = max(self.last_logged, t)
        self.last_raw = max(self.last_raw, float(t_raw))
        return t

    def trials(self, t_logged: Any) -> np.ndarray:
        """Return the trial index of each logged time (the trial that had begun by then)."""
        return np.searchsorted(self.starts, np.asarray(t_logged, dtype=float),
                               side='right') - 1


def clock_of(rec: Any) -> Optional[RunClock]:
    """Return the :class:`RunClock` registered for the recording ``rec`` (None if none)."""
    return _CLOCKS.get(rec)

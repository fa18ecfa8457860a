"""
The simulator's driver loop: what one timer tick publishes, as pure bookkeeping.

No rclpy here (the node publishes what this module hands it; unit-tested in
test/test_driver.py without DDS):

* :func:`advance` moves a :class:`Run` from its sim time towards a target
  time: the due grid samples of each stance (in order, through
  :meth:`SampleSchedule.take_range`), then the impact
  (:meth:`HybridSimulator.step`) that ends the stance, as an
  :class:`ImpactRecord` (:func:`impact_record`), and so on.  It stops at the
  end of the run (``halt_time``), at ``max_steps``, and after the tick's impact
  budget (:meth:`SampleSchedule.max_impacts`, so that a slow publish_rate with
  many stances per sample still keeps one tick short);
* :func:`stance_samples`: the joint values of a stance at grid samples
  k0..k0+n-1 (one vectorised sampler call), with their stamps;
* :func:`max_steps_change`: what a new ``max_steps`` does to a run;
* :func:`apply_push`: a ``~/push`` (delta theta_dot) on the stance in progress;
* :class:`StatusGate`: which ``/rimless/status`` values go out (state changes at
  once, plain step/time updates at most every :data:`STATUS_PERIOD` wall seconds,
  none over a message a reader has not acknowledged: :data:`STATUS_ACK_WAIT`).

Impact numbering: impact N is the N-th impact of the run (``Impact.step``,
1-based).  A parameter change requested after impact N takes effect at impact
N + 1: that impact still maps with the old alpha (eq. 2.10, the stance that
ends) and starts the first stance with the new parameters, so its record has
``alpha``/``phi`` = old and ``alpha_next``/``phi_next`` = new.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Callable, Dict, List, Mapping, Optional, Tuple, TypeVar

import numpy as np
from rimless_ros.analysis.records import ImpactRecord
from rimless_ros.model.hybrid import HybridSimulator, Impact, Stance
from rimless_ros.model.params import ParameterError
from rimless_ros.ros.sample_schedule import SampleSchedule


@dataclass
class Run:
    """One run: from the start or a ``~/reset`` to the next reset."""

    run_id: int
    theta_dot0: float
    """Initial rate [rad/s] of the run's first stance."""
    t0: float = 0.0
    """Sim time [s] at which the run started."""
    sim_time: float = 0.0
    """Sim time [s] published so far (/clock); never decreases."""
    prev_stance: Optional[Stance] = None
    """The stance before the current one: after a publish_rate change the new grid can have
    instants in it that are not published yet."""
    stopped_reason: Optional[str] = None
    """Why the run holds (max_steps), None while it may advance."""


@dataclass(frozen=True)
class Samples:
    """Joint values at consecutive grid samples (lists: one message per sample)."""

    sec: List[int]
    nanosec: List[int]
    theta: List[float]
    """Stance-leg angle theta [rad]."""
    wheel: List[float]
    """Accumulated wheel rotation [rad]."""
    theta_dot: List[float]
    """theta_dot [rad/s]."""


def stamp_fields(times: np.ndarray) -> tuple:
    """Return the (sec, nanosec) lists of ``times`` [s], rounded to the nearest nanosecond."""
    total = np.rint(np.asarray(times, dtype=float) * 1e9).astype(np.int64)
    sec, nanosec = np.divmod(total, 1_000_000_000)
    return sec.tolist(), nanosec.tolist()


def stance_samples(stance: Stance, k0: int, n: int, rate: float) -> Samples:
    """Return ``stance`` at the grid samples k0..k0+n-1, stamped k / ``rate`` [s]."""
    times = np.arange(k0, k0 + n) / rate
    sec, nanosec = stamp_fields(times)
    theta, wheel, theta_dot = (np.atleast_1d(x).tolist() for x in stance.sample_joint(times))
    return Samples(sec, nanosec, theta, wheel, theta_dot)


def impact_record(impact: Impact, ended: Stance, sim: HybridSimulator,
                  run_id: int) -> ImpactRecord:
    """Return the record of ``impact``: m, l, g of the stance ``ended`` and of the next one."""
    nxt = sim.params
    p = ended.params
    return ImpactRecord(impact=impact, mass=p.mass, leg_length=p.leg_length, gravity=p.gravity,
                        model=sim.model, run_id=run_id, mass_next=nxt.mass,
                        leg_length_next=nxt.leg_length, gravity_next=nxt.gravity)


def max_steps_reason(max_steps: int) -> str:
    """Return the stopped reason of a run held at impact ``max_steps``."""
    return f'stopped: max_steps = {max_steps} reached'


def advance(sim: HybridSimulator, schedule: SampleSchedule, run: Run, t_target: float,
            target_k: int, max_steps: int,
            publish_samples: Callable[[Stance, int, int], None],
            publish_impact: Callable[[ImpactRecord], None]) -> int:
    """
    Publish grid samples k <= ``target_k`` and impacts up to sim time ``t_target`` [s].

    ``publish_samples(stance, k0, n)`` gets the due samples of each stance,
    ``publish_impact(record)`` each impact, in time order.  Moves
    ``run.sim_time`` to where the run got (never back) and sets
    ``run.stopped_reason`` at ``max_steps`` (0 = unlimited).  Returns the
    number of impacts.
    """
    rate = schedule.rate
    # After a publish_rate change the next grid instants can lie before the
    # current sim time: sim time (and /clock) never goes back.
    t_target = max(t_target, run.sim_time)

    def publish_stance(stance: Stance, last_k: int) -> None:
        k0, n = schedule.take_range(last_k, stance.t_end)
        if n:
            publish_samples(stance, k0, n)

    if run.prev_stance is not None:
        publish_stance(run.prev_stance, target_k)  # new-grid instants of the ended stance
    impacts_left = schedule.max_impacts()
    impacts = 0
    while True:
        halt = sim.halt_time
        if t_target >= halt:
            t_target = halt
            target_k = min(target_k, math.floor(halt * rate))
        stance = sim.stance
        publish_stance(stance, target_k)
        if t_target < stance.t_end or sim.done:
            break
        run.prev_stance = stance
        impact = sim.step()
        if impact is None:
            break
        impacts += 1
        publish_impact(impact_record(impact, stance, sim, run.run_id))
        if max_steps and sim.step_index >= max_steps:
            run.stopped_reason = max_steps_reason(max_steps)
            t_target = impact.time
            break
        impacts_left -= 1
        if impacts_left <= 0 and t_target > impact.time:
            # Many stances per sample (a slow publish_rate): the rest next tick,
            # so that one tick stays within SampleSchedule's wall budget.
            t_target = impact.time
            break
    run.sim_time = t_target
    return impacts


def max_steps_change(run: Run, step: int, max_steps: int) -> bool:
    """
    Apply a new ``max_steps`` to ``run`` at impact ``step``; return True if it resumes.

    Set to or below the current step, the run stops here (not after one
    more impact); raised on a stopped run, the run continues from the impact
    where it stopped (the caller re-anchors the clock: no jump of sim time).
    """
    if max_steps and step >= max_steps:
        run.stopped_reason = max_steps_reason(max_steps) + (
            f' (lowered at step {step})' if step > max_steps else '')
        return False
    if run.stopped_reason:
        run.stopped_reason = None
        return True
    return False


def status_values(sim: HybridSimulator, run: Run, paused: bool, trial: int,
                  settings: Mapping[str, Any]) -> Dict[str, Any]:
    """
    Return the values of ``/rimless/status`` (:data:`rimless_ros.ros.wire.STATUS_KEYS`).

    alpha ... gravity are those of the stance in progress, pending_* the
    requested ones taking effect at the next impact; ``trial`` counts resets.
    """
    p = sim.params
    pending = sim.pending_params
    reason = sim.reason if sim.done else (run.stopped_reason or (
        'paused' if paused else 'walking'))
    return {'status': sim.status, 'reason': reason, 'step': sim.step_index,
            'time': run.sim_time, 'alpha': p.alpha, 'phi': p.phi, 'mass': p.mass,
            'leg_length': p.leg_length, 'gravity': p.gravity, 'model': sim.model,
            'theta_dot0': run.theta_dot0, 'paused': paused, 'run_id': run.run_id,
            'pending_alpha': pending.alpha if pending else None,
            'pending_phi': pending.phi if pending else None,
            'terrain_sigma': settings['terrain_sigma'], 'terrain_phi_mean': settings['phi'],
            'terrain_seed': settings['terrain_seed'], 'trial': trial}


def apply_push(sim: HybridSimulator, run: Run, delta: Any) -> Tuple[Optional[Dict[str, float]],
                                                                    str]:
    """
    Push the stance in progress by ``delta`` [rad/s] at the run's sim time; return (record, text).

    The push acts at once at ``run.sim_time`` (also while paused or held at
    max_steps: it then shows when the run goes on) through
    :meth:`HybridSimulator.push`; the limits are the model's (finite, the leg
    force stays >= 0 at the push).  ``record`` (None if refused) holds the
    :data:`rimless_ros.ros.wire.PUSH_FIELDS`; ``text`` is the /rosout line, a
    one-line reason when refused (no state change then).  "stance k" is the
    stance that began at impact k (0: the run's first) and ends at impact k + 1.
    """
    if isinstance(delta, bool) or not isinstance(delta, (int, float)):
        return None, f'push refused: data must be a number of rad/s, got {delta!r}'
    t, k = run.sim_time, sim.step_index
    try:
        after = sim.push(t, float(delta))
    except ParameterError as exc:
        return None, f'push refused: {exc}; no state change'
    theta_dot = after.theta_dot0 - float(delta)
    record = {'stance': float(k), 'time': t, 'delta': float(delta), 'theta': after.theta0,
              'theta_dot_before': theta_dot, 'theta_dot_after': after.theta_dot0,
              'run_id': float(run.run_id)}
    text = (f'push of {float(delta):+.6g} rad/s at t = {t:.6g} s (stance {k}, ends at impact '
            f'{k + 1}): theta = {after.theta0:.6g} rad, theta_dot {theta_dot:.6g} -> '
            f'{after.theta_dot0:.6g} rad/s')
    if sim.done:
        text += f'; {sim.reason}'
    return record, text


STATUS_PERIOD = 0.1
"""Wall seconds [s] between two ``/rimless/status`` messages that differ only in step and
time (at most 10 Hz)."""

STATUS_ACK_WAIT = 1.0
"""Wall seconds [s] a status waits at most for every reader to acknowledge the previous one:
a latched depth-1 writer that replaces a sample a reader has not acknowledged yet (a late
joiner such as ``ros2 topic echo --once`` still fetching it) makes that reader report a lost
message.  A reader that never acknowledges (a stopped process) cannot stall the status: while
it stays matched (until DDS drops it when its participant's lease expires), each status goes
out at most this long after the previous one, i.e. at least one status per second."""

T = TypeVar('T')


class StatusGate:
    """
    Decide which ``/rimless/status`` values to publish, and when.

    Values go out only when every reader has acknowledged the previous message
    (``acked``) or it is :data:`STATUS_ACK_WAIT` s old; then a change of
    anything but ``step`` and ``time`` (status, reason, paused, run_id,
    parameters, pending values, terrain, trial) at once, a plain step/time
    update only if the last message is at least ``period`` s old.  Values not
    sent are held until :meth:`release`: a held change keeps its own step and
    time (a reset's status tells where the new run starts) unless a newer
    change replaces it; a held plain update is replaced by the latest one.
    Times are wall seconds [s].  :meth:`send` is the publishing path: it asks
    for the acknowledgement last, right before the write (see there).
    """

    def __init__(self, period: float = STATUS_PERIOD, ack_wait: float = STATUS_ACK_WAIT) -> None:
        """Let the first values through."""
        self.period = period
        self.ack_wait = ack_wait
        self._held: Optional[Dict[str, Any]] = None
        self._sent: Optional[tuple] = None  # the key of the last values sent
        self._wall = -math.inf

    @staticmethod
    def _key(values: Mapping[str, Any]) -> tuple:
        return tuple((k, v) for k, v in values.items() if k not in ('step', 'time'))

    @property
    def pending(self) -> bool:
        """Tell whether values are held."""
        return self._held is not None

    def hold(self, values: Mapping[str, Any]) -> None:
        """Take the latest ``values`` (held until :meth:`release` lets them out)."""
        key = self._key(values)
        held = self._held
        if held is None or key != self._key(held) or key == self._sent:
            self._held = dict(values)

    def offer(self, values: Mapping[str, Any], now: float,
              acked: bool = True) -> Optional[Dict[str, Any]]:
        """Take the latest ``values``; return what to publish now (then sent), or None."""
        self.hold(values)
        return self.release(now, acked)

    def _may_replace(self, now: float, acked: bool) -> bool:
        """Tell whether the last message may be replaced at ``now``: acknowledged, or too old."""
        return acked or now - self._wall >= self.ack_wait

    def due(self, now: float, acked: bool = True) -> Optional[Dict[str, Any]]:
        """Return the held values if they may go out at ``now``, else None (nothing sent)."""
        held = self._held
        if held is None or not self._may_replace(now, acked):
            return None
        if self._key(held) == self._sent and now - self._wall < self.period:
            return None
        return held

    def release(self, now: float, acked: bool = True) -> Optional[Dict[str, Any]]:
        """Return the held values if they may go out at ``now`` (then sent), else None."""
        held = self.due(now, acked)
        if held is not None:
            self._held, self._sent, self._wall = None, self._key(held), now
        return held

    def send(self, now: float, acked: Callable[[], bool], encode: Callable[[Dict[str, Any]], T],
             publish: Callable[[T], None]) -> bool:
        """
        Publish the held values through ``publish(encode(values))`` if they may go out now.

        ``acked()`` (every reader has acknowledged the last message) is asked
        before encoding and once more after it, as the last step before
        ``publish``.  A reader that matches before that last ask is seen by it
        (Fast DDS adds the reader under the writer's lock, together with the
        heartbeat that announces the kept sample to it), so the values stay
        held until that reader has the kept sample; a reader that matches
        after the write gets the new sample only.  What is left is a match in
        the microseconds between the last ask and the write (docs/ros.md).
        Returns True if published.
        """
        if self._held is None:
            return False
        values = self.due(now, acked())
        if values is None:
            return False
        data = encode(values)
        if not self._may_replace(now, acked()):
            return False  # a reader matched while encoding: held for it
        publish(data)
        self.release(now)  # the values just published: now the last sent
        return True

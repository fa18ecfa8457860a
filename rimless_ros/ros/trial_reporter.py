"""
The analyzer's terrain reporting: slope per stance, trials, falls, online MFPT vs the chain.

Glue between the analyzer node and :mod:`rimless_ros.analysis.trial_stats`
(docs/metastability.md, "ROS"):

* ``/rimless/terrain/slope`` (std_msgs/Float64): the slope phi [rad] of
  every stance, published when it begins (``phi_next`` of each impact; the
  first stance's from the status of a new run);
* ``/rimless/trials`` (diagnostic_msgs/DiagnosticStatus, latched): after
  every impact and fall while the terrain is on, KeyValues
  :data:`TRIAL_KEYS`: trials, completed, the running forward-impact count of
  the trial in progress (``steps``) and since start (``total_steps``; of
  them ``received`` = forward impacts already seen by the analyzer), falls
  by mode, ``last_fall``, the online MFPT with its 95 % interval and the
  chain's prediction (``mfpt_chain`` from the gait of phi_bar,
  ``mfpt_chain_start`` from the trials' actual start rate theta_dot0,
  ``mfpt_lambda2``, the QSD band of q = K^-/(m g l)) and ``sample_time``,
  the stamp [s] of the latest ``/joint_states`` sample received (republished
  when it moves, at most every 0.25 s: ``rimless demo`` waits for it before
  a reset, so that the recording holds every sample of the trial).

The chain is solved once per (alpha, phi_bar, sigma, model, theta_dot0 /
omega) in a worker thread (0.1-1 s for 1000 cells), never in a callback;
results are cached.  Until it is ready the chain keys are empty.
"""

from __future__ import annotations

from concurrent.futures import Future, ThreadPoolExecutor
import math
import time
from typing import Any, Callable, Dict, List, Optional, Tuple

from rimless_ros.analysis.trial_stats import chain_prediction, q_of_rate, TrialStats
from rimless_ros.model.params import ParameterError
from rimless_ros.ros import topics
from rimless_ros.ros.wire import kv_text

TRIAL_KEYS = (
    'trials', 'completed', 'steps', 'total_steps', 'received', 'falls_roll_back', 'falls_rest',
    'falls_lift_off', 'last_fall', 'mfpt_online', 'mfpt_ci_lo', 'mfpt_ci_hi', 'mfpt_chain',
    'mfpt_chain_start', 'mfpt_chain_error', 'mfpt_lambda2', 'chain_no_apex', 'chain_lift_off',
    'q_eq', 'qsd_q05', 'qsd_q95', 'alpha', 'phi_bar', 'sigma', 'model',
    'theta_dot0', 'run_id', 'chain_error', 'sample_time')
"""KeyValue keys of ``/rimless/trials`` (empty value = not known yet)."""

SETTLE_AFTER = 2.0
"""Wall seconds after which a status fall is decided without its missing impacts."""

MAX_EARLY = topics.IMPACT_HISTORY.depth
"""Most impacts kept for drawing while the terrain law is not known yet: the latched
history a new subscriber receives before the first status (1000)."""

LawKey = Tuple[float, float, float, str, float]
"""(alpha, phi_bar, sigma, model, theta_dot0 / omega) of a chain prediction."""


def _float(values: Dict[str, str], key: str) -> Optional[float]:
    try:
        value = float(values.get(key, ''))
    except ValueError:
        return None
    return value if math.isfinite(value) else None


class TrialReporter:
    """Feed impacts and status into :class:`TrialStats`; publish slope and trial records."""

    def __init__(self, node: Any, sink: Optional[Callable[[], Any]] = None,
                 sample_time: Optional[Callable[[], float]] = None) -> None:
        """
        Create the publishers on ``node``; ``sink()`` returns the Rerun logger or None.

        ``sample_time()``: the stamp [s] of the latest joint-state sample received.
        """
        from diagnostic_msgs.msg import DiagnosticStatus
        from std_msgs.msg import Float64
        self._node = node
        self._sink = sink or (lambda: None)
        self._sample_time = sample_time or (lambda: -math.inf)
        self._published_sample_time = -math.inf
        self._view: Any = None
        self._float, self._diag = Float64, DiagnosticStatus
        self._slope_pub = node.create_publisher(Float64, topics.TERRAIN_SLOPE.name,
                                                topics.TERRAIN_SLOPE.qos())
        self._trials_pub = node.create_publisher(DiagnosticStatus, topics.TRIALS.name,
                                                 topics.TRIALS.qos())
        self.stats = TrialStats()
        self._law: Dict[str, Any] = {}
        self._key: Optional[LawKey] = None
        self._cache: Dict[LawKey, Dict[str, Any]] = {}
        self._pending: Dict[LawKey, Future] = {}
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix='rimless_chain')
        self._run_id: Optional[str] = None
        self._last_time = 0.0
        self._status: Dict[str, str] = {}
        self._early: List[Any] = []  # impacts received before the first terrain status
        self._pending_fall: Tuple[Any, float] = (None, 0.0)  # (pending fall, since [s])
        self._published_chain = False  # the record with the chain's prediction went out
        from rclpy.clock import Clock, ClockType
        # Publish once the worker has solved the chain, also after the last fall.
        node.create_timer(0.25, self._poll, clock=Clock(clock_type=ClockType.STEADY_TIME))

    # -- inputs -------------------------------------------------------------
    def on_status(self, values: Dict[str, str]) -> None:
        """Take the terrain law from ``/rimless/status``; record a rest / flight fall."""
        sigma = _float(values, 'terrain_sigma') or 0.0
        run_id = values.get('run_id', '')
        self._last_time = _float(values, 'time') or self._last_time
        if sigma > 0.0:
            self._set_law(values, sigma)
        elif self._early:
            # A run without terrain: the impacts kept for drawing its terrain never
            # will be (memory: without this they stayed, MAX_EARLY records).
            self._early = []
        if run_id and run_id != self._run_id:
            self._run_id = run_id
            phi = _float(values, 'phi')
            if phi is not None and (_float(values, 'step') or 0.0) == 0.0:
                self._publish_slope(phi)  # the first stance's slope
        if not self._law or not run_id.isdigit():
            return
        trial = self.stats.on_status(int(run_id), values.get('status', ''),
                                     int(_float(values, 'step') or 0))
        if trial is not None:
            self._on_fall(trial)
        self.publish()

    def on_impact(self, record: Any) -> None:
        """Count one impact (``ImpactRecord``); publish the next stance's slope."""
        impact = record.impact
        self._publish_slope(impact.phi_next)
        self._last_time = max(self._last_time, impact.time)
        view = self._terrain_view()
        if view is not None:
            self._draw(view, record)
        elif not self._law and len(self._early) < MAX_EARLY:
            # Impacts from the latched history can arrive before the first
            # status: drawn once the status tells that the terrain is on.
            self._early.append(record)
        trial = self.stats.on_impact(int(record.run_id), impact.step,
                                     impact.direction == 'forward')
        if trial is not None:
            self._on_fall(trial)
        if self._law:
            self.publish()

    @staticmethod
    def _draw(view: Any, record: Any) -> None:
        """Log one impact on the Rerun terrain view (the first stance's slope at step 1)."""
        impact = record.impact
        if impact.step == 1:
            view.stance(impact.time - impact.period, 0, impact.phi)
        omega2 = record.gravity / record.leg_length
        view.impact(impact.time, impact.step, impact.theta_dot_minus ** 2 / (2.0 * omega2),
                    impact.phi_next)

    def reset(self) -> None:
        """Forget the trials (the analyzer's ~/reset); the chain cache is kept."""
        self.stats = TrialStats()

    def close(self) -> None:
        """Stop the worker thread (a running solve finishes in the background)."""
        self._worker.shutdown(wait=False, cancel_futures=True)

    def _poll(self) -> None:
        """Timer: settle a status fall whose impacts never came; publish a new prediction."""
        cur = self.stats.current
        pending = cur.pending if cur is not None and cur.fall is None else None
        if pending != self._pending_fall[0]:
            self._pending_fall = (pending, time.monotonic())
        elif pending is not None and time.monotonic() - self._pending_fall[1] > SETTLE_AFTER:
            trial = self.stats.settle()
            if trial is not None:
                self._on_fall(trial)
                self.publish()
        if self._law and ((not self._published_chain and self.prediction())
                          or self._sample_time() != self._published_sample_time):
            self.publish()

    # -- chain ----------------------------------------------------------------
    def _set_law(self, values: Dict[str, str], sigma: float) -> None:
        alpha, phi_bar = _float(values, 'alpha'), _float(values, 'terrain_phi_mean')
        g, ell = _float(values, 'gravity'), _float(values, 'leg_length')
        rate = _float(values, 'theta_dot0')
        if None in (alpha, phi_bar, g, ell, rate):
            return
        omega = math.sqrt(g / ell)
        model = values.get('model', 'nonlinear')
        key: LawKey = (alpha, phi_bar, sigma, model, rate / omega)
        self._law = {'alpha': alpha, 'phi_bar': phi_bar, 'sigma': sigma, 'model': model,
                     'theta_dot0': rate}
        self._status = values
        view = self._terrain_view()
        if view is not None:
            for early in self._early:
                self._draw(view, early)
        self._early = []
        if key == self._key:
            return
        self._key = key
        self._published_chain = False
        if key not in self._cache and key not in self._pending:
            q0 = q_of_rate(rate, alpha, omega)
            self._pending[key] = self._worker.submit(self._solve, key, q0)

    def _solve(self, key: LawKey, q0: float) -> Dict[str, Any]:
        """Worker thread: the chain's prediction for ``key`` (or the reason it has none)."""
        alpha, phi_bar, sigma, model, _ = key
        try:
            return chain_prediction(alpha, phi_bar, sigma, model, q0=q0)
        except ParameterError as exc:
            return {'chain_error': str(exc)}

    def prediction(self) -> Dict[str, Any]:
        """Return the chain's prediction for the current law ({} while it is being solved)."""
        key = self._key
        if key is None:
            return {}
        if key not in self._cache:
            future = self._pending.get(key)
            if future is None or not future.done():
                return {}
            self._cache[key] = future.result()
            del self._pending[key]
            view = self._terrain_view()
            band = self._cache[key]
            if view is not None and 'qsd_q05' in band:
                view.set_band(band['q_eq'], band['qsd_q05'], band['qsd_q95'])
        return self._cache[key]

    # -- outputs --------------------------------------------------------------
    def values(self) -> Dict[str, Any]:
        """Return the current record of ``/rimless/trials``: trial statistics, chain, law."""
        out: Dict[str, Any] = dict(self.stats.summary())
        out.update(self.prediction())
        out.update(self._law)
        out['run_id'] = self._run_id
        t = self._sample_time()
        out['sample_time'] = t if math.isfinite(t) else None
        return out

    def publish(self) -> None:
        """Publish ``/rimless/trials`` (latched) with the current values."""
        from diagnostic_msgs.msg import KeyValue
        values = self.values()
        self._published_chain = bool(values.get('mfpt_chain') or values.get('chain_error'))
        self._published_sample_time = self._sample_time()
        msg = self._diag()
        msg.name = 'rimless trials'
        msg.hardware_id = 'rimless_ros'
        msg.level = self._diag.OK
        online, chain = values.get('mfpt_online'), values.get('mfpt_chain')
        msg.message = (f'{values["completed"]} trials fell; MFPT online '
                       f'{kv_text(online)} vs chain {kv_text(chain)} forward impacts')
        msg.values = [KeyValue(key=k, value=kv_text(values.get(k))) for k in TRIAL_KEYS]
        self._trials_pub.publish(msg)

    def _publish_slope(self, phi: float) -> None:
        self._slope_pub.publish(self._float(data=float(phi)))

    def _on_fall(self, trial: Any) -> None:
        values = self.values()
        text = (f'trial {len(self.stats.completed)} (run {trial.run_id}) fell: {trial.fall} '
                f'after {trial.steps} forward impacts; MFPT online '
                f'{kv_text(values.get("mfpt_online"))}, chain '
                f'{kv_text(values.get("mfpt_chain_start"))}')
        self._node.get_logger().info(text)
        view = self._terrain_view()
        if view is not None:
            view.fall(self._last_time, trial.steps, trial.fall, trial.steps,
                      values.get('mfpt_online'), values.get('mfpt_chain_start'))

    def _terrain_view(self) -> Any:
        """Return the Rerun terrain view on the analyzer's recording (None without Rerun)."""
        if self._view is None:
            if not self._law:
                return None  # no terrain: nothing to add to the recording
            sink = self._sink()
            rec = getattr(sink, 'recording', None)
            if rec is None:
                return None
            from rimless_ros.rerun_views.terrain_view import TerrainView
            self._view = TerrainView(rec, self._status)
        return self._view

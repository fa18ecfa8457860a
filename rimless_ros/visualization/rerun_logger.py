"""
Rerun logging of a walking rimless wheel and of its online stability analysis.

Pure module (rerun-sdk, numpy and the rimless core; no ROS).  The analyzer
node and the bag replay feed one :class:`RerunLogger` with joint states,
impacts, status and events; the logger owns one private
:class:`rerun.RecordingStream` (never the global one), so several loggers can
coexist in one process.

Timelines: ``sim_time`` (duration, seconds of simulated time) and ``step``
(sequence: the number of impacts so far, i.e. the index i of the paper).

Entities (x horizontal downhill, z up; Rerun's 2D views point y down, so the
2D entities hold (x, -z)):

* ``/world/ground``, ``/world/wheel/{spokes,stance_leg,marker_spoke,hub,foot}``,
  ``/world/hub_path``: the wheel walking down the slope; ``/world/hub_frame``
  is a transform to the hub, the origin of the close-up view that follows
  the wheel.  The stance foot
  moves only at impacts (:func:`rimless_ros.core.hybrid.next_foot`); the hub is
  foot + l (sin(theta), cos(theta)); spoke k points from the hub along
  -(sin(theta - k alpha), cos(theta - k alpha)), k = 0..n-1, n = round(2 pi /
  alpha), k = 0 is the stance leg; ``marker_spoke`` is the body-fixed spoke
  at wheel rotation theta + wheel_offset, so the rolling is visible;
* ``/phase/trajectory``: (theta, theta_dot / omega) trail (paper's Fig. 3);
* ``/plots/angle/{theta,theta_dot}``, ``/plots/energy/{kinetic,potential,
  linearized,nonlinear}``: time series; linearized is E(x) of eq. (3.03),
  flat during a stance and jumping at impacts (Fig. 4);
* ``/stability/step_error/{minus,plus}``: log10 |Delta theta_dot^-/+| per
  step (Fig. 5; Rerun has no log axis, so the value is log10 of the
  magnitude in rad/s), ``/stability/gain/{r_bar,q_bar,eigenvalue}/{estimate,
  secant,theory}`` (eqs. 2.14, 4.12, 4.13: cos(alpha), cos(alpha),
  cos^2(alpha)), ``/stability/period/{measured,theory}`` (T*, eq. 6.01 or the
  exact nonlinear period);
* ``/events``: text log of parameter changes, gait status, lost steps (gaps)
  and analysis events.

Joint states are buffered in numpy arrays and sent in batches with
:meth:`rerun.RecordingStream.send_columns` (a few microseconds per sample
amortized, see ``bench/bench_rerun.py``; in grpc mode also at least every
:data:`GRPC_MAX_LATENCY` s).  Each sample is drawn with the foot of the
stance it belongs to, looked up by its time among the impacts; an impact
that arrives after samples later than it were already sent re-sends the
geometry of those samples with the corrected foot (the later row wins in
Rerun's latest-at queries).

Shutdown: the owner (node, CLI, replay) must call :meth:`RerunLogger.close`
from its shutdown path (after catching KeyboardInterrupt /
ExternalShutdownException, or in a SIGTERM handler); close() flushes and
writes the .rrd footer so that ``rerun rrd verify`` passes.  An atexit hook
calls close() as a safety net.  Nothing here serves on the network: the
``grpc`` mode connects to a viewer (default ``rerun+http://127.0.0.1:9876/proxy``).
"""

from __future__ import annotations

import atexit
import math
import os
import time
from typing import Any, Dict, List, Optional
import weakref

import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb

from rimless_ros.core import theory
from rimless_ros.core.hybrid import initial_foot, next_foot
from rimless_ros.core.params import WheelParams
from rimless_ros.core.pipeline import params_from_status
from rimless_ros.core.step_analysis import energies as stance_energies, Theory

MODES = ('off', 'file', 'grpc')
DEFAULT_GRPC_URL = 'rerun+http://127.0.0.1:9876/proxy'
DEFAULT_BATCH_SIZE = 2048
GRPC_FLUSH_TIMEOUT = 2.0
"""Longest wait [s] of close() for an unreachable viewer (Rerun adds ~5 s on disconnect)."""
GRPC_MAX_LATENCY = 0.1
"""Longest wall time [s] a joint-state sample waits in the buffer in grpc mode."""
HUB_PATH_POINTS_PER_STANCE = 16
"""Hub-path points kept per stance (the arc is smooth; more only costs file size)."""
MAX_SEGMENTS = 256
"""Stances remembered for looking up the foot of buffered or re-sent samples."""
RESEND_WINDOW = 1024
"""Samples kept after sending, to redraw them when an impact record arrives late."""
HUB_PATH_STANCES = 64
"""Number of most recent stances whose hub arcs are drawn (bounds file growth)."""

# Colours (RGB): one palette for the live recording and the figures.
RED = (220, 50, 47)
BLUE = (38, 139, 210)
GREEN = (80, 160, 60)
ORANGE = (230, 140, 20)
VIOLET = (140, 90, 200)
GREY = (150, 150, 150)
DARK = (60, 60, 60)
BROWN = (140, 100, 60)

LEVELS = {'walking': 'INFO', 'at_rest': 'WARN', 'flight': 'ERROR'}

ENERGY_KEYS = ('kinetic', 'potential', 'potential_linearized', 'linearized', 'nonlinear')
"""Energies logged under ``/plots/energy/`` [J]."""
ENERGY_ALIASES = {'energy_linearized': 'linearized', 'energy_nonlinear': 'nonlinear'}
"""Keys of :func:`rimless_ros.core.step_analysis.energies` mapped to :data:`ENERGY_KEYS`."""


def to_view(x: Any, z: Any) -> np.ndarray:
    """Return world (x, z) [m] as Rerun 2D coordinates (x, -z) (Rerun's y points down)."""
    return np.stack([np.asarray(x, dtype=float), -np.asarray(z, dtype=float)], axis=-1)


_STRIP2D_TYPE = rr.components.LineStrip2DBatch._ARROW_DATATYPE


def strips_array(points: np.ndarray) -> pa.Array:
    """
    Return equal-length 2D line strips (S, P, 2) as the Arrow array of LineStrip2D.

    Rerun's own numpy path builds the offsets in a Python loop over strips;
    with P fixed the offsets are an arange, so this keeps the batch path
    vectorized (the dominant cost of a flush otherwise).
    """
    points = np.ascontiguousarray(points, dtype=np.float32)
    count, per = points.shape[0], points.shape[1]
    value_type = _STRIP2D_TYPE.value_type
    flat = pa.array(points.reshape(-1), type=value_type.value_type)
    inner = pa.FixedSizeListArray.from_arrays(flat, type=value_type)
    offsets = pa.array(np.arange(0, (count + 1) * per, per, dtype=np.int32))
    return pa.ListArray.from_arrays(offsets, inner, type=_STRIP2D_TYPE)


def spoke_count(alpha: float) -> int:
    """Return the number of drawn spokes n = round(2 pi / alpha) (at least 2)."""
    return max(2, int(round(2.0 * math.pi / alpha)))


def wheel_geometry(theta: np.ndarray, wheel_rotation: np.ndarray, foot_x: np.ndarray,
                   foot_z: np.ndarray, alpha: np.ndarray, leg_length: np.ndarray,
                   n: int) -> Dict[str, np.ndarray]:
    """
    Return hub, spoke ends and marker spoke of the wheel, in world coordinates [m].

    hub = foot + l (sin(theta), cos(theta)); spoke k ends at
    hub - l (sin(theta - k alpha), cos(theta - k alpha)), k = 0..n-1 (k = 0
    is the stance leg, ending at the foot); the marker spoke is body-fixed at
    angle ``wheel_rotation`` from the downward vertical.  All inputs are
    arrays of one length (one value per sample).
    """
    theta = np.asarray(theta, dtype=float)
    hub_x = foot_x + leg_length * np.sin(theta)
    hub_z = foot_z + leg_length * np.cos(theta)
    k = np.arange(n, dtype=float)
    angles = theta[:, None] - k[None, :] * np.asarray(alpha, dtype=float).reshape(-1, 1)
    ell = np.asarray(leg_length, dtype=float).reshape(-1, 1)
    end_x = hub_x[:, None] - ell * np.sin(angles)
    end_z = hub_z[:, None] - ell * np.cos(angles)
    mark_x = hub_x - leg_length * np.sin(wheel_rotation)
    mark_z = hub_z - leg_length * np.cos(wheel_rotation)
    return {'hub_x': hub_x, 'hub_z': hub_z, 'end_x': end_x, 'end_z': end_z,
            'mark_x': mark_x, 'mark_z': mark_z}


class _Segment:
    """One stance as seen by the logger: start time, foot, parameters, step count."""

    __slots__ = ('t0', 'foot_x', 'foot_z', 'params', 'step', 'model', 'theta_start')

    def __init__(self, t0: float, foot_x: float, foot_z: float, params: WheelParams,
                 step: int, model: str, theta_start: float) -> None:
        self.t0 = t0
        self.theta_start = theta_start
        self.foot_x = foot_x
        self.foot_z = foot_z
        self.params = params
        self.step = step
        self.model = model


class RerunLogger:
    """
    Log joint states, impacts, analysis and events of a rimless wheel to Rerun.

    Parameters
    ----------
    mode:
        ``'off'`` (every call is a no-op), ``'file'`` (``target`` is the .rrd
        path) or ``'grpc'`` (``target`` is a viewer URL, default
        :data:`DEFAULT_GRPC_URL`).
    target:
        File path or URL (see ``mode``).
    application_id, recording_id:
        Rerun identifiers of the recording.
    batch_size:
        Joint-state samples buffered before one ``send_columns`` (>= 1).
    params, model:
        Optional parameters and stance model of the first stance, so that the
        wheel is drawn before the first impact arrives (otherwise taken from
        :meth:`log_status` or the first impact).

    """

    def __init__(self, mode: str = 'file', target: Optional[str] = None,
                 application_id: str = 'rimless_ros', recording_id: Optional[str] = None,
                 batch_size: int = DEFAULT_BATCH_SIZE, params: Optional[WheelParams] = None,
                 model: str = 'nonlinear') -> None:
        """Open the recording (see the class docstring); raise ValueError on bad input."""
        if mode not in MODES:
            raise ValueError(f'rerun mode must be one of {" | ".join(MODES)}, got {mode!r}')
        if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
            raise ValueError(f'batch_size must be an integer >= 1, got {batch_size!r}')
        self.mode = mode
        self.batch_size = batch_size
        # A live viewer should not wait for a full batch: flush at least every
        # max_latency seconds of wall time (grpc only; files need no latency bound).
        self.max_latency: Optional[float] = GRPC_MAX_LATENCY if mode == 'grpc' else None
        self._last_flush = time.monotonic()
        self.closed = False
        self._rec: Optional[rr.RecordingStream] = None
        if mode == 'off':
            return
        if mode == 'file':
            target = check_rrd_path(target)
        else:
            target = _check_grpc_url(target)
        self.target = target
        rec = rr.RecordingStream(application_id, recording_id=recording_id,
                                 make_default=False, make_thread_default=False)
        blueprint = default_blueprint(params, model)
        if mode == 'file':
            save_recording(rec, target, blueprint)
        else:
            rec.connect_grpc(target, default_blueprint=blueprint)
        rec.set_log_time_enabled(False)
        self._rec = rec
        self._reset_state()
        self._params: Optional[WheelParams] = params
        self._model = model
        self._blueprint_params: Optional[WheelParams] = params
        self._log_styles()
        if params is not None:
            self._start_run(params, model)
        # Safety net only: the owner calls close() from its shutdown path.
        ref = weakref.ref(self)

        def _close_at_exit() -> None:
            logger = ref()
            if logger is not None:
                logger.close()
        self._atexit_hook = _close_at_exit
        atexit.register(_close_at_exit)

    # ------------------------------------------------------------------
    # state
    # ------------------------------------------------------------------

    def _reset_state(self) -> None:
        n = self.batch_size
        self._buf_t = np.empty(n)
        self._buf_theta = np.empty(n)
        self._buf_wheel = np.empty(n)
        self._buf_theta_dot = np.empty(n)
        self._buf_energy: Dict[str, np.ndarray] = {}
        self._count = 0
        self._last_time = 0.0
        self._segments: List[_Segment] = []
        self._last_sent: Optional[Dict[str, np.ndarray]] = None
        self._hub_arcs: List[np.ndarray] = []
        self._ground: List[tuple] = []
        self._run_id: Optional[str] = None
        self._last_status_text: Optional[str] = None

    def _start_run(self, params: WheelParams, model: str, t0: float = 0.0,
                   step: int = 0) -> None:
        """Place the first stance so that its hub starts at the world origin."""
        if self._blueprint_params is None and self._rec is not None:
            # First parameters known: resend the layout with ranges from theory.
            self._blueprint_params = params
            self._rec.send_blueprint(default_blueprint(params, model), make_active=True,
                                     make_default=True)
        foot_x, foot_z = initial_foot(params)
        self._segments = [_Segment(t0, foot_x, foot_z, params, step, model,
                                   params.theta_plus)]
        self._hub_arcs = []
        self._ground = [(foot_x, foot_z, params.phi)]
        self._log_ground(t0, step)

    @property
    def recording(self) -> Optional[rr.RecordingStream]:
        """Return the private recording stream (None in mode 'off')."""
        return self._rec

    # ------------------------------------------------------------------
    # public API
    # ------------------------------------------------------------------

    def log_joint_states(self, t: Any, theta: Any, wheel_rotation: Any, theta_dot: Any,
                         energies: Optional[Dict[str, Any]] = None) -> None:
        """
        Buffer joint-state samples (scalars or equal-length arrays).

        ``t`` sim time [s], ``theta`` stance-leg angle [rad], ``wheel_rotation``
        accumulated wheel rotation [rad], ``theta_dot`` [rad/s].  ``energies``
        (optional, J): any of ``kinetic``, ``potential``, ``linearized``,
        ``nonlinear``; missing ones are computed from the stance parameters
        (eqs. 3.005, 3.01, 3.03 and m g l cos(theta)).
        """
        if self._rec is None or self.closed:
            return
        if np.ndim(t) == 0:
            k = self._count
            self._buf_t[k] = t
            self._buf_theta[k] = theta
            self._buf_wheel[k] = wheel_rotation
            self._buf_theta_dot[k] = theta_dot
            if energies:
                for key, value in energies.items():
                    buf = self._buf_energy.get(key)
                    if buf is None:
                        buf = self._buf_energy[key] = np.full(self.batch_size, np.nan)
                    buf[k] = value
            self._count = k + 1
            if self._count >= self.batch_size or (
                    self.max_latency is not None
                    and time.monotonic() - self._last_flush >= self.max_latency):
                self.flush()
            return
        t = np.atleast_1d(np.asarray(t, dtype=float))
        cols = [np.broadcast_to(np.asarray(v, dtype=float), t.shape)
                for v in (theta, wheel_rotation, theta_dot)]
        extra = {key: np.broadcast_to(np.asarray(v, dtype=float), t.shape)
                 for key, v in (energies or {}).items()}
        # Copy into the buffer (vectorized), so that callers that batch small
        # arrays (the analyzer node every 10 ms) still get large chunks.
        start = 0
        while start < len(t):
            k = self._count
            take = min(self.batch_size - k, len(t) - start)
            src = slice(start, start + take)
            dst = slice(k, k + take)
            self._buf_t[dst] = t[src]
            self._buf_theta[dst] = cols[0][src]
            self._buf_wheel[dst] = cols[1][src]
            self._buf_theta_dot[dst] = cols[2][src]
            for key, value in extra.items():
                buf = self._buf_energy.get(key)
                if buf is None:
                    buf = self._buf_energy[key] = np.full(self.batch_size, np.nan)
                buf[dst] = value[src]
            self._count = k + take
            start += take
            if self._count >= self.batch_size:
                self.flush()
        if self.max_latency is not None and (
                time.monotonic() - self._last_flush >= self.max_latency):
            self.flush()

    def log_impact(self, record: Any, analysis: Any = None) -> None:
        """
        Log one impact (``ros_messages.ImpactRecord``) and its analysis (or None).

        Moves the stance foot (:func:`rimless_ros.core.hybrid.next_foot`), logs the
        impact velocities, the analysis estimates next to their theory lines,
        and text events for parameter changes and backward impacts.  The
        analysis' own ``events`` (segment start, gap = lost steps, reset) are
        for the caller to pass to :meth:`log_event` (the pipeline does), so
        they are not logged twice.
        """
        if self._rec is None or self.closed:
            return
        rec = self._rec
        impact = record.impact
        run_id = str(record.run_id)
        params = record.params
        params_next = record.params_next
        model = record.model
        if run_id != self._run_id or not self._segments:
            # Buffered samples belong to the previous run (or to no known stance).
            self.flush()
            if self._run_id is not None:
                self.log_event(impact.time, f'new run {run_id} (reset or restart)', 'WARN')
            self._run_id = run_id
            self._params = params
            self._model = model
            if impact.step <= 1 or not self._segments:
                self._start_run(params, model, 0.0 if impact.step <= 1 else impact.time
                                - impact.period, max(0, impact.step - 1))
        seg = self._segments[-1]
        foot_x, foot_z = next_foot(seg.foot_x, seg.foot_z, impact.theta_minus,
                                   impact.theta_plus, params.leg_length,
                                   params_next.leg_length)
        self._close_hub_arc(seg, impact)
        self._segments.append(_Segment(impact.time, foot_x, foot_z, params_next, impact.step,
                                       model, impact.theta_plus))
        # Buffered samples find their stance by time, so no flush is needed here;
        # keep enough stances for the buffer and the late-impact redraw window.
        del self._segments[:-MAX_SEGMENTS]
        self._params = params_next
        rec.set_time('sim_time', duration=self._time_or_last(impact.time))
        rec.set_time('step', sequence=impact.step)
        if params_next.phi != params.phi or params_next.leg_length != params.leg_length:
            self._ground.append((foot_x, foot_z, params_next.phi))
        self._log_ground(impact.time, impact.step)
        self._log_hub_path()
        if (params_next.alpha, params_next.phi) != (params.alpha, params.phi):
            self.log_event(impact.time, (
                f'step {impact.step}: parameters changed alpha {params.alpha:.6g} -> '
                f'{params_next.alpha:.6g} rad, phi {params.phi:.6g} -> '
                f'{params_next.phi:.6g} rad'), 'INFO')
        if impact.direction != 'forward':
            self.log_event(impact.time, f'step {impact.step}: backward impact', 'WARN')
        self._log_impact_scalars(record, analysis)
        if self._last_sent is not None and self._last_sent['t'][-1] >= impact.time:
            self._resend_after(impact.time)

    def log_status(self, t: float, status: Dict[str, Any]) -> None:
        """
        Log the gait status (``status``, ``reason``, ...) as a text event if it changed.

        A status dict that carries the parameters (``alpha``, ``phi``, ``mass``,
        ``leg_length``, ``gravity``, ``model``, ``run_id`` as in
        ``/rimless/status``) also tells the logger the first stance's
        parameters, so that the wheel is drawn before the first impact.
        """
        if self._rec is None or self.closed:
            return
        word = str(status.get('status', status.get('message', '?')))
        reason = str(status.get('reason', ''))
        params = params_from_status(status)
        run_id = status.get('run_id')
        if params is not None and run_id not in (None, '') and str(run_id) != self._run_id:
            self.flush()
            model = str(status.get('model') or self._model)
            step = _int_or(status.get('step'), 0)
            if step == 0 or not self._segments:
                self._run_id = str(run_id)
                self._params, self._model = params, model
                self._start_run(params, model, 0.0, 0)
        elif params is not None and self._params is None:
            self._params = params
            self._start_run(params, str(status.get('model') or self._model))
        text = f'status: {word}' + (f' ({reason})' if reason and reason != word else '')
        if text != self._last_status_text:
            self._last_status_text = text
            self.log_event(t, text, LEVELS.get(word, 'INFO'))

    def log_event(self, t: float, text: str, level: str = 'INFO') -> None:
        """Log a text event at sim time ``t`` [s] on ``/events``."""
        if self._rec is None or self.closed:
            return
        t = self._time_or_last(t)
        self._rec.set_time('sim_time', duration=t)
        self._rec.log('events', rr.TextLog(str(text), level=level))

    def _time_or_last(self, t: Any) -> float:
        """Return ``t`` [s] if finite, else the latest sim time seen (status without time)."""
        try:
            t = float(t)
        except (TypeError, ValueError):
            t = math.nan
        if math.isfinite(t):
            self._last_time = max(self._last_time, t)
            return t
        return self._last_time

    def flush(self) -> None:
        """Send the buffered joint states now."""
        if self._rec is None or self.closed or self._count == 0:
            return
        n = self._count
        self._count = 0
        if self.max_latency is not None:
            self._last_flush = time.monotonic()
        energies = {key: buf[:n].copy() for key, buf in self._buf_energy.items()}
        for buf in self._buf_energy.values():
            buf[:n] = np.nan
        self._send_samples(self._buf_t[:n].copy(), self._buf_theta[:n].copy(),
                           self._buf_wheel[:n].copy(), self._buf_theta_dot[:n].copy(),
                           energies)

    def close(self) -> None:
        """Flush everything and finalize the recording (writes the .rrd footer); idempotent."""
        if self.closed:
            return
        if self._rec is not None:
            try:
                self.flush()
                self._log_hub_path()
            finally:
                self.closed = True
                try:
                    # A file flushes to the end; a viewer that is gone must not
                    # hang the owner's shutdown (Rerun then drops the rest).
                    self._rec.flush(**({} if self.mode == 'file'
                                       else {'timeout_sec': GRPC_FLUSH_TIMEOUT}))
                except RuntimeError:
                    pass
                self._rec.disconnect()
                atexit.unregister(self._atexit_hook)
        self.closed = True

    def __enter__(self) -> 'RerunLogger':
        """Return self (context manager: close() on exit)."""
        return self

    def __exit__(self, *exc: Any) -> None:
        """Close the recording."""
        self.close()

    # ------------------------------------------------------------------
    # internals
    # ------------------------------------------------------------------

    def _log_styles(self) -> None:
        """Log the static styles: names, colours, widths of every entity."""
        rec = self._rec
        assert rec is not None
        series = {
            'plots/angle/theta': ('theta [rad]', BLUE),
            'plots/angle/theta_dot': ('theta_dot [rad/s]', RED),
            'plots/energy/kinetic': ('K kinetic [J] (eq. 3.005)', ORANGE),
            'plots/energy/potential': ('P = m g l cos(theta) [J]', GREEN),
            'plots/energy/potential_linearized': ('P linearized [J] (eq. 3.01)',
                                                  (150, 200, 120)),
            'plots/energy/linearized': ('E(x) linearized total [J] (eq. 3.03)', BLUE),
            'plots/energy/nonlinear': ('E nonlinear total K + m g l cos(theta) [J]', VIOLET),
            'stability/gain/r_bar/theory': ('R_bar theory cos(alpha) (eq. 2.14)', GREY),
            'stability/gain/q_bar/theory': ('Q_bar theory cos(alpha) (eq. 4.12)', GREY),
            'stability/gain/eigenvalue/theory': ('eigenvalue theory cos^2(alpha) (eq. 4.13)',
                                                 DARK),
            'stability/period/theory': ('T* theory [s] (eq. 6.01 / exact nonlinear)', GREY),
            'stability/gain/r_bar/secant': ('R_bar secant', (120, 180, 230)),
            'stability/gain/q_bar/secant': ('Q_bar secant', (240, 170, 120)),
            'stability/gain/eigenvalue/secant': ('eigenvalue secant', (180, 150, 220)),
        }
        for path, (name, color) in series.items():
            rec.log(path, rr.SeriesLines(names=name, colors=color, widths=1.5), static=True)
        points = {
            'stability/gain/r_bar/estimate': ('R_bar estimate', BLUE),
            'stability/gain/q_bar/estimate': ('Q_bar estimate', ORANGE),
            'stability/gain/eigenvalue/estimate': ('eigenvalue estimate', VIOLET),
            'stability/period/measured': ('step period [s]', BLUE),
            'stability/step_error/minus': ('log10|Delta theta_dot^-| [log10 rad/s]', RED),
            'stability/step_error/plus': ('log10|Delta theta_dot^+| [log10 rad/s]', BLUE),
            'stability/impact/theta_dot_minus': ('theta_dot^- [rad/s]', RED),
            'stability/impact/theta_dot_plus': ('theta_dot^+ [rad/s]', BLUE),
        }
        for path, (name, color) in points.items():
            rec.log(path, rr.SeriesPoints(names=name, colors=color, marker_sizes=3.0),
                    static=True)
        rec.log('world/ground', rr.LineStrips2D.from_fields(colors=BROWN, radii=0.02),
                static=True)
        rec.log('world/wheel/spokes', rr.LineStrips2D.from_fields(colors=DARK, radii=0.012),
                static=True)
        rec.log('world/wheel/stance_leg', rr.LineStrips2D.from_fields(colors=RED, radii=0.025),
                static=True)
        rec.log('world/wheel/marker_spoke',
                rr.LineStrips2D.from_fields(colors=ORANGE, radii=0.018), static=True)
        rec.log('world/wheel/hub', rr.Points2D.from_fields(colors=BLUE, radii=0.06),
                static=True)
        rec.log('world/wheel/foot', rr.Points2D.from_fields(colors=RED, radii=0.04),
                static=True)
        rec.log('world/hub_path', rr.LineStrips2D.from_fields(colors=BLUE, radii=0.008),
                static=True)
        rec.log('phase/trajectory', rr.Points2D.from_fields(colors=BLUE, radii=0.006),
                static=True)
        rec.log('phase/axes', rr.LineStrips2D(
            [[[-0.6, 0.0], [0.6, 0.0]], [[0.0, 0.05], [0.0, -1.0]]], colors=GREY,
            radii=0.002), static=True)
        rec.log('phase/axes/labels', rr.Points2D(
            [[0.6, 0.0], [0.0, -1.0]], radii=0.004, colors=DARK,
            labels=['theta [rad]', 'theta_dot / omega']), static=True)
        rec.log('readme', rr.TextDocument(_README, media_type='text/markdown'), static=True)

    def _segment_table(self) -> Dict[str, np.ndarray]:
        """Return per-segment arrays (few segments), indexed by :meth:`_segment_index`."""
        segs = self._segments
        return {
            'step': np.array([s.step for s in segs], dtype=np.int64),
            'foot_x': np.array([s.foot_x for s in segs]),
            'foot_z': np.array([s.foot_z for s in segs]),
            'alpha': np.array([s.params.alpha for s in segs]),
            'mass': np.array([s.params.mass for s in segs]),
            'leg_length': np.array([s.params.leg_length for s in segs]),
            'gravity': np.array([s.params.gravity for s in segs]),
            'omega': np.array([s.params.omega for s in segs]),
        }

    def _segment_index(self, t: np.ndarray) -> np.ndarray:
        starts = np.array([s.t0 for s in self._segments])
        return np.clip(np.searchsorted(starts, t, side='right') - 1, 0, len(starts) - 1)

    def _energies(self, idx: np.ndarray, theta: np.ndarray,
                  theta_dot: np.ndarray) -> Dict[str, np.ndarray]:
        """
        Return the :data:`ENERGY_KEYS` energies [J] of samples in stances ``idx``.

        :func:`rimless_ros.core.step_analysis.energies` (eqs. 3.005, 3.01, 3.03) with
        the m, l, g of each sample's stance, one call per stance.
        """
        out = {key: np.full(theta.shape, np.nan) for key in ENERGY_KEYS}
        for i in np.unique(idx).tolist():
            mask = idx == i
            part = stance_energies(self._segments[i].params, theta[mask], theta_dot[mask])
            for key, value in part.items():
                out[ENERGY_ALIASES.get(key, key)][mask] = value
        return out

    def _send_samples(self, t: np.ndarray, theta: np.ndarray, wheel: np.ndarray,
                      theta_dot: np.ndarray, energies: Dict[str, np.ndarray]) -> None:
        """Send one batch: time series, phase trail and (if the foot is known) the wheel."""
        if len(t) == 0:
            return
        rec = self._rec
        assert rec is not None
        have_segments = bool(self._segments)
        if have_segments:
            idx = self._segment_index(t)
            seg = self._segment_table()
            steps = seg['step'][idx]
        else:
            steps = np.zeros(len(t), dtype=np.int64)
        times = [rr.TimeColumn('sim_time', duration=t), rr.TimeColumn('step', sequence=steps)]
        rec.send_columns('plots/angle/theta', indexes=times,
                         columns=rr.Scalars.columns(scalars=theta))
        rec.send_columns('plots/angle/theta_dot', indexes=times,
                         columns=rr.Scalars.columns(scalars=theta_dot))
        energies = {ENERGY_ALIASES.get(key, key): value for key, value in energies.items()}
        missing = [key for key in ENERGY_KEYS
                   if key not in energies or np.isnan(energies[key]).any()]
        if have_segments and missing:
            # Only samples logged without energies (a caller other than the
            # pipeline) need them computed, from the stance each belongs to.
            computed = self._energies(idx, theta, theta_dot)
            for key in missing:
                given = energies.get(key)
                energies[key] = computed[key] if given is None else np.where(
                    np.isnan(given), computed[key], given)
        for key, value in energies.items():
            if key not in ENERGY_KEYS:
                continue
            rec.send_columns(f'plots/energy/{key}', indexes=times,
                             columns=rr.Scalars.columns(scalars=value))
        if not have_segments:
            # No parameters known yet: omega = sqrt(g/l) is unknown, so the
            # phase trail (theta_dot / omega) and the wheel wait for them.
            return
        omega = seg['omega'][idx]
        rec.send_columns('phase/trajectory', indexes=times,
                         columns=rr.Points2D.columns(
                             positions=np.stack([theta, -theta_dot / omega], axis=1)))
        self._send_wheel(t, theta, wheel, idx, times)
        # Keep the most recent samples, to re-send their wheel if an impact arrives late.
        last = self._last_sent
        window = RESEND_WINDOW
        if last is None:
            self._last_sent = {'t': t[-window:], 'theta': theta[-window:],
                               'wheel': wheel[-window:]}
        else:
            self._last_sent = {key: np.concatenate([last[key], new])[-window:]
                               for key, new in (('t', t), ('theta', theta), ('wheel', wheel))}
        self._last_time = max(self._last_time, float(t[-1]))

    def _send_wheel(self, t: np.ndarray, theta: np.ndarray, wheel: np.ndarray,
                    idx: np.ndarray, times: list) -> None:
        rec = self._rec
        assert rec is not None
        seg = self._segment_table()
        foot_x, foot_z = seg['foot_x'][idx], seg['foot_z'][idx]
        alpha, ell = seg['alpha'][idx], seg['leg_length'][idx]
        geo = wheel_geometry(theta, wheel, foot_x, foot_z, alpha, ell, 1)
        hub = to_view(geo['hub_x'], geo['hub_z'])
        # The spoke count n = round(2 pi / alpha) follows alpha: draw each run
        # of samples with one n (the stances between alpha changes) separately.
        counts = np.array([spoke_count(a) for a in seg['alpha'].tolist()])[idx]
        cuts = np.flatnonzero(np.diff(counts)) + 1
        if len(cuts) == 0:
            self._send_spokes(theta, foot_x, foot_z, alpha, ell, int(counts[0]), times)
        else:
            steps = seg['step'][idx]
            for lo, hi in zip(np.r_[0, cuts].tolist(), np.r_[cuts, len(t)].tolist()):
                part = [rr.TimeColumn('sim_time', duration=t[lo:hi]),
                        rr.TimeColumn('step', sequence=steps[lo:hi])]
                self._send_spokes(theta[lo:hi], foot_x[lo:hi], foot_z[lo:hi], alpha[lo:hi],
                                  ell[lo:hi], int(counts[lo]), part)
        rows = len(t)
        stance = np.stack([hub, to_view(geo['end_x'][:, 0], geo['end_z'][:, 0])], axis=1)
        rec.send_columns('world/wheel/stance_leg', indexes=times,
                         columns=rr.LineStrips2D.columns(strips=strips_array(stance)))
        marker = np.stack([hub, to_view(geo['mark_x'], geo['mark_z'])], axis=1)
        rec.send_columns('world/wheel/marker_spoke', indexes=times,
                         columns=rr.LineStrips2D.columns(strips=strips_array(marker)))
        rec.send_columns('world/wheel/hub', indexes=times,
                         columns=rr.Points2D.columns(positions=hub))
        # A frame at the hub: the close-up view uses it as its origin, so it
        # follows the wheel down the slope.
        rec.send_columns('world/hub_frame', indexes=times, columns=rr.Transform3D.columns(
            translation=np.column_stack([hub, np.zeros(rows)])))
        rec.send_columns('world/wheel/foot', indexes=times,
                         columns=rr.Points2D.columns(positions=to_view(foot_x, foot_z)))

    def _send_spokes(self, theta: np.ndarray, foot_x: np.ndarray, foot_z: np.ndarray,
                     alpha: np.ndarray, ell: np.ndarray, n: int, times: list) -> None:
        """Send the n spokes of samples that share one spoke count n."""
        rec = self._rec
        assert rec is not None
        geo = wheel_geometry(theta, theta, foot_x, foot_z, alpha, ell, n)
        rows = len(theta)
        spokes = np.empty((rows, n, 2, 2))
        spokes[:, :, 0, :] = to_view(geo['hub_x'], geo['hub_z'])[:, None, :]
        spokes[:, :, 1, :] = to_view(geo['end_x'], geo['end_z'])
        rec.send_columns('world/wheel/spokes', indexes=times, columns=rr.LineStrips2D.columns(
            strips=strips_array(spokes.reshape(rows * n, 2, 2))).partition(np.full(rows, n)))

    def _resend_after(self, t_impact: float) -> None:
        """Re-send the wheel of already-sent samples later than a late impact."""
        last = self._last_sent
        assert last is not None
        keep = last['t'] >= t_impact
        t = last['t'][keep]
        idx = self._segment_index(t)
        steps = self._segment_table()['step'][idx]
        times = [rr.TimeColumn('sim_time', duration=t), rr.TimeColumn('step', sequence=steps)]
        self._send_wheel(t, last['theta'][keep], last['wheel'][keep], idx, times)

    def _close_hub_arc(self, seg: _Segment, impact: Any) -> None:
        """Store the hub arc of the stance that ended (exactly on the circle about the foot)."""
        p = seg.params
        theta = np.linspace(seg.theta_start, impact.theta_minus, HUB_PATH_POINTS_PER_STANCE)
        ell = p.leg_length
        arc = to_view(seg.foot_x + ell * np.sin(theta), seg.foot_z + ell * np.cos(theta))
        self._hub_arcs.append(arc)
        del self._hub_arcs[:-HUB_PATH_STANCES]

    def _log_hub_path(self) -> None:
        if self._hub_arcs and self._rec is not None:
            self._rec.log('world/hub_path', rr.LineStrips2D([np.concatenate(self._hub_arcs)]))

    def _log_ground(self, t: float, step: int) -> None:
        """Log the slope as a polyline through the feet where phi (or l) changed."""
        rec = self._rec
        assert rec is not None
        if not self._ground or not self._segments:
            return
        ell = self._segments[-1].params.leg_length
        x0, z0, phi0 = self._ground[0]
        pts = [(x0 - 4.0 * ell * math.cos(phi0), z0 + 4.0 * ell * math.sin(phi0))]
        pts += [(x, z) for x, z, _ in self._ground]
        seg = self._segments[-1]
        phi = self._ground[-1][2]
        reach = 4.0 * ell
        last_x, last_z = seg.foot_x, seg.foot_z
        pts.append((last_x + reach * math.cos(phi), last_z - reach * math.sin(phi)))
        arr = np.array(pts)
        rec.set_time('sim_time', duration=float(t))
        rec.set_time('step', sequence=int(step))
        rec.log('world/ground', rr.LineStrips2D([to_view(arr[:, 0], arr[:, 1])]))

    def _log_impact_scalars(self, record: Any, analysis: Any) -> None:
        rec = self._rec
        assert rec is not None
        impact = record.impact
        params = record.params
        model = record.model
        rec.log('stability/impact/theta_dot_minus', rr.Scalars(impact.theta_dot_minus))
        rec.log('stability/impact/theta_dot_plus', rr.Scalars(impact.theta_dot_plus))
        rec.log('stability/period/measured', rr.Scalars(impact.period))
        a = analysis
        if a is None:
            # No analysis (a caller without the pipeline): the closed forms of
            # the stance that ended, None where the model has no gait.
            th = Theory.of(params, model)
            lines = (th.r_bar, th.q_bar, th.eigenvalue, th.t_star)
        else:
            lines = (a.r_bar_theory, a.q_bar_theory, a.eigenvalue_theory, a.t_star)
        # None = no steady gait: no theory line rather than a misleading one.
        for path, value in zip(('stability/gain/r_bar/theory', 'stability/gain/q_bar/theory',
                                'stability/gain/eigenvalue/theory', 'stability/period/theory'),
                               lines):
            _log_scalar(rec, path, value)
        if a is None:
            return
        for name in ('r_bar', 'q_bar', 'eigenvalue'):
            _log_scalar(rec, f'stability/gain/{name}/estimate', getattr(a, f'{name}_est', None))
            _log_scalar(rec, f'stability/gain/{name}/secant',
                        getattr(a, f'{name}_secant', None))
        for side in ('minus', 'plus'):
            err = getattr(a, f'step_error_{side}', None)
            if err is not None and math.isfinite(err) and err != 0.0:
                rec.log(f'stability/step_error/{side}', rr.Scalars(math.log10(abs(err))))
        # analysis.events (segment starts, gaps = lost steps, resets) are logged
        # by the caller through log_event (rimless_ros.core.pipeline), not twice here.


_README = """# rimless_ros live recording

* **world**: the wheel on the slope (x downhill, z up; red = stance leg, orange =
  body-fixed marker spoke, blue = hub and its path).
* **phase**: (theta, theta_dot / omega), Fig. 3 of Asano's paper.
* **energy**: E(x) (eq. 3.03) is flat in stance and jumps at impacts (Fig. 4).
* **step errors**: log10 |Delta theta_dot^-/+| per step fall with slope
  log10 cos(alpha) (Fig. 5).
* **gains**: R_bar, Q_bar -> cos(alpha), eigenvalue -> cos^2(alpha) (eqs. 2.14, 4.12, 4.13).
"""


def plot_ranges(params: Optional[WheelParams], model: str = 'nonlinear',
                theta_dot0: Optional[float] = None) -> Dict[str, tuple]:
    """
    Return y ranges of the time-series views from the theory of the first stance.

    The viewer would autoscale, but a fixed initial range makes the file open
    (and the headless screenshots render) on readable axes; the user can still
    zoom.  Keys: ``angle``, ``energy_total``, ``energy_parts``, ``step_error``,
    ``gain``, ``period``; empty if ``params`` is None.
    """
    if params is None:
        return {}
    from rimless_ros.core import flows as stance
    from rimless_ros.core.hybrid import default_theta_dot0
    omega = params.omega
    v0 = default_theta_dot0(params, model) if theta_dot0 is None else theta_dot0
    v_top = math.sqrt(max(stance.speed_squared_at(model, omega, params.theta_plus, v0,
                                                  params.theta_minus), v0 * v0))
    ranges: Dict[str, tuple] = {
        'angle': (min(params.theta_plus, 0.0) - 0.1, 1.15 * v_top + 0.1),
        'gain': (0.0, 1.1),
        'phase_x': (min(params.theta_plus, -0.05) - 0.1, params.theta_minus + 0.1),
        'phase_y': (-1.15 * v_top / omega - 0.05, 0.05),
    }
    p_max = params.p_max
    k_top = float(theory.kinetic_energy(params, v_top))
    # E(x) (eq. 3.03) and K + m g l cos(theta) at the start of the first
    # stance and, if a gait exists, at the end of the steady stance.
    states = [(params.theta_plus, v0)]
    v_eq = theory.theta_dot_minus_eq(params, model)
    if v_eq is not None:
        states.append((params.theta_minus, v_eq))
    totals = [float(f(params, theta, v)) for theta, v in states
              for f in (theory.linearized_energy, theory.nonlinear_energy)]
    v_plus = theory.theta_dot_plus_eq(params, model)
    if v_plus is not None:
        e0 = math.log10(max(abs(v0 - v_plus), 1e-12))
        ranges['step_error'] = (e0 - 6.0, e0 + 1.0)
    span = max(max(totals) - min(totals), 0.02 * p_max)
    ranges['energy_total'] = (min(totals) - 0.15 * span, max(totals) + 0.15 * span)
    ranges['energy_parts'] = (0.0, 1.1 * max(p_max, k_top))
    t_star = theory.step_period(params, model)
    if t_star is not None:
        ranges['period'] = (0.0, 2.0 * t_star)
    return ranges


def default_blueprint(params: Optional[WheelParams] = None, model: str = 'nonlinear',
                      theta_dot0: Optional[float] = None) -> rrb.Blueprint:
    """
    Return the layout of the live recording: wheel big, time series grouped, text log.

    With ``params`` the time-series views start on the ranges of
    :func:`plot_ranges`.
    """
    ranges = plot_ranges(params, model, theta_dot0)

    def legend(corner: str) -> rrb.PlotLegend:
        return rrb.PlotLegend(corner=corner)

    def axis(key: str) -> Optional[rrb.ScalarAxis]:
        return rrb.ScalarAxis(range=ranges[key], zoom_lock=False) if key in ranges else None
    trail = rrb.VisibleTimeRange('sim_time', start=rrb.TimeRangeBoundary.infinite(),
                                 end=rrb.TimeRangeBoundary.cursor_relative())
    ell = params.leg_length if params is not None else 1.0
    left = rrb.Vertical(
        rrb.Spatial2DView(origin='/world/hub_frame', contents='/world/**',
                          name='rimless wheel, following the hub (x downhill, z up)',
                          background=(255, 255, 255),
                          visual_bounds=rrb.VisualBounds2D(x_range=(-2.6 * ell, 2.6 * ell),
                                                           y_range=(-1.5 * ell, 1.6 * ell))),
        rrb.Horizontal(
            rrb.Spatial2DView(origin='/world', name='the whole walk',
                              background=(255, 255, 255)),
            rrb.Spatial2DView(origin='/phase', name='phase portrait (theta, theta_dot/omega)',
                              time_ranges=[trail], background=(255, 255, 255),
                              visual_bounds=rrb.VisualBounds2D(
                                  x_range=ranges['phase_x'], y_range=ranges['phase_y'])
                              if ranges else None),
            rrb.TextLogView(origin='/events', name='events'),
            column_shares=[1, 1, 1]),
        row_shares=[3, 2])
    right = rrb.Vertical(
        rrb.TimeSeriesView(origin='/plots/angle', name='theta [rad], theta_dot [rad/s]',
                           axis_y=axis('angle'), plot_legend=legend('LeftBottom')),
        rrb.TimeSeriesView(origin='/plots/energy', name='total energies E(x), E [J] (Fig. 4)',
                           contents=['/plots/energy/linearized', '/plots/energy/nonlinear'],
                           axis_y=axis('energy_total'), plot_legend=legend('RightBottom')),
        rrb.TimeSeriesView(origin='/plots/energy', name='K, P [J]',
                           contents=['/plots/energy/kinetic', '/plots/energy/potential',
                                     '/plots/energy/potential_linearized'],
                           axis_y=axis('energy_parts'), plot_legend=legend('RightBottom')),
        rrb.TimeSeriesView(origin='/stability/step_error',
                           name='log10 |step errors| (Fig. 5)', axis_y=axis('step_error'),
                           plot_legend=legend('LeftBottom')),
        rrb.TimeSeriesView(origin='/stability/gain',
                           name='R_bar, Q_bar, eigenvalue vs cos(alpha), cos^2(alpha)',
                           axis_y=axis('gain'), plot_legend=legend('RightBottom')),
        rrb.TimeSeriesView(origin='/stability/period', name='step period vs T* [s]',
                           axis_y=axis('period'), plot_legend=legend('RightBottom')),
    )
    return rrb.Blueprint(rrb.Horizontal(left, right, column_shares=[3, 2]),
                         rrb.TimePanel(timeline='sim_time', play_state='following',
                                       state='collapsed'),
                         collapse_panels=True)


def _log_scalar(rec: rr.RecordingStream, path: str, value: Any) -> None:
    if value is not None and math.isfinite(float(value)):
        rec.log(path, rr.Scalars(float(value)))


def _int_or(value: Any, default: int) -> int:
    try:
        return int(float(value))
    except (TypeError, ValueError):
        return default


class RecordingPathError(ValueError):
    """An .rrd target that cannot be written (one-line message naming the path)."""


def check_rrd_path(target: Any) -> str:
    """
    Return ``target`` as a writable .rrd path; raise :class:`RecordingPathError` if not.

    Refused: no path, a name not ending in .rrd, an existing directory, a
    missing or non-writable parent directory, an existing non-writable file.
    """
    if not isinstance(target, (str, os.PathLike)) or not os.fspath(target):
        raise RecordingPathError(f'rerun mode file needs a target .rrd path, got {target!r}')
    path = os.fspath(target)
    if not str(path).endswith('.rrd'):
        raise RecordingPathError(f'rerun target must end in .rrd, got {path!r}')
    if os.path.isdir(path):
        raise RecordingPathError(f'rerun target {path!r} is a directory, not a .rrd file')
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise RecordingPathError(f'rerun target directory does not exist: {parent!r}')
    if not os.access(parent, os.W_OK | os.X_OK):
        raise RecordingPathError(f'rerun target directory is not writable: {parent!r}')
    if os.path.exists(path) and not os.access(path, os.W_OK):
        raise RecordingPathError(f'rerun target {path!r} exists and is not writable')
    return path


def save_recording(rec: rr.RecordingStream, path: str, blueprint: Any = None) -> None:
    """
    Stream ``rec`` to the .rrd file ``path`` (:func:`check_rrd_path` first).

    Rerun reports a file it cannot create as a RuntimeError (e.g. 'Failed to
    create file: ...'); it is raised as a one-line :class:`RecordingPathError`.
    """
    path = check_rrd_path(path)
    try:
        rec.save(path, default_blueprint=blueprint)
    except (RuntimeError, OSError) as exc:
        text = str(exc).strip().splitlines()
        raise RecordingPathError(f'cannot write rerun target {path!r}: '
                                 f'{text[0] if text else type(exc).__name__}') from None


def _check_grpc_url(target: Optional[str]) -> str:
    url = DEFAULT_GRPC_URL if target in (None, '') else str(target)
    if not url.startswith(('rerun://', 'rerun+http://', 'rerun+https://')) or not url.endswith(
            '/proxy'):
        raise ValueError('rerun grpc target must look like rerun+http://127.0.0.1:9876/proxy '
                         f'(scheme rerun://, rerun+http:// or rerun+https://, path /proxy), '
                         f'got {url!r}')
    return url

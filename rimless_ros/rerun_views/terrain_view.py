"""
Rerun views of rough terrain: slope per stance, K^- with its quasi-stationary band, falls.

The wheel on the broken slope itself is the live recording's world view:
every impact record carries the slope of the stance it ends and of the
next one (``phi``/``phi_next``), and
:meth:`rimless_ros.rerun_views.wheel_geometry.StanceTrack.ground_polyline`
draws the ground through the feet where phi changes, i.e. one plane per
stance.  This module adds, on the same recording (``RerunLogger.recording``):

* ``terrain/slope``: phi_i [rad] of every stance, one point per stance;
* ``terrain/k_minus/measured``: q_i = K^-_i/(m g l) before every impact
  (the chain's state, docs/metastability.md), with the theory lines
  ``terrain/k_minus/q_eq`` (steady gait of phi_bar, eq. 2.03) and
  ``terrain/k_minus/qsd_q05`` / ``qsd_q95`` (5 % and 95 % quantiles of the
  quasi-stationary distribution of the chain), and the band between them
  shaded: ``terrain/k_minus/qsd_band``, :data:`BAND_LEVELS` levels from the
  5 % to the 95 % quantile in one Scalars batch, drawn as translucent lines
  wide enough to overlap into one region (Rerun's time series have no area
  fill); the band and its lines are constant over a trial, so they are
  logged at the trial's start and at its fall only;
* ``terrain/trials/count``: the forward-impact count of every trial when it
  falls, next to ``terrain/trials/mfpt_online`` and ``mfpt_chain`` and the
  running mean of the counts with its 95 % confidence interval
  (``terrain/trials/mean_ci_lo``/``mean_ci_hi``, mean -+ 1.96 s / sqrt(n));
  logged at the fall's sim time and on the ``trial`` timeline (the trial
  index: pick it in the time panel to plot them against the trial);
* a text event per fall (mode and count) on ``events``.

:func:`terrain_blueprint` returns a layout with a "terrain" tab next to
the given (default) layout.  No rclpy here.
"""

from __future__ import annotations

import math
import statistics
from typing import Any, Dict, List, Optional, Tuple

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from rimless_ros.rerun_views import style
from rimless_ros.rerun_views.run_clock import clock_of

SERIES_LINES: Dict[str, Tuple[str, style.Color]] = {
    'terrain/k_minus/q_eq': ('q_eq of phi_bar (eq. 2.03)', style.DARK),
    'terrain/k_minus/qsd_q05': ('quasi-stationary 5 % (chain)', style.GREY),
    'terrain/k_minus/qsd_q95': ('quasi-stationary 95 % (chain)', style.GREY),
    'terrain/trials/mfpt_online': ('MFPT online (mean of trials)', style.BLUE),
    'terrain/trials/mfpt_chain': ('MFPT chain (from the start state)', style.DARK),
    'terrain/trials/mean_ci_lo': ('running mean - 95 % CI', style.GREY),
    'terrain/trials/mean_ci_hi': ('running mean + 95 % CI', style.GREY),
}
"""Terrain time series drawn as lines: entity -> (legend name, colour)."""

BAND = 'terrain/k_minus/qsd_band'
BAND_LEVELS = 48
"""Levels of the shaded band: with :data:`BAND_WIDTH` px lines they overlap on a plot of
the default layout (the band spans tens of px)."""
BAND_WIDTH = 4.0
"""Line width [ui px] of each level of the band."""
BAND_COLOR = (150, 150, 150, 24)
"""Translucent grey (RGBA) of the band: the overlapping lines add up to a light fill."""

SERIES_POINTS: Dict[str, Tuple[str, style.Color]] = {
    'terrain/slope': ('slope phi_i of the stance [rad]', style.BROWN),
    'terrain/k_minus/measured': ('q_i = K^-_i / (m g l)', style.RED),
    'terrain/trials/count': ('forward impacts of a trial at its fall', style.ORANGE),
}
"""Terrain time series drawn as one point per event: entity -> (legend name, colour)."""


class TerrainView:
    """Log the terrain series onto ``rec`` (a rerun.RecordingStream); see the module docstring."""

    def __init__(self, rec: rr.RecordingStream, status: Optional[Dict[str, Any]] = None) -> None:
        """
        Log the series styles (static) once; with ``status``, send the layout with a terrain tab.

        ``status``: the ``/rimless/status`` values (alpha, terrain_phi_mean,
        mass, leg_length, gravity, model) for the ranges of the default layout.
        """
        self.rec = rec
        if status:
            rec.send_blueprint(terrain_blueprint(_default_layout(status)), make_active=True)
        for path, (name, color) in SERIES_LINES.items():
            rec.log(path, rr.SeriesLines(names=name, colors=[color], widths=1.5), static=True)
        for path, (name, color) in SERIES_POINTS.items():
            rec.log(path, rr.SeriesPoints(names=name, colors=[color], marker_sizes=3.0),
                    static=True)
        # One name for every level: the legend shows the band once.
        rec.log(BAND, rr.SeriesLines(names=['quasi-stationary 5-95 % band (chain)']
                                     * BAND_LEVELS,
                                     colors=[BAND_COLOR] * BAND_LEVELS,
                                     widths=[BAND_WIDTH] * BAND_LEVELS), static=True)
        self.band: Optional[Tuple[float, float, float]] = None
        self.counts: List[float] = []
        self._band_open = False  # the band was logged since the trial began

    def _at(self, t: float, step: int) -> None:
        # The recording's time (one forward timeline over the trials) and trial.
        clock = clock_of(self.rec)
        t = clock.at(t) if clock is not None else float(t)
        self.rec.set_time('sim_time', duration=t)
        self.rec.set_time('step', sequence=int(step))
        self.rec.set_time('trial', sequence=int(clock.trials(t)) if clock is not None
                          else len(self.counts))

    def set_band(self, q_eq: float, q05: float, q95: float) -> None:
        """Use the theory lines q_eq and the QSD quantiles [K^-/(m g l)] from now on."""
        self.band = (float(q_eq), float(q05), float(q95))

    def _log_band(self) -> None:
        """Log q_eq, the quantile lines and the shaded band at the current time."""
        if self.band is None:
            return
        q_eq, q05, q95 = self.band
        for path, value in zip(('q_eq', 'qsd_q05', 'qsd_q95'), self.band):
            self.rec.log(f'terrain/k_minus/{path}', rr.Scalars(value))
        self.rec.log(BAND, rr.Scalars(np.linspace(q05, q95, BAND_LEVELS)))
        self._band_open = True

    def impact(self, t: float, step: int, q_minus: float, phi_next: float) -> None:
        """Log q_i before impact ``step`` at sim time ``t`` [s] and the next stance's slope."""
        self._at(t, step)
        rec = self.rec
        rec.log('terrain/k_minus/measured', rr.Scalars(float(q_minus)))
        rec.log('terrain/slope', rr.Scalars(float(phi_next)))
        if not self._band_open:
            self._log_band()  # the chain's band became known during this trial

    def stance(self, t: float, step: int, phi: float) -> None:
        """Log the slope of a stance that begins without an impact (start of a trial)."""
        self._at(t, step)
        self.rec.log('terrain/slope', rr.Scalars(float(phi)))
        self._log_band()

    def fall(self, t: float, step: int, mode: str, count: int, mfpt_online: Optional[float],
             mfpt_chain: Optional[float]) -> None:
        """Log one fall: its mode, its forward-impact count, the MFPT lines at sim time ``t``."""
        self._at(t, step)
        self._log_band()  # the band's end: the next trial logs it again at its start
        self._band_open = False
        rec = self.rec
        rec.log('terrain/trials/count', rr.Scalars(float(count)))
        self.counts.append(float(count))
        n = len(self.counts)
        if n >= 2:
            mean = statistics.fmean(self.counts)
            half = 1.96 * statistics.stdev(self.counts) / math.sqrt(n)
            rec.log('terrain/trials/mean_ci_lo', rr.Scalars(mean - half))
            rec.log('terrain/trials/mean_ci_hi', rr.Scalars(mean + half))
        for path, value in (('mfpt_online', mfpt_online), ('mfpt_chain', mfpt_chain)):
            if value is not None:
                rec.log(f'terrain/trials/{path}', rr.Scalars(float(value)))
        text = f'fall: {mode} after {count} forward impacts'
        if mfpt_online is not None:
            text += f' (MFPT online {mfpt_online:.4g}'
            text += f', chain {mfpt_chain:.4g})' if mfpt_chain is not None else ')'
        rec.log('events', rr.TextLog(text, level='WARN'))


def _default_layout(status: Dict[str, Any]) -> Any:
    """Return the live recording's default blueprint for the parameters of ``status``."""
    from rimless_ros.model.params import ParameterError, WheelParams
    from rimless_ros.rerun_views.blueprint import default_blueprint
    try:
        params: Optional[WheelParams] = WheelParams(
            alpha=float(status['alpha']), phi=float(status['terrain_phi_mean']),
            mass=float(status['mass']), leg_length=float(status['leg_length']),
            gravity=float(status['gravity']))
    except (KeyError, TypeError, ValueError, ParameterError):
        params = None
    return default_blueprint(params, str(status.get('model') or 'nonlinear'))


def terrain_container() -> rrb.Vertical:
    """Return the terrain tab: slope per stance, K^- with the QSD band, fall counts vs MFPT."""
    legend = rrb.PlotLegend(corner='RightTop')
    return rrb.Vertical(
        rrb.TimeSeriesView(origin='/terrain/slope', name='slope phi_i per stance [rad]',
                           plot_legend=legend),
        rrb.TimeSeriesView(origin='/terrain/k_minus',
                           name='K^- / (m g l) before each impact, quasi-stationary 5-95 %',
                           plot_legend=legend),
        rrb.TimeSeriesView(origin='/terrain/trials',
                           name='forward impacts per trial vs MFPT, running mean 95 % CI '
                                '(trial timeline: against the trial index)',
                           plot_legend=legend),
        name='terrain')


def terrain_blueprint(base: Any, active: Optional[int] = None) -> rrb.Blueprint:
    """
    Return ``base`` (an rrb.Blueprint, e.g. ``blueprint.default_blueprint``) with a terrain tab.

    A base whose root is ``rrb.Tabs`` (walk, stability) gets "terrain" as its
    last tab; any other root becomes the first tab next to it.  The active tab
    stays the base's unless ``active`` (an index) is given.
    """
    root = getattr(base, 'root_container', None)
    if isinstance(root, rrb.Tabs):
        tabs = list(root.contents)
        tab = root.active_tab
    else:
        tabs = [root] if root is not None else []
        tab = None
    tabs.append(terrain_container())
    if active is not None:
        tab = active
    return rrb.Blueprint(rrb.Tabs(*tabs, active_tab=tab),
                         rrb.TimePanel(timeline='sim_time', play_state='following',
                                       state='collapsed'),
                         collapse_panels=True)

"""
How the live recording looks: its blueprint (layout), plot ranges, styles and readme.

:func:`default_blueprint` arranges the wheel (big, following the hub), the
whole walk, the phase portrait, the events, and the time series of angles,
energies (Fig. 4), step errors (Fig. 5), gains (eqs. 2.14, 4.12, 4.13) and
the step period; :func:`plot_ranges` starts them on ranges from the closed
forms; :func:`log_styles` logs the static names, colours and widths of
:mod:`rimless_ros.visualization.style`.
"""

from __future__ import annotations

import math
from typing import Dict, Optional

import rerun as rr
import rerun.blueprint as rrb

from rimless_ros.core import flows
from rimless_ros.core import theory
from rimless_ros.core.hybrid import default_theta_dot0
from rimless_ros.core.params import WheelParams
from rimless_ros.visualization import style

RECORDING_README = """# rimless_ros live recording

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
    omega = params.omega
    v0 = default_theta_dot0(params, model) if theta_dot0 is None else theta_dot0
    v_top = math.sqrt(max(flows.speed_squared_at(model, omega, params.theta_plus, v0,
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


def log_styles(rec: rr.RecordingStream) -> None:
    """Log the static styles of every entity (names, colours, widths), the axes and readme."""
    for path, (name, color) in style.SERIES_LINES.items():
        rec.log(path, rr.SeriesLines(names=name, colors=color, widths=1.5), static=True)
    for path, (name, color) in style.SERIES_POINTS.items():
        rec.log(path, rr.SeriesPoints(names=name, colors=color, marker_sizes=3.0),
                static=True)
    for path, (color, radius) in style.STRIPS.items():
        rec.log(path, rr.LineStrips2D.from_fields(colors=color, radii=radius), static=True)
    for path, (color, radius) in style.POINTS.items():
        rec.log(path, rr.Points2D.from_fields(colors=color, radii=radius), static=True)
    rec.log('phase/axes', rr.LineStrips2D(
        [[[-0.6, 0.0], [0.6, 0.0]], [[0.0, 0.05], [0.0, -1.0]]], colors=style.GREY,
        radii=0.002), static=True)
    rec.log('phase/axes/labels', rr.Points2D(
        [[0.6, 0.0], [0.0, -1.0]], radii=0.004, colors=style.DARK,
        labels=['theta [rad]', 'theta_dot / omega']), static=True)
    rec.log('readme', rr.TextDocument(RECORDING_README, media_type='text/markdown'),
            static=True)

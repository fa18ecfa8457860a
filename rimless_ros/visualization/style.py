"""
Colours and entity styles of every Rerun recording (the live walk and the paper's figures).

Pure data, no rerun import: :func:`rimless_ros.visualization.blueprint.log_styles`
logs them as static components.
"""

from __future__ import annotations

from typing import Dict, Tuple

Color = Tuple[int, int, int]
"""RGB, 0..255."""

RED: Color = (220, 50, 47)
BLUE: Color = (38, 139, 210)
GREEN: Color = (80, 160, 60)
ORANGE: Color = (230, 140, 20)
VIOLET: Color = (140, 90, 200)
GREY: Color = (150, 150, 150)
DARK: Color = (60, 60, 60)
BROWN: Color = (140, 100, 60)
LIGHT_GREEN: Color = (150, 200, 120)
LIGHT_BLUE: Color = (120, 180, 230)
LIGHT_ORANGE: Color = (240, 170, 120)
LIGHT_VIOLET: Color = (180, 150, 220)

SERIES_LINES: Dict[str, Tuple[str, Color]] = {
    'plots/angle/theta': ('theta [rad]', BLUE),
    'plots/angle/theta_dot': ('theta_dot [rad/s]', RED),
    'plots/energy/kinetic': ('K kinetic [J] (eq. 3.005)', ORANGE),
    'plots/energy/potential': ('P = m g l cos(theta) [J]', GREEN),
    'plots/energy/potential_linearized': ('P linearized [J] (eq. 3.01)', LIGHT_GREEN),
    'plots/energy/linearized': ('E(x) linearized total [J] (eq. 3.03)', BLUE),
    'plots/energy/nonlinear': ('E nonlinear total K + m g l cos(theta) [J]', VIOLET),
    'stability/gain/r_bar/theory': ('R_bar theory cos(alpha) (eq. 2.14)', GREY),
    'stability/gain/q_bar/theory': ('Q_bar theory cos(alpha) (eq. 4.12)', GREY),
    'stability/gain/eigenvalue/theory': ('eigenvalue theory cos^2(alpha) (eq. 4.13)', DARK),
    'stability/period/theory': ('T* theory [s] (eq. 6.01 / exact nonlinear)', GREY),
    'stability/gain/r_bar/secant': ('R_bar secant', LIGHT_BLUE),
    'stability/gain/q_bar/secant': ('Q_bar secant', LIGHT_ORANGE),
    'stability/gain/eigenvalue/secant': ('eigenvalue secant', LIGHT_VIOLET),
}
"""Time series drawn as lines: entity -> (legend name, colour); width 1.5."""

SERIES_POINTS: Dict[str, Tuple[str, Color]] = {
    'stability/gain/r_bar/estimate': ('R_bar estimate', BLUE),
    'stability/gain/q_bar/estimate': ('Q_bar estimate', ORANGE),
    'stability/gain/eigenvalue/estimate': ('eigenvalue estimate', VIOLET),
    'stability/period/measured': ('step period [s]', BLUE),
    'stability/step_error/minus': ('log10|Delta theta_dot^-| [log10 rad/s]', RED),
    'stability/step_error/plus': ('log10|Delta theta_dot^+| [log10 rad/s]', BLUE),
    'stability/impact/theta_dot_minus': ('theta_dot^- [rad/s]', RED),
    'stability/impact/theta_dot_plus': ('theta_dot^+ [rad/s]', BLUE),
}
"""Time series drawn as one point per step: entity -> (legend name, colour); size 3."""

STRIPS: Dict[str, Tuple[Color, float]] = {
    'world/ground': (BROWN, 0.02),
    'world/wheel/spokes': (DARK, 0.012),
    'world/wheel/stance_leg': (RED, 0.025),
    'world/wheel/marker_spoke': (ORANGE, 0.018),
    'world/hub_path': (BLUE, 0.008),
}
"""Line strips of the world view: entity -> (colour, radius [m])."""

POINTS: Dict[str, Tuple[Color, float]] = {
    'world/wheel/hub': (BLUE, 0.06),
    'world/wheel/foot': (RED, 0.04),
    'phase/trajectory': (BLUE, 0.006),
}
"""Points: entity -> (colour, radius [m, or rad in the phase plane])."""

"""
Names, titles and captions of the tabs of the paper recording (pure data, no Rerun).

One tab per figure (:data:`FIGURES`); :func:`caption` is the markdown text
shown under each tab (:mod:`rimless_ros.rerun_views.paper_layout`).
"""

from __future__ import annotations

import math
import re

from rimless_ros.model.params import WheelParams

FIGURES = ('fig1', 'fig2', 'fig3', 'fig4', 'fig5', 'fig6', 'fig7', 'forming')
"""Tabs of the paper recording, in order."""

IMAGES = {'fig1': 'fig1_schematic', 'fig2': 'fig2_com_paths', 'fig3': 'fig3_phase_plane',
          'fig4': 'fig4_energy', 'fig5': 'fig5_state_errors', 'fig6': 'fig6_t_star_surface',
          'fig7': 'fig7_t_star_map', 'forming': 'forming_condition'}
"""Matplotlib figure (:data:`rimless_ros.figures.figure_data.FIGURES`) of each tab."""

TAB_NAMES = {'fig1': 'Fig. 1', 'fig2': 'Fig. 2', 'fig3': 'Fig. 3', 'fig4': 'Fig. 4',
             'fig5': 'Fig. 5', 'fig6': 'Fig. 6', 'fig7': 'Fig. 7', 'forming': 'forming'}
"""Tab labels."""

TITLES = {
    'fig1': 'Fig. 1: the rimless wheel, its symbols and legs',
    'fig2': 'Fig. 2: CoM paths, nonlinear (x_c, z_c) and linearized (x_bar_c, z_bar_c)',
    'fig3': 'Fig. 3: steady gaits in the phase plane (theta, theta_dot)',
    'fig4': 'Fig. 4: total energy from a fast start (flat in stance, jumps at impacts)',
    'fig5': 'Fig. 5: state errors |Delta theta_dot^-|, |Delta theta_dot^+| per step',
    'fig6': 'Fig. 6: T*(alpha, phi) [s], red: T*(alpha, phi_min + 1e-4)',
    'fig7': 'Fig. 7: T*(alpha, phi) [s] in the alpha-phi plane',
    'forming': 'Forming condition phi_min(alpha) < phi < phi_max(alpha)',
}
"""Title of each tab's figure."""

CAPTIONS = {
    'fig1': 'Point mass m at the hub, legs of length l, alpha between adjacent legs, slope '
            'phi, stance-leg angle theta from the vertical (positive downhill), gravity g.',
    'fig2': 'Right: the paths in metres at equal aspect (x downhill, z up, stance foot at '
            'the origin). Blue: nonlinear, a circle of radius l. Red: linearized, z_bar = '
            'l (1 - theta^2/2), x_bar from the conserved energy (sec. III-C). Thick: the '
            'steady stance [theta^+, theta^-].',
    'fig3': 'Steady gait of each model from the exact hybrid simulation, with the impact '
            'theta_dot^+ = cos(alpha) theta_dot^- at fixed posture (eq. 2.10).',
    'fig4': 'From the impact posture with a high angular velocity, one view per energy (the '
            'two differ by less than a line width): E(x) (eq. 3.03) is flat in every stance '
            'of the linearized gait and drops at its impacts; the nonlinear gait conserves '
            'K + m g l cos(theta) instead.',
    'fig5': 'Top: log10 of the errors of each model per half step (timeline `half_step`: '
            '2 i for theta_dot^-_i, dark; 2 i + 1 for theta_dot^+_i, light, i.e. at i + 1/2). '
            'Bottom: the claim, the error ratio of each phase against cos(alpha) (eqs. 2.13, '
            '4.12): stance Delta theta_dot^-_{i+1} / Delta theta_dot^+_i, collision Delta '
            'theta_dot^+_i / Delta theta_dot^-_i.',
    'fig6': 'T* = atanh(F(alpha, phi)) / omega (eqs. 6.01-6.02) over phi_min + 1e-4 <= phi '
            '< 1, 0 < alpha < pi/2. 3D view: x = alpha [rad], y = phi [rad], z = T* [s] '
            '(drawn x 0.35), coloured by T* (viridis, 0 to 2 s); red: T*(alpha, phi_min '
            '+ 1e-4).',
    'fig7': 'Linear T*(alpha, phi); grey: no gait (phi <= phi_min); red: phi_min = '
            '(alpha/2) tan^2(alpha/2).',
    'forming': 'A nonlinear gait exists for phi_min(alpha) < phi < phi_max(alpha); above '
               'phi_max the leg force would be negative before impact (lift-off). Colour: '
               'the exact nonlinear step period.',
}
"""Caption text of each tab."""

CODE_SPAN = re.compile(r'(`[^`]*`)')
"""A markdown code span: shown verbatim, so nothing in it is escaped."""


def md(text: str) -> str:
    """
    Return ``text`` as one markdown paragraph that renders it literally.

    ``*`` and ``_`` outside code spans are escaped (T* and theta_dot^-_i are
    no emphasis); inside a code span a backslash would show.  The text view
    wraps the paragraph to its width; a text that starts with '+' or '-' is
    no list item.
    """
    parts = CODE_SPAN.split(text)
    out = ''.join(part if k % 2 else part.replace('*', '\\*').replace('_', '\\_')
                  for k, part in enumerate(parts))
    return '\\' + out if out[:1] in '+-' else out


def caption(key: str, params: WheelParams, steps: int) -> str:
    """Return the markdown caption of tab ``key`` (``all``: every tab's)."""
    head = (f'alpha = {params.alpha:.4f} rad (pi/{math.pi / params.alpha:.3g}; the paper '
            f'gives no alpha), phi = {params.phi:.3g} rad, m = {params.mass:g} kg, '
            f'l = {params.leg_length:g} m, g = {params.gravity:g} m/s^2, {steps} steps.')
    if key == 'all':
        return md(head) + '\n\n' + '\n\n'.join(f'**{md(TITLES[k])}**: {md(CAPTIONS[k])}'
                                               for k in FIGURES)
    return f'**{md(TITLES[key])}**  \n{md(CAPTIONS[key])}  \n{md(head)}'

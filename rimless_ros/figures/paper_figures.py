"""
Publication-quality static figures with matplotlib: ``rimless figures --out DIR``.

:func:`write_figures` draws every figure of :data:`figure_data.FIGURES`
(the paper's Figs. 1-7, the forming condition and five figures beyond the
paper) as vector PDF and SVG plus a 200 dpi PNG, and writes the numbers
behind each figure next to it (``<name>_<part>.csv`` or ``.npz``, see
:mod:`rimless_ros.figures.figure_data`).  The Agg backend is used: no
display is needed.

Colours mean the same in every figure (:data:`figure_style.PALETTE`): blue = nonlinear
model (eq. 4.01), red = linearized model (eq. 4.015); theory / closed forms
are lines, simulation results (:func:`rimless_ros.model.simulation.simulate`)
are open markers.  Wherever both periods appear, the linear one is labelled
"linear T* (eq. 6.01)" and the other "nonlinear exact period".
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor
import math
import multiprocessing
import os
import sys
from typing import Callable, Dict, Optional, Sequence

import numpy as np
from rimless_ros.figures import extra_figures as extra
from rimless_ros.figures import figure_data as fd
from rimless_ros.figures.figure_captions import CAPTIONS  # noqa: F401 (re-exported)
from rimless_ros.figures.figure_style import (label_contours, legend_below,
                                              LINEAR_MARKER, map_axes, mask_patches, masked,
                                              MEASURED,
                                              MODEL_LABEL, PALETTE, pyplot, region_above,
                                              region_below, THEORY)
from rimless_ros.figures.figure_units import save_figure, write_failure
from rimless_ros.model.params import ParameterError

FORMATS = ('pdf', 'svg', 'png')
"""Image formats written by :func:`write_figures` (PDF and SVG vector)."""

DPI = 200
"""Resolution of the PNG files [dots per inch]."""

WORKERS = 2
"""Processes that compute and draw the figures in parallel (:func:`write_figures`)."""

MARK_EVERY = 3
"""Every how many steps Fig. 5 draws a marker (the thin line joins all of them)."""


# ---------------------------------------------------------------------------
# the figures
# ---------------------------------------------------------------------------

def draw_schematic(plt, data: fd.Data):
    """Fig. 1: the wheel on the slope with alpha, phi, theta, l, m, g, stance and swing legs."""
    from matplotlib.patches import Arc, FancyArrowPatch
    meta = {k: float(v[0]) for k, v in data['meta'].items()}
    alpha, phi, theta = meta['alpha'], meta['phi'], meta['theta']
    hub = np.array([meta['hub_x'], meta['hub_z']])
    ell = meta['leg_length']
    feet = np.column_stack([data['spokes']['foot_x'], data['spokes']['foot_z']])
    fig, ax = plt.subplots(figsize=(5.2, 4.0))
    ax.set_aspect('equal')
    # The slope through the stance foot (origin), falling downhill (+x).
    xs = np.array([-1.3, 1.9]) * ell
    ax.plot(xs, -np.tan(phi) * xs, color='k', linewidth=1.2)
    ax.fill_between(xs, -np.tan(phi) * xs, -np.tan(phi) * xs - 0.12 * ell, facecolor='0.93',
                    hatch='////', edgecolor='0.45', linewidth=0.0)
    # Spokes: others thin, stance leg and swing leg thick.
    for k, foot in enumerate(feet):
        if k in (0, 1):
            continue
        ax.plot([hub[0], foot[0]], [hub[1], foot[1]], color='0.55', linewidth=1.0)
    ax.plot([hub[0], feet[0, 0]], [hub[1], feet[0, 1]], color='k',
            linewidth=2.6, label='stance leg', solid_capstyle='round')
    ax.plot([hub[0], feet[1, 0]], [hub[1], feet[1, 1]], color=PALETTE['accent'],
            linewidth=2.6, label='swing leg (next to touch down)', solid_capstyle='round')
    ax.plot(*hub, 'o', color='k', markersize=9, zorder=5)
    ax.annotate('$m$', hub, xytext=(10, 8), textcoords='offset points', fontsize=12)
    # l along the stance leg.
    mid = 0.5 * hub
    normal = np.array([-hub[1], hub[0]]) / ell
    ax.annotate('$l$', mid - 0.09 * normal * ell, ha='center', va='center', fontsize=12)
    # theta: from the vertical through the stance foot to the stance leg.
    ax.plot([0.0, 0.0], [0.0, 0.62 * ell], color=PALETTE['reference'], linestyle='--',
            linewidth=0.9)
    r = 0.42 * ell
    ax.add_patch(Arc((0.0, 0.0), 2 * r, 2 * r, theta1=90.0 - math.degrees(theta),
                     theta2=90.0, color='k', linewidth=1.0))
    t_mid = math.radians(90.0) - theta / 2.0
    ax.annotate(r'$\theta$',
                (1.3 * r * math.cos(t_mid) - 0.04 * ell, 1.3 * r * math.sin(t_mid)),
                ha='center', va='center', fontsize=12)
    # alpha: between stance and swing legs at the hub.
    d0 = feet[0] - hub
    d1 = feet[1] - hub
    a0, a1 = (math.degrees(math.atan2(d[1], d[0])) for d in (d0, d1))
    ra = 0.3 * ell
    ax.add_patch(Arc(hub, 2 * ra, 2 * ra, theta1=min(a0, a1), theta2=max(a0, a1), color='k',
                     linewidth=1.0))
    am = math.radians(0.5 * (a0 + a1))
    ax.annotate(r'$\alpha$', hub + 1.25 * ra * np.array([math.cos(am), math.sin(am)]),
                ha='center', va='center', fontsize=12)
    # phi: between the horizontal (dashed, to the right) and the slope, above the ground.
    p0 = np.array([0.75 * ell, -np.tan(phi) * 0.75 * ell])
    rp = 0.6 * ell
    ax.plot([p0[0], p0[0] + rp + 0.35 * ell], [p0[1], p0[1]], color=PALETTE['reference'],
            linestyle='--', linewidth=0.9)
    ax.add_patch(Arc(p0, 2 * rp, 2 * rp, theta1=-math.degrees(phi), theta2=0.0, color='k',
                     linewidth=1.2))
    ax.annotate(r'$\phi$', p0 + np.array([rp + 0.05 * ell, -0.045 * ell]), ha='left',
                va='center', fontsize=12)
    # g: gravity arrow.
    g0 = np.array([-1.0 * ell, 1.05 * ell])
    ax.add_patch(FancyArrowPatch(g0, g0 - np.array([0.0, 0.4 * ell]), arrowstyle='-|>',
                                 mutation_scale=14, color='k', linewidth=1.2))
    ax.annotate('$g$', g0 - np.array([-0.05 * ell, 0.2 * ell]), ha='left', va='center',
                fontsize=12)
    ax.set_xlim(-1.3 * ell, 1.9 * ell)
    ax.set_ylim(-0.45 * ell, 2.05 * ell)
    ax.set_xlabel('x (horizontal, downhill) [m]')
    ax.set_ylabel('z (vertical) [m]')
    ax.set_title(rf'Fig. 1: rimless wheel, $\alpha$ = {alpha:.4f} rad ($\pi$/'
                 rf'{math.pi / alpha:.3g}), $\phi$ = {phi:g} rad, $\theta$ = {theta:.3f} rad')
    ax.grid(False)
    legend_below(fig, ax)
    return fig


def draw_com_paths(plt, data: fd.Data):
    """Fig. 2: CoM paths of both models, equal aspect."""
    fig, ax = plt.subplots(figsize=(5.6, 2.9))
    for model in ('nonlinear', 'linear'):
        path, stance = data['path'], data['stance']
        label = (r'nonlinear $(l\sin\theta,\ l\cos\theta)$' if model == 'nonlinear'
                 else r'linearized $(\bar{x}_c, \bar{z}_c)$, sec. III-C')
        ax.plot(path[f'x_{model}'], path[f'z_{model}'], color=PALETTE[model], linewidth=1.0,
                label=label + r', $|\theta| \leq 1$')
        # The nonlinear stance is drawn wider, under the linear one (they nearly coincide).
        ax.plot(stance[f'x_{model}'], stance[f'z_{model}'], color=PALETTE[model],
                linewidth=5.0 if model == 'nonlinear' else 2.2, label=f'{model}: steady '
                r'stance $\theta^+ \ldots \theta^-$')
    ax.set_aspect('equal')
    ax.set_xlabel(r'$x_c$ [m] (horizontal, from the stance foot)')
    ax.set_ylabel(r'$z_c$ [m]')
    ax.set_title('Fig. 2: CoM paths of the nonlinear and linearized models')
    ax.set_ylim(0.45, 1.08)
    legend_below(fig, ax)
    return fig


def draw_phase_plane(plt, data: fd.Data):
    """Fig. 3: steady gaits in the phase plane."""
    fig, ax = plt.subplots(figsize=(5.6, 3.6))
    for model in ('nonlinear', 'linear'):
        o = data[model]
        ax.plot(o['theta'], o['theta_dot'], color=PALETTE[model], **THEORY,
                label=f'{MODEL_LABEL[model]}: steady stance (simulated)')
        jump = data[f'{model}_impact']
        ax.plot(jump['theta'], jump['theta_dot'], color=PALETTE[model], linestyle=':',
                linewidth=1.2, label=f'{model}: impact (eq. 2.10)')
    ax.axvline(0.0, color=PALETTE['reference'], linewidth=0.8, linestyle='--',
               label=r'upright $\theta = 0$ (mid-stance)')
    ax.set_xlabel(r'$\theta$ [rad]')
    ax.set_ylabel(r'$\dot\theta$ [rad/s]')
    ax.set_title(r'Fig. 3: steady gaits in the phase plane ($\phi$ = 0.10 rad)')
    legend_below(fig, ax)
    return fig


def draw_energy(plt, data: fd.Data):
    """Fig. 4: E(x) over time for the linearized gait (and the nonlinear analogue)."""
    fig, axes = plt.subplots(2, 1, figsize=(6.0, 4.6), sharex=True)
    specs = (('linear', 'energy_linearized', r'$E(\mathbf{x})$ (eq. 3.03), linearized gait'),
             ('nonlinear', 'energy_nonlinear',
              r'$K + mgl\cos\theta$, nonlinear gait'))
    for ax, (model, key, label) in zip(axes, specs):
        d = data[model]
        # One line per stance, so the impact jumps are not drawn as slopes.
        stance = d['stance']
        for k in np.unique(stance):
            sel = stance == k
            ax.plot(d['time'][sel], d[key][sel], color=PALETTE[model], **THEORY,
                    label=label if k == stance[0] else None)
        imp = data[f'{model}_impacts']
        ax.axhline(imp['energy_eq'][0], color=PALETTE['reference'], linestyle='--',
                   linewidth=0.9, label='limit-cycle value')
        ax.set_ylabel('energy [J]')
        ax.legend(loc='upper right')
        lo, hi = np.min(d[key]), np.max(d[key])
        ax.set_ylim(lo - 0.05 * (hi - lo), hi + 0.35 * (hi - lo))
    axes[-1].set_xlabel('time [s]')
    axes[0].set_title('Fig. 4: total mechanical energy from a fast start')
    return fig


def draw_state_errors(plt, data: fd.Data, cos_alpha: float):
    """
    Fig. 5: |Delta theta_dot^-/+_i| against i (log scale) and the per-phase ratios.

    Top: the errors per model, every :data:`MARK_EVERY`-th marker on a thin
    line through all of them, so the cos(alpha) rate line stays visible.
    Bottom: the claim itself, the ratio of each phase, stance
    Delta theta_dot^-_{i+1} / Delta theta_dot^+_i and collision
    Delta theta_dot^+_i / Delta theta_dot^-_i, against cos(alpha) (eqs. 2.13, 4.12).
    """
    fig, axes = plt.subplots(2, 2, figsize=(7.2, 5.6),
                             gridspec_kw={'height_ratios': [1.4, 1.0]})
    for ax, model in zip(axes[0], ('nonlinear', 'linear')):
        d = data[model]
        marker = 'o' if model == 'nonlinear' else LINEAR_MARKER
        line = {'color': PALETTE[model], 'linewidth': 0.6, 'alpha': 0.6}
        ax.semilogy(d['step'], np.abs(d['error_minus']), **line)
        ax.semilogy(d['step'], np.abs(d['error_minus']), color=PALETTE[model],
                    **dict(MEASURED, marker=marker), markevery=MARK_EVERY,
                    label=r'$|\Delta\dot\theta^-_i|$ (simulated)')
        ax.semilogy(d['step_plus'], np.abs(d['error_plus']), color=PALETTE[model],
                    **dict(MEASURED, marker=marker, markersize=3.0,
                           markerfacecolor=PALETTE[model]), markevery=MARK_EVERY,
                    label=r'$|\Delta\dot\theta^+_i|$ (simulated, at $i + 1/2$, filled)')
        # Rate of eqs. 2.13 and 4.12: cos(alpha) per phase, from the first error.
        i = np.sort(np.concatenate([d['step'], d['step_plus']]))
        ref = np.abs(d['error_minus'][0]) * cos_alpha ** (2.0 * (i - d['step'][0]))
        ax.semilogy(i, ref, color=PALETTE['reference'], linewidth=1.0, linestyle='--',
                    label=r'$\cos\alpha$ per phase, $\cos^2\alpha$ per step')
        ax.set_title(MODEL_LABEL[model], color=PALETTE[model])
        ax.set_xlabel('step $i$')
    axes[0, 0].set_ylabel(r'$|\Delta\dot\theta|$ [rad/s]')
    for ax, phase in zip(axes[1], ('stance', 'collision')):
        for model in ('nonlinear', 'linear'):
            d = data[model]
            minus, plus = d['error_minus'], d['error_plus']
            if phase == 'stance':
                i, ratio = d['step'][:-1], minus[1:] / plus[:-1]
            else:
                i, ratio = d['step'], plus / minus
            marker = 'o' if model == 'nonlinear' else LINEAR_MARKER
            ax.plot(i, ratio, color=PALETTE[model], linewidth=0.6, alpha=0.6)
            ax.plot(i, ratio, color=PALETTE[model], **dict(MEASURED, marker=marker),
                    markevery=MARK_EVERY, label=f'{model} (simulated)')
        ax.axhline(cos_alpha, color=PALETTE['reference'], linewidth=1.0, linestyle='--',
                   label=rf'$\cos\alpha$ = {cos_alpha:.3f}')
        ax.set_title(r'stance: $\Delta\dot\theta^-_{i+1} / \Delta\dot\theta^+_i$'
                     if phase == 'stance' else
                     r'collision: $\Delta\dot\theta^+_i / \Delta\dot\theta^-_i$')
        ax.set_xlabel('step $i$')
        ax.legend(loc='upper right')
    # One scale for both phases (the collision ratio is cos(alpha) to 1e-12):
    # no offset notation.
    hi = max(ax.get_ylim()[1] for ax in axes[1])
    for ax in axes[1]:
        ax.set_ylim(cos_alpha - 0.25 * (hi - cos_alpha), hi + 0.5 * (hi - cos_alpha))
        ax.ticklabel_format(axis='y', useOffset=False)
    axes[1, 0].set_ylabel('error ratio per phase [-]')
    for ax in axes[0]:
        ax.legend(*_neutral_entries(ax), loc='upper right', fontsize=7)
    fig.suptitle('Fig. 5: state errors against the step number', y=1.0)
    fig.tight_layout()
    return fig


def _neutral_entries(ax) -> tuple:
    """Return the legend handles and labels of ``ax`` (its model is in the title)."""
    return ax.get_legend_handles_labels()


def draw_t_star_surface(plt, data: fd.Data):
    """Fig. 6: lit 3D surface of T*(alpha, phi) with the red T*(alpha, phi_min + 1e-4) curve."""
    from matplotlib import cm
    from matplotlib.colors import LightSource, LogNorm
    s, e = data['surface'], data['edge']
    fig = plt.figure(figsize=(6.4, 4.8))
    ax = fig.add_subplot(projection='3d')
    # Colour on a log scale: T* spans 0.05 s (steep slopes) to ~3 s near phi_min.
    norm = LogNorm(0.05, 4.0)
    # Grid order reversed along phi so that the facet normals point up (lit from above).
    a, p, t = (s[k][:, ::-1] for k in ('alpha', 'phi', 't_star'))
    colors = cm.viridis(norm(np.clip(t, 0.05, 4.0)))
    surf = ax.plot_surface(a, p, t, facecolors=colors, shade=True,
                           lightsource=LightSource(azdeg=300, altdeg=65), rstride=1, cstride=1,
                           linewidth=0.0, antialiased=False)
    surf.set_rasterized(True)
    ax.plot(e['alpha'], e['phi_edge'], e['t_star_edge'], color=PALETTE['linear'],
            linewidth=2.2, label=r'$T^*(\alpha, \phi_{\min} + 10^{-4})$', zorder=10)
    ax.set_xlabel(r'$\alpha$ [rad]')
    ax.set_ylabel(r'$\phi$ [rad]')
    ax.set_zlabel(r'linear $T^*$ [s]')
    ax.set_xlim(0.0, math.pi / 2.0)
    ax.set_ylim(0.0, 1.0)
    ax.set_zlim(0.0, 3.5)
    ax.view_init(elev=30, azim=-125)
    ax.set_box_aspect((1.4, 1.0, 0.9), zoom=0.9)
    bar = fig.colorbar(cm.ScalarMappable(norm=norm, cmap='viridis'), ax=ax, shrink=0.6,
                       pad=0.04, label=r'linear $T^*$ [s] (colour, log scale)')
    bar.set_ticks([0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 4.0])
    bar.set_ticklabels(['0.05', '0.1', '0.2', '0.5', '1', '2', '4'])
    bar.minorticks_off()
    ax.legend(loc='upper left', bbox_to_anchor=(0.0, 1.0))
    ax.set_title(r'Fig. 6: linear $T^*(\alpha, \phi)$ (eqs. 6.01-6.02)')
    return fig


def draw_t_star_map(plt, data: fd.Data):
    """Fig. 7: contours of T*(alpha, phi) with every mask labelled by its condition."""
    g, c = data['grid'], data['curves']
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    levels = np.arange(0.0, 1.51, 0.125)
    cf = ax.contourf(g['alpha'], g['phi'], masked(g['t_star']).T, levels=levels,
                     cmap='viridis', extend='max')
    cf.set_rasterized(True)
    cs = ax.contour(g['alpha'], g['phi'], masked(g['t_star']).T,
                    levels=[0.25, 0.5, 0.75, 1.0, 1.25, 1.5], colors='k', linewidths=0.6)
    map_axes(ax, 1.0)
    label_contours(ax, cs, c['alpha'], c['phi_min_linear'], '%.2f s',
                   phi_top=math.pi / 2.0 - c['alpha'] / 2.0)
    # Exact boundaries (closed forms), not the grid cells: phi_min and
    # alpha/2 + phi = pi/2.
    region_below(ax, c['alpha'], c['phi_min_linear'])
    region_above(ax, c['alpha'], math.pi / 2.0 - c['alpha'] / 2.0, 1.0, '////')
    ax.plot(c['alpha'], c['phi_min_linear'], color=PALETTE['linear'], **THEORY,
            label=r'$\phi_{\min} = (\alpha/2)\tan^2(\alpha/2)$')
    ax.plot(c['alpha'], 1.0 - c['alpha'] / 2.0, color=PALETTE['reference'], linestyle='--',
            linewidth=1.0, label=r'$\alpha/2 + \phi = 1$ (eq. 3.05)')
    fig.colorbar(cf, ax=ax, label=r'linear $T^*$ [s]', pad=0.02)
    handles = mask_patches([
        (PALETTE['mask'], '', r'no gait: $\phi \leq \phi_{\min}$'),
        ('white', '////', r'no posture: $\alpha/2 + \phi \geq \pi/2$')])
    legend_below(fig, ax, extra=handles)
    ax.set_title(r'Fig. 7: linear $T^*(\alpha, \phi)$ in the $\alpha$-$\phi$ plane')
    return fig


# ---------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------

def drawers(params) -> Dict[str, Callable]:
    """Return ``{figure name: draw(plt, data) -> Figure}`` for the parameters ``params``."""
    example = (params.alpha, params.phi)
    return {
        'fig1_schematic': draw_schematic,
        'fig2_com_paths': draw_com_paths,
        'fig3_phase_plane': draw_phase_plane,
        'fig4_energy': draw_energy,
        'fig5_state_errors': lambda plt, d: draw_state_errors(plt, d, math.cos(params.alpha)),
        'fig6_t_star_surface': draw_t_star_surface,
        'fig7_t_star_map': draw_t_star_map,
        'forming_condition': lambda plt, d: extra.draw_forming(plt, d, example),
        'cobweb_return_map': lambda plt, d: extra.draw_cobweb(plt, d, params.alpha),
        't_star_vs_phi': extra.draw_t_star_vs_phi,
        'eigenvalue_vs_alpha': extra.draw_eigenvalues,
        'period_difference_map': lambda plt, d: extra.draw_period_difference(plt, d, example),
        'q_bar_comparison': extra.draw_q_bar,
    }


def check_formats(formats: Sequence[str]) -> tuple:
    """Return ``formats`` as a tuple, or raise ParameterError naming a bad one."""
    formats = tuple(formats)
    bad = [f for f in formats if f not in FORMATS]
    if bad or not formats:
        raise ParameterError(f'formats must be a non-empty subset of {", ".join(FORMATS)}, '
                             f'got {", ".join(map(str, formats)) or "none"}')
    return formats


def write_figures(out_dir: str, formats: Sequence[str] = FORMATS,
                  progress: Optional[Callable[[str], None]] = None,
                  which: Sequence[str] = fd.FIGURES) -> Dict[str, Dict[str, object]]:
    """
    Draw the figures ``which`` into ``out_dir`` (created if missing).

    Returns ``{name: {'files': [paths], 'data': figure data}}``; the data
    files (CSV/npz) are listed with the images.  ``progress`` is called with
    one line per written figure.  Bad ``formats``/``which`` raise
    ParameterError; an unwritable ``out_dir`` raises OSError.
    """
    formats = check_formats(formats)
    unknown = [w for w in which if w not in fd.FIGURES]
    if unknown:
        raise ParameterError(f'figure must be one of {", ".join(fd.FIGURES)}, '
                             f'got {unknown[0]!r}')
    os.makedirs(out_dir, exist_ok=True)
    jobs = [(out_dir, name, formats) for name in which]
    out: Dict[str, Dict[str, object]] = {}
    # Each figure is computed once and drawn in the process that computed it;
    # two workers halve the wall time on two cores (the slowest figure is a
    # third of the total).
    workers = min(WORKERS, len(jobs), os.cpu_count() or 1)
    if workers <= 1:
        results = map(write_one, jobs)
        pool = None
    else:
        pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context('spawn'))
        results = pool.map(write_one, jobs)
    try:
        for name, result in zip(which, results):
            out[name] = result
            if progress is not None:
                progress(f'wrote {name}: ' + ', '.join(os.path.basename(str(f))
                                                       for f in result['files']))
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    return out


def write_one(job: tuple) -> Dict[str, object]:
    """Compute, write and draw one figure: ``job`` = (out_dir, name, formats)."""
    out_dir, name, formats = job
    plt = pyplot()
    params = fd.paper_params()
    data = fd.figure_data(name, params)
    files = fd.write_data(out_dir, name, data)
    files += save_figure(plt, drawers(params)[name](plt, data), out_dir, name, formats, DPI)
    return {'files': files, 'data': data}


def configure_parser(parser: argparse.ArgumentParser, required: bool = True) -> None:
    """
    Add the options of ``rimless figures --out DIR [--formats pdf,svg,png]``.

    ``required=False`` when the parser also offers the Rerun recording
    (``--rrd``); :func:`run` then does nothing without ``--out``.
    """
    parser.add_argument('--out', required=required, default=None, metavar='DIR',
                        help='write the static figures (PDF/SVG/PNG) and their data '
                             '(CSV/npz) into DIR (created if missing)')
    parser.add_argument('--formats', default=','.join(FORMATS),
                        help=f'comma-separated image formats of --out ({",".join(FORMATS)})')
    parser.add_argument('--metastability', action='store_true',
                        help='with --out: also the rough-terrain figures (MFPT against sigma, '
                             'quasi-stationary density, fall-mode map; ~30 s)')


def run(args: argparse.Namespace) -> int:
    """
    Write the figures of ``args.out`` (nothing if None); return 0.

    Bad input raises ParameterError with a one-line message naming the value
    (``rimless`` prints it and exits 2), before anything is written.  A file
    that cannot be written (a full disk) raises OSError naming it
    (:func:`~rimless_ros.figures.figure_units.write_failure`; exit 1).
    """
    if args.out is None:
        return 0
    formats = tuple(f.strip() for f in str(args.formats).split(',') if f.strip())
    try:
        check_formats(formats)
    except ParameterError as exc:
        raise ParameterError(f'--formats: {exc}') from None
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        raise ParameterError(f'--out is not a directory: {args.out!r}')
    try:
        os.makedirs(args.out, exist_ok=True)
    except OSError as exc:
        raise ParameterError(f'--out {args.out!r}: {exc.strerror or exc}') from None
    # A failed write (a full disk) is an OSError naming the file, for the caller to
    # report (exit 1); the file is as it was before (figure_units.complete_file).
    write_figures(args.out, formats, progress=print)
    if getattr(args, 'metastability', False):
        from rimless_ros.figures import metastability_figures
        metastability_figures.write_figures(args.out, formats, progress=print)
    return 0


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point: ``python -m rimless_ros.figures.paper_figures --out DIR``."""
    parser = argparse.ArgumentParser(prog='rimless figures', description=__doc__.split('\n')[1])
    configure_parser(parser)
    args = parser.parse_args(argv)
    try:
        return run(args)
    except ParameterError as exc:
        print(f'rimless figures: error: {exc}', file=sys.stderr)
        return 2
    except OSError as exc:
        print(f'rimless figures: error: {write_failure(exc)}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())

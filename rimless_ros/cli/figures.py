"""
``rimless figures [--out DIR] [--rrd paper.rrd [--png DIR]]``: the paper's figures.

``--out DIR`` writes the static matplotlib figures (PDF/SVG/PNG and their
data, :mod:`rimless_ros.figures.paper_figures`); ``--rrd`` the Rerun
recording (:mod:`rimless_ros.rerun_views.paper_recording`), one tab per
figure; at least one of them is required.  The modules are imported when
the command runs; this module checks the options (one-line errors, exit
status 2) and writes the outputs and the screenshots.  Every file is
written complete or not at all: a full disk is exit status 1 with one line
naming the file, which is then as it was before (or absent); a screenshot
is taken into a temporary directory, checked (:func:`check_png`) and then
copied into ``--png DIR`` through :func:`rimless_ros.output.files.replacing`.
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import tempfile

from rimless_ros.cli.args import CommandError, finite_float, positive_int, UsageError
from rimless_ros.model import theory
from rimless_ros.model.params import WheelParams


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Add the ``rimless figures`` options (matplotlib ``--out`` and Rerun ``--rrd``)."""
    from rimless_ros.figures import paper_figures
    paper_figures.configure_parser(parser, required=False)
    parser.add_argument('--rrd', default=None, help='output .rrd recording (one tab per figure)')
    parser.add_argument('--png', default=None, metavar='DIR',
                        help='also write one headless screenshot per figure (tab) into DIR')
    parser.add_argument('--alpha', type=finite_float, default=math.pi / 6.0,
                        help='angle between legs [rad] (pi/6; the paper does not state it)')
    parser.add_argument('--phi', type=finite_float, default=0.10,
                        help="slope [rad] (0.10, the paper's example)")
    parser.add_argument('--steps', type=positive_int, default=30,
                        help='steps of the fast start of Figs. 4-5 (30)')
    parser.add_argument('--grid', type=positive_int, default=120,
                        help='grid resolution of the Fig. 6 surface (120)')
    parser.add_argument('--window-size', default='1600x1000',
                        help='screenshot size in points, WIDTHxHEIGHT (1600x1000)')


PNG_END = b'\x00\x00\x00\x00IEND\xaeB`\x82'
"""The last 12 bytes of every complete PNG file: the empty IEND chunk with its CRC."""


def check_png(path: str) -> None:
    """Raise OSError (naming ``path``) unless ``path`` is a PNG file that ends complete."""
    with open(path, 'rb') as f:
        head = f.read(8)
        f.seek(0, os.SEEK_END)
        f.seek(max(f.tell() - len(PNG_END), 0))
        tail = f.read()
    if head != b'\x89PNG\r\n\x1a\n' or tail != PNG_END:
        raise OSError(None, 'the screenshot is not a complete PNG file', path)


def paper_figures_run(args: argparse.Namespace) -> int:
    """Write ``--out`` (:func:`rimless_ros.figures.paper_figures.run`); a failed write: exit 1."""
    from rimless_ros.figures import paper_figures
    from rimless_ros.figures.figure_units import write_failure
    try:
        return paper_figures.run(args)
    except OSError as exc:
        raise CommandError(write_failure(exc)) from None


def write_screenshot(shot: str, png: str) -> None:
    """Copy the checked screenshot ``shot`` to ``png``, complete or not at all (exit 1)."""
    from rimless_ros.output.files import replacing
    try:
        check_png(shot)
        with open(shot, 'rb') as src, replacing(png) as out:
            shutil.copyfileobj(src, out)
    except OSError as exc:
        raise CommandError(f'cannot write {png!r}: {exc.strerror or exc}') from None


def run(args: argparse.Namespace) -> int:
    """Run ``rimless figures``; bad input raises UsageError / ParameterError."""
    if args.out is None and args.rrd is None:
        raise UsageError('give --out DIR (matplotlib figures) and/or --rrd FILE.rrd '
                         '(Rerun recording)')
    if args.rrd is None:
        if args.png is not None:
            raise UsageError('--png needs --rrd (it screenshots the Rerun recording)')
        return paper_figures_run(args)
    from rimless_ros.rerun_views.paper_recording import (check_unshare, FIGURES,
                                                         figures_blueprint, ScreenshotError,
                                                         write_recording)
    from rimless_ros.rerun_views.rerun_io import (check_rrd_path, RecordingPathError,
                                                  screenshot_tab)
    params = WheelParams(alpha=args.alpha, phi=args.phi)
    for model_name in ('linear', 'nonlinear'):
        if not theory.walks(params, model_name):
            raise UsageError(f'the {model_name} model has no steady gait at alpha = '
                             f'{args.alpha:g} rad, phi = {args.phi:g} rad; choose phi in '
                             f'({theory.phi_min(args.alpha, "nonlinear"):.4g}, '
                             f'{theory.phi_max(args.alpha):.4g}) rad')
    if not 2 <= args.steps <= 1000:
        raise UsageError(f'--steps must be in [2, 1000], got {args.steps}')
    if not 4 <= args.grid <= 1000:
        raise UsageError(f'--grid must be in [4, 1000], got {args.grid}')
    rrd = args.rrd
    if not rrd.endswith('.rrd'):
        raise UsageError(f'--rrd must end in .rrd, got {rrd!r}')
    parent = os.path.dirname(os.path.abspath(rrd))
    if not os.path.isdir(parent):
        raise UsageError(f'--rrd directory does not exist: {parent!r}')
    try:
        check_rrd_path(rrd)  # a directory, an unwritable parent or file
    except RecordingPathError as exc:
        raise UsageError(f'--rrd: {exc}') from None
    size = str(args.window_size)
    parts = size.split('x')
    if len(parts) != 2 or not all(p.isdigit() and 100 <= int(p) <= 8000 for p in parts):
        raise UsageError(f'--window-size must be WIDTHxHEIGHT with 100..8000 each, got {size!r}')
    if args.png is not None:
        if os.path.exists(args.png) and not os.path.isdir(args.png):
            raise UsageError(f'--png is not a directory: {args.png!r}')
        try:
            check_unshare()
        except ScreenshotError as exc:
            raise UsageError(str(exc)) from None
    if args.out is not None:
        paper_figures_run(args)
    try:
        write_recording(rrd, params, args.steps, args.grid)
    except (RecordingPathError, OSError) as exc:
        raise UsageError(f'--rrd: {exc}') from None
    print(f'wrote {rrd}: {", ".join(FIGURES)} (alpha = {params.alpha:.6g} rad, '
          f'phi = {params.phi:.6g} rad)')
    if args.png is None:
        return 0
    try:
        os.makedirs(args.png, exist_ok=True)  # created like --out
    except OSError as exc:
        raise UsageError(f'--png {args.png!r}: {exc.strerror or exc}') from None
    # One screenshot per tab: the same recording with that tab's layout appended.
    for index, name in enumerate(FIGURES):
        png = os.path.join(args.png, f'{name}.png')
        with tempfile.TemporaryDirectory(prefix='rimless-png-') as tmp:
            shot = os.path.join(tmp, f'{name}.png')
            try:
                screenshot_tab(rrd, figures_blueprint(FIGURES, active=index, params=params),
                               'rimless_ros_figures', shot, size)
            except ScreenshotError as exc:
                raise UsageError(str(exc)) from None
            write_screenshot(shot, png)
        print(f'wrote {png}')
    return 0

"""
The ``rimless`` command line: a thin front end over the core modules.

Subcommands::

    rimless theory   --alpha A --phi P [--mass M --leg-length L --gravity G] [--json]
    rimless simulate --alpha A --phi P --steps N [--model nonlinear|linear]
                     [--theta-dot0 V] [--json | --jsonl]
    rimless sweep    --out FILE.csv|FILE.npz [grid options] [--json]
    rimless demo     ...   (ROS 2: simulator + analyzer, see rimless_ros.cli.demo)
    rimless figures  ...   (the paper's figures in Rerun, see rimless_ros.cli.figures)
    rimless record   ...   (rosbag2/MCAP recording, see rimless_ros.cli.record)
    rimless replay   ...   (offline analysis of a bag into Rerun, see rimless_ros.cli.replay)

``simulate`` (:mod:`rimless_ros.cli.simulate`) and the last four live in
their own modules, imported only when they run.  Bad arguments exit with
status 2 and a one-line message on stderr; no traceback is ever shown
(:func:`rimless_ros.cli.args.report_errors`).  JSON output has the
documented keys (README) and uses ``null`` for quantities that do not exist.
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
import sys
from types import ModuleType
from typing import Any, Dict, Iterable, List, Optional, Sequence

from rimless_ros.cli.args import (add_physics_arguments, finite_float, format_table,
                                  format_value, params_from_args, Parser,
                                  positive_int, print_json, report_errors, UsageError)
from rimless_ros.core.params import WheelParams
from rimless_ros.core.reporting import dumps, missing_dependency, one_line


# ---------------------------------------------------------------------------
# theory
# ---------------------------------------------------------------------------

THEORY_ROWS = [
    ('walks', 'steady gait exists', '-'),
    ('epsilon', 'energy-loss coefficient cos^2(alpha), eq. 2.02', '-'),
    ('delta_e', 'restored energy per step, eq. 2.02', 'J'),
    ('k_eq', 'K^-_eq = dE/(1-eps), eq. 2.03', 'J'),
    ('theta_dot_minus_eq', 'theta_dot^-_eq', 'rad/s'),
    ('theta_dot_plus_eq', 'theta_dot^+_eq = cos(alpha) theta_dot^-_eq, eq. 2.12', 'rad/s'),
    ('r_bar', 'collision error gain R_bar, eq. 2.14', '-'),
    ('q_bar', 'stance error gain Q_bar, eq. 4.12', '-'),
    ('eigenvalue', 'return-map eigenvalue Q_bar R_bar, eq. 4.13', '-'),
    ('F', 'F(alpha, phi) = tanh(omega T*), eq. 6.02', '-'),
    ('step_period', 'steady step period (linear T*, eq. 6.01)', 's'),
    ('phi_min', 'lower slope bound', 'rad'),
    ('phi_max', 'upper slope bound (lift-off)', 'rad'),
    ('effective_range_ok', 'alpha/2 + phi <= 1, eq. 3.05', '-'),
]


def cmd_theory(args: argparse.Namespace) -> int:
    """``rimless theory``: every closed form for one (alpha, phi)."""
    from rimless_ros.core import theory
    params = params_from_args(args)
    result = theory.summary(params)
    if args.json:
        print_json(result)
        return 0
    lin, nl = result['linear'], result['nonlinear']
    print(f'rimless wheel: alpha = {params.alpha:.10g} rad, phi = {params.phi:.10g} rad, '
          f'm = {params.mass:g} kg, l = {params.leg_length:g} m, g = {params.gravity:g} m/s^2')
    rows = [(desc, unit, lin.get(key), nl.get(key)) for key, desc, unit in THEORY_ROWS]
    print(format_table(rows, ['quantity', 'unit', 'linear', 'nonlinear']))
    return 0


# ---------------------------------------------------------------------------
# sweep
# ---------------------------------------------------------------------------

SWEEP_FIELDS = ('phi_min_linear', 'phi_min_nonlinear', 'phi_max', 'F', 't_star',
                't_nonlinear', 'walks_linear', 'walks_nonlinear')


def cmd_sweep(args: argparse.Namespace) -> int:
    """``rimless sweep``: maps of T*, the nonlinear period and gait existence."""
    import numpy as np

    from rimless_ros.core import theory
    for alpha in (args.alpha_min, args.alpha_max):
        WheelParams(alpha=alpha, phi=0.0, mass=args.mass, leg_length=args.leg_length,
                    gravity=args.gravity)
    if not args.alpha_min < args.alpha_max:
        raise UsageError(f'--alpha-min ({args.alpha_min}) must be < --alpha-max '
                         f'({args.alpha_max})')
    if not args.phi_min < args.phi_max:
        raise UsageError(f'--phi-min ({args.phi_min}) must be < --phi-max ({args.phi_max})')
    if not args.phi_min >= 0.0 or not args.phi_max < math.pi / 2.0:
        raise UsageError(f'--phi-min/--phi-max must lie in [0, pi/2) rad, got '
                         f'{args.phi_min}, {args.phi_max}')
    out = args.out
    if not (out.endswith('.csv') or out.endswith('.npz')):
        raise UsageError(f'--out must end in .csv or .npz, got {out!r}')
    out_dir = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(out_dir) or not os.access(out_dir, os.W_OK):
        raise UsageError(f'cannot write {out!r}: directory {out_dir!r} does not exist or is '
                         'not writable')
    omega = math.sqrt(args.gravity / args.leg_length)
    alpha = np.linspace(args.alpha_min, args.alpha_max, args.alpha_n)
    phi = np.linspace(args.phi_min, args.phi_max, args.phi_n)
    chunks: List[Dict[str, Any]] = []
    rows_per_chunk = max(1, 200_000 // max(1, args.phi_n))
    from rimless_ros.cli.progress import progress_bar
    with progress_bar('sweep', total=len(alpha), unit='row', enabled=not args.quiet) as bar:
        for start in range(0, len(alpha), rows_per_chunk):
            chunk = theory.sweep(alpha[start:start + rows_per_chunk], phi, omega)
            chunks.append(chunk)
            bar.update(len(chunk['phi_max']))
    maps = {key: np.concatenate([c[key] for c in chunks]) for key in SWEEP_FIELDS}
    summary = sweep_summary(alpha, phi, maps)
    summary.update(out=out, omega=omega, gravity=args.gravity, leg_length=args.leg_length)
    try:
        if out.endswith('.npz'):
            np.savez_compressed(out, alpha=alpha, phi=phi, **maps)
            with open(out[:-4] + '.json', 'w') as fh:
                fh.write(dumps(summary, indent=2))
        else:
            _write_sweep_csv(out, alpha, phi, maps)
    except OSError as exc:
        raise UsageError(f'cannot write {out!r}: {exc.strerror}') from None
    if args.json:
        print_json(summary)
    else:
        print(f'wrote {out}: {len(alpha)} x {len(phi)} grid')
        for key, value in summary.items():
            print(f'  {key}: {format_value(value)}')
    return 0


def sweep_summary(alpha: Any, phi: Any, maps: Dict[str, Any]) -> Dict[str, Any]:
    """Summarize a sweep: counts and ranges (JSON-ready)."""
    import numpy as np
    exists = maps['phi_min_nonlinear'] < maps['phi_max']
    alpha_crit: Optional[float] = None
    if exists.any() and not exists.all():
        alpha_crit = float(alpha[np.nonzero(exists)[0].max()])

    def rng(a: Any) -> List[Optional[float]]:
        finite = a[np.isfinite(a)]
        return [float(finite.min()), float(finite.max())] if finite.size else [None, None]
    return {
        'alpha_n': int(len(alpha)), 'phi_n': int(len(phi)),
        'alpha_range': [float(alpha[0]), float(alpha[-1])],
        'phi_range': [float(phi[0]), float(phi[-1])],
        'cells_walking_linear': int(maps['walks_linear'].sum()),
        'cells_walking_nonlinear': int(maps['walks_nonlinear'].sum()),
        't_star_range': rng(maps['t_star']),
        't_nonlinear_range': rng(maps['t_nonlinear']),
        'largest_alpha_with_forming_interval': alpha_crit,
    }


def _write_sweep_csv(path: str, alpha: Any, phi: Any, maps: Dict[str, Any]) -> None:
    import numpy as np
    a, p = np.meshgrid(alpha, phi, indexing='ij')
    cols = [a.ravel(), p.ravel()]
    for key in SWEEP_FIELDS:
        value = maps[key]
        if value.ndim == 1:
            value = np.repeat(value[:, None], len(phi), axis=1)
        cols.append(value.ravel().astype(float))
    table = np.column_stack(cols)
    np.savetxt(path, table, delimiter=',', fmt='%.17g',
               header=','.join(('alpha', 'phi') + SWEEP_FIELDS), comments='')


# ---------------------------------------------------------------------------
# parser and dispatch
# ---------------------------------------------------------------------------

# Subcommands that live in their own modules, imported only when they run (so
# that ``rimless --help`` and ``rimless theory`` load neither rclpy nor rerun):
# name -> (module with configure_parser(parser) and run(args) -> int, help).
EXTERNAL_COMMANDS = {
    'simulate': ('rimless_ros.cli.simulate', 'exact hybrid simulation (streamed JSON)'),
    'demo': ('rimless_ros.cli.demo',
             'run both ROS 2 nodes and show theory next to measurement'),
    'figures': ('rimless_ros.cli.figures', "the paper's figures as a Rerun recording"),
    'record': ('rimless_ros.cli.record',
               'record the simulator topics to a rosbag2 (MCAP) bag'),
    'replay': ('rimless_ros.cli.replay',
               'analyze a recorded bag offline into a Rerun recording'),
}


def build_parser(configure: Optional[Iterable[str]] = None) -> argparse.ArgumentParser:
    """
    Build the ``rimless`` argument parser.

    ``configure`` names the :data:`EXTERNAL_COMMANDS` whose module is imported
    to add its options (None = all of them); the others are listed with their
    help only.  Raises :class:`UsageError` if such a module needs a
    third-party package that is not installed.
    """
    wanted = set(EXTERNAL_COMMANDS if configure is None else configure)
    parser = Parser(prog='rimless', description=__doc__.split('\n')[0])
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', parser_class=Parser)
    sub.required = True

    p = sub.add_parser('theory', help="the paper's closed forms (both models)")
    add_physics_arguments(p)
    p.add_argument('--json', action='store_true', help='machine-readable output')
    p.set_defaults(func=cmd_theory)

    p = sub.add_parser('sweep', help='maps of T*, nonlinear period, gait existence')
    p.add_argument('--out', required=True, help='output .csv, or .npz (+ .json summary)')
    p.add_argument('--alpha-min', type=finite_float, default=0.01, help='[rad] (0.01)')
    p.add_argument('--alpha-max', type=finite_float, default=math.pi / 2.0 - 0.01,
                   help='[rad] (pi/2 - 0.01)')
    p.add_argument('--alpha-n', type=positive_int, default=200, help='grid points (200)')
    p.add_argument('--phi-min', type=finite_float, default=0.001, help='[rad] (0.001)')
    p.add_argument('--phi-max', type=finite_float, default=1.0, help='[rad] (1.0)')
    p.add_argument('--phi-n', type=positive_int, default=200, help='grid points (200)')
    add_physics_arguments(p, slope=False)
    p.add_argument('--quiet', action='store_true', help='no progress bar')
    p.add_argument('--json', action='store_true', help='summary as JSON')
    p.set_defaults(func=cmd_sweep)

    for name, (module_name, help_text) in EXTERNAL_COMMANDS.items():
        p = sub.add_parser(name, help=help_text)
        if name in wanted:
            module = load_command(name)
            module.configure_parser(p)
            p.set_defaults(func=module.run)
    return parser


def load_command(name: str) -> ModuleType:
    """
    Import the module of subcommand ``name`` (:data:`EXTERNAL_COMMANDS`).

    A missing third-party package (rclpy, rerun, rosbags, ...) is a
    :class:`UsageError` "not available in this install"; an ImportError of a
    ``rimless_ros`` module is a bug and propagates as such.
    """
    module_name = EXTERNAL_COMMANDS[name][0]
    try:
        return importlib.import_module(module_name)
    except ImportError as exc:
        if not missing_dependency(exc):
            raise
        raise UsageError(f'the {name!r} command is not available in this install '
                         f'({module_name}: {one_line(exc)})') from None


def _command_in(argv: Sequence[str]) -> Optional[str]:
    """Return the subcommand named in ``argv`` (the first non-option word), if any."""
    for word in argv:
        if not word.startswith('-'):
            return word
    return None


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of ``rimless``; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    command = _command_in(argv)
    configure = [command] if command in EXTERNAL_COMMANDS else []

    def run() -> int:
        args = build_parser(configure).parse_args(argv)
        return int(args.func(args))
    return report_errors(command or 'rimless', run)


if __name__ == '__main__':
    sys.exit(main())

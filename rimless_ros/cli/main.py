"""
The ``rimless`` command line: a thin front end over the core modules.

Subcommands::

    rimless theory   --alpha A --phi P [--mass M --leg-length L --gravity G] [--json]
    rimless simulate --alpha A --phi P --steps N [--model nonlinear|linear]
                     [--theta-dot0 V] [--json]
    rimless sweep    --out FILE.csv|FILE.npz [grid options] [--json]
    rimless demo     ...   (ROS 2: simulator + analyzer, see rimless_ros.cli.demo)
    rimless figures  ...   (the paper's figures in Rerun,
                            see rimless_ros.visualization.paper_recording)
    rimless record   ...   (rosbag2/MCAP recording, see rimless_ros.cli.bags)
    rimless replay   ...   (offline analysis of a bag into Rerun, see rimless_ros.cli.bags)

Bad arguments exit with status 2 and a one-line message on stderr; no
traceback is ever shown.  JSON output has the documented keys (README) and
uses ``null`` for quantities that do not exist.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import sys
from typing import Any, Callable, Dict, List, Optional, Sequence

from rimless_ros.core.params import MODELS, ParameterError, WheelParams


class UsageError(Exception):
    """Bad command-line input; reported as one line with exit status 2."""


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line and exit with status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        """Print ``prog: error: message`` and exit 2 (no usage block)."""
        sys.stderr.write(f'{self.prog}: error: {message}\n')
        sys.exit(2)


def finite_float(text: str) -> float:
    """Argparse type: a finite float."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a number, got {text!r}') from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f'expected a finite number, got {text!r}')
    return value


def non_negative_int(text: str) -> int:
    """Argparse type: an integer >= 0."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected an integer >= 0, got {text!r}') from None
    if value < 0:
        raise argparse.ArgumentTypeError(f'expected an integer >= 0, got {text!r}')
    return value


def positive_int(text: str) -> int:
    """Argparse type: an integer >= 1."""
    value = non_negative_int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f'expected an integer >= 1, got {text!r}')
    return value


def add_physics_arguments(parser: argparse.ArgumentParser, slope: bool = True) -> None:
    """Add --alpha/--phi (required) and --mass/--leg-length/--gravity (SI units)."""
    if slope:
        parser.add_argument('--alpha', type=finite_float, required=True,
                            help='angle between adjacent legs [rad], in (0, pi/2)')
        parser.add_argument('--phi', type=finite_float, required=True,
                            help='slope [rad], |phi| < pi/2 - alpha/2')
    parser.add_argument('--mass', type=finite_float, default=1.0, help='mass m [kg] (1)')
    parser.add_argument('--leg-length', type=finite_float, default=1.0,
                        help='leg length l [m] (1)')
    parser.add_argument('--gravity', type=finite_float, default=9.81,
                        help='gravity g [m/s^2] (9.81)')


def params_from_args(args: argparse.Namespace) -> WheelParams:
    """Build validated :class:`WheelParams` from parsed arguments."""
    return WheelParams(alpha=args.alpha, phi=args.phi, mass=args.mass,
                       leg_length=args.leg_length, gravity=args.gravity)


def json_ready(value: Any) -> Any:
    """Convert numpy scalars and non-finite floats (-> None) for strict JSON."""
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if hasattr(value, 'item') and not isinstance(value, (str, bytes)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def print_json(obj: Any) -> None:
    """Write ``obj`` as strict JSON (no NaN) to stdout."""
    json.dump(json_ready(obj), sys.stdout, indent=2, allow_nan=False)
    sys.stdout.write('\n')


def _fmt(value: Any) -> str:
    if value is None:
        return '-'
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    if isinstance(value, float):
        return f'{value:.10g}'
    return str(value)


def format_table(rows: Sequence[Sequence[Any]], header: Sequence[str]) -> str:
    """Plain aligned text table."""
    cells = [[str(h) for h in header]] + [[_fmt(c) for c in row] for row in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    lines = ['  '.join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in cells]
    lines.insert(1, '  '.join('-' * w for w in widths))
    return '\n'.join(lines)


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
# simulate
# ---------------------------------------------------------------------------

def cmd_simulate(args: argparse.Namespace) -> int:
    """``rimless simulate``: the exact hybrid simulation for N impacts."""
    from rimless_ros.core import hybrid as model
    params = params_from_args(args)
    result = model.simulate(params, args.model, args.steps, args.theta_dot0)
    impacts = [i.as_dict() for i in result.impacts]
    for row in impacts:
        for key in ('alpha', 'phi', 'alpha_next', 'phi_next'):
            row.pop(key)
    out: Dict[str, Any] = {
        'params': dict(params.as_dict(), model=result.model, theta_dot0=result.theta_dot0,
                       steps=args.steps),
        'status': result.status,
        'reason': result.reason,
        'rest_time': result.rest_time,
        'flight': result.flight,
        'impacts': impacts,
    }
    if args.json:
        print_json(out)
        return 0
    print(f'{result.model} rimless wheel, alpha = {params.alpha:.10g} rad, '
          f'phi = {params.phi:.10g} rad, theta_dot0 = {result.theta_dot0:.10g} rad/s')
    header = ['step', 'time [s]', 'theta- [rad]', 'theta_dot- [rad/s]', 'theta+ [rad]',
              'theta_dot+ [rad/s]', 'period [s]', 'direction']
    rows = [(i['step'], i['time'], i['theta_minus'], i['theta_dot_minus'], i['theta_plus'],
             i['theta_dot_plus'], i['period'], i['direction']) for i in impacts]
    if rows:
        print(format_table(rows, header))
    print(f'status: {result.status} ({result.reason})')
    return 0


# ---------------------------------------------------------------------------
# sweep
# ---------------------------------------------------------------------------

SWEEP_FIELDS = ('phi_min_linear', 'phi_min_nonlinear', 'phi_max', 'F', 't_star',
                't_nonlinear', 'walks_linear', 'walks_nonlinear')


def _progress(done: int, total: int, stream=None) -> None:
    stream = stream or sys.stderr
    if not stream.isatty() and done not in (total,) and done % max(1, total // 10):
        return
    width = 30
    filled = int(width * done / total)
    stream.write(f'\rsweep [{"#" * filled}{"." * (width - filled)}] {done}/{total} rows')
    if done == total:
        stream.write('\n')
    stream.flush()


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
    show = not args.quiet
    for start in range(0, len(alpha), rows_per_chunk):
        chunks.append(theory.sweep(alpha[start:start + rows_per_chunk], phi, omega))
        if show:
            _progress(min(len(alpha), start + rows_per_chunk), len(alpha))
    maps = {key: np.concatenate([c[key] for c in chunks]) for key in SWEEP_FIELDS}
    summary = sweep_summary(alpha, phi, maps)
    summary.update(out=out, omega=omega, gravity=args.gravity, leg_length=args.leg_length)
    try:
        if out.endswith('.npz'):
            np.savez_compressed(out, alpha=alpha, phi=phi, **maps)
            with open(out[:-4] + '.json', 'w') as fh:
                json.dump(json_ready(summary), fh, indent=2, allow_nan=False)
        else:
            _write_sweep_csv(out, alpha, phi, maps)
    except OSError as exc:
        raise UsageError(f'cannot write {out!r}: {exc.strerror}') from None
    if args.json:
        print_json(summary)
    else:
        print(f'wrote {out}: {len(alpha)} x {len(phi)} grid')
        for key, value in summary.items():
            print(f'  {key}: {_fmt(value)}')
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

# Subcommands that live in their own modules, imported lazily:
# name -> (module, configure_parser(parser) attribute, run(args) -> int attribute, help).
EXTERNAL_COMMANDS = {
    'demo': ('rimless_ros.cli.demo', 'configure_parser', 'run',
             'run both ROS 2 nodes and show theory next to measurement'),
    'figures': ('rimless_ros.visualization.paper_recording', 'configure_parser', 'run',
                "the paper's figures as a Rerun recording"),
    'record': ('rimless_ros.cli.bags', 'configure_record_parser', 'run_record',
               'record the simulator topics to a rosbag2 (MCAP) bag'),
    'replay': ('rimless_ros.cli.bags', 'configure_replay_parser', 'run_replay',
               'analyze a recorded bag offline into a Rerun recording'),
}


def build_parser() -> argparse.ArgumentParser:
    """Build the ``rimless`` argument parser."""
    parser = _Parser(prog='rimless', description=__doc__.split('\n')[0])
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', parser_class=_Parser)
    sub.required = True

    p = sub.add_parser('theory', help="the paper's closed forms (both models)")
    add_physics_arguments(p)
    p.add_argument('--json', action='store_true', help='machine-readable output')
    p.set_defaults(func=cmd_theory)

    p = sub.add_parser('simulate', help='exact hybrid simulation')
    add_physics_arguments(p)
    p.add_argument('--steps', type=non_negative_int, required=True,
                   help='number of impacts to simulate')
    p.add_argument('--model', choices=MODELS, default='nonlinear',
                   help='stance model (nonlinear)')
    p.add_argument('--theta-dot0', type=finite_float, default=None,
                   help='initial rate [rad/s] >= 0 at theta = phi - alpha/2 (default: '
                        'theta_dot^+_eq + min(theta_dot^+_eq, v_max - theta_dot^+_eq)/2, '
                        'i.e. up to 1.5x the steady rate while keeping the leg on the ground)')
    p.add_argument('--json', action='store_true', help='machine-readable output')
    p.set_defaults(func=cmd_simulate)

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

    for name, (module, configure_attr, run_attr, help_text) in EXTERNAL_COMMANDS.items():
        p = sub.add_parser(name, help=help_text)
        p.set_defaults(module=module, run_attr=run_attr, command=name)
        configure = _external(module, configure_attr)
        if configure is not None:
            configure(p)
    return parser


def _one_line(text: str) -> str:
    """Return the first line of ``text`` (messages stay one line)."""
    return text.strip().splitlines()[0] if text.strip() else ''


def _external(module: str, attr: str) -> Optional[Callable[..., Any]]:
    try:
        return getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError):
        return None


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of ``rimless``; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if hasattr(args, 'func'):
            return int(args.func(args))
        run = _external(args.module, args.run_attr)
        if run is None:
            raise UsageError(f'the {args.command!r} command is not available in this install '
                             f'(module {args.module} failed to import)')
        return int(run(args))
    except (ParameterError, UsageError) as exc:
        sys.stderr.write(f'rimless {args.command}: error: {exc}\n')
        return 2
    except KeyboardInterrupt:
        sys.stderr.write(f'rimless {args.command}: interrupted\n')
        return 130
    except BrokenPipeError:
        return 0
    except OSError as exc:
        # A file or device problem the command did not foresee: say which.
        where = f' ({exc.filename})' if getattr(exc, 'filename', None) else ''
        sys.stderr.write(f'rimless {args.command}: error: {exc.strerror or exc}{where}\n')
        return 1
    except Exception as exc:  # noqa: B902 - last resort: one line, never a traceback
        sys.stderr.write(f'rimless {args.command}: internal error: {type(exc).__name__}: '
                         f'{_one_line(str(exc))} (please report it)\n')
        return 1


if __name__ == '__main__':
    sys.exit(main())

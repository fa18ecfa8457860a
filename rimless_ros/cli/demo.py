"""
``rimless demo``: run the simulator and the analyzer and show theory next to measurement.

Starts ``rimless_simulator`` and ``rimless_analyzer`` as separate processes
(as a launch file would), with the loopback-only DDS profile (docs/network.md).  The
simulator starts paused with ``max_steps`` = the first --change STEP (else
--steps); once the analyzer can see the run from its first sample (t = 0,
:mod:`rimless_ros.ros.demo_driver`) the demo resumes it, follows
``/rimless/impact`` and ``/rimless/analysis/summary`` (progress line).  The
simulator holds at impact STEP, whenever the demo sees it; the demo then
sends ALPHA, PHI and max_steps = the next STEP (else --steps) in one
``set_parameters_atomically`` request, which resumes the run: the change
takes effect at impact STEP + 1 (eq. 2.10 with the old alpha; its
alpha_next/phi_next are new), so impact STEP + 2 is the first of the new
segment (:mod:`rimless_ros.analysis.step_analysis` segment rules).  Finally it
asks the analyzer (``/analyzer/summary``) for its per-segment
results: the table shows the closed forms (theta_dot^-_eq, theta_dot^+_eq
eq. 2.12, the step period of the model: T* eq. 6.01 for the linear one, R_bar
eq. 2.14, Q_bar eq. 4.12, eigenvalue eq. 4.13) next to what the analyzer
measured through the ROS pipeline.

Both children are stopped on every exit path (SIGINT, then SIGTERM/SIGKILL). A child
that then does not exit 0 makes the demo fail (exit status 1, one line): its outputs,
the analyzer's .rrd above all, may be incomplete (:func:`unclean_exit`).
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
from typing import Any, Dict, List, Optional, Sequence, Tuple

from rimless_ros.cli import terrain_demo
from rimless_ros.cli.args import (CommandError, finite_float, format_table, number,
                                  positive_int, print_json, UsageError)
from rimless_ros.model.params import MODELS, ParameterError, WheelParams
from rimless_ros.output.rrd_path import check_rrd_path, RecordingPathError
from rimless_ros.ros.processes import Child, node_command, ros_param_args, stop_all

# Not imported at start-up: rclpy, Rerun, SciPy (rimless_ros.ros.parameters and
# model.theory through model.hybrid, ~0.5-0.8 s), rimless_ros.ros.demo_driver.
# The arguments are checked first (in well under 0.5 s, test_outside_make), the
# children start next and the heavy imports run while they come up.


class DemoError(CommandError):
    """A failure of the run, reported as one line with exit status 1."""


def _change(text: str) -> Tuple[int, float, float]:
    parts = text.split(':')
    try:
        if len(parts) != 3:
            raise ValueError
        step, alpha, phi = int(parts[0]), number(parts[1]), number(parts[2])
    except ValueError:
        raise argparse.ArgumentTypeError(
            f'expected STEP:ALPHA:PHI (integer step >= 1, angles in rad), got {text!r}') from None
    if step < 1 or not (math.isfinite(alpha) and math.isfinite(phi)):
        raise argparse.ArgumentTypeError(
            f'expected STEP >= 1 and finite ALPHA, PHI [rad], got {text!r}')
    return step, alpha, phi


def configure_parser(parser: argparse.ArgumentParser) -> None:
    """Add the ``rimless demo`` options."""
    parser.add_argument('--steps', type=positive_int, default=50,
                        help='impacts to simulate (50)')
    parser.add_argument('--alpha', type=finite_float, default=math.pi / 6.0,
                        help='angle between legs [rad], a number or e.g. pi/3 (pi/6)')
    parser.add_argument('--phi', type=finite_float, default=0.1, help='slope [rad] (0.1)')
    parser.add_argument('--model', choices=MODELS, default='nonlinear',
                        help='stance model (nonlinear)')
    parser.add_argument('--real-time-factor', type=finite_float, default=5.0,
                        help='sim s per wall s, 0 = as fast as possible (5)')
    parser.add_argument('--change', type=_change, action='append', default=[],
                        metavar='STEP:ALPHA:PHI',
                        help='at impact STEP set alpha and phi [rad] atomically (repeatable; '
                             'takes effect at the next impact)')
    parser.add_argument('--rrd', default=None, metavar='PATH',
                        help='let the analyzer write a Rerun recording to PATH')
    parser.add_argument('--json', action='store_true', help='print the segments as JSON')
    terrain_demo.add_arguments(parser)


OPTION_OF = {'alpha': '--alpha', 'phi': '--phi', 'real_time_factor': '--real-time-factor',
             'max_steps': '--steps', 'model': '--model', 'theta_dot0': '--alpha/--phi'}
"""Simulator parameter -> the demo option that sets it (for the error message)."""


def _check_options(args: argparse.Namespace) -> List[Tuple[int, WheelParams]]:
    """
    Check what needs no SciPy: ranges, --change steps, --rrd; return the changes.

    One-line errors (exit 2), nothing imported beyond the light modules and
    nothing started.  --rrd goes through
    :func:`rimless_ros.output.rrd_path.check_rrd_path` (what the analyzer
    would refuse only after both nodes started).
    """
    if not math.isfinite(args.real_time_factor) or args.real_time_factor < 0.0:
        raise UsageError(f'--real-time-factor must be >= 0, got {args.real_time_factor!r}')
    try:
        WheelParams(alpha=args.alpha, phi=args.phi)
    except ParameterError as exc:
        option = next((opt for name, opt in OPTION_OF.items() if str(exc).startswith(name)),
                      'demo')
        raise UsageError(f'{option}: {exc}') from None
    seen: Dict[int, str] = {}
    changes = []
    for step, alpha, phi in sorted(args.change):
        text = f'{step}:{alpha!r}:{phi!r}'
        if step in seen:
            raise UsageError(f'--change {text}: step {step} is given twice (also '
                             f'{seen[step]}); one change per step')
        seen[step] = text
        if step >= args.steps:
            raise UsageError(f'--change step {step} must be < --steps ({args.steps})')
        try:
            changes.append((step, WheelParams(alpha=alpha, phi=phi)))
        except ParameterError as exc:
            raise ParameterError(f'--change {text}: {exc}') from None
    if args.rrd is not None:
        try:
            check_rrd_path(args.rrd)
        except RecordingPathError as exc:
            raise UsageError(f'--rrd: {exc}') from None
    if terrain_demo.enabled(args):
        terrain_demo.check_options(args)
    return changes


def _validate(args: argparse.Namespace) -> List[Tuple[int, WheelParams]]:
    """
    Check every argument up front: one-line errors (exit 2), nothing started.

    First :func:`_check_options`, then the simulator's start-up values and
    each --change through the node's own validation
    (:func:`rimless_ros.ros.parameters.validate`: the ranges of its ParamSpec
    table), and the terrain run's chain (:func:`terrain_demo.validate`).
    """
    changes = _check_options(args)
    from rimless_ros.ros import parameters as ros_params
    values = {spec.name: spec.default for spec in ros_params.SIMULATOR_PARAMETERS}
    values.update(_sim_params(args, int(args.steps)))
    try:
        values['theta_dot0'] = ros_params.startup_theta_dot0(values)
        ros_params.validate(values)
    except ParameterError as exc:
        option = next((opt for name, opt in OPTION_OF.items() if str(exc).startswith(name)),
                      'demo')
        raise UsageError(f'{option}: {exc}') from None
    for step, params in changes:
        try:
            ros_params.validate(dict(values, alpha=params.alpha, phi=params.phi))
        except ParameterError as exc:
            raise ParameterError(f'--change {step}:{params.alpha!r}:{params.phi!r}: '
                                 f'{exc}') from None
    if terrain_demo.enabled(args):
        terrain_demo.validate(args)
    return changes


def _sim_params(args: argparse.Namespace, max_steps: int) -> Dict[str, object]:
    """Return the simulator's start-up parameters (paused until the analyzer is there)."""
    params: Dict[str, object] = {
        'alpha': float(args.alpha), 'phi': float(args.phi), 'model': args.model,
        'real_time_factor': float(args.real_time_factor), 'max_steps': int(max_steps),
        'start_paused': True}
    if terrain_demo.enabled(args) and args.terrain_sigma > 0.0:
        params.update(terrain_demo.simulator_parameters(args))
    return params


def run(args: argparse.Namespace) -> int:
    """
    Run the demo; return the exit status (0: done or interrupted by Ctrl-C).

    A failure raises :class:`DemoError` (exit status 1 through
    :func:`rimless_ros.cli.args.report_errors`), after the children are stopped.
    """
    changes = _validate(args)
    interrupted = False
    interrupt = _Interrupt()
    previous_int = signal.signal(signal.SIGINT, interrupt)
    previous_term = signal.signal(signal.SIGTERM, interrupt)
    children: List[Child] = []
    terrain = terrain_demo.enabled(args)
    try:
        children = _start_children(args, changes[0][0] if changes else int(args.steps))
        from rimless_ros.ros import demo_driver
        try:
            results, status = demo_driver.drive(args, changes, children, terrain)
        except demo_driver.DriverError as exc:
            raise DemoError(str(exc)) from None
    except KeyboardInterrupt:
        # Ctrl-C is a normal way to end the demo: children stopped, status 0.
        sys.stderr.write('\nrimless demo: interrupted, nodes stopped\n')
        interrupted = True
    finally:
        # A second Ctrl-C (or a SIGTERM) while the children are stopped must
        # not cut stop_all short: it would leave a hung child behind.
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        try:
            stop_all(children)
        finally:
            signal.signal(signal.SIGTERM, previous_term)
            signal.signal(signal.SIGINT, previous_int)
    problem = unclean_exit(children, args.rrd)
    if problem is not None:
        raise DemoError(problem)
    if interrupted:
        return 0
    if terrain:
        if args.json:
            print_json(results)
        else:
            print(terrain_demo.format_trials(results))
        return 0
    if args.json:
        print_json({'steps': args.steps, 'status': status.get('status', 'walking'),
                    'reason': status.get('reason', ''), 'segments': results})
    else:
        print(format_segments(results))
        if status.get('status') in TERMINAL:
            print(f'status: {status["status"]} after step {status.get("step", "?")}: '
                  f'{status.get("reason", "")}')
    return 0


def unclean_exit(children: Sequence[Child], rrd: Optional[str]) -> Optional[str]:
    """
    Return why the run's outputs cannot be trusted, or None: a node that did not exit 0.

    ``stop_all`` gives each node SIGINT, then SIGTERM and SIGKILL after
    :data:`rimless_ros.ros.processes.STOP_TIMEOUT` s each; a node killed so (or one
    that failed) may not have written everything: the analyzer closes the .rrd
    last, so its recording may then lack the end of the run.
    """
    bad = [c for c in children if c.proc.returncode not in (0, None)]
    if not bad:
        return None
    from rimless_ros.ros.demo_driver import how_it_ended
    how = [f'{c.name} {how_it_ended(c.proc.returncode)}' for c in bad]
    lost = (f'; the recording {rrd} may be incomplete'
            if rrd and any(c.name == 'rimless_analyzer' for c in bad) else '')
    return f'{", ".join(how)} when the demo stopped it{lost}'


TERMINAL = ('at_rest', 'flight')
"""The terminal statuses of :mod:`rimless_ros.model.hybrid` (equal: test_demo checks)."""


class _Interrupt:
    """SIGINT/SIGTERM handler: raise KeyboardInterrupt once, ignore any later signal."""

    def __init__(self) -> None:
        """Arm the handler."""
        self.raised = False

    def __call__(self, signum: int, frame: Any) -> None:
        """Raise KeyboardInterrupt the first time only (the demo is then stopping)."""
        if not self.raised:
            self.raised = True
            raise KeyboardInterrupt


def _start_children(args: argparse.Namespace, max_steps: int) -> List[Child]:
    sim_params = _sim_params(args, max_steps)
    ana_params: Dict[str, object] = {'use_sim_time': True}
    if args.rrd:
        ana_params.update({'rerun': 'file', 'rerun_path': args.rrd})
    children = []
    try:
        children.append(Child('rimless_simulator', node_command(
            'rimless_simulator', 'rimless_ros.ros.simulator_node') + ros_param_args(sim_params)))
        children.append(Child('rimless_analyzer', node_command(
            'rimless_analyzer', 'rimless_ros.ros.analyzer_node') + ros_param_args(ana_params)))
    except OSError as exc:
        stop_all(children)
        raise DemoError(f'cannot start the nodes: {exc}') from None
    return children


ROWS = (
    ('theta_dot^-_eq [rad/s]', 'theta_dot_minus_eq', ('theta_dot_minus_last',)),
    ('theta_dot^+_eq [rad/s]', 'theta_dot_plus_eq', ('theta_dot_plus_last',)),
    ('step period [s]', 't_star', ('period_last',)),
    ('R_bar (eq. 2.14)', 'r_bar_theory', ('r_bar_est', 'r_bar_secant')),
    ('Q_bar (eq. 4.12)', 'q_bar_theory', ('q_bar_est', 'q_bar_secant')),
    ('eigenvalue (eq. 4.13)', 'eigenvalue_theory', ('eigenvalue_est', 'eigenvalue_secant')),
)


def _measured(seg: Dict[str, Any], keys: Sequence[str]) -> Optional[float]:
    for k in keys:
        if seg.get(k) is not None:
            return seg[k]
    return None


PERIOD_LABEL = {'linear': 'step period T* (eq. 6.01) [s]', 'nonlinear': 'step period [s]'}
"""The period row by model: T* is the linear model's closed form; the nonlinear one has none."""


def format_segments(segments: Sequence[Dict[str, Any]]) -> str:
    """Return the theory-vs-measured table, one block per parameter segment."""
    blocks = []
    for seg in segments:
        rows = []
        for label, theory_key, measured_keys in ROWS:
            if theory_key == 't_star':
                label = PERIOD_LABEL.get(seg.get('model'), label)
            th, me = seg.get(theory_key), _measured(seg, measured_keys)
            err = rel = None
            if th is not None and me is not None:
                err = me - th
                rel = err / th if th else None
            rows.append((label, th, me, err, rel))
        head = (f'segment {seg.get("segment")}: steps {seg.get("first_step")}-'
                f'{seg.get("last_step")}  alpha {seg.get("alpha"):.6g} rad  '
                f'phi {seg.get("phi"):.6g} rad  model {seg.get("model")}')
        errors = (f'step errors of the last impact: theta_dot^- - eq '
                  f'{_num(seg.get("step_error_minus_last"))} rad/s, theta_dot^+ - eq '
                  f'{_num(seg.get("step_error_plus_last"))} rad/s')
        blocks.append('\n'.join([head, format_table(
            rows, ('quantity', 'theory', 'measured', 'error', 'rel. error')), errors]))
    if not blocks:
        return 'no segments analysed'
    return '\n\n'.join(blocks)


def _num(value: Any) -> str:
    return '-' if value is None else f'{value:.3g}'

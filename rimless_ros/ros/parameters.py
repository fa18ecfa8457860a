"""
ROS parameters: :class:`ParamSpec`, both nodes' tables, validation, generated files.

:class:`ParamSpec` is the one description of a ROS parameter (name, type,
unit, :class:`Bounds`, default, read-only-ness, when a change takes effect).
:data:`SIMULATOR_PARAMETERS` and :data:`ANALYZER_PARAMETERS` are the tables
the two nodes declare; everything else is derived from them:

* each numeric parameter has one :class:`Bounds` (low, high, open or closed
  ends): the descriptor's ``floating_point_range``/``integer_range`` (closed
  ends just inside an open interval, so ``ros2 param describe`` shows Min/Max,
  rqt_reconfigure a slider, and rclpy refuses an out-of-range value itself),
  the constraint text, the docs table, the YAML comment and :func:`validate`;
* ``config/rimless.yaml`` is :func:`config_yaml`, the parameter tables of
  ``docs/ros.md`` are :func:`markdown_table` (``make params`` rewrites both:
  ``python -m rimless_ros.ros.parameters --yaml`` / ``--update-docs FILE``);
* the launch file's arguments are checked against :func:`launch_default` and
  :func:`launch_description` (``test/test_param_specs.py``, which also fails
  when a generated file drifts).

What a range cannot express is one sentence in ``ParamSpec.rule`` (|phi| <
pi/2 - alpha/2 depends on alpha), checked through
:class:`rimless_ros.model.params.WheelParams`.

When a change takes effect (``ParamSpec.takes_effect``):

* ``next impact``: alpha, phi, mass, leg_length, gravity go to
  ``HybridSimulator.request_params``; the stance in progress keeps its
  parameters (an impact map uses the alpha of the stance that ends, eq. 2.10);
* ``next reset``: model, theta_dot0 (they define a run's initial condition);
* ``immediately``: publish_rate, real_time_factor, burst_limit, max_steps, frame_id;
* ``start-up``: read once (start_paused).  Such a parameter is declared
  read-only (``ParamSpec.read_only``): ``ros2 param set`` is refused.

Integers given for double parameters (``ros2 param set /simulator alpha 1``,
``-p mass:=1``) are converted to doubles (:func:`as_declared_type`), so
``ros2 param get`` shows ``1.0``.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import math
import re
import reprlib
import sys
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

from rimless_ros.analysis.step_analysis import ABS_FLOOR, REL_FLOOR
from rimless_ros.model.hybrid import default_theta_dot0
from rimless_ros.model.params import (MODELS, ParameterError, phi_limit, SCALE_RANGE,
                                      WheelParams)
from rimless_ros.ros.param_spec import Bounds, KINDS, NAME_LENGTH, ParamSpec, ros_type

__all__ = ['Bounds', 'KINDS', 'ParamSpec', 'ros_type']  # re-exported: the nodes import them here

DEFAULT_ALPHA = math.pi / 6.0
DEFAULT_PHI = 0.1
MAX_PUBLISH_RATE = 10000.0
"""Upper bound of ``publish_rate`` [Hz of sim time]."""
MAX_REAL_TIME_FACTOR = 1.0e6
MAX_BURST_LIMIT = 100000
MAX_INDEX = 2 ** 62
"""Upper bound of max_steps and terrain_seed (an int64 parameter with room to spare)."""
MAX_NAME_LENGTH = NAME_LENGTH
"""Longest frame id [characters] (a tf2 frame name is a short identifier)."""
MAX_PATH_LENGTH = 4096
"""Longest file path and URL [characters]: Linux's PATH_MAX."""


SCALE = Bounds(*SCALE_RANGE, low_text='1e-100', high_text='1e100')
SCALE_RULE = 'so that omega = sqrt(g/l) and m g l stay finite in float64'
PHI_RULE = '|phi| < pi/2 - alpha/2 (impact posture above the ground; depends on alpha)'

SIMULATOR_PARAMETERS: Tuple[ParamSpec, ...] = (
    ParamSpec('alpha', 'double', DEFAULT_ALPHA, 'rad',
              'angle between adjacent legs alpha (paper Fig. 1)',
              'together with phi: |phi| < pi/2 - alpha/2', 'next impact', default_text='pi/6',
              bounds=Bounds(0.0, math.pi / 2.0, True, True, high_text='pi/2')),
    ParamSpec('phi', 'double', DEFAULT_PHI, 'rad', 'slope angle phi, positive downhill',
              PHI_RULE, 'next impact',
              bounds=Bounds(-math.pi / 2.0, math.pi / 2.0, True, True, '-pi/2', 'pi/2')),
    ParamSpec('mass', 'double', 1.0, 'kg', 'point mass m at the hub', SCALE_RULE,
              'next impact', bounds=SCALE),
    ParamSpec('leg_length', 'double', 1.0, 'm', 'leg length l', SCALE_RULE, 'next impact',
              bounds=SCALE),
    ParamSpec('gravity', 'double', 9.81, 'm/s^2', 'gravitational acceleration g', SCALE_RULE,
              'next impact', bounds=SCALE),
    ParamSpec('model', 'string', 'nonlinear', '',
              'stance model: nonlinear (eq. 4.01) or linear (eq. 4.015)',
              ' | '.join(MODELS), 'next reset', choices=MODELS),
    ParamSpec('theta_dot0', 'double', None, 'rad/s',
              'initial rate at theta = phi - alpha/2; default: '
              'model.default_theta_dot0 of the start-up parameters', '', 'next reset',
              bounds=Bounds(0.0, math.inf, high_open=True),
              default_text='`model.default_theta_dot0` of the start-up values of alpha, phi, '
                           'mass, leg_length, gravity, model'),
    ParamSpec('publish_rate', 'double', 100.0, 'Hz of sim time',
              '/joint_states sampling rate on the sim-time grid k / publish_rate', '',
              'immediately', bounds=Bounds(0.0, MAX_PUBLISH_RATE, low_open=True)),
    ParamSpec('real_time_factor', 'double', 1.0, '-',
              'sim seconds per wall second; 0 = as fast as possible (bursts of at most '
              'burst_limit samples per 1 ms tick)', '', 'immediately',
              bounds=Bounds(0.0, MAX_REAL_TIME_FACTOR)),
    ParamSpec('burst_limit', 'integer', 10, 'messages',
              'most /joint_states samples per timer tick (1 ms at real_time_factor 0); '
              'bounds the output rate so that reliable subscribers keep up', '',
              'immediately', bounds=Bounds(1, MAX_BURST_LIMIT)),
    ParamSpec('max_steps', 'integer', 0, 'impacts',
              'hold the run at this impact (0 = unlimited); set to or below the current '
              'step it stops at once, raising it resumes a stopped run', '', 'immediately',
              bounds=Bounds(0, MAX_INDEX, high_text='2**62')),
    ParamSpec('start_paused', 'bool', False, '',
              'start paused (resume with ~/pause false), e.g. to let subscribers of the '
              'volatile /joint_states connect before a fast run', 'true | false',
              'start-up'),
    ParamSpec('frame_id', 'string', '', '', 'header.frame_id of /joint_states',
              'any string', 'immediately', max_length=MAX_NAME_LENGTH),
    # Rough terrain (docs/metastability.md, ROS section): one slope per stance.
    ParamSpec('terrain_sigma', 'double', 0.0, 'rad',
              'rough terrain: each stance gets its own slope from N(phi, terrain_sigma^2) '
              'truncated to |phi_i| < pi/2 - alpha/2 (phi is then the mean slope); 0 = off',
              'at most pi/2, the largest admissible |phi_i|', 'next impact',
              bounds=Bounds(0.0, math.pi / 2.0, high_text='pi/2')),
    ParamSpec('terrain_seed', 'integer', 0, '-',
              'seed of the terrain: trial k (k = resets so far) draws its slopes from '
              'numpy default_rng([terrain_seed, k, first stance])', '', 'next impact',
              bounds=Bounds(0, MAX_INDEX, high_text='2**62')),
)
"""Every parameter of the ``simulator`` node, in declaration order."""

RERUN_MODES = ('off', 'file', 'grpc')
DEFAULT_RERUN_URL = 'rerun+http://127.0.0.1:9876/proxy'
DEFAULT_RERUN_PATH = 'rimless_analysis.rrd'
REL_FLOOR_RANGE = (0.0, 1e-3)
ABS_FLOOR_RANGE = (1e-300, 1.0)
ENERGY_RATE_RANGE = (0.0, 1000.0)
DEFAULT_ENERGY_RATE = 100.0

ANALYZER_PARAMETERS: Tuple[ParamSpec, ...] = (
    ParamSpec('rerun', 'string', 'off', '', 'Rerun logging',
              ' | '.join(RERUN_MODES) + ' (file: rerun_path, grpc: rerun_url)', 'start-up',
              choices=RERUN_MODES),
    ParamSpec('rerun_path', 'string', DEFAULT_RERUN_PATH, '',
              '.rrd file written when rerun=file', 'non-empty path', 'start-up',
              max_length=MAX_PATH_LENGTH),
    ParamSpec('rerun_url', 'string', DEFAULT_RERUN_URL, '',
              'Rerun gRPC URL used when rerun=grpc', 'rerun+http://127.0.0.1:PORT/proxy',
              'start-up', max_length=MAX_PATH_LENGTH),
    ParamSpec('noise_floor', 'double', REL_FLOOR, '-',
              'relative noise floor: an error is used only if |error| > '
              'max(abs_noise_floor, noise_floor * theta_dot_eq)', '', 'next impact',
              bounds=Bounds(*REL_FLOOR_RANGE)),
    ParamSpec('abs_noise_floor', 'double', ABS_FLOOR, 'rad/s',
              'absolute noise floor of errors and rate differences', '', 'next impact',
              bounds=Bounds(*ABS_FLOOR_RANGE)),
    ParamSpec('energy_publish_rate', 'double', DEFAULT_ENERGY_RATE, 'Hz of wall time',
              'most energy_linearized / energy_kinetic messages per second, each the '
              'latest sample; 0 = one message per /joint_states sample', '', 'immediately',
              bounds=Bounds(*ENERGY_RATE_RANGE)),
)
"""Every parameter of the ``analyzer`` node (besides use_sim_time), in declaration order;
the rerun* ones are read-only (read at start-up)."""

PARAMETERS: Dict[str, Tuple[str, ...]] = {
    'simulator': tuple(p.name for p in SIMULATOR_PARAMETERS),
    'analyzer': tuple(p.name for p in ANALYZER_PARAMETERS),
}
"""Node name -> declared parameter names."""

SPECS: Dict[str, ParamSpec] = {p.name: p for p in SIMULATOR_PARAMETERS}
ANALYZER_SPECS: Dict[str, ParamSpec] = {p.name: p for p in ANALYZER_PARAMETERS}

WHEEL_FIELDS = ('alpha', 'phi', 'mass', 'leg_length', 'gravity')
TERRAIN_FIELDS = ('terrain_sigma', 'terrain_seed')


_SHOWN = reprlib.Repr()
_SHOWN.maxstring = _SHOWN.maxother = 80  # a refused value is quoted, not echoed in full
_SHOWN.maxlist = _SHOWN.maxarray = 8


def shown(value: Any) -> str:
    """Return ``repr(value)`` shortened to about 80 characters, with the length if cut."""
    text = _SHOWN.repr(value)
    if isinstance(value, str) and len(value) > _SHOWN.maxstring:
        text += f' ({len(value)} characters)'
    elif not isinstance(value, str) and hasattr(value, '__len__') and len(
            value) > _SHOWN.maxlist:
        text += f' ({len(value)} items)'
    return text


def describe_range(name: str, values: Mapping[str, Any]) -> str:
    """Return the valid range of parameter ``name`` as a phrase (given the other values)."""
    if name == 'phi':
        alpha = values.get('alpha')
        try:
            limit = phi_limit(float(alpha))
            return f'with |phi| < pi/2 - alpha/2 = {limit:.6f} rad (alpha = {alpha!r} rad)'
        except (TypeError, ValueError):
            return 'with |phi| < pi/2 - alpha/2 rad'
    return SPECS[name].range_phrase() if name in SPECS else ''


def as_declared_type(name: str, value: Any) -> Any:
    """
    Return ``value`` converted to the declared type of parameter ``name``, if lossless.

    An integer for a double parameter becomes the double (``alpha 1`` -> 1.0),
    as a ROS user expects; everything else is returned unchanged (and
    checked by :func:`type_error_reason`/:func:`validate`).
    """
    spec = SPECS.get(name)
    if (spec is not None and spec.kind == 'double' and isinstance(value, int)
            and not isinstance(value, bool) and abs(value) <= 2 ** 53):
        return float(value)
    return value


def as_declared_types(parameters: List[Any]) -> List[Any]:
    """Pre-set-parameters callback: :func:`as_declared_type` on rclpy Parameters (1 -> 1.0)."""
    from rclpy.parameter import Parameter
    out = []
    for p in parameters:
        value = as_declared_type(p.name, p.value)
        out.append(p if value is p.value else Parameter(p.name, Parameter.Type.DOUBLE, value))
    return out


@dataclass(frozen=True)
class Settings:
    """A complete, valid set of simulator parameter values (what :func:`validate` returns)."""

    values: Dict[str, Any]
    """Parameter name -> value, normalised (doubles as float)."""
    wheel: WheelParams
    """alpha, phi, mass, leg_length, gravity: validated once, alone and together."""

    def __getitem__(self, name: str) -> Any:
        """Return the value of parameter ``name``."""
        return self.values[name]


def check_value(spec: ParamSpec, value: Any) -> Any:
    """
    Return ``value`` (a double as float) if of the spec's kind and bounds, else raise.

    A string longer than the spec's ``max_length`` is refused first, with its
    length (never the value) in the message.
    """
    too_long = spec.length_error(value)
    if too_long is not None:
        raise ParameterError(too_long)
    kind = KINDS[spec.kind]
    ok = isinstance(value, kind.python) and not (kind.python is int and isinstance(value, bool))
    if spec.kind == 'double' and isinstance(value, int) and not isinstance(value, bool):
        value, ok = float(value), True
    if ok and spec.bounds is not None:
        ok = spec.bounds.contains(value)
    if ok and spec.choices:
        ok = value in spec.choices
    if not ok:
        what = '' if spec.choices and spec.bounds is None else f'{kind.article} '
        raise ParameterError(f'{spec.name} must be {what}{spec.range_phrase()}, '
                             f'got {shown(value)}')
    return value


def validate(values: Mapping[str, Any]) -> Settings:
    """
    Validate a complete set of simulator parameter values; return them as :class:`Settings`.

    Raises :class:`ParameterError` whose message names the first bad
    parameter, its value and its valid range: each value against its spec
    (kind, :class:`Bounds`, choices), then alpha with phi (the rule no range
    states) through :class:`rimless_ros.model.params.WheelParams`, built here
    once.
    """
    out = {spec.name: check_value(spec, values[spec.name]) for spec in SIMULATOR_PARAMETERS}
    return Settings(out, WheelParams(**{k: out[k] for k in WHEEL_FIELDS}))


def terrain_changed(old: Mapping[str, Any], new: Mapping[str, Any]) -> bool:
    """Tell whether the slope law changes: a terrain field, or alpha/phi while terrain is on."""
    if any(old[k] != new[k] for k in TERRAIN_FIELDS):
        return True
    return bool(new['terrain_sigma']) and any(old[k] != new[k] for k in ('alpha', 'phi'))


def startup_theta_dot0(values: Mapping[str, Any]) -> float:
    """Return the default theta_dot0 [rad/s]: model.default_theta_dot0 of ``values``."""
    wheel = WheelParams(**{k: values[k] for k in WHEEL_FIELDS})
    return default_theta_dot0(wheel, check_value(SPECS['model'], values['model']))


def type_error_reason(name: str, expected: str, got: str, value: Any = None) -> str:
    """
    Return the one-sentence reason for a value of the wrong ROS type ``got``.

    Names the parameter, the expected type with its range, the value given
    and, for a double given to an integer parameter, what to write instead.
    """
    rule = f' {describe_range(name, {})}' if name in SPECS else ''
    given = f'the {got} {shown(value)}' if value is not None else f'a {got}'
    hint = ''
    if expected == 'integer' and isinstance(value, float) and math.isfinite(value):
        hint = f'; write {math.floor(value)} or {math.ceil(value)}'
        if value == int(value):
            hint = f'; write {int(value)}'
    elif expected == 'bool':
        hint = '; write true or false'
    article = KINDS[expected].article if expected in KINDS else expected
    return f'{name} must be {article}{rule}, got {given}{hint}'


def type_error(parameter: Any) -> Optional[str]:
    """
    Return the reason an rclpy Parameter has the wrong ROS type for its ParamSpec, or None.

    The simulator declares its parameters with ``dynamic_typing`` so that this
    check, not rclpy's (whose reason does not state the range), rejects a value
    of another ROS type: static typing with a reason that names the parameter,
    the expected type and the valid range.
    """
    spec = SPECS.get(parameter.name)
    if spec is None or parameter.type_.value == ros_type(spec.kind):
        return None
    return type_error_reason(parameter.name, spec.kind, parameter.type_.name.lower(),
                             parameter.value)


# ------------------------------------------------------------------ generated files
# config/rimless.yaml and the tables of docs/ros.md are rendered from the specs
# (``make params``); test/test_param_specs.py fails when a file drifts from them.

BUILTIN_VALUES: Dict[str, Tuple[Tuple[str, Any, str], ...]] = {
    'simulator': (),
    'analyzer': (('use_sim_time', True, "the analyzer runs on the simulator's /clock"),),
}
"""Node -> (name, value, comment) of rclpy's own parameters set in config/rimless.yaml."""

YAML_HEADER = (
    '# Parameters of the rimless_ros nodes (ros2 run ... --ros-args --params-file '
    'config/rimless.yaml,\n'
    '# or launch/rimless.launch.py).  Units and ranges: docs/ros.md.\n'
    '# Generated from the ParamSpec tables (rimless_ros/ros/parameters.py)\n'
    '# by `make params`: edit the specs, not this file.\n')

DOC_BEGIN = '<!-- parameters:{node} generated by `make params` from ParamSpec; do not edit -->'
DOC_END = '<!-- end parameters:{node} -->'


def node_parameters() -> Dict[str, Tuple[ParamSpec, ...]]:
    """Return node name -> its ParamSpec table (simulator, analyzer), in declaration order."""
    return {'simulator': SIMULATOR_PARAMETERS, 'analyzer': ANALYZER_PARAMETERS}


def yaml_value(value: Any) -> str:
    """Return ``value`` as a YAML 1.1 scalar that reads back with the same type and value."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        text = repr(value)
        mantissa, _, exponent = text.partition('e')
        if exponent and '.' not in mantissa:  # YAML 1.1 reads 1e-09 as a string
            text = f'{mantissa}.0e{exponent}'
        return text
    return "'" + str(value).replace("'", "''") + "'"


def _unit_prefix(spec: ParamSpec) -> str:
    return f'[{spec.unit}] ' if spec.unit and spec.unit != '-' else ''


def config_yaml(nodes: Optional[Mapping[str, Sequence[ParamSpec]]] = None) -> str:
    """
    Return the text of config/rimless.yaml: every parameter at its default.

    Each line's comment gives the unit, the valid range and ``read-only``; a
    parameter without a static default (theta_dot0) is a comment saying so.
    """
    nodes = node_parameters() if nodes is None else nodes
    lines = [YAML_HEADER.rstrip('\n')]
    for node, specs in nodes.items():
        lines += [f'{node}:', '  ros__parameters:']
        for name, value, comment in BUILTIN_VALUES.get(node, ()):
            lines.append(f'    {name + ": " + yaml_value(value):<33} # {comment}')
        for spec in specs:
            comment = _unit_prefix(spec) + spec.constraints
            if spec.read_only:
                comment += '; read-only'
            if spec.default is None:
                lines.append(f'    # {spec.name}: {comment}; left out = '
                             f'{spec.default_text or "computed at start-up"}')
                continue
            lines.append(f'    {spec.name + ": " + yaml_value(spec.default):<33} # {comment}')
    return '\n'.join(lines) + '\n'


def _cell(text: str) -> str:
    return text.replace('|', '\\|') if text else '-'


def markdown_table(specs: Sequence[ParamSpec]) -> str:
    """Return the docs table of ``specs``: name, type, unit, default, valid, read-only, ..."""
    rows = ['| name | type | unit | default | valid | read-only | takes effect | meaning |',
            '|---|---|---|---|---|---|---|---|']
    for spec in specs:
        if spec.default_text:
            default = spec.default_text
        elif spec.kind == 'string':
            default = repr(spec.default) if spec.default == '' else str(spec.default)
        else:
            default = yaml_value(spec.default)
        rows.append('| ' + ' | '.join([
            f'`{spec.name}`', spec.kind, _cell(spec.unit), _cell(default),
            _cell(spec.constraints), 'yes' if spec.read_only else 'no',
            _cell(spec.takes_effect), _cell(spec.description)]) + ' |')
    return '\n'.join(rows) + '\n'


def update_docs(text: str, nodes: Optional[Mapping[str, Sequence[ParamSpec]]] = None) -> str:
    """Return ``text`` with every marked parameter table replaced by :func:`markdown_table`."""
    nodes = node_parameters() if nodes is None else nodes
    for node, specs in nodes.items():
        begin, end = DOC_BEGIN.format(node=node), DOC_END.format(node=node)
        pattern = re.compile(re.escape(begin) + r'\n.*?' + re.escape(end), re.S)
        text = pattern.sub(lambda _: f'{begin}\n{markdown_table(specs)}{end}', text)
    return text


def launch_default(spec: ParamSpec) -> str:
    """Return the ``default_value`` of the launch argument of ``spec`` (a string)."""
    return yaml_value(spec.default).strip("'") if spec.kind == 'string' else yaml_value(
        spec.default)


def launch_description(spec: ParamSpec) -> str:
    """Return the ``description`` of the launch argument of ``spec``: meaning, unit, range."""
    unit = f' [{spec.unit}]' if spec.unit and spec.unit != '-' else ''
    return f'{spec.description}{unit}; valid: {spec.constraints}'


def main(argv: Optional[List[str]] = None) -> int:
    """Print config/rimless.yaml (``--yaml``) or a docs table, or update a docs file."""
    parser = argparse.ArgumentParser(
        prog='python -m rimless_ros.ros.parameters',
        description='Render the files generated from the ParamSpec tables.')
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument('--yaml', action='store_true', help='print config/rimless.yaml')
    group.add_argument('--markdown', choices=('simulator', 'analyzer'),
                       help='print the parameter table of a node')
    group.add_argument('--update-docs', metavar='FILE',
                       help='rewrite the marked parameter tables of FILE in place')
    args = parser.parse_args(argv)
    if args.yaml:
        sys.stdout.write(config_yaml())
    elif args.markdown:
        sys.stdout.write(markdown_table(node_parameters()[args.markdown]))
    else:
        with open(args.update_docs) as f:
            text = f.read()
        new = update_docs(text)
        if DOC_BEGIN.format(node='simulator') not in new:
            print(f'{args.update_docs}: no "{DOC_BEGIN.format(node="simulator")}" marker',
                  file=sys.stderr)
            return 2
        if new != text:
            with open(args.update_docs, 'w') as f:
                f.write(new)
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""
ROS parameters of the simulator node: one table, descriptors and validation glue.

:data:`SIMULATOR_PARAMETERS` is the single source of truth for the names,
types, units, ranges and defaults of the ``simulator`` node's parameters;
the node declares exactly these, ``docs/ros.md`` documents them and
``test/test_launch_file.py`` checks the launch file and config against them.
The physics checks themselves live in :mod:`rimless_ros.core.params` and
:mod:`rimless_ros.core.hybrid` (``WheelParams``, ``check_model``,
``check_theta_dot0``); this module only maps ROS parameter values onto them.

When a change takes effect (``ParamSpec.takes_effect``):

* ``next impact``: alpha, phi, mass, leg_length, gravity go to
  ``HybridSimulator.request_params``; the stance in progress keeps its
  parameters (an impact map uses the alpha of the stance that ends, eq. 2.10);
* ``next reset``: model, theta_dot0 (they define a run's initial condition);
* ``immediately``: publish_rate, real_time_factor, burst_limit, max_steps, frame_id;
* ``start-up``: start_paused (read once; later changes are accepted and ignored).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Dict, Mapping, Optional, Tuple

from rimless_ros.core.hybrid import check_theta_dot0, default_theta_dot0
from rimless_ros.core.params import (check_finite, check_model, MODELS, ParameterError,
                                     phi_limit, WheelParams)

DEFAULT_ALPHA = math.pi / 6.0
DEFAULT_PHI = 0.1
MAX_PUBLISH_RATE = 10000.0
"""Upper bound of ``publish_rate`` [Hz of sim time]."""
MAX_REAL_TIME_FACTOR = 1.0e6
MAX_BURST_LIMIT = 100000


@dataclass(frozen=True)
class ParamSpec:
    """
    One declared ROS parameter.

    ``kind`` is the static ROS type (``double``, ``integer``, ``string``,
    ``bool``); ``float_range``/``int_range`` the closed range put in the
    descriptor (rclpy enforces it); ``constraints`` the full rule in words
    (open ends, combinations), enforced by :func:`validate`.
    """

    name: str
    kind: str
    default: Any
    unit: str
    description: str
    constraints: str
    takes_effect: str
    float_range: Optional[Tuple[float, float]] = None
    int_range: Optional[Tuple[int, int]] = None

    def descriptor(self) -> Any:
        """Return the rcl_interfaces/ParameterDescriptor (static typing)."""
        from rcl_interfaces.msg import (FloatingPointRange, IntegerRange,
                                        ParameterDescriptor, ParameterType)
        types = {'double': ParameterType.PARAMETER_DOUBLE,
                 'integer': ParameterType.PARAMETER_INTEGER,
                 'string': ParameterType.PARAMETER_STRING,
                 'bool': ParameterType.PARAMETER_BOOL}
        unit = f' [{self.unit}]' if self.unit else ''
        text = f'{self.description}{unit}'
        if self.takes_effect not in ('immediately', 'start-up'):
            text += f'; takes effect at the {self.takes_effect}'
        d = ParameterDescriptor(
            name=self.name, type=types[self.kind], description=text,
            additional_constraints=self.constraints, read_only=False, dynamic_typing=False)
        if self.float_range is not None:
            d.floating_point_range = [FloatingPointRange(
                from_value=float(self.float_range[0]), to_value=float(self.float_range[1]),
                step=0.0)]
        if self.int_range is not None:
            d.integer_range = [IntegerRange(from_value=int(self.int_range[0]),
                                            to_value=int(self.int_range[1]), step=1)]
        return d


SIMULATOR_PARAMETERS: Tuple[ParamSpec, ...] = (
    ParamSpec('alpha', 'double', DEFAULT_ALPHA, 'rad',
              'angle between adjacent legs alpha (paper Fig. 1)',
              'open interval (0, pi/2); together with phi: |phi| < pi/2 - alpha/2',
              'next impact', float_range=(0.0, math.pi / 2.0)),
    ParamSpec('phi', 'double', DEFAULT_PHI, 'rad', 'slope angle phi, positive downhill',
              '|phi| < pi/2 - alpha/2 (impact posture above the ground)',
              'next impact', float_range=(-math.pi / 2.0, math.pi / 2.0)),
    ParamSpec('mass', 'double', 1.0, 'kg', 'point mass m at the hub', '> 0, finite',
              'next impact', float_range=(0.0, math.inf)),
    ParamSpec('leg_length', 'double', 1.0, 'm', 'leg length l', '> 0, finite',
              'next impact', float_range=(0.0, math.inf)),
    ParamSpec('gravity', 'double', 9.81, 'm/s^2', 'gravitational acceleration g',
              '> 0, finite', 'next impact', float_range=(0.0, math.inf)),
    ParamSpec('model', 'string', 'nonlinear', '',
              'stance model: nonlinear (eq. 4.01) or linear (eq. 4.015)',
              ' | '.join(MODELS), 'next reset'),
    ParamSpec('theta_dot0', 'double', None, 'rad/s',
              'initial rate at theta = phi - alpha/2; default: '
              'model.default_theta_dot0 of the start-up parameters',
              '>= 0, finite', 'next reset', float_range=(0.0, math.inf)),
    ParamSpec('publish_rate', 'double', 100.0, 'Hz of sim time',
              '/joint_states sampling rate on the sim-time grid k / publish_rate',
              f'(0, {MAX_PUBLISH_RATE:g}]', 'immediately',
              float_range=(0.0, MAX_PUBLISH_RATE)),
    ParamSpec('real_time_factor', 'double', 1.0, '-',
              'sim seconds per wall second; 0 = as fast as possible (bursts of at most '
              'burst_limit samples per 1 ms tick)',
              f'[0, {MAX_REAL_TIME_FACTOR:g}]', 'immediately',
              float_range=(0.0, MAX_REAL_TIME_FACTOR)),
    ParamSpec('burst_limit', 'integer', 10, 'messages',
              'most /joint_states samples per timer tick (1 ms at real_time_factor 0); '
              'bounds the output rate so that reliable subscribers keep up',
              f'[1, {MAX_BURST_LIMIT}]', 'immediately', int_range=(1, MAX_BURST_LIMIT)),
    ParamSpec('max_steps', 'integer', 0, 'impacts',
              'hold the run at this impact (0 = unlimited); set to or below the current '
              'step it stops at once, raising it resumes a stopped run',
              '>= 0', 'immediately', int_range=(0, 2 ** 62)),
    ParamSpec('start_paused', 'bool', False, '',
              'start paused (resume with ~/pause false), e.g. to let subscribers of the '
              'volatile /joint_states connect before a fast run', 'true | false', 'start-up'),
    ParamSpec('frame_id', 'string', '', '', 'header.frame_id of /joint_states',
              'any string', 'immediately'),
)
"""Every parameter of the ``simulator`` node, in declaration order."""

PARAMETERS: Dict[str, Tuple[str, ...]] = {
    'simulator': tuple(p.name for p in SIMULATOR_PARAMETERS),
}
"""Node name -> declared parameter names (simulator; the analyzer's: analyzer_node.PARAMETERS)."""

SPECS: Dict[str, ParamSpec] = {p.name: p for p in SIMULATOR_PARAMETERS}

WHEEL_FIELDS = ('alpha', 'phi', 'mass', 'leg_length', 'gravity')
NEXT_IMPACT = frozenset(WHEEL_FIELDS)
NEXT_RESET = frozenset(('model', 'theta_dot0'))


def describe_range(name: str, values: Mapping[str, Any]) -> str:
    """Return the valid range of parameter ``name`` in words (given the other values)."""
    if name == 'phi':
        alpha = values.get('alpha')
        try:
            limit = phi_limit(float(alpha))
            return f'|phi| < pi/2 - alpha/2 = {limit:.6f} rad (alpha = {alpha!r})'
        except (TypeError, ValueError):
            return SPECS['phi'].constraints
    spec = SPECS[name]
    unit = f' {spec.unit}' if spec.unit and spec.unit != '-' else ''
    return f'{spec.constraints}{unit}'


def validate(values: Mapping[str, Any]) -> Dict[str, Any]:
    """
    Validate a complete set of simulator parameter values; return them normalised.

    Raises :class:`ParameterError` whose message names the first bad
    parameter, its value and its valid range.  Checks the wheel parameters
    alone and in combination (alpha with phi) through
    :class:`rimless_ros.core.params.WheelParams`.
    """
    out = dict(values)
    for name in ('alpha', 'phi', 'mass', 'leg_length', 'gravity', 'theta_dot0',
                 'publish_rate', 'real_time_factor'):
        if name in out:
            try:
                out[name] = check_finite(name, out[name])
            except ParameterError as exc:
                raise ParameterError(f'{exc}; valid: {describe_range(name, out)}') from None
    wheel_params(out)
    out['model'] = check_model(out['model'])
    try:
        out['theta_dot0'] = check_theta_dot0(out['theta_dot0'])
    except ParameterError as exc:
        raise ParameterError(str(exc)) from None
    rate = out['publish_rate']
    if not 0.0 < rate <= MAX_PUBLISH_RATE:
        raise ParameterError(f'publish_rate must be in (0, {MAX_PUBLISH_RATE:g}] Hz of sim '
                             f'time, got {rate!r}')
    rtf = out['real_time_factor']
    if not 0.0 <= rtf <= MAX_REAL_TIME_FACTOR:
        raise ParameterError(f'real_time_factor must be in [0, {MAX_REAL_TIME_FACTOR:g}] '
                             f'(0 = as fast as possible), got {rtf!r}')
    for name, low, high in (('burst_limit', 1, MAX_BURST_LIMIT), ('max_steps', 0, 2 ** 62)):
        value = out[name]
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            raise ParameterError(f'{name} must be an integer in [{low}, {high}], '
                                 f'got {value!r}')
    if not isinstance(out['start_paused'], bool):
        raise ParameterError(f'start_paused must be true or false, got {out["start_paused"]!r}')
    if not isinstance(out['frame_id'], str):
        raise ParameterError(f'frame_id must be a string, got {out["frame_id"]!r}')
    return out


def wheel_params(values: Mapping[str, Any]) -> WheelParams:
    """Return the WheelParams of ``values`` (raises ParameterError naming the bad field)."""
    return WheelParams(**{k: values[k] for k in WHEEL_FIELDS})


def startup_theta_dot0(values: Mapping[str, Any]) -> float:
    """Return the default theta_dot0 [rad/s]: model.default_theta_dot0 of ``values``."""
    return default_theta_dot0(wheel_params(values), check_model(values['model']))


def type_error_reason(name: str, expected: str, got: str) -> str:
    """Return a clear reason for a value of the wrong ROS type (keeps rclpy's prefix)."""
    spec = SPECS.get(name)
    rule = f'; valid: {spec.kind} {describe_range(name, {})}' if spec else ''
    return f'Wrong parameter type for {name!r}: expected {expected}, got {got}{rule}'

"""
What a ROS parameter of the nodes is: :class:`ParamSpec`, its :class:`Bounds` and kinds.

The tables of both nodes and everything derived from them (validation, the
config file, the docs tables): :mod:`rimless_ros.ros.parameters`.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Dict, NamedTuple, Optional, Tuple


class Kind(NamedTuple):
    """A ParamSpec kind: its ROS type name (``ParameterType.PARAMETER_<ros>``), Python type."""

    ros: str
    python: type
    article: str


KINDS: Dict[str, Kind] = {
    'double': Kind('DOUBLE', float, 'a double'), 'integer': Kind('INTEGER', int, 'an integer'),
    'string': Kind('STRING', str, 'a string'), 'bool': Kind('BOOL', bool, 'a bool')}
"""ParamSpec kind -> the one ROS parameter type accepted for it (the one kind map)."""


def ros_type(kind: str) -> int:
    """Return the rcl_interfaces ParameterType value of ``kind`` (= rclpy Parameter.Type)."""
    from rcl_interfaces.msg import ParameterType
    return int(getattr(ParameterType, 'PARAMETER_' + KINDS[kind].ros))


NAME_LENGTH = 256
"""Length bound [characters] of a name-like string: a frame id, a choice (``model``, ``rerun``)."""


def _number(value: float) -> str:
    return str(value) if isinstance(value, int) else f'{value:g}'


@dataclass(frozen=True)
class Bounds:
    """
    The valid interval of a numeric parameter: low and high, each end open or closed.

    ``low_text``/``high_text`` spell an end for people (``pi/2``); by default
    the number itself.  An infinite end is always open.
    """

    low: float
    high: float
    low_open: bool = False
    high_open: bool = False
    low_text: str = ''
    high_text: str = ''

    def text(self) -> str:
        """Return the interval as written in the docs, e.g. ``(0, pi/2)``, ``[0, 1e+06]``."""
        return (('(' if self.low_open else '[') + (self.low_text or _number(self.low)) + ', '
                + (self.high_text or _number(self.high)) + (')' if self.high_open else ']'))

    def contains(self, value: float) -> bool:
        """Return whether ``value`` lies in the interval (NaN never does)."""
        above = self.low < value if self.low_open else self.low <= value
        below = value < self.high if self.high_open else value <= self.high
        return above and below

    def closed(self) -> Optional[Tuple[float, float]]:
        """
        Return the closed range of the descriptor: an open end moves to the next double inside.

        None when an end is infinite (no slider spans it; the text still states it).
        """
        if not (math.isfinite(self.low) and math.isfinite(self.high)):
            return None
        low = math.nextafter(self.low, math.inf) if self.low_open else self.low
        high = math.nextafter(self.high, -math.inf) if self.high_open else self.high
        return low, high


@dataclass(frozen=True)
class ParamSpec:
    """
    One declared ROS parameter.

    ``kind`` is the static ROS type (:data:`KINDS`); ``bounds`` the valid
    interval of a number; ``rule`` what the bounds cannot say, in one sentence
    (a combination with another parameter, the choices of a string);
    ``constraints`` is both, as the descriptor, the docs and the YAML give it.
    ``read_only`` defaults to ``takes_effect == 'start-up'`` (a value read once
    is declared read-only); ``default_text`` is how the docs write the default
    when its repr would not explain it (pi/6, a default computed at start-up).
    ``max_length`` bounds a string [characters]: every string parameter has
    one (:data:`NAME_LENGTH` for one with choices, by default), so that no
    request can make a node keep, echo or publish an arbitrarily long value.
    """

    name: str
    kind: str
    default: Any
    unit: str
    description: str
    rule: str
    takes_effect: str
    read_only: Optional[bool] = None
    default_text: str = ''
    bounds: Optional[Bounds] = None
    choices: Tuple[str, ...] = ()
    max_length: Optional[int] = None

    def __post_init__(self) -> None:
        """Resolve the default read-only-ness and length bound (frozen: setattr)."""
        if self.read_only is None:
            object.__setattr__(self, 'read_only', self.takes_effect == 'start-up')
        if self.max_length is None and self.choices:
            object.__setattr__(self, 'max_length', NAME_LENGTH)
        if self.kind == 'string' and self.max_length is None:
            raise ValueError(f'string parameter {self.name} needs a max_length')

    def length_error(self, value: Any) -> Optional[str]:
        """
        Return why the string ``value`` is longer than ``max_length``, or None.

        One line naming the parameter, the length and the bound (never the value).
        """
        if self.max_length is None or not isinstance(value, str) or len(
                value) <= self.max_length:
            return None
        return (f'{self.name} must be a string of at most {self.max_length} characters, '
                f'got one of {len(value)} characters')

    @property
    def constraints(self) -> str:
        """Return the full rule in words: the bounds, then ``rule`` (and a string's length)."""
        length = (f'at most {self.max_length} characters'
                  if self.max_length is not None and not self.choices else '')
        return '; '.join(t for t in (self.bounds.text() if self.bounds else '', self.rule,
                                     length) if t)

    def range_phrase(self) -> str:
        """Return the valid values as they read after "NAME must be a TYPE ..."."""
        if self.bounds is not None:
            unit = f' {self.unit}' if self.unit and self.unit != '-' else ''
            return f'in {self.bounds.text()}{unit}'
        if self.choices:
            return 'one of ' + ' | '.join(self.choices)
        return 'true or false' if self.kind == 'bool' else self.rule

    def descriptor(self, with_range: bool = True, dynamic_typing: bool = False,
                   more: str = '') -> Any:
        """
        Return the rcl_interfaces/ParameterDescriptor: type, text, range of the bounds.

        ``with_range`` False leaves the ranges out (the text still states them);
        ``dynamic_typing`` lets the node's own check reject another ROS type
        with a reason that names the range; ``more`` is appended to the description.
        """
        from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
        unit = f' [{self.unit}]' if self.unit else ''
        text = f'{self.description}{unit}'
        if self.takes_effect not in ('immediately', 'start-up'):
            text += f'; takes effect at the {self.takes_effect}'
        d = ParameterDescriptor(
            name=self.name, type=ros_type(self.kind), description=text + more,
            additional_constraints=self.constraints, read_only=bool(self.read_only),
            dynamic_typing=dynamic_typing)
        closed = self.bounds.closed() if self.bounds is not None and with_range else None
        if closed is not None and self.kind == 'double':
            d.floating_point_range = [FloatingPointRange(
                from_value=float(closed[0]), to_value=float(closed[1]), step=0.0)]
        elif closed is not None and self.kind == 'integer':
            d.integer_range = [IntegerRange(from_value=int(closed[0]), to_value=int(closed[1]),
                                            step=1)]
        return d

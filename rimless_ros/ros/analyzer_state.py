"""
The analyzer node's state and rules, without rclpy (unit-tested in test/test_analyzer_state.py).

:class:`rimless_ros.ros.analyzer_node.AnalyzerNode` is glue: it declares the
parameters, subscribes and publishes, and hands every decision to this module:

* :class:`Settings` and :func:`settings_error`: the run-time parameters
  (noise floors, energy_publish_rate) and the check of a requested change
  (the ``on_set`` callback only validates, the ``post_set`` one applies);
* :func:`startup_error` and :func:`make_sink`: the start-up parameters (Rerun);
* :class:`EnergyThrottle`: at most ``energy_publish_rate`` energy messages per
  wall second, each the latest sample;
* :class:`RunFilter`: impact records of a run the simulator's status did not
  announce are held back (bounded) and refused when another run is announced;
* :func:`summary_values`, :func:`summary_text`: the per-impact summary;
  :func:`summaries_json`: the ``~/summary`` reply, strict JSON;
* :class:`Counters` and :func:`counter_values`: the joint-state and impact counters
  of ``/diagnostics`` (impact records dropped before delivery:
  :class:`rimless_ros.ros.sequence_gaps.SequenceGaps`).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field, replace
import math
from typing import Any, Callable, Deque, Dict, Iterable, List, Optional, Tuple

from rimless_ros.analysis.records import ImpactRecord
from rimless_ros.analysis.sample_loss import GridLossDetector
from rimless_ros.analysis.step_analysis import ImpactAnalysis
from rimless_ros.model.params import ParameterError
from rimless_ros.output.reporting import dumps, json_ready, one_line
from rimless_ros.ros import topics
from rimless_ros.ros.parameters import ANALYZER_SPECS, check_value
from rimless_ros.ros.sequence_gaps import SequenceGaps
from rimless_ros.ros.wire import kv_text


SUMMARY_KEYS = (
    'step', 'time', 'segment', 'run_id', 'model', 'direction', 'alpha', 'phi', 'gap',
    'theta_dot_minus', 'theta_dot_minus_eq', 'theta_dot_plus', 'theta_dot_plus_eq',
    'period', 't_star', 'step_error_minus', 'step_error_plus', 'kinetic_error',
    'r_bar_est', 'r_bar_secant', 'r_bar_theory',
    'q_bar_est', 'q_bar_secant', 'q_bar_theory',
    'eigenvalue_est', 'eigenvalue_secant', 'eigenvalue_theory')
"""KeyValues of ``/rimless/analysis/summary``: measured next to theory (``*_theory``, ``*_eq``,
``t_star``); '' for a value that does not exist (no gait / below the noise floor)."""


class StartupError(Exception):
    """A parameter given at start-up is invalid (one-line message, exit status 2)."""


@dataclass(frozen=True)
class Settings:
    """The analyzer's run-time parameters: noise floors [-], [rad/s]; energy rate [Hz wall]."""

    rel_floor: float
    abs_floor: float
    energy_rate: float

    NAMES = {'noise_floor': 'rel_floor', 'abs_noise_floor': 'abs_floor',
             'energy_publish_rate': 'energy_rate'}
    """Parameter name -> field."""

    @classmethod
    def of(cls, values: Dict[str, Any]) -> 'Settings':
        """Return the settings of the parameter values ``values`` (name -> value)."""
        return cls(**{f: float(values[name]) for name, f in cls.NAMES.items()})

    def with_values(self, values: Iterable[Tuple[str, Any]]) -> 'Settings':
        """Return these settings with the (parameter name, value) pairs that name a field."""
        changes = {self.NAMES[name]: float(value) for name, value in values
                   if name in self.NAMES}
        return replace(self, **changes)


def settings_error(s: Settings) -> Optional[str]:
    """Return why ``s`` is refused (one line naming the value and its range), or None."""
    for name, field_name in Settings.NAMES.items():
        try:  # the bounds of the parameter's ParamSpec (ros/parameters.py)
            check_value(ANALYZER_SPECS[name], getattr(s, field_name))
        except ParameterError as exc:
            return str(exc)
    return None


def startup_error(rerun: str, rerun_path: str, rerun_url: str = '') -> Optional[str]:
    """Return why the start-up Rerun parameters are refused (a choice, a length), or None."""
    for name, value in (('rerun', rerun), ('rerun_path', rerun_path), ('rerun_url', rerun_url)):
        try:
            check_value(ANALYZER_SPECS[name], value)
        except ParameterError as exc:
            return str(exc)
    if rerun == 'file' and not rerun_path:
        return "rerun_path must be a non-empty path when rerun is 'file'"
    return None


def make_sink(mode: str, path: str, url: str, warn: Callable[[str], Any]) -> Any:
    """
    Return a ``rimless_ros.rerun_views.rerun_logger.RerunLogger`` for ``mode``, or None.

    None for 'off', and (with a warning) if the module is not importable or
    the logger cannot be started: the analysis runs without it.  An invalid
    path or URL raises :class:`StartupError`.
    """
    if mode == 'off':
        return None
    try:
        from rimless_ros.rerun_views.rerun_logger import RerunLogger
    except ImportError as exc:
        warn(f'rerun={mode} requested but rimless_ros.rerun_views.rerun_logger '
             f'is not importable ({exc}); running without Rerun logging')
        return None
    try:
        return RerunLogger(mode=mode, target=path if mode == 'file' else url)
    except ValueError as exc:  # bad rerun_path / rerun_url: a start-up error
        raise StartupError(one_line(exc)) from None
    except Exception as exc:  # noqa: B902 - e.g. no viewer listening: run without it
        warn(f'could not start Rerun logging (rerun={mode}): {exc}; running without it')
        return None


@dataclass(frozen=True)
class EnergyPair:
    """E(x) (eq. 3.03) and K (eq. 3.005) [J] of one joint-state sample."""

    linearized: float
    kinetic: float


@dataclass
class EnergyThrottle:
    """
    At most ``rate`` energy messages per wall second, each the latest sample (0 = all).

    :meth:`offer` keeps the latest pair; :meth:`take_due` returns it once a
    period has passed since the last one (no catch-up burst after a quiet spell).
    """

    rate: float
    due: float = 0.0
    latest: Optional[EnergyPair] = None

    def set_rate(self, rate: float) -> None:
        """Take a new rate [Hz]; the next pair is due at once."""
        self.rate, self.due = rate, 0.0

    def offer(self, pair: EnergyPair) -> None:
        """Keep ``pair`` as the latest unpublished one."""
        self.latest = pair

    def take_due(self, now: float) -> Optional[EnergyPair]:
        """Return the pair to publish at wall time ``now`` [s], or None."""
        if self.latest is None or self.rate == 0.0 or now < self.due:
            return None
        pair, self.latest = self.latest, None
        period = 1.0 / self.rate
        # On the grid while on time; after a quiet spell the next is a period from now.
        self.due = self.due + period if now - self.due < period else now + period
        return pair


MAX_HELD = topics.IMPACT_HISTORY.depth
"""Most impact records held back for a run not announced yet (the run's latched history)."""


@dataclass
class RunFilter:
    """
    Pass the impact records of the run the simulator's status announced; hold back the rest.

    Before any status names a run, every record passes (a bag or a test without
    status).  Afterwards a record of another ``run_id`` is held back (at most
    :data:`MAX_HELD`, oldest dropped first): the status of a new run may arrive
    after its first impacts.  When a status announces a run, its held records
    are released in arrival order and the others are refused; every refused or
    dropped record is counted in ``foreign``.  So a flood of foreign records
    costs at most :data:`MAX_HELD` records of memory and never enters the analysis.
    """

    run_id: Optional[int] = None
    foreign: int = 0
    held: Deque[ImpactRecord] = field(default_factory=deque)

    def admit(self, record: ImpactRecord) -> bool:
        """Return whether ``record`` goes on to the analysis now (else it is held back)."""
        if self.run_id is None or record.run_id == self.run_id:
            return True
        if len(self.held) >= MAX_HELD:
            self.held.popleft()
            self.foreign += 1
        self.held.append(record)
        return False

    def announce(self, run_id: Optional[int]) -> List[ImpactRecord]:
        """Take the run of a status; return its held records, in order, to analyse now."""
        if run_id is None or run_id == self.run_id:
            return []
        self.run_id = run_id
        released = [r for r in self.held if r.run_id == run_id]
        self.foreign += len(self.held) - len(released)
        self.held.clear()
        return released


def status_run_id(status: Dict[str, str]) -> Optional[int]:
    """Return the run id of a decoded ``/rimless/status`` (None if it has none)."""
    try:
        return int(float(status.get('run_id', '')))
    except (TypeError, ValueError, OverflowError):
        return None


def first(*values: Optional[float]) -> Optional[float]:
    """Return the first value that is not None (the estimate, else the secant)."""
    return next((v for v in values if v is not None), None)


def floor_text(s: Settings) -> str:
    """Return the noise floor of ``s`` in words."""
    return f'|error| > max({s.abs_floor!r} rad/s, {s.rel_floor!r} * theta_dot_eq)'


def gain_estimate(r: ImpactAnalysis, gain: str) -> Optional[float]:
    """Return ``gain`` (r_bar, q_bar, eigenvalue) of ``r``: the estimate, else the secant."""
    return first(getattr(r, f'{gain}_est'), getattr(r, f'{gain}_secant'))


def summary_values(analysis: ImpactAnalysis, settings: Settings) -> List[Tuple[str, str]]:
    """Return the (key, text) pairs of the summary message for one impact analysis."""
    data = analysis.as_dict()
    pairs = [(k, kv_text(data[k])) for k in SUMMARY_KEYS]
    pairs.append(('events', '; '.join(analysis.events)))
    pairs.append(('noise_floor', floor_text(settings)))
    return pairs


def summary_text(r: ImpactAnalysis) -> Tuple[bool, str]:
    """Return (OK level, message) of the summary: OK for a forward impact of a gait."""
    ok = r.direction == 'forward' and r.theta_dot_minus_eq is not None
    eigenvalue = gain_estimate(r, 'eigenvalue')
    return ok, (f'step {r.step} (segment {r.segment}): theta_dot^- '
                f'{r.theta_dot_minus:.6g} rad/s (eq {kv_text(r.theta_dot_minus_eq)}), '
                f'eigenvalue {kv_text(eigenvalue)} (theory {kv_text(r.eigenvalue_theory)})')


def summaries_json(rows: List[Dict[str, Any]]) -> str:
    """
    Return the segment summaries as strict JSON (no NaN / Infinity token).

    A value that is not a finite number (foreign records near 1e300 overflow
    the closed forms) becomes null, and the row's ``not_finite`` says which
    keys and why.
    """
    out = []
    for row in rows:
        bad = sorted(k for k, v in row.items() if isinstance(v, float) and not math.isfinite(v))
        clean = json_ready(row)
        if bad:
            clean['not_finite'] = {k: f'{row[k]!r}: not a finite number (overflow of the '
                                      'closed forms or the record)' for k in bad}
        out.append(clean)
    return dumps(out)


@dataclass
class Counters:
    """What the node counts besides the pipeline and the buffer."""

    analysed: int = 0
    """/joint_states samples that entered the analysis (parameters known)."""
    energy_published: int = 0
    callback_errors: int = 0
    """Exceptions of callbacks (e.g. rclpy's /clock with sec < 0)."""
    impacts_lost: int = 0
    """Impact records a reliable writer dropped before the reader had them (DDS sample lost:
    a flood that outran the reader); also in ``gaps.dropped`` once a later record of the same
    publisher arrives."""
    gaps: SequenceGaps = field(default_factory=SequenceGaps)
    """Impact records publishers sent that never arrived (their sequence numbers jump)."""
    run_impacts_dropped: int = 0
    """Of ``gaps.dropped``: those revealed by a record that entered the analysis, i.e. records
    of the analysed run (the simulator's) lost: real data loss (level WARN)."""

    def on_impacts_lost(self, info: Any) -> None:
        """Take rclpy's message-lost event (``info.total_count``) of the impact reader."""
        self.impacts_lost = int(info.total_count)

    def on_run_drop(self, dropped: int, record: ImpactRecord) -> str:
        """Count ``dropped`` records lost before the analysed ``record``; return the warning."""
        self.run_impacts_dropped += dropped
        return (f'{dropped} impact records of the analysed run were dropped before step '
                f"{record.impact.step} of run {record.run_id} (the publisher's sequence "
                f'numbers jump; {self.run_impacts_dropped} so far): real data loss')


def counter_values(counters: Counters, buffer: Any, refused: Dict[str, int], loss:
                   GridLossDetector, stances_incomplete: int, runs: RunFilter,
                   energy_rate: float) -> List[Tuple[str, str]]:
    """Return the (key, text) pairs of the 'rimless analyzer joint states' diagnostics."""
    last_gap = (f'{loss.gaps[-1].missing} samples before t = {loss.gaps[-1].t_after:.9g} s'
                if loss.gaps else '')
    pairs = [('received', buffer.received), ('analysed', counters.analysed),
             ('buffered', len(buffer)), ('buffer_overflow', buffer.overflow),
             ('malformed', sum(refused.values())), *refused.items(),
             ('foreign_run', runs.foreign), ('impacts_held', len(runs.held)),
             ('impacts_lost', counters.impacts_lost), ('impacts_dropped', counters.gaps.dropped),
             ('run_impacts_dropped', counters.run_impacts_dropped),
             ('impact_publishers_forgotten', counters.gaps.forgotten),
             ('impacts_unchecked', counters.gaps.unchecked),
             ('samples_missing', loss.missing), ('sample_gaps', loss.gap_count),
             ('last_gap', last_gap), ('stances_incomplete', stances_incomplete),
             ('callback_errors', counters.callback_errors),
             ('energy_messages', counters.energy_published),
             ('energy_publish_rate', repr(energy_rate))]
    return [(k, str(v)) for k, v in pairs]

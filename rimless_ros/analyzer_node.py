"""
ROS 2 analyzer node (``rimless_analyzer``, default node name ``analyzer``): thin glue.

Subscribes ``/joint_states``, ``/rimless/impact`` (reliable, transient_local,
depth 1000: a late or restarted analyzer gets the recent impacts) and
``/rimless/status`` (transient_local); runs them through
:class:`rimless_ros.pipeline.AnalysisPipeline` (all physics lives in
:mod:`rimless_ros.analysis`) and publishes std_msgs/Float64 on
``/rimless/analysis/``:

* per impact: ``step_period`` [s], ``step_error_minus``/``step_error_plus``
  [rad/s] (when the model has a gait), ``r_bar``, ``q_bar``, ``eigenvalue``
  [-] (only when an estimate exists: the fixed-point estimate, else the
  theory-free secant);
* per joint-state sample: ``energy_linearized`` E(x) (eq. 3.03) and
  ``energy_kinetic`` K (eq. 3.005) [J];
* ``summary`` (diagnostic_msgs/DiagnosticStatus, per impact): measured values
  next to the closed forms, key by key; ``/diagnostics`` at 1 Hz (wall time).

Parameters: ``rerun`` ('off' | 'file' | 'grpc'), ``rerun_path``,
``rerun_url``, ``noise_floor`` (relative), ``abs_noise_floor`` [rad/s].
Services: ``~/reset`` (std_srvs/Trigger) clears the analysis; ``~/summary``
(std_srvs/Trigger) returns the segment summaries as JSON in ``message``.
``use_sim_time`` defaults to true (the node runs on ``/clock``).
"""

from __future__ import annotations

import json
import math
import sys
from typing import Any, List, Optional

from rimless_ros import ros_messages as rm
from rimless_ros.analysis import ABS_FLOOR, ImpactAnalysis, REL_FLOOR
from rimless_ros.pipeline import AnalysisPipeline

NODE_NAME = 'analyzer'
RERUN_MODES = ('off', 'file', 'grpc')
DEFAULT_RERUN_URL = 'rerun+http://127.0.0.1:9876/proxy'
DEFAULT_RERUN_PATH = 'rimless_analysis.rrd'
REL_FLOOR_RANGE = (0.0, 1e-3)
ABS_FLOOR_RANGE = (1e-300, 1.0)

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


def _text(value: Any) -> str:
    if value is None:
        return ''
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _first(*values: Optional[float]) -> Optional[float]:
    for v in values:
        if v is not None:
            return v
    return None


def summary_values(analysis: ImpactAnalysis, rel_floor: float,
                   abs_floor: float) -> List[tuple]:
    """Return the (key, text) pairs of the summary message for one impact analysis."""
    data = analysis.as_dict()
    pairs = [(k, _text(data[k])) for k in SUMMARY_KEYS]
    pairs.append(('events', '; '.join(analysis.events)))
    pairs.append(('noise_floor', f'|error| > max({abs_floor!r} rad/s, '
                                 f'{rel_floor!r} * theta_dot_eq)'))
    return pairs


def make_sink(mode: str, path: str, url: str, warn: Any) -> Any:
    """
    Return a ``rimless_ros.rerun_log.RerunLogger`` for ``mode``, or None.

    None for 'off', and (with a warning) if the module is not importable or
    the logger cannot be started: the analysis runs without it.  An invalid
    path or URL raises :class:`StartupError`.
    """
    if mode == 'off':
        return None
    try:
        from rimless_ros.rerun_log import RerunLogger
    except ImportError as exc:
        warn(f'rerun={mode} requested but rimless_ros.rerun_log is not importable '
             f'({exc}); running without Rerun logging')
        return None
    try:
        return RerunLogger(mode=mode, target=path if mode == 'file' else url)
    except ValueError as exc:  # bad rerun_path / rerun_url: a start-up error
        raise StartupError(_one_line(exc)) from None
    except Exception as exc:  # noqa: B902 - e.g. no viewer listening: run without it
        warn(f'could not start Rerun logging (rerun={mode}): {exc}; running without it')
        return None


def main(args: Optional[List[str]] = None) -> int:
    """Run the analyzer node until SIGINT/SIGTERM; return the exit status (0, or 2)."""
    import rclpy
    from rclpy.executors import ExternalShutdownException

    rclpy.init(args=args)
    node = None
    status = 0
    try:
        node = _create_node()
        rclpy.spin(node)
    except StartupError as exc:
        print(f'rimless_analyzer: {exc}', file=sys.stderr)
        status = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return status


def _create_node() -> Any:
    """Create the node (the class is built here so that importing needs no rclpy)."""
    return _node_class()()


def _node_class() -> type:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rcl_interfaces.msg import (FloatingPointRange, ParameterDescriptor,
                                    SetParametersResult)
    from rclpy.clock import Clock, ClockType
    from rclpy.exceptions import (InvalidParameterTypeException,
                                  InvalidParameterValueException)
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64
    from std_srvs.srv import Trigger

    class AnalyzerNode(Node):
        """The ``analyzer`` node; see the module docstring."""

        def __init__(self) -> None:
            """Declare parameters, open the sink, create the ROS interfaces."""
            super().__init__(NODE_NAME)
            # use_sim_time defaults to true unless given (-p / --params-file).
            if 'use_sim_time' not in getattr(self, '_parameter_overrides', {}):
                self.set_parameters([Parameter('use_sim_time', Parameter.Type.BOOL, True)])
            self._declare()
            self._pipeline = AnalysisPipeline(
                sink=make_sink(self._rerun, self._rerun_path, self._rerun_url,
                               self.get_logger().warning),
                abs_floor=self._abs_floor, rel_floor=self._rel_floor, log=self._log)
            self.add_on_set_parameters_callback(self._on_set_parameters)
            topic = rm.ANALYSIS_PREFIX
            self._pubs = {name: self.create_publisher(Float64, topic + name, 10)
                          for name in ('r_bar', 'q_bar', 'eigenvalue', 'step_period',
                                       'step_error_minus', 'step_error_plus',
                                       'energy_linearized', 'energy_kinetic')}
            self._summary_pub = self.create_publisher(DiagnosticStatus, topic + 'summary', 10)
            self._diag_pub = self.create_publisher(DiagnosticArray, rm.TOPIC_DIAGNOSTICS, 10)
            latched = {'reliability': ReliabilityPolicy.RELIABLE,
                       'durability': DurabilityPolicy.TRANSIENT_LOCAL}
            self.create_subscription(JointState, rm.TOPIC_JOINT_STATES, self._on_joint_state,
                                     QoSProfile(depth=100,
                                                reliability=ReliabilityPolicy.RELIABLE))
            self.create_subscription(JointState, rm.TOPIC_IMPACT, self._on_impact,
                                     QoSProfile(depth=1000, **latched))
            self.create_subscription(DiagnosticStatus, rm.TOPIC_STATUS, self._on_status,
                                     QoSProfile(depth=1, **latched))
            self.create_service(Trigger, '~/reset', self._on_reset)
            self.create_service(Trigger, '~/summary', self._on_summary)
            # Diagnostics on wall time: they must keep coming when /clock stops.
            self.create_timer(1.0, self._publish_diagnostics,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
            self._last_summary: Optional[Any] = None
            self.get_logger().info(
                f'analyzer ready: rerun={self._rerun}, noise floor max('
                f'{self._abs_floor!r} rad/s, {self._rel_floor!r} * theta_dot_eq)')

        # -- parameters ---------------------------------------------------

        def _declare(self) -> None:
            def fdesc(text: str, lo: float, hi: float) -> Any:
                return ParameterDescriptor(
                    description=text, floating_point_range=[
                        FloatingPointRange(from_value=lo, to_value=hi, step=0.0)])
            specs = [
                ('rerun', 'off', ParameterDescriptor(
                    description="Rerun logging: 'off' | 'file' (rerun_path) | 'grpc' "
                                '(rerun_url); read-only', read_only=True)),
                ('rerun_path', DEFAULT_RERUN_PATH, ParameterDescriptor(
                    description='.rrd file written when rerun=file; read-only',
                    read_only=True)),
                ('rerun_url', DEFAULT_RERUN_URL, ParameterDescriptor(
                    description='Rerun gRPC URL used when rerun=grpc; read-only',
                    read_only=True)),
                ('noise_floor', REL_FLOOR, fdesc(
                    'relative noise floor [-]: an error is used only if |error| > '
                    'max(abs_noise_floor, noise_floor * theta_dot_eq)', *REL_FLOOR_RANGE)),
                ('abs_noise_floor', ABS_FLOOR, fdesc(
                    'absolute noise floor [rad/s] of errors and rate differences',
                    *ABS_FLOOR_RANGE)),
            ]
            values = {}
            for name, default, desc in specs:
                try:
                    values[name] = self.declare_parameter(name, default, desc).value
                except (InvalidParameterValueException,
                        InvalidParameterTypeException) as exc:
                    raise StartupError(_one_line(exc)) from None
            if values['rerun'] not in RERUN_MODES:
                raise StartupError(f"rerun must be one of {' | '.join(RERUN_MODES)}, "
                                   f"got {values['rerun']!r}")
            if values['rerun'] == 'file' and not values['rerun_path']:
                raise StartupError("rerun_path must be a non-empty path when rerun is 'file'")
            self._rerun = values['rerun']
            self._rerun_path = values['rerun_path']
            self._rerun_url = values['rerun_url']
            self._rel_floor = float(values['noise_floor'])
            self._abs_floor = float(values['abs_noise_floor'])

        def _on_set_parameters(self, params: List[Any]) -> Any:
            # The descriptor ranges are already enforced by rclpy; the floors
            # apply from the next impact on (no re-analysis of the past).
            rel, abs_ = self._rel_floor, self._abs_floor
            for p in params:
                if p.name == 'noise_floor':
                    rel = float(p.value)
                elif p.name == 'abs_noise_floor':
                    abs_ = float(p.value)
            if not (math.isfinite(rel) and REL_FLOOR_RANGE[0] <= rel <= REL_FLOOR_RANGE[1]):
                return SetParametersResult(
                    successful=False, reason=f'noise_floor must be in [0, 1e-3], got {rel!r}')
            if not (math.isfinite(abs_) and ABS_FLOOR_RANGE[0] <= abs_ <= ABS_FLOOR_RANGE[1]):
                return SetParametersResult(
                    successful=False,
                    reason=f'abs_noise_floor must be in (0, 1] rad/s, got {abs_!r}')
            self._rel_floor, self._abs_floor = rel, abs_
            self._pipeline.analyzer.rel_floor = rel
            self._pipeline.analyzer.abs_floor = abs_
            return SetParametersResult(successful=True)

        # -- callbacks ----------------------------------------------------

        def _log(self, level: str, text: str) -> None:
            logger = self.get_logger()
            {'INFO': logger.info, 'WARN': logger.warning}.get(level, logger.error)(text)

        def _publish(self, name: str, value: Optional[float]) -> None:
            if value is not None and math.isfinite(value):
                self._pubs[name].publish(Float64(data=float(value)))

        def _on_joint_state(self, msg: Any) -> None:
            sample = rm.parse_joint_state(msg)
            if sample is None:
                return
            out = self._pipeline.on_joint_state(*sample)
            if out is not None:
                self._publish('energy_linearized', out['energy_linearized'])
                self._publish('energy_kinetic', out['kinetic'])

        def _on_impact(self, msg: Any) -> None:
            try:
                record = rm.parse_impact(msg)
            except rm.MessageFormatError as exc:
                self.get_logger().warning(f'ignoring a malformed {rm.TOPIC_IMPACT}: {exc}')
                return
            result = self._pipeline.on_impact(record)
            if result is None:
                return
            for text in result.events:
                self.get_logger().info(text)
            self._publish('step_period', result.period)
            self._publish('step_error_minus', result.step_error_minus)
            self._publish('step_error_plus', result.step_error_plus)
            self._publish('r_bar', _first(result.r_bar_est, result.r_bar_secant))
            self._publish('q_bar', _first(result.q_bar_est, result.q_bar_secant))
            self._publish('eigenvalue', _first(result.eigenvalue_est,
                                               result.eigenvalue_secant))
            status = DiagnosticStatus()
            status.level = DiagnosticStatus.OK if result.direction == 'forward' and (
                result.theta_dot_minus_eq is not None) else DiagnosticStatus.WARN
            status.name = 'rimless analyzer'
            status.hardware_id = 'rimless_ros'
            status.message = (
                f'step {result.step} (segment {result.segment}): '
                f'theta_dot^- {result.theta_dot_minus:.6g} rad/s '
                f'(eq {_text(result.theta_dot_minus_eq)}), '
                f'eigenvalue {_text(_first(result.eigenvalue_est, result.eigenvalue_secant))} '
                f'(theory {_text(result.eigenvalue_theory)})')
            status.values = [KeyValue(key=k, value=v) for k, v in summary_values(
                result, self._rel_floor, self._abs_floor)]
            self._summary_pub.publish(status)
            self._last_summary = status

        def _on_status(self, msg: Any) -> None:
            self._pipeline.on_status(rm.parse_status(msg))

        def _on_reset(self, request: Any, response: Any) -> Any:
            n = self._pipeline.impacts
            segments = self._pipeline.analyzer.segments
            self._pipeline.reset()
            self._last_summary = None
            response.success = True
            response.message = f'analysis cleared ({n} impacts, {segments} segments)'
            self.get_logger().info(response.message)
            return response

        def _on_summary(self, request: Any, response: Any) -> Any:
            response.success = True
            response.message = json.dumps(self._pipeline.summaries())
            return response

        def _publish_diagnostics(self) -> None:
            array = DiagnosticArray()
            array.header.stamp = self.get_clock().now().to_msg()
            if self._last_summary is not None:
                array.status = [self._last_summary]
            else:
                idle = DiagnosticStatus(level=DiagnosticStatus.WARN, name='rimless analyzer',
                                        message='no impact analysed yet',
                                        hardware_id='rimless_ros')
                array.status = [idle]
            self._diag_pub.publish(array)

        def close(self) -> None:
            """Close the sink (called at shutdown)."""
            self._pipeline.close()

    return AnalyzerNode


def _one_line(exc: Exception) -> str:
    return ' '.join(str(exc).split())


if __name__ == '__main__':
    sys.exit(main())

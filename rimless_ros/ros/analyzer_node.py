"""
ROS 2 analyzer node (``rimless_analyzer``, default node name ``analyzer``): thin glue.

Subscribes ``/joint_states``, ``/rimless/impact/history`` (reliable, transient_local: a
restarted analyzer gets the run's impacts) and ``/rimless/status``; runs them through
:class:`rimless_ros.analysis.pipeline.AnalysisPipeline` (the physics) and the node's rules
(:mod:`rimless_ros.ros.analyzer_state`); publishes std_msgs/Float64 on ``/rimless/analysis/``:

* per impact: ``step_period`` [s], ``step_error_minus``/``step_error_plus``
  [rad/s], ``r_bar``, ``q_bar``, ``eigenvalue`` [-] (the fixed-point estimate,
  else the secant; a converged gait re-publishes the segment's last one:
  :class:`rimless_ros.ros.events.GainHold`), latched (depth 1);
* ``energy_linearized`` E(x) (eq. 3.03) and ``energy_kinetic`` K (eq. 3.005)
  [J] of the latest sample, at most ``energy_publish_rate`` per wall second;
* ``summary`` (diagnostic_msgs/DiagnosticStatus, per impact): measured values
  next to the closed forms; ``/diagnostics`` at 1 Hz (wall time).

Joint states.  One node on one SingleThreadedExecutor, no QoS event handlers (each would
cost every wait a Python step).  Samples go to a
:class:`~rimless_ros.ros.joint_state_buffer.JointStateBuffer`, analysed as one vectorized
batch every :data:`FLUSH_PERIOD` s (wall time), at :data:`MAX_BATCH` samples, before every
status and reset; an impact first takes the samples at t <= its time, so each sample is
analysed with its own stance, as in the bag replay.  Impacts: per message, in order; those
of a run no status announced are held back (:class:`.analyzer_state.RunFilter`); records
dropped before delivery are counted from the sequence numbers
(:class:`.sequence_gaps.SequenceGaps`).

Parameters: :data:`rimless_ros.ros.parameters.ANALYZER_PARAMETERS`; ``use_sim_time``
defaults to true (:data:`SIM_TIME_DEFAULT`).
Services (std_srvs/Trigger): ``~/reset`` clears the analysis, ``~/summary`` returns the
segment summaries (strict JSON).  Counters: :func:`.analyzer_state.counter_values`.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any, Dict, List, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rimless_ros.analysis.pipeline import AnalysisPipeline
from rimless_ros.output.reporting import one_line
from rimless_ros.ros import analyzer_state as state
from rimless_ros.ros import events
from rimless_ros.ros import inputs
from rimless_ros.ros import topics
from rimless_ros.ros.analyzer_state import StartupError, SUMMARY_KEYS
from rimless_ros.ros.guarded_spin import spin_guarded
from rimless_ros.ros.joint_state_buffer import JointStateBuffer
from rimless_ros.ros.lean_node import LeanNode
from rimless_ros.ros.parameters import ANALYZER_PARAMETERS
from rimless_ros.ros.shutdown import node_main
from rimless_ros.ros.trial_reporter import TrialReporter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

__all__ = ('AnalyzerNode', 'main', 'SUMMARY_KEYS', 'StartupError')

NODE_NAME = 'analyzer'
FLUSH_PERIOD = 0.01
"""Wall period [s] of the joint-state batch flush (bounds the added latency)."""
MAX_BATCH = 1000
"""Buffered joint-state samples that trigger a flush before the timer does."""
JOINT_STATE_DEPTH = 2000
"""History of the /joint_states subscription: 2 s at 1000 samples/s (real_time_factor 10,
publish_rate 100) while the executor analyses a batch or an impact."""
IMPACT_DEPTH = 20_000
"""History of the impact subscription: a flood of foreign records is taken and refused, and
the simulator's (reliable: re-sent if refused) all arrive.  Allocated on demand (~1 kB each)."""


class AnalyzerNode(LeanNode):
    """The ``analyzer`` node; see the module docstring."""

    def __init__(self, node_name: str = NODE_NAME, **kwargs: Any) -> None:
        """Declare parameters, open the sink, create the ROS interfaces (StartupError if bad)."""
        super().__init__(node_name, **kwargs)
        values = self._declare()
        self.settings = state.Settings.of(values)
        self.pipeline = AnalysisPipeline(
            sink=state.make_sink(values['rerun'], values['rerun_path'], values['rerun_url'],
                                 self.get_logger().warning),
            abs_floor=self.settings.abs_floor, rel_floor=self.settings.rel_floor, log=self._log)
        self.buffer = JointStateBuffer()  # received, not yet analysed /joint_states samples
        self.refused = inputs.InputCounts()  # refused impacts and status messages
        self.counters = state.Counters()
        self.energy = state.EnergyThrottle(self.settings.energy_rate)
        self.runs = state.RunFilter()
        self.gains = events.GainHold()
        self.last_summary: Optional[DiagnosticStatus] = None
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.pubs = {name: self.create_publisher(Float64, spec.name, spec.qos())
                     for name, spec in topics.ANALYSIS.items()}
        self.summary_pub = self.create_publisher(
            DiagnosticStatus, topics.ANALYSIS_SUMMARY.name, topics.ANALYSIS_SUMMARY.qos())
        self.diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS.name,
                                              topics.DIAGNOSTICS.qos())
        self.trials = TrialReporter(self, lambda: self.pipeline.sink,  # rough terrain
                                    lambda: self.buffer.last_time)
        for spec, msg_type, callback, depth, lost in (
                (topics.JOINT_STATES, JointState, self._on_joint_state, JOINT_STATE_DEPTH, None),
                (topics.IMPACT_HISTORY, JointState, self._on_impact, IMPACT_DEPTH,
                 self.counters.on_impacts_lost),
                (topics.STATUS, DiagnosticStatus, self._on_status, 0, None)):
            qos = spec.reader_qos()
            qos.depth = depth or qos.depth  # depth is not matched: the offered QoS is unchanged
            self.create_subscription(msg_type, spec.name, callback, qos, event_callbacks=(
                SubscriptionEventCallbacks(message_lost=lost, use_default_callbacks=False)))
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_service(Trigger, '~/summary', self._on_summary)
        # Diagnostics and the batch flush on wall time: they go on when /clock stops.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        self.create_timer(FLUSH_PERIOD, self._on_flush_timer, clock=steady)
        self.get_logger().info(f'analyzer ready: rerun={values["rerun"]}, noise floor '
                               f'{state.floor_text(self.settings)}')

    # -- parameters ---------------------------------------------------

    def _declare(self) -> Dict[str, Any]:
        values = {}
        for spec in ANALYZER_PARAMETERS:
            desc = spec.descriptor()
            desc.read_only = spec.takes_effect == 'start-up'
            if desc.read_only:
                desc.description += '; read-only'
            try:
                values[spec.name] = self.declare_parameter(spec.name, spec.default, desc).value
            except (InvalidParameterValueException, InvalidParameterTypeException) as exc:
                raise StartupError(one_line(exc)) from None
        error = state.startup_error(values['rerun'], values['rerun_path'], values['rerun_url'])
        if error:
            raise StartupError(error)
        return values

    def _validate_parameters(self, params: List[Any]) -> SetParametersResult:
        """on_set: accept or refuse the whole request; changes nothing."""
        error = state.settings_error(self.settings.with_values((p.name, p.value) for p in params))
        return SetParametersResult(successful=error is None, reason=error or '')

    def _apply_parameters(self, params: List[Any]) -> None:
        """post_set: take the accepted values (the floors apply from the next impact on)."""
        self.settings = self.settings.with_values((p.name, p.value) for p in params)
        self.pipeline.analyzer.rel_floor = self.settings.rel_floor
        self.pipeline.analyzer.abs_floor = self.settings.abs_floor
        if any(p.name == 'energy_publish_rate' for p in params):
            self.energy.set_rate(self.settings.energy_rate)

    # -- callbacks ----------------------------------------------------

    def _log(self, level: str, text: str) -> None:
        logger = self.get_logger()
        {'INFO': logger.info, 'WARN': logger.warning}.get(level, logger.error)(text)

    def _publish(self, name: str, value: Optional[float]) -> None:
        if value is not None and math.isfinite(value):
            self.pubs[name].publish(Float64(data=float(value)))

    def _on_joint_state(self, msg: JointState) -> None:
        self.buffer.append(msg)
        if len(self.buffer) >= MAX_BATCH:
            self._flush()

    def _flush(self, publish: bool = True, until: Optional[float] = None) -> None:
        """Analyse the buffered samples (those at t <= ``until`` [s] if given) as one batch."""
        batch = self.buffer.take(until)
        out = batch and self.pipeline.on_joint_state(batch.t, batch.theta, batch.wheel,
                                                     batch.theta_dot)
        if not out:
            return  # nothing buffered, or no parameters known yet (no impact, no status)
        self.counters.analysed += len(batch)
        if not publish:
            return
        e_lin, kin = out['energy_linearized'], out['kinetic']
        if self.settings.energy_rate == 0.0:
            for pair in zip(e_lin.tolist(), kin.tolist()):
                self._publish_energy(state.EnergyPair(*pair))
        else:
            self.energy.offer(state.EnergyPair(float(e_lin[-1]), float(kin[-1])))

    def _publish_energy(self, pair: state.EnergyPair) -> None:
        self._publish('energy_linearized', pair.linearized)
        self._publish('energy_kinetic', pair.kinetic)
        self.counters.energy_published += 1

    def _on_flush_timer(self) -> None:
        self._flush()
        pair = self.energy.take_due(time.monotonic())
        if pair is not None:
            self._publish_energy(pair)

    def _refuse(self, exc: inputs.InputError) -> None:
        self.refused.add(exc)
        self.get_logger().warning(f'{exc} ({exc.key})', throttle_duration_sec=5.0)

    def _on_impact(self, msg: JointState, info: Dict[str, Any]) -> None:
        # Two parameters: rclpy passes the message_info (sequence number, publisher gid).
        dropped = self.counters.gaps.take(info)
        try:
            record = inputs.decode_impact(msg)
        except inputs.InputError as exc:
            self._refuse(exc)
            return
        if self.runs.admit(record):
            if dropped:
                self.get_logger().warning(self.counters.on_run_drop(dropped, record),
                                          throttle_duration_sec=5.0)
            self._analyse(record)

    def _analyse(self, record: Any) -> None:
        # The samples of the stance this impact ends first, the later ones after it.
        self._flush(until=record.impact.time)
        result = self.pipeline.on_impact(record)
        self.trials.on_impact(record)
        if result is None:
            return
        for text in result.events:
            self.get_logger().info(text)
        self._publish('step_period', result.period)
        self._publish('step_error_minus', result.step_error_minus)
        self._publish('step_error_plus', result.step_error_plus)
        for gain in topics.GAINS:
            self._publish(gain, self.gains.update((result.run_id, result.segment), gain,
                                                  state.gain_estimate(result, gain)))
        ok, message = state.summary_text(result)
        pairs = state.summary_values(result, self.settings)
        self.last_summary = DiagnosticStatus(
            level=DiagnosticStatus.OK if ok else DiagnosticStatus.WARN, name='rimless analyzer',
            hardware_id='rimless_ros', message=message,
            values=[KeyValue(key=k, value=v) for k, v in pairs])
        self.summary_pub.publish(self.last_summary)

    def _on_status(self, msg: DiagnosticStatus) -> None:
        try:
            status = inputs.decode_status(msg)
        except inputs.InputError as exc:
            self._refuse(exc)
            return
        self._flush()
        self.pipeline.on_status(status)
        self.trials.on_status(status)
        for record in self.runs.announce(state.status_run_id(status)):
            self._analyse(record)

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        self._flush()
        self.energy.latest = None
        n, segments = self.pipeline.impacts, self.pipeline.analyzer.segments
        self.pipeline.reset()
        self.gains.clear()
        self.trials.reset()
        self.last_summary = None
        response.success = True
        response.message = f'analysis cleared ({n} impacts, {segments} segments)'
        self.get_logger().info(response.message)
        return response

    def _on_summary(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        response.success, response.message = True, state.summaries_json(self.pipeline.summaries())
        return response

    def _publish_diagnostics(self) -> None:
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        loss = self.pipeline.loss
        array.status = [self.last_summary or DiagnosticStatus(
            level=DiagnosticStatus.WARN, name='rimless analyzer',
            message='no impact analysed yet', hardware_id='rimless_ros'), DiagnosticStatus(
            level=DiagnosticStatus.WARN if loss.missing or self.counters.run_impacts_dropped
            else DiagnosticStatus.OK,
            name='rimless analyzer joint states', hardware_id='rimless_ros',
            message=f'{self.counters.analysed} samples analysed',
            values=[KeyValue(key=k, value=v) for k, v in state.counter_values(
                self.counters, self.buffer, self.input_counts(), loss,
                self.pipeline.stances_incomplete, self.runs, self.settings.energy_rate)])]
        self.diag_pub.publish(array)

    def on_callback_error(self, exc: Exception) -> None:
        """Count and log an exception a callback raised (see :mod:`.guarded_spin`)."""
        self.counters.callback_errors += 1
        self.get_logger().error(f'ignoring a message whose callback failed: '
                                f'{type(exc).__name__}: {one_line(exc)}',
                                throttle_duration_sec=5.0)

    def input_counts(self) -> Dict[str, int]:
        """Return the refused messages per :data:`rimless_ros.ros.inputs.INPUT_KEYS` key."""
        counts = self.refused.as_dict()
        counts['joint_state_layout'] += self.buffer.layout
        counts['joint_state_nonfinite'] += self.buffer.malformed
        counts['invalid_impact'] += self.pipeline.rejected  # refused by the analysis
        return counts

    def destroy_node(self) -> None:
        """Analyse the buffered samples, stop the chain worker, close the sink; destroy."""
        try:
            self.trials.close()
            self._flush(publish=False)  # the context may be shut down already
            self.pipeline.end_of_input()
        finally:
            try:
                self.pipeline.close()
            finally:
                super().destroy_node()


SIM_TIME_DEFAULT = ('--ros-args', '-p', 'use_sim_time:=true', '--')
"""ROS arguments put before the command line's: the node runs on /clock unless a later
``-p use_sim_time:=...`` or ``--params-file`` says otherwise (rcl: the last value wins)."""


def main(args: Optional[List[str]] = None) -> int:
    """Run the analyzer node until SIGINT/SIGTERM; return the exit status (0, or 2)."""
    argv = list(sys.argv if args is None else args)
    return node_main(AnalyzerNode, argv[:1] + list(SIM_TIME_DEFAULT) + argv[1:],
                     'rimless_analyzer', startup_errors=(StartupError,),
                     spin_node=lambda node, executor: spin_guarded(
                         node, node.on_callback_error, executor))


if __name__ == '__main__':
    sys.exit(main())

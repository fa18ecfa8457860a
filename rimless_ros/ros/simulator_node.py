"""
ROS 2 node ``simulator``: publishes the exact hybrid simulation live.

Glue over :class:`rimless_ros.model.hybrid.HybridSimulator`: a steady timer runs the
driver loop (:func:`rimless_ros.ros.driver.advance`; :class:`SampleSchedule` says when
a sample is due), which hands over the due ``/joint_states`` samples (stamped with sim
time) and impacts (``/rimless/impact`` latched, ``/rimless/impact/history`` per run);
``/clock`` follows.  ``/rimless/status`` (latched): state and parameter changes at once,
plain step/time updates at most 10 Hz, and never over a message a reader has not
acknowledged yet (:class:`driver.StatusGate`); ``/diagnostics`` at
1 Hz, /rosout lines from :mod:`rimless_ros.ros.events`.  ``~/push`` (Float64, delta
theta_dot [rad/s]) pushes the stance in progress at the current sim time
(:func:`driver.apply_push`; the node spins in one thread, so between two ticks), recorded
on ``/rimless/push``.  Parameters
(:mod:`rimless_ros.ros.parameters`, docs/ros.md): the on-set callback only validates,
the post-set callback applies.  Services ``~/reset`` (Trigger), ``~/pause`` (SetBool).
The node is the clock source: its timers use the steady clock.
"""

from __future__ import annotations

import sys
import time
from typing import Any, Dict, List, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from rimless_ros.analysis.records import ImpactRecord
from rimless_ros.analysis.trial_stats import trial_terrain
from rimless_ros.model.hybrid import HybridSimulator, Stance
from rimless_ros.model.params import ParameterError
from rimless_ros.ros import driver
from rimless_ros.ros import events
from rimless_ros.ros import parameters as ros_params
from rimless_ros.ros import topics
from rimless_ros.ros import wire
from rimless_ros.ros.guarded_spin import logged, spin_guarded
from rimless_ros.ros.lean_node import LeanNode
from rimless_ros.ros.markers import MarkerPublisher
from rimless_ros.ros.sample_schedule import SampleSchedule
from rimless_ros.ros.shutdown import node_main
from rimless_ros.ros.simulator_params import declare_simulator_parameters
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import SetBool, Trigger


class SimulatorNode(LeanNode):
    """The ``simulator`` node (see the module docstring)."""

    def __init__(self, node_name: str = 'simulator', **kwargs: Any) -> None:
        """
        Declare and validate the parameters, create the simulator and the ROS I/O.

        Raises :class:`ParameterError` (one-line message) for a bad start-up value.
        """
        super().__init__(node_name, **kwargs)
        self._settings = declare_simulator_parameters(self)
        self._accepted: Optional[ros_params.Settings] = None  # on-set -> post-set
        self._trial = 0  # resets so far: trial k runs on the terrain seeded (seed, k)
        self._publish_failures = 0  # messages DDS refused to take (dropped, counted)
        self._sim = HybridSimulator(self._settings.wheel, self._settings['model'],
                                    self._settings['theta_dot0'], terrain=self._terrain(0))
        self._schedule = SampleSchedule(self._settings['publish_rate'],
                                        self._settings['real_time_factor'],
                                        self._settings['burst_limit'])
        self._js_msg = wire.build_joint_state(0.0, 0.0, 0.0, 0.0)  # refilled per sample
        self._pub_js = self.create_publisher(JointState, topics.JOINT_STATES.name,
                                             topics.JOINT_STATES.qos())
        self._pub_clock = self.create_publisher(ClockMsg, topics.CLOCK.name, topics.CLOCK.qos())
        self._pub_impact = self.create_publisher(JointState, topics.IMPACT.name,
                                                 topics.IMPACT.qos())
        self._pub_history: Any = None  # a new one per run (_start_run)
        self._status_gate = driver.StatusGate()
        self._pub_status = self.create_publisher(DiagnosticStatus, topics.STATUS.name,
                                                 topics.STATUS.qos())
        self._pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS.name,
                                               topics.DIAGNOSTICS.qos())
        self._pub_push = self.create_publisher(JointState, topics.PUSH.name, topics.PUSH.qos())
        self.create_subscription(Float64, topics.PUSH_INPUT.name, self._on_push,
                                 topics.PUSH_INPUT.qos())
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_service(SetBool, '~/pause', self._on_pause)
        self._paused = bool(self._settings['start_paused'])
        self._state: Optional[str] = None  # the state last logged (events.run_state)
        self._markers = MarkerPublisher(self)
        self._start_run()
        self.add_pre_set_parameters_callback(ros_params.as_declared_types)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = self.create_timer(self._schedule.tick_period(), self._tick,
                                        clock=self._steady)
        self.create_timer(1.0, self._publish_diagnostics, clock=self._steady)
        v = self._settings
        self.get_logger().info(
            f'simulating alpha={v["alpha"]:g} rad phi={v["phi"]:g} rad model={v["model"]} '
            f'run_id={self._run.run_id}'
            + (' (paused: resume with ~/pause false)' if self._paused else ''))
        self._warn_forming_condition()

    # ----------------------------------------------------------- parameters
    def _on_set_parameters(self, parameters: List[Parameter]) -> SetParametersResult:
        """On-set callback: validate all changes together (applied by _apply_parameters)."""
        candidate = dict(self._settings.values)
        for p in parameters:
            reason = ros_params.type_error(p)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
            if p.name in ros_params.SPECS:
                candidate[p.name] = p.value
        try:
            # Kept for the post-set callback: the WheelParams is built once, here.
            self._accepted = ros_params.validate(candidate)
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters: List[Parameter]) -> None:
        """Post-set callback: apply the settings :meth:`_on_set_parameters` accepted."""
        old, new = self._settings, self._accepted
        self._settings, self._accepted = new, None
        for text in events.requested_texts(ros_params.SIMULATOR_PARAMETERS, old.values,
                                           new.values, self._sim.step_index, self._sim.done):
            self.get_logger().info(text)
        if any(old[k] != new[k] for k in ('alpha', 'phi', 'model')):
            self._warn_forming_condition()
        terrain = ros_params.terrain_changed(old.values, new.values)
        if old.wheel != new.wheel or terrain:
            self._sim.request_params(new.wheel)
        if terrain:
            # The new law gives the slope of the stance after the next impact.
            self._sim.set_terrain(self._terrain(self._sim.step_index + 1))
        schedule = self._schedule
        schedule.burst_limit = new['burst_limit']
        if old['publish_rate'] != new['publish_rate']:
            oldest = self._run.prev_stance or self._sim.stance
            schedule.change_rate(new['publish_rate'], self._run.sim_time, oldest.t0)
        if (old['publish_rate'], old['real_time_factor']) != (new['publish_rate'],
                                                              new['real_time_factor']):
            schedule.real_time_factor = new['real_time_factor']
            self.destroy_timer(self._timer)  # a new period; re-anchored at the current sim time
            self._timer = self.create_timer(schedule.tick_period(), self._tick,
                                            clock=self._steady)
            schedule.unanchor()
        if new['max_steps'] != old['max_steps'] and driver.max_steps_change(
                self._run, self._sim.step_index, new['max_steps']):
            schedule.unanchor()
        self._publish_status()

    def _terrain(self, first_stance: int) -> Any:
        """Return the terrain of this trial from ``first_stance`` on (None: terrain_sigma 0)."""
        v = self._settings
        return trial_terrain(v['phi'], v['terrain_sigma'], v['alpha'], v['terrain_seed'],
                             self._trial, first_stance)

    # ----------------------------------------------------------------- runs
    def _start_run(self, t0: float = 0.0) -> None:
        """Begin a run at sim time ``t0`` [s] (start, reset): new run_id and impact history."""
        self._run = driver.Run(run_id=wire.new_run_id(), theta_dot0=self._sim.stance.theta_dot0,
                               t0=t0, sim_time=t0)
        # A new history publisher per run: a late or restarted analyzer gets this
        # run's impacts only (transient_local delivers the publisher's own history).
        if self._pub_history is not None:
            self.destroy_publisher(self._pub_history)
        self._pub_history = self.create_publisher(JointState, topics.IMPACT_HISTORY.name,
                                                  topics.IMPACT_HISTORY.qos())
        self._schedule.restart(t0)
        self._markers.start(self._sim.stance)
        self._publish_clock()
        self._publish_status()

    def _advancing(self) -> bool:
        return not (self._paused or self._run.stopped_reason
                    or self._run.sim_time >= self._sim.halt_time)

    # ---------------------------------------------------------------- timer
    def _tick(self) -> None:
        """Publish the samples and impacts due now (and a held status update, the markers)."""
        if self._status_gate.pending:
            self._send_status()
        self._markers.tick(time.monotonic())
        if not self._advancing():
            return
        due = self._schedule.target(time.monotonic(), self._run.sim_time,
                                    lambda: self._timer.time_until_next_call() * 1e-9)
        if due is not None:
            k0, wall0 = self._schedule.next_k, time.monotonic()
            impacts = self._advance(*due)
            # Wall cost per sample/impact: bounds the next ticks to TICK_BUDGET.
            self._schedule.record_tick(self._schedule.next_k - k0 + impacts,
                                       time.monotonic() - wall0)

    def _advance(self, t_target: float, target_k: int) -> int:
        """Run the driver loop up to sim time ``t_target`` [s]; return the impacts."""
        impacts = driver.advance(self._sim, self._schedule, self._run, t_target, target_k,
                                 self._settings['max_steps'], self._publish_samples,
                                 self._publish_impact)
        self._publish_clock()
        self._markers.at(self._run.sim_time)
        if impacts or not self._advancing():
            self._publish_status()
        return impacts

    # --------------------------------------------------------------- output
    def _publish_samples(self, stance: Stance, k0: int, n: int) -> None:
        """Publish /joint_states at the grid samples k0..k0+n-1 of ``stance``."""
        samples = driver.stance_samples(stance, k0, n, self._schedule.rate)
        msg = self._js_msg
        msg.header.frame_id = self._settings['frame_id']
        for s, ns, theta, wheel, theta_dot in zip(samples.sec, samples.nanosec, samples.theta,
                                                  samples.wheel, samples.theta_dot):
            msg.header.stamp.sec, msg.header.stamp.nanosec = s, ns
            msg.position[0], msg.position[1] = theta, wheel
            msg.velocity[0], msg.velocity[1] = theta_dot, theta_dot
            self._publish(self._pub_js, msg, topics.JOINT_STATES.name)

    def _publish_impact(self, record: ImpactRecord) -> None:
        msg = wire.build_impact(record)
        self._publish(self._pub_impact, msg, topics.IMPACT.name)
        self._publish(self._pub_history, msg, topics.IMPACT_HISTORY.name)
        self._markers.enter(self._sim.stance)
        text = events.taking_effect_text(record)
        if text is not None:
            self.get_logger().info(text)

    def _publish(self, publisher: Any, msg: Any, topic: str) -> None:
        """
        Publish ``msg``; count a message DDS refused (full reliable history) and go on.

        The analyzer counts the dropped sample (or step) as loss; the simulator never dies.
        """
        try:
            publisher.publish(msg)
        except Exception as exc:  # noqa: B902 (rclpy's RCLError has no public name)
            if not self.context.ok():
                raise  # the requested shutdown: node_main ends quietly
            self._publish_failures += 1
            self.get_logger().warning(
                f'publishing on {topic} failed ({" ".join(str(exc).split())}); the message '
                f'is dropped ({self._publish_failures} so far, publish_failures on '
                f'/diagnostics)', throttle_duration_sec=5.0)

    def _publish_clock(self) -> None:
        msg = ClockMsg()
        msg.clock.sec, msg.clock.nanosec = wire.seconds_to_stamp_fields(self._run.sim_time)
        self._pub_clock.publish(msg)

    def _status_values(self) -> Dict[str, Any]:
        return driver.status_values(self._sim, self._run, self._paused, self._trial,
                                    self._settings.values)

    def _publish_status(self) -> None:
        values = self._status_values()
        self._status_gate.hold(values)
        self._send_status()
        self._log_state(values)

    def _send_status(self) -> None:
        """Publish the held status if due, serialized before the last acknowledgement check."""
        pub = self._pub_status
        self._status_gate.send(time.monotonic(), lambda: pub.wait_for_all_acked(Duration()),
                               lambda v: serialize_message(wire.build_status(v)), pub.publish)

    def _publish_diagnostics(self) -> None:
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        status = wire.build_status(self._status_values())
        status.values.append(KeyValue(key='publish_failures', value=str(self._publish_failures)))
        msg.status = [status]
        self._pub_diag.publish(msg)
        if not self._advancing():
            self._publish_clock()  # keep late /clock subscribers at the frozen time

    # -------------------------------------------------------------- /rosout
    def _log_state(self, values: Dict[str, Any]) -> None:
        """Log a change of the state (walking, paused, at_rest, flight, stopped)."""
        state = events.run_state(values['status'], self._paused, bool(self._run.stopped_reason))
        old, self._state = self._state, state
        if old is None or old == state:
            return  # start-up and reset say so themselves
        text = events.state_change_text(old, state, values['step'], values['time'],
                                        values['reason'])
        log = self.get_logger().warning if events.is_warning(state) else self.get_logger().info
        log(text)

    def _warn_forming_condition(self) -> None:
        """Warn on /rosout when the requested (alpha, phi) lies outside the forming condition."""
        v = self._settings
        text = events.forming_condition_warning(v['alpha'], v['phi'], v['model'])
        if text is not None:
            self.get_logger().warning(text + ' (accepted)')

    # ------------------------------------------------------------- services
    def _on_reset(self, request: Any, response: Any) -> Any:
        """Start a new run at the current sim time (/clock goes on) with the current values."""
        v, t0 = self._settings, self._run.sim_time
        self._trial += 1  # fresh slopes for the new trial
        self._sim.set_terrain(self._terrain(0))
        self._sim.reset(params=v.wheel, theta_dot0=v['theta_dot0'], model=v['model'], t0=t0)
        self._state = None  # the reset line below tells the new state
        self._start_run(t0)
        response.success = True
        response.message = f'reset: run_id {self._run.run_id}'
        self.get_logger().info(
            f'{response.message} at t = {t0:.6g} s: {self._state}, alpha = {v["alpha"]:.6g} '
            f'rad, phi = {v["phi"]:.6g} rad, model {v["model"]}, theta_dot0 = '
            f'{self._run.theta_dot0:.6g} rad/s')
        return response

    def _on_push(self, msg: Any) -> None:
        """Push the stance in progress by ``msg.data`` [rad/s] now; refuse a bad value."""
        record, text = driver.apply_push(self._sim, self._run, getattr(msg, 'data', None))
        if record is None:
            self.get_logger().warning(text)
            return
        self._markers.track.restart(self._sim.stance)
        self._publish(self._pub_push, wire.build_push(record), topics.PUSH.name)
        self.get_logger().info(text)
        self._publish_status()

    def _on_pause(self, request: Any, response: Any) -> Any:
        """Pause (data = true) or resume (false) the simulation."""
        self._paused = bool(request.data)
        self._schedule.unanchor()  # no jump of sim time on resume
        # Logged here, also when the run has ended (no state change then).
        values = self._status_values()
        self._state = events.run_state(values['status'], self._paused,
                                       bool(self._run.stopped_reason))
        self.get_logger().info(events.pause_text(self._paused, values['status'],
                                                 values['step'], values['time']))
        self._publish_status()
        response.success = True
        response.message = 'paused' if self._paused else 'running'
        return response


def main(args: Optional[List[str]] = None) -> int:
    """Entry point of ``rimless_simulator``: spin until SIGINT/SIGTERM (exit 0); 2 = bad -p."""
    return node_main(SimulatorNode, args, 'rimless_simulator', spin_node=lambda node, ex:
                     spin_guarded(node, logged(node), ex))


if __name__ == '__main__':
    sys.exit(main())

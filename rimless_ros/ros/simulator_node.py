"""
ROS 2 node ``simulator``: publishes the exact hybrid simulation live.

Thin glue over :class:`rimless_ros.core.hybrid.HybridSimulator` (no physics here):

* real time (real_time_factor > 0): sim time is read off a wall-clock anchor,
  t = sim_anchor + (steady_now - wall_anchor) * real_time_factor, re-anchored
  on start, reset, pause/resume and rate changes (no summing of dt, so no
  drift); a steady timer with period 1 / (publish_rate * real_time_factor)
  (at least :data:`TICK_PERIOD`) publishes each sample when it is due, its
  phase chosen so that due instants fall half a period before a tick; after
  a stall the backlog is caught up (``burst_limit`` per tick) up to
  :data:`MAX_BACKLOG`, beyond which sim time falls behind (re-anchored);
* as fast as possible (real_time_factor 0): ``burst_limit`` samples per 1 ms
  tick;
* the current stance is sampled on the sim-time grid k / publish_rate
  (:meth:`Stance.sample`, vectorised) and published on ``/joint_states``
  (stamp = sim time) and ``/clock``;
* when sim time passes the end of the stance, ``HybridSimulator.step()`` is
  called and the impact is published on ``/rimless/impact``;
* ``/rimless/status`` (latched) at start, on every status change, parameter
  change, reset and pause; ``/diagnostics`` at 1 Hz.

Parameters and when changes take effect: :mod:`rimless_ros.ros.parameters` and
``docs/ros.md``.  Services: ``~/reset`` (std_srvs/Trigger), ``~/pause``
(std_srvs/SetBool).  The node is the clock source: its timers use the steady
clock whatever ``use_sim_time`` says.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from rimless_ros.core.hybrid import HybridSimulator
from rimless_ros.core.params import ParameterError
from rimless_ros.ros import parameters as ros_params
from rimless_ros.ros import topics
from rimless_ros.ros import wire

TICK_PERIOD = 0.001
"""Timer period [s wall] used when samples are due faster than 1 kHz or at rtf 0."""
MAX_BACKLOG = 0.5
"""Largest backlog [s wall] caught up after a stall (``burst_limit`` samples per tick);
beyond it (the machine truly stalled, or ``burst_limit`` per tick is below the due rate)
the clock is re-anchored at the last published sample: sim time then falls behind wall
time by the excess instead of publishing a huge burst."""
IMPACT_DEPTH = 1000
STAMP_RESOLUTION = 1e-9
"""Resolution of a ROS stamp [s]: grid instants closer than half of it are the same stamp."""


def first_index_after(t: float, rate: float, inclusive: bool = False) -> int:
    """
    Return the smallest grid index k with k / rate > t (>= t if ``inclusive``).

    ``t`` [s], ``rate`` [Hz].  Instants within half a stamp resolution of
    ``t`` count as equal to it, so a float round-off in t * rate can neither
    repeat the stamp t nor skip the next grid instant.
    """
    eps = 0.5 * STAMP_RESOLUTION
    k = max(0, math.floor(t * rate))
    while k > 0 and ((k - 1) / rate >= t - eps if inclusive else (k - 1) / rate > t + eps):
        k -= 1
    while (k / rate < t - eps) if inclusive else (k / rate <= t + eps):
        k += 1
    return k


def qos_profiles() -> Dict[str, Any]:
    """Return the QoS of every published topic (REP 2003; see docs/ros.md)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    reliable = {'reliability': ReliabilityPolicy.RELIABLE, 'history': HistoryPolicy.KEEP_LAST}
    return {
        'joint_states': QoSProfile(depth=topics.JOINT_STATES.depth,
                                   durability=DurabilityPolicy.VOLATILE, **reliable),
        'clock': QoSProfile(depth=10, durability=DurabilityPolicy.VOLATILE, **reliable),
        'impact': QoSProfile(depth=IMPACT_DEPTH, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                             **reliable),
        'status': QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, **reliable),
        'diagnostics': QoSProfile(depth=10, durability=DurabilityPolicy.VOLATILE, **reliable),
    }


def _make_node_class() -> type:
    """Build the Node subclass (deferred so that importing this module needs no rclpy)."""
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rcl_interfaces.msg import SetParametersResult
    from rclpy.clock import Clock, ClockType
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock as ClockMsg
    from sensor_msgs.msg import JointState
    from std_srvs.srv import SetBool, Trigger

    class SimulatorNode(Node):
        """The ``simulator`` node (see the module docstring)."""

        def __init__(self, node_name: str = 'simulator', **kwargs: Any) -> None:
            """Declare parameters, validate them, create the simulator and the ROS I/O."""
            super().__init__(node_name, **kwargs)
            values: Dict[str, Any] = {}
            for spec in ros_params.SIMULATOR_PARAMETERS:
                if spec.name == 'theta_dot0':
                    continue
                values[spec.name] = self.declare_parameter(
                    spec.name, spec.default, spec.descriptor()).value
            # Sentinel-free default: computed from the start-up parameters.
            spec = ros_params.SPECS['theta_dot0']
            default = ros_params.startup_theta_dot0(values)
            values['theta_dot0'] = self.declare_parameter(
                'theta_dot0', default, spec.descriptor()).value
            self._values = ros_params.validate(values)
            self._sim = HybridSimulator(ros_params.wheel_params(self._values),
                                        self._values['model'], self._values['theta_dot0'])
            self._steady = Clock(clock_type=ClockType.STEADY_TIME)
            qos = qos_profiles()
            self._pub_js = self.create_publisher(JointState, topics.JOINT_STATES.name,
                                                 qos['joint_states'])
            self._pub_clock = self.create_publisher(ClockMsg, topics.CLOCK.name, qos['clock'])
            self._pub_impact = self.create_publisher(JointState, topics.IMPACT.name,
                                                     qos['impact'])
            self._pub_status = self.create_publisher(DiagnosticStatus, topics.STATUS.name,
                                                     qos['status'])
            self._pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS.name,
                                                   qos['diagnostics'])
            self.create_service(Trigger, '~/reset', self._on_reset)
            self.create_service(SetBool, '~/pause', self._on_pause)
            self._paused = bool(self._values['start_paused'])
            self._status_dirty = False
            self._stopped_reason: Optional[str] = None
            self._clock_msg = ClockMsg
            self._time_msg = Time
            self._result_type = SetParametersResult
            self._start_run()
            self.add_on_set_parameters_callback(self._on_set_parameters)
            self._timer = None
            self._arm_timer()
            self._diag_timer = self.create_timer(1.0, self._publish_diagnostics,
                                                 clock=self._steady)
            self.get_logger().info(
                f'simulating alpha={self._values["alpha"]:g} rad phi={self._values["phi"]:g} '
                f'rad model={self._values["model"]} run_id={self._run_id}')

        # ----------------------------------------------------------------- runs
        def _start_run(self) -> None:
            """Begin a run at t = 0 (start or reset); new run_id."""
            self._run_id = wire.new_run_id()
            self._run_theta_dot0 = self._sim.stance.theta_dot0
            self._sim_time = 0.0
            self._next_k = 0  # next grid index k: sample at t = k / publish_rate
            # The stance before the current one: after a publish_rate change the
            # new grid can have instants in it that are not published yet.
            self._prev_stance: Any = None
            self._anchor: Optional[Tuple[float, float]] = None  # (wall, sim) [s]
            self._stopped_reason = None
            self._publish_clock(0.0)
            self._publish_status()

        # ---------------------------------------------------------------- timer
        def _tick_period(self) -> float:
            """Return the timer period [s wall]: one sample period, at least TICK_PERIOD."""
            rate, rtf = self._values['publish_rate'], self._values['real_time_factor']
            return TICK_PERIOD if rtf == 0.0 else max(TICK_PERIOD, 1.0 / (rate * rtf))

        def _arm_timer(self) -> None:
            """(Re)create the tick timer for the current rate and real-time factor."""
            if self._timer is not None:
                self.destroy_timer(self._timer)
            self._timer = self.create_timer(self._tick_period(), self._tick,
                                            clock=self._steady)
            self._anchor = None

        def _set_anchor(self, now: float) -> None:
            """
            Anchor sim time (self._sim_time) to the wall clock (real time only).

            When one sample is due per tick, the wall anchor is delayed by less
            than a period so that due instants fall half a period before a
            tick: timer jitter below half a period then never moves a sample to
            the neighbouring tick (a 1-period jitter otherwise).
            """
            rate, rtf = self._values['publish_rate'], self._values['real_time_factor']
            period = self._tick_period()
            delay = 0.0
            if rate * rtf * TICK_PERIOD <= 1.0:  # one sample per tick
                next_tick = now + self._timer.time_until_next_call() * 1e-9
                to_sample = (self._next_k / rate - self._sim_time) / rtf
                delay = (next_tick - 0.5 * period - now - to_sample) % period
            self._anchor = (now + delay, self._sim_time)

        def _advancing(self) -> bool:
            return not (self._paused or self._stopped_reason
                        or self._sim_time >= self._sim.halt_time)

        def _tick(self) -> None:
            """Publish the samples and impacts due now (see the module docstring)."""
            if not self._advancing():
                return
            rate, rtf = self._values['publish_rate'], self._values['real_time_factor']
            burst = self._values['burst_limit']
            if rtf == 0.0:
                target_k = self._next_k + burst - 1
                self._advance(target_k / rate, target_k, rate)
                return
            now = time.monotonic()
            if self._anchor is None:
                self._set_anchor(now)
            wall_anchor, sim_anchor = self._anchor
            t_target = sim_anchor + (now - wall_anchor) * rtf
            if t_target <= self._sim_time:
                return  # before the (phase-aligned) anchor instant
            target_k = math.floor(t_target * rate)
            if target_k >= self._next_k + burst:
                # Backlog after a stall: burst_limit samples now, the rest on the
                # next ticks, sim time following the published samples.
                target_k = self._next_k + burst - 1
                t_target = target_k / rate
                if (sim_anchor + (now - wall_anchor) * rtf - t_target) / rtf > MAX_BACKLOG:
                    # Give up catching up (documented); never re-anchor backwards.
                    self._anchor = (now, max(t_target, self._sim_time))
            self._advance(t_target, target_k, rate)

        def _advance(self, t_target: float, target_k: int, rate: float) -> None:
            """Publish grid samples k <= target_k and impacts up to sim time t_target."""
            was_advancing = True
            # After a publish_rate change the next grid instants can lie before
            # the current sim time: sim time (and /clock) never goes back.
            t_target = max(t_target, self._sim_time)
            if self._prev_stance is not None:
                # New-grid instants of the stance that already ended (rate change).
                self._publish_stance(self._prev_stance, target_k, rate)
            while True:
                halt = self._sim.halt_time
                if t_target >= halt:
                    t_target = halt
                    target_k = min(target_k, math.floor(halt * rate))
                st = self._sim.stance
                self._publish_stance(st, target_k, rate)
                if t_target < st.t_end or self._sim.done:
                    break
                self._prev_stance = st
                impact = self._sim.step()
                if impact is None:
                    break
                nxt = self._sim.params
                record = wire.ImpactRecord(
                    impact=impact, mass=st.params.mass, leg_length=st.params.leg_length,
                    gravity=st.params.gravity, model=self._sim.model, run_id=self._run_id,
                    mass_next=nxt.mass, leg_length_next=nxt.leg_length,
                    gravity_next=nxt.gravity)
                self._pub_impact.publish(wire.build_impact(record))
                self._status_dirty = True
                max_steps = self._values['max_steps']
                if max_steps and self._sim.step_index >= max_steps:
                    self._stopped_reason = f'stopped: max_steps = {max_steps} reached'
                    t_target = impact.time
                    break
            self._sim_time = t_target
            self._publish_clock(t_target)
            if self._status_dirty or (was_advancing and not self._advancing()):
                self._status_dirty = False
                self._publish_status()

        def _publish_stance(self, stance: Any, target_k: int, rate: float) -> None:
            """
            Publish the grid samples next_k..target_k that lie in ``stance``.

            A stance owns the grid times in [t0, t_end]: the impact instant
            itself belongs to the stance that ends.
            """
            t_end = stance.t_end
            last_k = target_k if not math.isfinite(t_end) else min(
                target_k, math.floor(t_end * rate))
            if last_k >= self._next_k:
                ks = np.arange(self._next_k, last_k + 1)
                self._publish_samples(stance, ks / rate)
                self._next_k = last_k + 1

        def _publish_samples(self, stance: Any, times: np.ndarray) -> None:
            """Publish /joint_states at sim ``times`` [s] of ``stance`` (one reused message)."""
            theta, wheel, theta_dot = (np.atleast_1d(x) for x in stance.sample_joint(times))
            # publish() serialises synchronously, so one message object can be
            # refilled per sample (saves building a JointState per sample).
            msg = wire.build_joint_state(0.0, 0.0, 0.0, 0.0)
            msg.header.frame_id = self._values['frame_id']
            stamp = msg.header.stamp
            publish = self._pub_js.publish
            for t, th, w, v in zip(times.tolist(), theta.tolist(), wheel.tolist(),
                                   theta_dot.tolist()):
                stamp.sec, stamp.nanosec = wire.seconds_to_stamp_fields(t)
                msg.position = [th, w]
                msg.velocity = [v, v]
                publish(msg)

        def _publish_clock(self, t: float) -> None:
            msg = self._clock_msg()
            msg.clock.sec, msg.clock.nanosec = wire.seconds_to_stamp_fields(t)
            self._pub_clock.publish(msg)

        # --------------------------------------------------------------- status
        def _status_values(self) -> Dict[str, Any]:
            sim = self._sim
            p = sim.params
            pending = sim.pending_params
            reason = sim.reason if sim.done else (self._stopped_reason or (
                'paused' if self._paused else 'walking'))
            return {'status': sim.status, 'reason': reason, 'step': sim.step_index,
                    'time': self._sim_time, 'alpha': p.alpha, 'phi': p.phi, 'mass': p.mass,
                    'leg_length': p.leg_length, 'gravity': p.gravity, 'model': sim.model,
                    'theta_dot0': self._run_theta_dot0, 'paused': self._paused,
                    'run_id': self._run_id,
                    'pending_alpha': pending.alpha if pending else None,
                    'pending_phi': pending.phi if pending else None}

        def _publish_status(self) -> None:
            self._pub_status.publish(wire.build_status(self._status_values()))

        def _publish_diagnostics(self) -> None:
            msg = DiagnosticArray()
            msg.header.stamp = self.get_clock().now().to_msg()
            msg.status = [wire.build_status(self._status_values())]
            self._pub_diag.publish(msg)
            if not self._advancing():
                # Keep late /clock subscribers (use_sim_time) at the frozen time.
                self._publish_clock(self._sim_time)

        # ------------------------------------------------------------- services
        def _on_reset(self, request: Any, response: Any) -> Any:
            """Restart at t = 0 with the current parameters (model, theta_dot0 included)."""
            v = self._values
            self._sim.reset(params=ros_params.wheel_params(v), theta_dot0=v['theta_dot0'],
                            model=v['model'])
            self._start_run()
            response.success = True
            response.message = f'reset: run_id {self._run_id}'
            return response

        def _on_pause(self, request: Any, response: Any) -> Any:
            """Pause (data = true) or resume (false) the simulation."""
            self._paused = bool(request.data)
            self._anchor = None  # no jump of sim time on resume
            self._publish_status()
            response.success = True
            response.message = 'paused' if self._paused else 'running'
            return response

        # ----------------------------------------------------------- parameters
        def _apply_descriptor(self, parameter: Any, descriptor: Any = None,
                              check_read_only: bool = True) -> Any:
            """Run rclpy's descriptor checks; make their reasons name the rule."""
            result = super()._apply_descriptor(parameter, descriptor, check_read_only)
            if not result.successful and parameter.name in ros_params.SPECS:
                spec = ros_params.SPECS[parameter.name]
                if result.reason.startswith('Wrong parameter type'):
                    got = parameter.type_.name.lower()
                    result.reason = ros_params.type_error_reason(
                        parameter.name, spec.kind, got)
                else:
                    rule = ros_params.describe_range(parameter.name, self._values_or_empty())
                    result.reason = f'{result.reason}; valid: {rule}'
            return result

        def _continue_grid(self, old_rate: float, new_rate: float) -> int:
            """
            Return the first index of the new grid k / new_rate [Hz] to publish.

            The grid continues right after the last published stamp (from the
            current sim time, inclusive, when nothing was published yet, e.g.
            paused at t = 0): no instant of the new grid is skipped and no stamp
            repeats.  Instants before the previous stance are not kept.
            """
            if self._next_k == 0:
                return first_index_after(self._sim_time, new_rate, inclusive=True)
            k = first_index_after((self._next_k - 1) / old_rate, new_rate)
            oldest = self._prev_stance or self._sim.stance
            return max(k, first_index_after(oldest.t0, new_rate, inclusive=True))

        def _apply_max_steps(self, max_steps: int) -> None:
            """
            Stop now if the run has reached a lowered max_steps; resume if raised.

            Raising max_steps on a stopped run continues it from the impact where
            it stopped (re-anchored: no jump of sim time).
            """
            step = self._sim.step_index
            if max_steps and step >= max_steps:
                # Lowered to or below the current step: stop here, not after
                # one more impact.
                self._stopped_reason = f'stopped: max_steps = {max_steps} reached' + (
                    f' (lowered at step {step})' if step > max_steps else '')
            elif self._stopped_reason:
                self._stopped_reason = None
                self._anchor = None

        def _values_or_empty(self) -> Dict[str, Any]:
            return getattr(self, '_values', {})

        def _on_set_parameters(self, parameters: List[Any]) -> Any:
            """Validate all changes together; apply them only if all are valid."""
            candidate = dict(self._values)
            for p in parameters:
                if p.name in ros_params.SPECS:
                    candidate[p.name] = p.value
            try:
                candidate = ros_params.validate(candidate)
            except ParameterError as exc:
                return self._result_type(successful=False, reason=str(exc))
            old, self._values = self._values, candidate
            if any(old[k] != candidate[k] for k in ros_params.WHEEL_FIELDS):
                self._sim.request_params(ros_params.wheel_params(candidate))
            if (old['publish_rate'] != candidate['publish_rate']
                    or old['real_time_factor'] != candidate['real_time_factor']):
                if old['publish_rate'] != candidate['publish_rate']:
                    self._next_k = self._continue_grid(old['publish_rate'],
                                                       candidate['publish_rate'])
                self._arm_timer()  # re-anchors at the current sim time
            if candidate['max_steps'] != old['max_steps']:
                self._apply_max_steps(candidate['max_steps'])
            self._publish_status()
            return self._result_type(successful=True)

    return SimulatorNode


_NODE_CLASS: Optional[type] = None


def node_class() -> type:
    """Return the SimulatorNode class (created on first use)."""
    global _NODE_CLASS
    if _NODE_CLASS is None:
        _NODE_CLASS = _make_node_class()
    return _NODE_CLASS


def main(args: Optional[List[str]] = None) -> int:
    """Entry point of ``rimless_simulator``: spin until SIGINT/SIGTERM, exit 0."""
    import rclpy
    from rclpy.exceptions import (InvalidParameterTypeException,
                                  InvalidParameterValueException)
    from rclpy.executors import ExternalShutdownException
    argv = sys.argv if args is None else args
    rclpy.init(args=argv)
    node = None
    status = 0
    try:
        node = node_class()()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ParameterError, InvalidParameterValueException,
            InvalidParameterTypeException) as exc:
        sys.stderr.write(f'rimless_simulator: error: {_one_line(exc)}\n')
        status = 2
    except Exception:
        # A signal shuts the context down asynchronously; a callback running
        # at that moment fails to publish ("context is invalid").  That is the
        # requested shutdown, not an error.
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return status


def _one_line(exc: BaseException) -> str:
    return ' '.join(str(exc).split())


if __name__ == '__main__':
    sys.exit(main())

"""
The client side of ``rimless demo``: an rclpy node that drives the simulator and the analyzer.

:func:`drive` runs it: the demo's own node joins the children's graph (the
loopback-only profile), waits until the analyzer can see the run from its
first sample, resumes the paused simulator, follows the impacts, applies the
``--change`` requests and finally asks the analyzer for its segments
(:class:`DemoDriver`), or runs rough-terrain trials until K fell
(:class:`TerrainDriver`).

The walk from t = 0: the simulator starts paused at sim time 0 and
publishes nothing but its latched status.  ``/joint_states`` is volatile,
and the analyzer drops samples until it knows the parameters (from the
latched status or an impact), so the resume (:meth:`DemoDriver.resume`) waits for

1. the simulator's latched status, paused (the demo's status reader matched);
2. the analyzer's subscriptions of ``/joint_states``, ``/rimless/impact/history``
   and ``/rimless/status`` in the graph (besides the demo's own two), and the
   simulator's pause and the analyzer's summary services (:meth:`DemoDriver.ready`);
3. an answer of the analyzer's summary service: the graph shows a node's
   subscriptions as it creates them, before its executor spins (on a loaded
   machine the simulator finished a 10-step walk before the analyzer's
   constructor returned); the answer shows that it spins, so it takes the
   latched status at once, before the first sample is flushed.

The first joint-state sample the analyzer logs is then the one at t = 0.

Rough terrain (:class:`TerrainDriver`): ``/joint_states``, ``/rimless/status``
and the impacts are three topics, so under load the analyzer reads a
reset's status while the samples before it still wait in its queue.  After
each fall the driver pauses the simulator at sim time t_p, waits until the
analyzer has received the last sample the simulator published, the one at
the last grid instant <= t_p (``sample_time`` on ``/rimless/trials``), then
resets (the new run starts paused at t_p), waits until the analyzer has read
the new run's status and resumes: every trial reaches the recording whole,
from its first sample after the reset to its last.
Failures raise :class:`DriverError` (one line; the CLI reports it).
"""

from __future__ import annotations

import json
import math
import os
import signal
import time
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from rimless_ros.output.progress import progress_bar
from rimless_ros.ros import topics

AT_REST, FLIGHT = 'at_rest', 'flight'
"""The terminal statuses of :mod:`rimless_ros.model.hybrid` (equal: test_demo checks)."""

DISCOVERY_TIMEOUT = 30.0
"""Seconds to wait for the nodes to come up and match (discovery takes ~2.6 s)."""
STALL_TIMEOUT = 30.0
"""Seconds without a new impact after which the demo gives up."""
LAST_IMPACTS_TIMEOUT = 5.0
"""Seconds to wait for the analyzer to receive the impacts of the last trial."""
CATCH_UP_TIMEOUT = 60.0
"""Seconds to wait for the analyzer to receive the samples of a trial (a loaded machine)."""
ANSWER_TIMEOUT = 60.0
"""Seconds to wait for the analyzer's record after the last fall (chain solve included)."""

Change = Tuple[int, Any]
"""(impact STEP, WheelParams with the new alpha and phi) of one ``--change``."""


class DriverError(RuntimeError):
    """A failure of the run, one line (the demo exits with status 1)."""


def how_it_ended(code: int) -> str:
    """Return how a process with exit status ``code`` ended ('was killed by SIGKILL', ...)."""
    if code >= 0:
        return f'exited with status {code}'
    try:
        return f'was killed by {signal.Signals(-code).name}'
    except ValueError:
        return f'was killed by signal {-code}'


def exit_reason(name: str, code: int, tail: str = '') -> str:
    """
    Return why node ``name`` ended: its exit status (or signal), one line.

    The last stderr line ``tail`` is added for an exit status >= 0 (a node
    that failed says why there; one killed by a signal said nothing about it).
    """
    how = how_it_ended(code) + (f' (exit status {code})' if code < 0 else '')
    if code < 0 or not tail:
        return f'{name} {how}; the demo stops'
    return f'{name} {how}; the demo stops; its last output: {tail}'


def check_children(children: Sequence[Any]) -> None:
    """Raise :class:`DriverError` naming the first child that exited, with its status."""
    for child in children:
        code = child.poll()
        if code is not None:
            raise DriverError(exit_reason(child.name, code, child.stderr_tail()))


def hold_step(changes: Sequence[Change], steps: int) -> int:
    """
    Return the simulator's max_steps until the next change: its STEP, else ``steps``.

    The simulator stops (holds) at exactly that impact, so a change is
    requested at impact STEP however late the demo sees it; raising max_steps
    in the same atomic request resumes the run.
    """
    return int(changes[0][0]) if changes else int(steps)


def drive(args: Any, changes: List[Change], children: Sequence[Any],
          terrain: bool) -> Tuple[Any, Dict[str, str]]:
    """
    Drive the run through an rclpy node of its own; return (results, terminal status).

    ``args``: the demo's options (steps, trials).  Results: the analyzer's
    segments, or with ``terrain`` its latched trials record.  The status is
    ``at_rest`` / ``flight`` with its reason, empty while walking.
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    from rimless_ros.ros import dds_profile
    # The demo's own node lives on the children's graph: the loopback-only profile
    # (processes.child_env gives them the same); before rclpy creates a participant.
    loopback = dds_profile.ros_env(os.environ)
    for key in set(os.environ) - set(loopback):
        del os.environ[key]
    os.environ.update(loopback)
    context = Context()
    # The demo's own SIGINT handling (KeyboardInterrupt): the children must be stopped.
    rclpy.init(args=[], context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        node = rclpy.create_node('rimless_demo', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        driver = (TerrainDriver if terrain else DemoDriver)(node, executor, args, changes,
                                                            children)
        return driver.run()
    finally:
        if node is not None:
            node.destroy_node()
        context.try_shutdown()


class DemoDriver:
    """The demo's client side: wait for the graph, resume, follow, apply changes."""

    def __init__(self, node: Any, executor: Any, args: Any, changes: List[Change],
                 children: Sequence[Any]) -> None:
        """Create the subscriptions and clients on ``node`` (spun by ``executor``)."""
        from diagnostic_msgs.msg import DiagnosticStatus
        from rcl_interfaces.srv import SetParametersAtomically
        from sensor_msgs.msg import JointState
        from std_srvs.srv import SetBool, Trigger
        self.node, self.executor, self.args = node, executor, args
        self.changes = list(changes)
        self.children = children
        self.last_step = 0
        self.run_id: Optional[int] = None
        self.last_summary: Dict[str, str] = {}
        self.status: Dict[str, str] = {}
        self.statuses = 0  # /rimless/status messages received
        self.last_impact_wall = time.monotonic()
        self.bad_impacts = 0  # malformed /rimless/impact messages (ignored)
        # The lossless stream (/rimless/impact itself is the latched latest, depth 1).
        node.create_subscription(JointState, topics.IMPACT_HISTORY.name, self._on_impact,
                                 topics.IMPACT_HISTORY.reader_qos())
        node.create_subscription(DiagnosticStatus, topics.ANALYSIS_PREFIX + 'summary',
                                 self._on_summary, 100)
        node.create_subscription(DiagnosticStatus, topics.STATUS.name, self._on_status,
                                 topics.STATUS.qos())
        self.pause = node.create_client(SetBool, '/simulator/pause')
        self.set_atomic = node.create_client(SetParametersAtomically,
                                             '/simulator/set_parameters_atomically')
        self.summary = node.create_client(Trigger, '/analyzer/summary')
        self.trigger_type, self.setbool_type = Trigger, SetBool
        self.atomic_type = SetParametersAtomically

    # -- callbacks ---------------------------------------------------------
    def _on_impact(self, msg: Any) -> None:
        from rimless_ros.ros import wire
        try:
            record = wire.parse_impact(msg)
        except (wire.MessageFormatError, ValueError, OverflowError):
            # A foreign publisher on the topic must not end the demo.
            self.bad_impacts += 1
            return
        if self.run_id is None:
            self.run_id = record.run_id
        if record.run_id == self.run_id:
            self.last_step = max(self.last_step, record.impact.step)
            self.last_impact_wall = time.monotonic()

    def _on_summary(self, msg: Any) -> None:
        self.last_summary = {kv.key: kv.value for kv in msg.values}

    def _on_status(self, msg: Any) -> None:
        from rimless_ros.ros import wire
        self.status = wire.parse_status(msg)
        self.statuses += 1

    def terminal(self) -> bool:
        """Tell whether the simulator reported at_rest or flight for this run."""
        status = self.status
        same_run = self.run_id is None or status.get('run_id') == str(self.run_id)
        return same_run and status.get('status') in (AT_REST, FLIGHT)

    # -- helpers -----------------------------------------------------------
    def spin_until(self, predicate: Callable[[], bool], timeout: float, what: str) -> None:
        """Spin until ``predicate()``; :class:`DriverError` after ``timeout`` [s] or a death."""
        deadline = time.monotonic() + timeout
        while not predicate():
            check_children(self.children)
            if time.monotonic() > deadline:
                raise DriverError(f'timed out after {timeout:g} s waiting for {what}')
            self.executor.spin_once(timeout_sec=0.05)

    def call(self, client: Any, request: Any, what: str) -> Any:
        """Call service ``client`` once it is ready; return the response."""
        self.spin_until(client.service_is_ready, DISCOVERY_TIMEOUT, what)
        future = client.call_async(request)
        self.spin_until(future.done, DISCOVERY_TIMEOUT, f'the answer of {what}')
        return future.result()

    def ready(self) -> bool:
        """
        Tell whether the paused simulator may be resumed (module doc, points 1 and 2).

        Counts: the analyzer's subscriptions besides the demo's own (one of
        ``/rimless/impact/history`` and one of ``/rimless/status``).
        """
        node = self.node
        return (self.status.get('paused') == 'True'
                and node.count_subscribers(topics.JOINT_STATES.name) >= 1
                and node.count_subscribers(topics.IMPACT_HISTORY.name) >= 2
                and node.count_subscribers(topics.STATUS.name) >= 2
                and self.summary.service_is_ready() and self.pause.service_is_ready())

    def resume(self) -> None:
        """Wait until :meth:`ready` and the analyzer spins, then resume the walk at t = 0."""
        self.spin_until(self.ready, DISCOVERY_TIMEOUT, 'the simulator and the analyzer to start')
        self.call(self.summary, self.trigger_type.Request(), '/analyzer/summary')
        self.call(self.pause, self.setbool_type.Request(data=False), '/simulator/pause')

    def _progress(self, bar: Any) -> None:
        """Show the step reached and the analyzer's latest estimates on ``bar``."""
        s = self.last_summary
        eig = s.get('eigenvalue_est') or s.get('eigenvalue_secant') or '-'
        bar.set_postfix_str(f'alpha {s.get("alpha", "-")[:8]}  theta_dot^- '
                            f'{s.get("theta_dot_minus", "-")[:10]}  eigenvalue {eig[:10]}  '
                            f'(theory {s.get("eigenvalue_theory", "-")[:10]})', refresh=False)
        bar.update(min(self.last_step, self.args.steps) - bar.n)

    # -- the run -----------------------------------------------------------
    def run(self) -> Tuple[Any, Dict[str, str]]:
        """Resume, follow the walk, return (segments, terminal status or {})."""
        self.resume()
        with progress_bar('demo', total=self.args.steps, unit='step') as bar:
            self._walk(bar)
            segments = self._wait_for_analysis()
            self._progress(bar)
        return segments, (self.status if self.terminal() else {})

    def _walk(self, bar: Any) -> None:
        """Follow the impacts up to --steps (or rest/flight), applying the --change requests."""
        shown = -1
        while self.last_step < self.args.steps:
            self.spin_until(lambda: self.last_step != shown or self.stalled()
                            or self.terminal(), STALL_TIMEOUT, 'impacts')
            if self.terminal():
                # The wheel came to rest or lifted off: a result, not a failure.
                break
            if self.stalled():
                raise DriverError(f'no impact for {STALL_TIMEOUT:g} s after step '
                                  f'{self.last_step}; the wheel stopped walking (try a steeper '
                                  'slope or see rimless theory)')
            shown = self.last_step
            while self.changes and self.last_step >= self.changes[0][0]:
                step, params = self.changes.pop(0)
                self._apply(step, params, hold_step(self.changes, self.args.steps))
            self._progress(bar)

    def stalled(self) -> bool:
        """Tell whether no impact (or trial record) arrived for STALL_TIMEOUT s."""
        return time.monotonic() - self.last_impact_wall > STALL_TIMEOUT

    def _apply(self, step: int, params: Any, max_steps: int) -> None:
        """
        Request alpha, phi and the next hold ``max_steps`` in one atomic request.

        The simulator is held at impact ``step`` (max_steps): the stance in
        progress keeps the old parameters, the change takes effect at impact
        step + 1 (its alpha_next/phi_next are new), which resumes the run.
        """
        from rclpy.parameter import Parameter
        request = self.atomic_type.Request()
        request.parameters = [Parameter('alpha', value=params.alpha).to_parameter_msg(),
                              Parameter('phi', value=params.phi).to_parameter_msg(),
                              Parameter('max_steps', value=int(max_steps)).to_parameter_msg()]
        result = self.call(self.set_atomic, request, 'set_parameters_atomically').result
        if not result.successful:
            raise DriverError(f'the simulator rejected --change {step}: {result.reason}')

    def _wait_for_analysis(self) -> List[Dict[str, Any]]:
        """Ask the analyzer until it has analysed every impact of the run."""
        deadline = time.monotonic() + DISCOVERY_TIMEOUT
        while True:
            response = self.call(self.summary, self.trigger_type.Request(), '/analyzer/summary')
            segments = [s for s in json.loads(response.message or '[]')
                        if self.run_id is None or s.get('run_id') == self.run_id]
            done = max((s.get('last_step') or 0 for s in segments), default=0)
            target = min(self.args.steps, self.last_step)
            if done >= target:
                return segments
            if time.monotonic() > deadline:
                raise DriverError(f'the analyzer reported {done} of {target} impacts')
            # Poll again after a short spin (keeps the subscriptions serviced).
            poll_end = time.monotonic() + 0.2
            self.spin_until(lambda: time.monotonic() > poll_end, 1.0, 'the analyzer')


class TerrainDriver(DemoDriver):
    """Run trials: resume, wait for each fall on /rimless/trials, reset, repeat."""

    def __init__(self, *a: Any, **kw: Any) -> None:
        """Add the trials subscription and the reset client."""
        super().__init__(*a, **kw)
        from diagnostic_msgs.msg import DiagnosticStatus
        from std_srvs.srv import Trigger
        self.trials: Dict[str, str] = {}
        self.reset = self.node.create_client(Trigger, '/simulator/reset')
        self.node.create_subscription(DiagnosticStatus, topics.TRIALS.name,
                                      self._on_trials, topics.TRIALS.qos())

    def _on_trials(self, msg: Any) -> None:
        self.trials = {kv.key: kv.value for kv in msg.values}
        self.last_impact_wall = time.monotonic()

    def _received(self) -> bool:
        t = self.trials
        return int(t.get('received') or 0) >= int(t.get('total_steps') or 0)

    def _completed(self) -> int:
        return int(self.trials.get('completed') or 0)

    def ready(self) -> bool:
        """:meth:`DemoDriver.ready` and the reset service (a fall must be seen on status)."""
        return super().ready() and self.reset.service_is_ready()

    def _progress(self, bar: Any) -> None:
        t = self.trials
        bar.set_postfix_str(f'steps {t.get("steps", "-")}  MFPT online '
                            f'{t.get("mfpt_online", "-")[:8]}  chain '
                            f'{t.get("mfpt_chain", "-")[:8]}', refresh=False)
        bar.update(min(self._completed(), self.args.trials) - bar.n)

    def _sample_time(self) -> float:
        try:
            return float(self.trials.get('sample_time') or '-inf')
        except ValueError:
            return -math.inf

    def _pause_and_catch_up(self) -> None:
        """
        Pause the simulator; wait until the analyzer has its last published sample.

        The simulator publishes the grid instants k / publish_rate <= t_p, the
        sim time of the paused status (module doc).
        """
        from rimless_ros.ros.parameters import SIMULATOR_PARAMETERS
        rate = next(s.default for s in SIMULATOR_PARAMETERS if s.name == 'publish_rate')
        before = self.statuses
        self.call(self.pause, self.setbool_type.Request(data=True), '/simulator/pause')
        self.spin_until(lambda: self.statuses > before and self.status.get('paused') == 'True',
                        DISCOVERY_TIMEOUT, 'the paused status')
        t_pause = float(self.status.get('time') or 0.0)
        last = math.floor(t_pause * rate + 1e-6) / rate  # the last grid instant <= t_pause
        self.spin_until(lambda: self._sample_time() >= last - 1e-6, CATCH_UP_TIMEOUT,
                        f"the analyzer's joint states up to t = {last:g} s")

    def _next_trial(self) -> None:
        """Reset (paused), wait until the analyzer read the new run's status, resume."""
        old = self.status.get('run_id')
        self.call(self.reset, self.trigger_type.Request(), '/simulator/reset')
        self.spin_until(lambda: self.status.get('run_id') not in (None, old), DISCOVERY_TIMEOUT,
                        "the new run's status")
        new = self.status.get('run_id')
        self.spin_until(lambda: self.trials.get('run_id') == new, DISCOVERY_TIMEOUT,
                        "the analyzer's view of the new run")
        self.call(self.pause, self.setbool_type.Request(data=False), '/simulator/pause')

    def run(self) -> Tuple[Any, Dict[str, str]]:
        """Run --trials trials; return the analyzer's latched trials record and {}."""
        self.resume()
        with progress_bar('demo', total=self.args.trials, unit='trial') as bar:
            while self._completed() < self.args.trials:
                seen = self._completed()
                self.spin_until(lambda: self._completed() > seen or self.stalled(),
                                STALL_TIMEOUT + 1.0, 'a fall')
                if self.stalled():
                    raise DriverError(f'no progress on {topics.TRIALS.name} for '
                                      f'{STALL_TIMEOUT:g} s after {seen} trials')
                self._progress(bar)
                # The trial whole in the analyzer before the next one begins.
                self._pause_and_catch_up()
                if self._completed() < self.args.trials:
                    # The next trial: new run_id, fresh slopes.
                    self._next_trial()
            self.spin_until(lambda: bool(self.trials.get('mfpt_chain')
                                         or self.trials.get('chain_error')),
                            ANSWER_TIMEOUT, "the chain's prediction on /rimless/trials")
            # A fall's status can overtake its last impacts: let the analyzer
            # see them (for its Rerun recording; the counts are already final).
            end = time.monotonic() + LAST_IMPACTS_TIMEOUT
            self.spin_until(lambda: self._received() or time.monotonic() > end,
                            LAST_IMPACTS_TIMEOUT + 1.0, 'the last impacts')
            self._progress(bar)
        return self.trials, {}

"""
The ``rimless_simulator`` node as a real process over real DDS.

Compared with the core (``simulation.simulate``) the node must be exact: it runs
the same HybridSimulator, so impact values agree to round-off.
"""

import math
import signal

import pytest
from rimless_ros.model import theory
from rimless_ros.model.hybrid import default_theta_dot0
from rimless_ros.model.params import WheelParams
from rimless_ros.model.simulation import simulate
from rimless_ros.ros import topics
from rimless_ros.ros import wire
from ros_helpers import (get_parameters, set_parameters, start_node, TestNode)

pytestmark = pytest.mark.ros

ALPHA0 = math.pi / 6.0
PHI0 = 0.1
TIMEOUT = 20.0
ROUND_OFF = 1e-12


class Listener:
    """Subscribe to the simulator's topics and keep what arrives."""

    def __init__(self, t: TestNode) -> None:
        from diagnostic_msgs.msg import DiagnosticStatus
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        self.t = t
        self.impacts = []
        self.joint_states = []
        self.clock = []
        self.status = []
        n = t.node
        self.subs = [
            n.create_subscription(JointState, topics.IMPACT_HISTORY.name,
                                  lambda m: self.impacts.append(wire.parse_impact(m)),
                                  topics.IMPACT_HISTORY.qos()),
            n.create_subscription(JointState, topics.JOINT_STATES.name,
                                  lambda m: self.joint_states.append(wire.parse_joint_state(m)),
                                  topics.JOINT_STATES.qos()),
            n.create_subscription(Clock, topics.CLOCK.name,
                                  lambda m: self.clock.append(wire.stamp_to_seconds(m.clock)),
                                  topics.CLOCK.qos()),
            n.create_subscription(DiagnosticStatus, topics.STATUS.name,
                                  lambda m: self.status.append(wire.parse_status(m)),
                                  topics.STATUS.qos()),
        ]

    def wait_connected(self) -> None:
        for sub in self.subs:
            self.t.wait_for_publishers(sub)

    def resume(self) -> None:
        """Unpause a simulator started with start_paused (after wait_connected)."""
        from std_srvs.srv import SetBool
        client = self.t.node.create_client(SetBool, '/simulator/pause')
        assert self.t.call(client, SetBool.Request(data=False)).success

    def wait_impacts(self, n: int, what: str = '') -> None:
        self.t.spin_until(lambda: len(self.impacts) >= n, TIMEOUT, what or f'{n} impacts')


def _sim(params=None, **kw):
    p = {'real_time_factor': 0.0}
    p.update(params or {})
    return start_node('rimless_simulator', p, **kw)


def _assert_grid(stamps, pieces) -> None:
    """
    Assert that ``stamps`` [s] are exactly the concatenated grids of ``pieces``.

    Each piece (rate [Hz], after [s], last [s]) is the grid k / rate from the
    first instant after the previous piece's last stamp (``after`` inclusive
    for the first piece) up to ``last``; stamps are compared at 1 ns.
    """
    want = []
    for rate, after, last in pieces:
        k = math.ceil(after * rate - 1e-6)
        if want and k / rate <= want[-1] + 1e-9:
            k += 1
        while k / rate <= last + 1e-9:
            want.append(k / rate)
            k += 1
    assert len(stamps) == len(want), (len(stamps), len(want))
    assert stamps == pytest.approx(want, abs=1e-9)


def _contiguous(impacts) -> bool:
    steps = [r.impact.step for r in impacts]
    return steps == list(range(steps[0], steps[0] + len(steps)))


def test_streams_agree_with_core_simulation():
    """Joint states, clock and impacts flow; impacts equal simulation.simulate to round-off."""
    steps = 40
    alpha, phi = 0.45, 0.08
    # 5 x real time: 500 samples/s (and as many /clock messages), which the Python
    # listener takes without loss even on a loaded machine (checked below).
    with _sim({'alpha': alpha, 'phi': phi, 'max_steps': steps, 'start_paused': True,
               'real_time_factor': 5.0}) as proc, TestNode() as t:
        lis = Listener(t)
        lis.wait_connected()
        t.spin_until(lambda: lis.status, TIMEOUT, 'latched /rimless/status')
        assert lis.status[-1]['paused'] == 'True'
        lis.resume()
        lis.wait_impacts(steps)
        t.spin_until(lambda: lis.status and lis.status[-1]['reason'].startswith('stopped'),
                     TIMEOUT, 'status after max_steps')
        t_last = lis.impacts[-1].impact.time
        t.spin_until(lambda: lis.clock and abs(lis.clock[-1] - t_last) < 1e-9, TIMEOUT,
                     '/clock at the last impact (frozen after max_steps)')
        # /joint_states is a stream of its own (it can lag /clock): its last grid sample.
        last_k = math.floor(t_last * 100.0 + 1e-6)
        t.spin_until(lambda: lis.joint_states and round(lis.joint_states[-1][0] * 100.0)
                     >= last_k, TIMEOUT, f'/joint_states sample {last_k} / 100 s')
        assert proc.poll() is None, proc.output()
    params = WheelParams(alpha=alpha, phi=phi)
    ref = simulate(params, 'nonlinear', steps)
    got = lis.impacts
    # transient_local + depth 1000: every impact of the run, in order, none lost.
    assert [r.impact.step for r in got] == list(range(1, steps + 1))
    assert len({r.run_id for r in got}) == 1
    for rec, want in zip(got, ref.impacts):
        for field in ('time', 'theta_minus', 'theta_dot_minus', 'theta_plus',
                      'theta_dot_plus', 'period', 'alpha', 'phi', 'alpha_next', 'phi_next'):
            assert getattr(rec.impact, field) == pytest.approx(
                getattr(want, field), rel=ROUND_OFF, abs=ROUND_OFF), field
        assert rec.impact.direction == want.direction
    # Joint states: stamped with sim time on the 100 Hz grid, values of the exact stance.
    assert lis.joint_states, 'no /joint_states received'
    # The complete grid k / 100, k = 0..floor(100 t_last): no gap, no duplicate.
    _assert_grid([js[0] for js in lis.joint_states], [(100.0, 0.0, t_last)])
    for stamp, theta, wheel, theta_dot in lis.joint_states[::7]:
        k = round(stamp * 100.0)
        assert stamp == pytest.approx(k / 100.0, abs=1e-9)
        st = next(s for s in ref.stances if s.t0 <= stamp <= s.t_end)
        th, v = st.sample(stamp)
        assert theta == pytest.approx(float(th), abs=1e-9)
        assert theta_dot == pytest.approx(float(v), abs=1e-9)
        assert wheel == pytest.approx(float(th) + st.wheel_offset, abs=1e-9)
    # /clock advances monotonically to the last impact.
    assert lis.clock and lis.clock[-1] > 0.0
    assert all(b >= a for a, b in zip(lis.clock, lis.clock[1:]))
    assert lis.clock[-1] == pytest.approx(ref.impacts[-1].time, abs=1e-9)
    assert len(lis.clock) > 10


def test_atomic_change_takes_effect_at_next_impact():
    """Alpha and phi set atomically mid-run: the next impact starts the new stance."""
    new_alpha, new_phi = 0.4, 0.12
    assert theory.walks(WheelParams(alpha=new_alpha, phi=new_phi), 'nonlinear')
    with _sim({'burst_limit': 2}) as proc, TestNode() as t:
        lis = Listener(t)
        lis.wait_connected()
        lis.wait_impacts(3)
        [result] = set_parameters(t, 'simulator',
                                  {'alpha': new_alpha, 'phi': new_phi, 'mass': 2.0},
                                  atomically=True)
        assert result.successful, result.reason
        t.spin_until(lambda: any(r.impact.alpha == new_alpha for r in lis.impacts[-3:]),
                     TIMEOUT, 'impacts with the new alpha')
        values = get_parameters(t, 'simulator', ['alpha', 'phi'])
        assert proc.poll() is None, proc.output()
    assert values == {'alpha': new_alpha, 'phi': new_phi}
    got = lis.impacts
    assert _contiguous(got)
    k = next(i for i, r in enumerate(got) if r.impact.alpha_next == new_alpha)
    switch = got[k].impact
    # The switching impact uses the old alpha (its stance), starts the new stance.
    assert (switch.alpha, switch.phi) == (ALPHA0, PHI0)
    assert (switch.alpha_next, switch.phi_next) == (new_alpha, new_phi)
    # m, l, g travel the same way: the ended stance's and the next one's.
    assert (got[k].mass, got[k].mass_next) == (1.0, 2.0)
    assert all(r.mass == 2.0 == r.params_next.mass for r in got[k + 1:])
    assert switch.theta_dot_plus == pytest.approx(math.cos(ALPHA0) * switch.theta_dot_minus,
                                                  rel=ROUND_OFF)
    # The new wheel lands on the footstep just completed (slope PHI0); the new slope
    # is the ground ahead, where its next foothold lies.
    assert switch.theta_plus == pytest.approx(PHI0 - new_alpha / 2.0, abs=ROUND_OFF)
    for r in got[:k]:
        assert (r.impact.alpha, r.impact.alpha_next) == (ALPHA0, ALPHA0)
    for r in got[k + 1:]:
        assert (r.impact.alpha, r.impact.phi) == (new_alpha, new_phi)
        assert r.impact.theta_minus == pytest.approx(new_alpha / 2.0 + new_phi, abs=ROUND_OFF)


BAD_CHANGES = [
    {'alpha': math.nan}, {'alpha': math.inf}, {'alpha': -math.inf}, {'alpha': 0.0},
    {'alpha': 2.0}, {'alpha': -0.1}, {'alpha': 'abc'}, {'alpha': 2}, {'burst_limit': 2.5},
    {'phi': 1.4}, {'phi': math.nan}, {'phi': -1.4},
    {'mass': 0.0}, {'mass': -1.0}, {'mass': math.inf}, {'leg_length': math.nan},
    {'gravity': -9.81}, {'model': 'quadratic'}, {'model': 1.0}, {'theta_dot0': -1.0},
    {'theta_dot0': math.inf}, {'publish_rate': 0.0}, {'publish_rate': 20000.0},
    {'real_time_factor': -1.0}, {'real_time_factor': math.nan}, {'max_steps': -1},
    {'burst_limit': 0},
]


def test_bad_values_are_rejected_and_nothing_changes():
    """Every bad value (alone or in combination) fails with a reason naming it."""
    names = ['alpha', 'phi', 'mass', 'leg_length', 'gravity', 'model', 'theta_dot0',
             'publish_rate', 'real_time_factor', 'max_steps', 'burst_limit']
    with _sim({'burst_limit': 2}) as proc, TestNode() as t:
        lis = Listener(t)
        lis.wait_connected()
        lis.wait_impacts(1)
        before = get_parameters(t, 'simulator', names)
        for change in BAD_CHANGES:
            for atomically in (False, True):
                results = set_parameters(t, 'simulator', change, atomically=atomically)
                assert results and not any(r.successful for r in results), change
                reason = ' '.join(r.reason for r in results)
                assert any(name in reason for name in change), (change, reason)
        # Each valid alone, not together (|phi| < pi/2 - alpha/2 = 0.97 rad).  Only
        # atomically: set_parameters applies its list one by one, so alpha alone
        # would (rightly) be accepted there.
        [result] = set_parameters(t, 'simulator', {'alpha': 1.2, 'phi': 1.0}, atomically=True)
        assert not result.successful and 'phi' in result.reason, result.reason
        after = get_parameters(t, 'simulator', names)
        n = len(lis.impacts)
        lis.wait_impacts(n + 5, '5 more impacts after the rejected changes')
        assert proc.poll() is None, proc.output()
    assert after == before
    assert _contiguous(lis.impacts)
    for r in lis.impacts:
        assert (r.impact.alpha, r.impact.phi, r.impact.alpha_next) == (ALPHA0, PHI0, ALPHA0)
        assert r.mass == 1.0


def test_late_joiner_gets_the_latest_impact_and_the_run_history():
    """
    /rimless/impact offers the latest impact (depth 1), /rimless/impact/history the run.

    The run holds at impact 8 (max_steps); a late subscriber of /rimless/impact gets
    impact 8 only, one of the history steps 1..8; after a reset (new history publisher)
    a late history subscriber gets the new run only.
    """
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger

    def late(t, spec, n, what):
        got = []
        sub = t.node.create_subscription(JointState, spec.name,
                                         lambda m: got.append(wire.parse_impact(m)),
                                         spec.reader_qos())
        t.wait_for_publishers(sub)
        t.spin_until(lambda: len(got) >= n, TIMEOUT, what)
        t.spin_for(0.5)  # nothing more is offered
        t.node.destroy_subscription(sub)
        return got

    with _sim({'max_steps': 8}) as proc, TestNode() as t:
        lis = Listener(t)
        lis.wait_connected()
        t.spin_until(lambda: lis.status and lis.status[-1]['step'] == '8', TIMEOUT,
                     'the run held at impact 8')
        latest = late(t, topics.IMPACT, 1, 'the latest impact')
        assert [r.impact.step for r in latest] == [8]
        history = late(t, topics.IMPACT_HISTORY, 8, 'the history')
        assert [r.impact.step for r in history] == list(range(1, 9))
        run_id = latest[0].run_id
        reset = t.node.create_client(Trigger, '/simulator/reset')
        assert t.call(reset, Trigger.Request()).success
        t.spin_until(lambda: lis.status[-1]['step'] == '8' and lis.status[-1]['run_id']
                     != str(run_id), TIMEOUT, 'the new run held at impact 8')
        history = late(t, topics.IMPACT_HISTORY, 8, 'the history of the new run')
        assert [r.impact.step for r in history] == list(range(1, 9))
        assert {r.run_id for r in history} == {int(lis.status[-1]['run_id'])}
        assert proc.poll() is None, proc.output()


def test_integers_for_doubles_are_stored_as_doubles():
    """-p mass:=2 and a set of gravity 10: accepted as the doubles 2.0 and 10.0."""
    with _sim({'mass': 2, 'start_paused': True}) as proc, TestNode() as t:
        lis = Listener(t)
        lis.wait_connected()
        for atomically in (False, True):
            [result] = set_parameters(t, 'simulator', {'gravity': 10}, atomically=atomically)
            assert result.successful, result.reason
        got = get_parameters(t, 'simulator', ['mass', 'gravity'])
        assert got == {'mass': 2.0, 'gravity': 10.0}
        assert all(type(v) is float for v in got.values()), got
        [result] = set_parameters(t, 'simulator', {'start_paused': False})
        assert not result.successful and 'read-only' in result.reason, result.reason
        assert proc.poll() is None, proc.output()


def test_reset_and_pause():
    """Pause stops impacts and clock; resume continues; reset starts a run at the same time."""
    from std_srvs.srv import SetBool, Trigger
    with _sim({'burst_limit': 2}) as proc, TestNode() as t:
        lis = Listener(t)
        lis.wait_connected()
        lis.wait_impacts(3)
        pause = t.node.create_client(SetBool, '/simulator/pause')
        reset = t.node.create_client(Trigger, '/simulator/reset')
        assert t.call(pause, SetBool.Request(data=True)).success
        t.spin_until(lambda: lis.status and lis.status[-1]['paused'] == 'True', TIMEOUT,
                     'paused status')
        t_pause = float(lis.status[-1]['time'])
        n_clock, n_impacts = len(lis.clock), len(lis.impacts)
        t.spin_for(1.0)  # collect what arrives while paused
        assert all(c <= t_pause + 1e-9 for c in lis.clock[n_clock:])
        assert all(r.impact.time <= t_pause + 1e-9 for r in lis.impacts[n_impacts:])
        assert t.call(pause, SetBool.Request(data=False)).success
        t.spin_until(lambda: lis.impacts[-1].impact.time > t_pause, TIMEOUT,
                     'an impact after resuming')
        old_run = lis.impacts[-1].run_id
        old_len, n_clock = len(lis.impacts), len(lis.clock)
        t.spin_until(lambda: len(lis.clock) > n_clock, TIMEOUT, '/clock before the reset')
        clock_before = lis.clock[-1]
        response = t.call(reset, Trigger.Request())
        assert response.success
        t.spin_until(lambda: any(r.run_id != old_run for r in lis.impacts[old_len:]),
                     TIMEOUT, 'impacts of the new run')
        assert proc.poll() is None, proc.output()
    new = [r for r in lis.impacts[old_len:] if r.run_id != old_run]
    assert new[0].impact.step == 1
    assert str(new[0].run_id) in response.message
    # The new run starts at the sim time of the reset (its first status says when):
    # its first impact comes one first-stance duration later, as in the core from 0.
    t0 = float(next(s for s in lis.status if s['run_id'] == str(new[0].run_id))['time'])
    assert t0 >= clock_before > 0.0
    params = WheelParams(alpha=ALPHA0, phi=PHI0)
    ref = simulate(params, 'nonlinear', 1, theta_dot0=default_theta_dot0(params, 'nonlinear'))
    assert new[0].impact.time - t0 == pytest.approx(ref.impacts[0].time, rel=1e-9)
    # Sim time only moves forward: /clock never decreases, also across the reset.
    assert all(b >= a for a, b in zip(lis.clock, lis.clock[1:]))
    assert lis.clock[-1] > clock_before


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_signal_exits_cleanly(sig):
    """SIGINT/SIGTERM: exit 0, no traceback, no Fast DDS shared memory left behind."""
    with _sim() as proc, TestNode() as t:
        lis = Listener(t)
        lis.wait_connected()
        lis.wait_impacts(1)
        proc.record_shm()
        code = proc.stop(sig)
    assert code == 0, proc.output()
    assert 'Traceback' not in proc.stderr, proc.output()
    assert not proc.leftover_shm()


@pytest.mark.parametrize('args', [{'alpha': 2.0}, {'alpha': 'abc'}, {'phi': 1.4},
                                  {'publish_rate': -5.0}, {'model': 'cubic'}])
def test_bad_startup_parameter_is_one_line_error(args):
    """A bad -p value at start-up: exit status 2, one line naming it, no traceback."""
    with _sim(args) as proc:
        code = proc.wait(TIMEOUT)
    assert code == 2, proc.output()
    err = proc.stderr
    assert 'Traceback' not in err
    lines = [line for line in err.splitlines() if 'error' in line]
    assert len(lines) == 1 and next(iter(args)) in lines[0], err


def test_analyzer_follows_atomic_change():
    """With the analyzer running, r_bar, q_bar -> cos(new alpha), eigenvalue -> cos^2."""
    from diagnostic_msgs.msg import DiagnosticStatus
    new_alpha, new_phi = 0.4, 0.12
    with _sim({'start_paused': True, 'real_time_factor': 20.0}) as sim, \
            start_node('rimless_analyzer', {'use_sim_time': True}) as ana, \
            TestNode() as t:
        lis = Listener(t)
        analysed = {}  # step -> the analyzer's summary of that impact
        sub = t.node.create_subscription(
            DiagnosticStatus, topics.ANALYSIS_SUMMARY.name,
            lambda m: analysed.__setitem__(int(_kv(m)['step']), _kv(m)), 1000)
        lis.wait_connected()
        t.wait_for_publishers(sub)
        t.spin_until(lambda: t.node.count_subscribers(topics.JOINT_STATES.name) >= 1,
                     TIMEOUT, 'the analyzer on /joint_states')
        lis.resume()
        lis.wait_impacts(5)
        [result] = set_parameters(t, 'simulator',
                                  {'alpha': new_alpha, 'phi': new_phi, 'mass': 2.0},
                                  atomically=True)
        assert result.successful, result.reason
        t.spin_until(lambda: sum(r.impact.alpha == new_alpha for r in lis.impacts) >= 20,
                     TIMEOUT * 3, '20 impacts with the new alpha')
        # The analysis of that 20th impact, not whatever arrived last: the analyzer
        # may be several impacts behind the simulator on a loaded machine.
        step = [r.impact.step for r in lis.impacts if r.impact.alpha == new_alpha][19]
        t.spin_until(lambda: step in analysed, TIMEOUT, f'the analysis of impact {step}')
        assert sim.poll() is None and ana.poll() is None, sim.output() + ana.output()
    got = analysed[step]
    assert float(got['alpha']) == new_alpha

    def gain(name):
        return float(got[f'{name}_est'] or got[f'{name}_secant'])
    # R_bar is exact per impact (eq. 2.14); Q_bar and the eigenvalue come from
    # error ratios that converge to the fixed point (eqs. 4.12, 4.13).
    assert gain('r_bar') == pytest.approx(math.cos(new_alpha), rel=1e-9)
    assert gain('q_bar') == pytest.approx(math.cos(new_alpha), rel=1e-2)
    assert gain('eigenvalue') == pytest.approx(math.cos(new_alpha) ** 2, rel=1e-2)


def _kv(msg):
    return {kv.key: kv.value for kv in msg.values}


def test_publish_rate_change_keeps_a_complete_grid():
    """
    A publish_rate change continues the grid after the last stamp: no gap, no duplicate.

    Changed at t = 0 while start_paused (the t = 0 sample is not skipped), then
    again while paused mid-run (the new grid starts right after the last
    published stamp, also for instants before the current sim time).
    """
    from std_srvs.srv import SetBool
    steps, rate1, rate2 = 8, 30.0, 70.0
    # Twice real time: the pause lands mid-run, a few stances before max_steps.
    with _sim({'start_paused': True, 'max_steps': steps, 'real_time_factor': 2.0}) as proc, \
            TestNode() as t:
        lis = Listener(t)
        lis.wait_connected()
        t.spin_until(lambda: lis.status, TIMEOUT, 'latched /rimless/status')
        [result] = set_parameters(t, 'simulator', {'publish_rate': rate1})
        assert result.successful, result.reason
        lis.resume()
        lis.wait_impacts(2)
        pause = t.node.create_client(SetBool, '/simulator/pause')
        assert t.call(pause, SetBool.Request(data=True)).success
        t.spin_until(lambda: lis.status[-1]['paused'] == 'True', TIMEOUT, 'paused status')
        t_pause = float(lis.status[-1]['time'])
        assert int(lis.status[-1]['step']) < steps - 1, lis.status[-1]
        [result] = set_parameters(t, 'simulator', {'publish_rate': rate2})
        assert result.successful, result.reason
        assert t.call(pause, SetBool.Request(data=False)).success
        lis.wait_impacts(steps)
        t.spin_until(lambda: lis.status[-1]['reason'].startswith('stopped'), TIMEOUT,
                     'status after max_steps')
        t_last = lis.impacts[-1].impact.time
        t.spin_until(lambda: lis.joint_states and lis.joint_states[-1][0]
                     >= math.floor(t_last * rate2 + 1e-6) / rate2 - 1e-9,
                     TIMEOUT, 'the last sample before the final impact')
        assert proc.poll() is None, proc.output()
    stamps = [js[0] for js in lis.joint_states]
    t_switch = math.floor(t_pause * rate1 + 1e-6) / rate1  # last stamp on the first grid
    _assert_grid(stamps, [(rate1, 0.0, t_switch), (rate2, t_switch, t_last)])


def test_lowering_max_steps_stops_at_the_current_step():
    """max_steps lowered below the current step stops there; raising it continues exactly."""
    from std_srvs.srv import SetBool
    with _sim({'burst_limit': 2}) as proc, TestNode() as t:
        lis = Listener(t)
        lis.wait_connected()
        lis.wait_impacts(3)
        pause = t.node.create_client(SetBool, '/simulator/pause')
        assert t.call(pause, SetBool.Request(data=True)).success
        # The latched status can arrive after the impacts (no order between topics).
        t.spin_until(lambda: lis.status and lis.status[-1]['paused'] == 'True', TIMEOUT,
                     'paused status')
        step = int(lis.status[-1]['step'])
        assert step >= 3
        [result] = set_parameters(t, 'simulator', {'max_steps': 1})
        assert result.successful, result.reason
        n = len(lis.status)
        assert t.call(pause, SetBool.Request(data=False)).success
        t.spin_until(lambda: any(s['paused'] == 'False' for s in lis.status[n:]), TIMEOUT,
                     'status after resuming')
        resumed = next(s for s in lis.status[n:] if s['paused'] == 'False')
        # Stopped at once, at the step it had reached: not one impact later.
        assert resumed['reason'].startswith('stopped'), resumed
        assert int(resumed['step']) == step, resumed
        [result] = set_parameters(t, 'simulator', {'max_steps': step + 2})
        assert result.successful, result.reason
        t.spin_until(lambda: lis.status[-1]['reason'].startswith('stopped')
                     and int(lis.status[-1]['step']) == step + 2, TIMEOUT,
                     f'stopped at step {step + 2}')
        lis.wait_impacts(step + 2)
        assert proc.poll() is None, proc.output()
    assert [r.impact.step for r in lis.impacts] == list(range(1, step + 3))

"""
``~/push`` through DDS: the simulator pushes the walk, the analyzer sees the error decay.

The simulator starts on the steady gait (theta_dot0 = theta_dot^+_eq, eq. 4.12),
so every step error is round-off until the push.  A push delta in stance k
(between impacts k and k + 1) at (theta_p, theta_dot_p) keeps the posture, so by
energy conservation in stance (eq. 3.05, the gait's stance has the same energy
as the unpushed one) the next impact has exactly

    (theta_dot^-_(k+1))^2 - (theta_dot^-_eq)^2 = (theta_dot_p + delta)^2 - theta_dot_p^2.

After it the errors decay by cos(alpha) per phase: at the impact exactly
(Delta theta_dot^+_n = cos(alpha) Delta theta_dot^-_n, eq. 2.13), in stance
to first order (eq. 2.145): exactly Delta^-_(n+1) (theta_dot^-_(n+1) +
theta_dot^-_eq) = Delta^+_n (theta_dot^+_n + theta_dot^+_eq), so the ratio
Delta^-_(n+1) / Delta^+_n = cos(alpha) (2 + Delta^+_n / theta_dot^+_eq) /
(2 + Delta^-_(n+1) / theta_dot^-_eq) lies within cos(alpha) |Delta^+_n| /
theta_dot^+_eq of cos(alpha) (the tolerance used).
"""

import math

import pytest
from rimless_ros.model import theory
from rimless_ros.model.params import WheelParams
from rimless_ros.ros import topics
from rimless_ros.ros import wire
from ros_helpers import start_node, TestNode, wait_until

pytestmark = pytest.mark.ros

ALPHA = math.pi / 6.0
PHI = 0.1
DELTA = 0.5
PHASES = 6
TIMEOUT = 30.0
ROUND_OFF = 1e-9


def test_push_through_dds_decays_at_cos_alpha_per_phase():
    """Bad pushes are refused; +0.5 rad/s is applied, recorded, and decays at cos(alpha)."""
    from diagnostic_msgs.msg import DiagnosticStatus
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64
    params = WheelParams(alpha=ALPHA, phi=PHI)
    v_minus_eq = theory.theta_dot_minus_eq(params, 'nonlinear')
    v_plus_eq = theory.theta_dot_plus_eq(params, 'nonlinear')
    cos_a = math.cos(ALPHA)
    summaries = {}
    pushes = []
    with start_node('rimless_simulator', {'alpha': ALPHA, 'phi': PHI, 'theta_dot0': v_plus_eq,
                                          'real_time_factor': 2.0}) as sim, \
            start_node('rimless_analyzer', {'use_sim_time': True}) as ana, TestNode() as t:
        n = t.node
        subs = [
            n.create_subscription(
                DiagnosticStatus, topics.ANALYSIS_SUMMARY.name,
                lambda m: summaries.setdefault(int(float(wire.parse_status(m)['step'])),
                                               wire.parse_status(m)),
                topics.ANALYSIS_SUMMARY.qos()),
            n.create_subscription(JointState, topics.PUSH.name,
                                  lambda m: pushes.append(wire.values_of(m, wire.PUSH_FIELDS)),
                                  topics.PUSH.qos())]
        pub = n.create_publisher(Float64, '/simulator/push', topics.PUSH_INPUT.qos())
        for sub in subs:
            t.wait_for_publishers(sub)
        t.wait_for_subscribers(pub)
        # Our reader may see the analyzer's (volatile) summary writer before that writer
        # sees our reader: a summary received proves both sides matched, so none of the
        # summaries after the push can be missed.
        t.spin_until(lambda: summaries, TIMEOUT, 'a first summary (both sides matched)')
        for bad in (math.nan, math.inf, 100.0):
            pub.publish(Float64(data=bad))
        wait_until(lambda: sim.output().count('push refused') >= 3, TIMEOUT,
                   'three refusals on /rosout')
        pub.publish(Float64(data=DELTA))
        t.spin_until(lambda: pushes, TIMEOUT, 'the push record on /rimless/push')
        k = int(pushes[0]['stance'])
        last = k + 1 + PHASES
        t.spin_until(lambda: all(s in summaries for s in range(k + 1, last + 1)), TIMEOUT,
                     f'the analysis of impacts {k + 1}..{last}')
        assert sim.poll() is None and ana.poll() is None, sim.output() + ana.output()
        out = sim.output()
    # The refusals changed nothing: one record, the good push.
    assert len(pushes) == 1 and pushes[0]['delta'] == DELTA, pushes
    assert out.count('push refused') == 3 and 'must be finite' in out
    assert 'would lift the leg off' in out
    push = pushes[0]
    assert f'push of +0.5 rad/s at t = {push["time"]:.6g} s (stance {k}' in out
    assert push['theta_dot_after'] == push['theta_dot_before'] + DELTA

    def value(step, key):
        return float(summaries[step][key])
    run_ids = {summaries[s]['run_id'] for s in range(k + 1, last + 1)}
    assert run_ids == {str(int(push['run_id']))}
    # Before the push: the steady gait, whose rate at theta_p follows from energy (eq. 3.05):
    # theta_dot_p^2 = (theta_dot^+_eq)^2 + 2 (g / l) (cos(theta^+) - cos(theta_p)).
    assert push['theta_dot_before'] ** 2 == pytest.approx(
        v_plus_eq ** 2 + 2.0 * params.gravity / params.leg_length * (
            math.cos(params.theta_plus) - math.cos(push['theta'])), rel=ROUND_OFF)
    first = k + 1
    jump = push['theta_dot_after'] ** 2 - push['theta_dot_before'] ** 2
    assert value(first, 'theta_dot_minus') ** 2 - v_minus_eq ** 2 == pytest.approx(
        jump, rel=ROUND_OFF)
    for s in range(first, last):
        err_m, err_p = value(s, 'step_error_minus'), value(s, 'step_error_plus')
        nxt = value(s + 1, 'step_error_minus')
        assert err_p == pytest.approx(cos_a * err_m, rel=ROUND_OFF)  # eq. 2.13
        assert nxt * (value(s + 1, 'theta_dot_minus') + v_minus_eq) == pytest.approx(
            err_p * (value(s, 'theta_dot_plus') + v_plus_eq), rel=ROUND_OFF)
        assert abs(nxt / err_p - cos_a) <= cos_a * abs(err_p) / v_plus_eq, (s, nxt / err_p)
        assert abs(nxt) < abs(err_m)


def test_push_is_recorded_and_listed_by_replay(tmp_path):
    """
    ``rimless record`` records /rimless/push by default; replay lists it; it decodes.

    The push is applied while paused (at sim time 0, stance 0) and is latched, so the
    recorder started after it records it.
    """
    import json
    import os
    from mcap.reader import make_reader
    from rimless_ros.bags import bag_io
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64
    from std_srvs.srv import SetBool
    from ros_helpers import executable_command, NodeProcess, run_rimless
    bag = tmp_path / 'bag'
    pushes = []
    with start_node('rimless_simulator', {'real_time_factor': 5.0,
                                          'start_paused': True}) as sim, TestNode() as t:
        sub = t.node.create_subscription(
            JointState, topics.PUSH.name,
            lambda m: pushes.append(wire.values_of(m, wire.PUSH_FIELDS)), topics.PUSH.qos())
        pub = t.node.create_publisher(Float64, '/simulator/push', topics.PUSH_INPUT.qos())
        t.wait_for_publishers(sub)
        t.wait_for_subscribers(pub)
        pub.publish(Float64(data=-0.1))  # while paused: at the frozen sim time 0
        t.spin_until(lambda: pushes, TIMEOUT, 'the push record')
        with NodeProcess(executable_command('rimless') + [
                'record', '--out', str(bag), '--steps', '5']) as rec:
            # The recorder subscribed to the latched push and to the impacts: resume.
            t.spin_until(lambda: t.node.count_subscribers(topics.PUSH.name) >= 2
                         and t.node.count_subscribers(topics.IMPACT_HISTORY.name) >= 1,
                         TIMEOUT, 'the recorder on /rimless/push')
            pause = t.node.create_client(SetBool, '/simulator/pause')
            assert t.call(pause, SetBool.Request(data=False)).success
            assert rec.wait(timeout=60.0) == 0, rec.output()
        assert sim.poll() is None, sim.output()
    [name] = [f for f in os.listdir(bag) if f.endswith('.mcap')]
    ts = bag_io.default_typestore()
    with open(bag / name, 'rb') as f:
        recorded = [ts.deserialize_cdr(message.data, topics.PUSH.msgtype) for _, _, message
                    in make_reader(f).iter_messages(topics=[topics.PUSH.name])]
    assert [wire.values_of(m, wire.PUSH_FIELDS) for m in recorded] == pushes
    assert pushes[0]['stance'] == 0.0 and pushes[0]['time'] == 0.0
    replay = run_rimless('replay', bag, '--rrd', tmp_path / 'replay.rrd', '--json')
    assert replay.returncode == 0, replay.stderr
    listed = json.loads(replay.stdout)['topics_in_bag']
    assert listed[topics.PUSH.name] == topics.PUSH.msgtype

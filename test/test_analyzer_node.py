"""
ROS tests of the ``rimless_analyzer`` node, fed synthetic messages from the exact simulator.

The test process publishes /clock, /rimless/status, /rimless/impact and
/joint_states built with wire.build_* from a simulation.simulate run and
checks /rimless/analysis/* against the closed forms.  Tolerance NOISE = 1e-5
(ratios of errors above the 1e-9 relative noise floor; see test_analysis.py).
All waits are on conditions (matching, message counts) with timeouts >= 10 s.
"""

import json
import math
import os
import signal
import tempfile
import time

import pytest

from rimless_ros.analysis.records import ImpactRecord
from rimless_ros.model import simulation
from rimless_ros.model import theory
from rimless_ros.model.params import WheelParams
from rimless_ros.ros import topics
from rimless_ros.ros import wire

import ros_helpers  # noqa: I100 - test/ helper module (on sys.path via rootdir conftest)
pytestmark = pytest.mark.ros

NOISE = 1e-5
TIMEOUT = 20.0
ALPHA = math.pi / 6
PHI = 0.1
MODEL = 'linear'
RUN_ID = 424242


@pytest.fixture(scope='module')
def run():
    """Return (params, impacts, stances) of a linear run that converges to the gait."""
    p = WheelParams(ALPHA, PHI)
    assert theory.walks(p, MODEL)
    sim = simulation.simulate(p, MODEL, 60)
    assert len(sim.impacts) == 60
    return p, sim.impacts, sim.stances


class Harness:
    """A test node publishing the simulator's topics and collecting the analyzer's."""

    def __init__(self):
        from diagnostic_msgs.msg import DiagnosticStatus
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64
        self.tn = ros_helpers.TestNode('analyzer_test')
        node = self.tn.node
        self.impact_pub = node.create_publisher(JointState, topics.IMPACT_HISTORY.name,
                                                topics.IMPACT_HISTORY.qos())
        self.status_pub = node.create_publisher(DiagnosticStatus, topics.STATUS.name,
                                                topics.STATUS.qos())
        self.joint_pub = node.create_publisher(JointState, topics.JOINT_STATES.name,
                                               topics.JOINT_STATES.qos())
        self.clock_pub = node.create_publisher(Clock, topics.CLOCK.name, topics.CLOCK.qos())
        self.Clock = Clock
        reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.values = {}
        for name in ('r_bar', 'q_bar', 'eigenvalue', 'step_period', 'step_error_minus',
                     'step_error_plus', 'energy_linearized', 'energy_kinetic'):
            self.values[name] = self.tn.collect(Float64, topics.ANALYSIS_PREFIX + name, reliable)
        self.summaries = self.tn.collect(DiagnosticStatus, topics.ANALYSIS_PREFIX + 'summary',
                                         reliable)

    def close(self):
        self.tn.close()

    def clear(self):
        for v in self.values.values():
            v.clear()
        self.summaries.clear()

    def wait_for_analyzer(self, node_name):
        """Wait until ``node_name`` subscribes our topics and publishes its summary to us."""
        node = self.tn.node

        def matched():
            subs = {i.node_name
                    for i in node.get_subscriptions_info_by_topic(topics.IMPACT_HISTORY.name)}
            pubs = {i.node_name for t in ('summary', 'r_bar', 'energy_kinetic')
                    for i in node.get_publishers_info_by_topic(topics.ANALYSIS_PREFIX + t)}
            return node_name in subs and node_name in pubs
        self.tn.spin_until(matched, TIMEOUT, f'{node_name} to match our topics')

    def publish_status(self, p):
        self.status_pub.publish(wire.build_status({
            'status': 'walking', 'reason': 'walking', 'step': 0, 'time': 0.0,
            'alpha': p.alpha, 'phi': p.phi, 'mass': p.mass, 'leg_length': p.leg_length,
            'gravity': p.gravity, 'model': MODEL, 'theta_dot0': 0.0, 'paused': False,
            'run_id': RUN_ID}))

    def publish_impacts(self, impacts, p):
        for imp in impacts:
            clock = self.Clock()
            clock.clock.sec, clock.clock.nanosec = wire.seconds_to_stamp_fields(imp.time)
            self.clock_pub.publish(clock)
            rec = ImpactRecord(impact=imp, mass=p.mass, leg_length=p.leg_length,
                               gravity=p.gravity, model=MODEL, run_id=RUN_ID)
            self.impact_pub.publish(wire.build_impact(rec))

    def summary_steps(self):
        return [int({kv.key: kv.value for kv in s.values}['step'])
                for s in self.summaries]

    def wait_summary_step(self, step):
        self.tn.spin_until(lambda: step in self.summary_steps(), TIMEOUT,
                           f'analysis summary of step {step}')


@pytest.fixture
def harness():
    h = Harness()
    yield h
    h.close()


def start_analyzer(name='analyzer', params=None, extra=()):
    args = ros_helpers.ros_args(params, node_name=name if name != 'analyzer' else None)
    return ros_helpers.NodeProcess(
        ros_helpers.executable_command('rimless_analyzer') + args + list(extra))


def assert_clean_exit(proc, sig):
    rc = proc.stop(sig)
    assert rc == 0, proc.output()
    assert 'Traceback' not in proc.stderr, proc.output()


def kv(status):
    return {k.key: k.value for k in status.values}


def check_estimates(h, p, v_eq):
    """Check the published gains against the closed forms (r_bar, eigenvalue exact)."""
    c = math.cos(p.alpha)
    r_bar = [m.data for m in h.values['r_bar']]
    eig = [m.data for m in h.values['eigenvalue']]
    q_bar = [m.data for m in h.values['q_bar']]
    assert len(r_bar) >= 3 and len(eig) >= 3 and len(q_bar) >= 3
    assert max(abs(v - c) for v in r_bar) <= NOISE
    assert max(abs(v - c * c) for v in eig) <= NOISE
    assert abs(q_bar[-1] - c) <= NOISE
    assert all(not math.isnan(m.data) for v in h.values.values() for m in v)


def test_analyzer_matches_closed_forms(harness, run):
    p, impacts, stances = run
    c = math.cos(p.alpha)
    v_eq = theory.theta_dot_minus_eq(p, MODEL)
    t_star = theory.step_period(p, MODEL)
    # energy_publish_rate 0: one energy message per joint-state sample.
    with start_analyzer(params={'energy_publish_rate': 0.0}) as proc:
        harness.wait_for_analyzer('analyzer')
        harness.publish_status(p)
        # Joint states of stance 3 (fully inside it): E(x) is constant (eq. 3.03).
        st = stances[3]
        samples = [st.t0 + (k + 1) * st.duration / 12 for k in range(11)]
        harness.publish_impacts(impacts, p)
        harness.wait_summary_step(60)
        for t in samples:
            th, v = (float(x) for x in st.sample(t))
            harness.joint_pub.publish(wire.build_joint_state(t, th, th, v))
        harness.tn.spin_until(lambda: len(harness.values['energy_linearized']) >= 11
                              and len(harness.values['energy_kinetic']) >= 11,
                              TIMEOUT, 'energy samples')
        assert proc.poll() is None, proc.output()
        check_estimates(harness, p, v_eq)
        periods = [m.data for m in harness.values['step_period']]
        assert len(periods) == 60
        assert periods == pytest.approx([i.period for i in impacts], rel=1e-15)
        # The state error after 59 return maps is ~0.5 cos^2(alpha)^59 ~ 2e-8 relative.
        assert abs(periods[-1] - t_star) <= 1e-6 * t_star
        errors = [m.data for m in harness.values['step_error_minus']]
        assert errors == pytest.approx([i.theta_dot_minus - v_eq for i in impacts],
                                       abs=1e-12)
        e_lin = [m.data for m in harness.values['energy_linearized']]
        assert len(e_lin) == 11
        e_ref = float(theory.linearized_energy(p, st.theta0, st.theta_dot0))
        assert max(abs(e - e_ref) for e in e_lin) <= 1e-12 * p.p_max
        k = [m.data for m in harness.values['energy_kinetic']]
        # K = m l^2 theta_dot^2 / 2 (eq. 3.005), m = l = 1, sample by sample, in order.
        assert k == pytest.approx([0.5 * float(st.sample(t)[1]) ** 2 for t in samples],
                                  rel=1e-12)
        last = kv(harness.summaries[-1])
        assert float(last['r_bar_theory']) == pytest.approx(c, abs=1e-15)
        assert float(last['eigenvalue_theory']) == pytest.approx(c * c, abs=1e-15)
        assert float(last['theta_dot_minus_eq']) == pytest.approx(v_eq, rel=1e-15)
        assert float(last['t_star']) == pytest.approx(t_star, rel=1e-15)
        assert 'noise_floor' in last and last['segment'] == '0'
        assert_clean_exit(proc, signal.SIGINT)


def joint_state_counters(harness, node_name, tn=None):
    """Return the analyzer's joint-state counters from its next /diagnostics message."""
    from diagnostic_msgs.msg import DiagnosticArray
    tn = tn or harness.tn
    got = []
    sub = tn.node.create_subscription(
        DiagnosticArray, topics.DIAGNOSTICS.name,
        lambda m: got.extend(kv(s) for s in m.status
                             if s.name == 'rimless analyzer joint states'), 10)
    try:
        tn.spin_until(lambda: got, TIMEOUT, f'{node_name} /diagnostics')
    finally:
        tn.node.destroy_subscription(sub)
    return got[-1]


def test_energy_topics_publish_the_latest_sample(harness, run):
    """Default energy_publish_rate: decimated plot topics, every sample analysed."""
    p, impacts, stances = run
    st = stances[3]
    samples = [st.t0 + (k + 1) * st.duration / 41 for k in range(40)]
    with start_analyzer('analyzer_rate') as proc:
        harness.wait_for_analyzer('analyzer_rate')
        harness.publish_status(p)
        harness.publish_impacts(impacts[:5], p)
        harness.wait_summary_step(5)
        for t in samples:
            th, v = (float(x) for x in st.sample(t))
            harness.joint_pub.publish(wire.build_joint_state(t, th, th, v))
        # The latest sample's K (eq. 3.005) is published once the batch is flushed.
        k_last = 0.5 * float(st.sample(samples[-1])[1]) ** 2
        harness.tn.spin_until(
            lambda: harness.values['energy_kinetic'] and abs(
                harness.values['energy_kinetic'][-1].data - k_last) <= 1e-12 * k_last,
            TIMEOUT, 'the energy of the last sample')
        k_all = {0.5 * float(st.sample(t)[1]) ** 2 for t in samples}
        k_pub = [m.data for m in harness.values['energy_kinetic']]
        assert 1 <= len(k_pub) <= len(samples)
        assert all(min(abs(k - ref) for ref in k_all) <= 1e-12 * k_last for k in k_pub)
        e_ref = float(theory.linearized_energy(p, st.theta0, st.theta_dot0))
        e_pub = [m.data for m in harness.values['energy_linearized']]
        assert max(abs(e - e_ref) for e in e_pub) <= 1e-12 * p.p_max
        counters = joint_state_counters(harness, 'analyzer_rate')
        assert counters['received'] == counters['analysed'] == str(len(samples))
        assert counters['energy_messages'] == str(len(k_pub))
        # A bad rate is rejected with its range; nothing changes.
        res = ros_helpers.set_parameters(harness.tn, 'analyzer_rate',
                                         {'energy_publish_rate': -1.0})
        assert not res[0].successful and 'energy_publish_rate' in res[0].reason
        got = ros_helpers.get_parameters(harness.tn, 'analyzer_rate', ['energy_publish_rate'])
        assert got == {'energy_publish_rate': 100.0}
        assert_clean_exit(proc, signal.SIGINT)


def test_analyzer_restart_recovers_from_transient_local(harness, run):
    p, impacts, _ = run
    c = math.cos(p.alpha)
    v_eq = theory.theta_dot_minus_eq(p, MODEL)
    first = start_analyzer('analyzer_a')
    try:
        harness.wait_for_analyzer('analyzer_a')
        harness.publish_impacts(impacts[:30], p)
        harness.wait_summary_step(30)
    finally:
        first.stop(signal.SIGKILL)  # a crash mid-run
        first.__exit__(None, None, None)
    harness.clear()
    with start_analyzer('analyzer_b') as second:
        harness.wait_for_analyzer('analyzer_b')
        # The restarted analyzer got steps 1..30 from the transient_local history.
        from std_srvs.srv import Trigger
        client = harness.tn.node.create_client(Trigger, '/analyzer_b/summary')

        def seen_30():
            segs = json.loads(harness.tn.call(client, Trigger.Request()).message)
            return bool(segs) and segs[-1]['last_step'] == 30
        harness.tn.spin_until(seen_30, TIMEOUT, 'analyzer_b to replay steps 1..30')
        segs = json.loads(harness.tn.call(client, Trigger.Request()).message)
        assert len(segs) == 1 and segs[0]['first_step'] == 1 and segs[0]['impacts'] == 30
        harness.clear()
        harness.publish_impacts(impacts[30:], p)
        harness.wait_summary_step(60)
        check_estimates(harness, p, v_eq)
        last = kv(harness.summaries[-1])
        assert last['segment'] == '0' and last['gap'] == '0'
        segs = json.loads(harness.tn.call(client, Trigger.Request()).message)
        assert segs[0]['impacts'] == 60 and abs(segs[0]['q_bar_est'] - c) <= NOISE
        # ~/reset clears the analysis.
        reset = harness.tn.node.create_client(Trigger, '/analyzer_b/reset')
        assert harness.tn.call(reset, Trigger.Request()).success
        assert json.loads(harness.tn.call(client, Trigger.Request()).message) == []
        assert_clean_exit(second, signal.SIGTERM)


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_signals_exit_zero(harness, sig):
    with start_analyzer('analyzer_sig') as proc:
        harness.wait_for_analyzer('analyzer_sig')
        assert_clean_exit(proc, sig)


def test_params_file_remap_and_sim_time_default(harness):
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, 'analyzer.yaml')
        with open(path, 'w') as f:
            f.write('other:\n  ros__parameters:\n    noise_floor: 1.0e-8\n')
        with start_analyzer('other', extra=['--params-file', path]) as proc:
            harness.wait_for_analyzer('other')
            got = ros_helpers.get_parameters(harness.tn, 'other',
                                             ['noise_floor', 'use_sim_time', 'rerun'])
            assert got == {'noise_floor': 1e-8, 'use_sim_time': True, 'rerun': 'off'}
            res = ros_helpers.set_parameters(harness.tn, 'other', {'noise_floor': 0.5})
            assert not res[0].successful
            assert_clean_exit(proc, signal.SIGINT)
    with start_analyzer('analyzer_wall', params={'use_sim_time': False}) as proc:
        harness.wait_for_analyzer('analyzer_wall')
        got = ros_helpers.get_parameters(harness.tn, 'analyzer_wall', ['use_sim_time'])
        assert got == {'use_sim_time': False}
        assert_clean_exit(proc, signal.SIGINT)


@pytest.mark.parametrize('params,needle', [
    ({'rerun': 'bogus'}, "rerun must be one of off | file | grpc, got 'bogus'"),
    ({'noise_floor': 0.5}, 'noise_floor'),
])
def test_bad_parameters_one_line_exit_2(params, needle):
    proc = start_analyzer(params=params)
    with proc:
        rc = proc.wait(TIMEOUT)
    assert rc == 2, proc.output()
    assert needle in proc.stderr and 'Traceback' not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.output()


def test_foreign_and_malformed_messages_are_ignored(harness, run):
    """Empty arrays, NaN and foreign layouts on our topics: counted, never a crash."""
    from sensor_msgs.msg import JointState
    p, impacts, stances = run
    with start_analyzer(params={'energy_publish_rate': 0.0}) as proc:
        harness.wait_for_analyzer('analyzer')
        harness.publish_status(p)
        harness.publish_impacts(impacts[:5], p)
        harness.wait_summary_step(5)
        # Legal JointStates that carry no usable sample, and a NaN one.
        empty = JointState(name=['stance_leg', 'wheel'])
        other = JointState(name=['elbow'], position=[1.0], velocity=[0.0])
        nan_state = wire.build_joint_state(stances[5].t0, math.nan, 0.0, 1.0)
        for msg in (empty, other, nan_state):
            harness.joint_pub.publish(msg)
        # Impacts: NaN step, too few values, foreign names.
        bad = wire.build_impact(ImpactRecord(impact=impacts[5], mass=1.0, leg_length=1.0,
                                             gravity=9.81, model=MODEL, run_id=RUN_ID))
        bad.position[0] = math.nan
        short = JointState(name=list(wire.IMPACT_FIELDS), position=[1.0])
        foreign = JointState(name=['a', 'b'], position=[1.0, 2.0])
        for msg in (bad, short, foreign):
            harness.impact_pub.publish(msg)
        # The node survives and goes on analysing well-formed messages.
        harness.publish_impacts(impacts[5:8], p)
        harness.wait_summary_step(8)
        st = stances[8]
        t = st.t0 + 0.5 * st.duration
        th, v = (float(x) for x in st.sample(t))
        harness.joint_pub.publish(wire.build_joint_state(t, th, th, v))
        harness.tn.spin_until(lambda: len(harness.values['energy_kinetic']) >= 1, TIMEOUT,
                              'the energy of the good sample')
        assert proc.poll() is None, proc.output()
        assert [m.data for m in harness.values['energy_kinetic']] == pytest.approx(
            [0.5 * p.mass * p.leg_length ** 2 * v * v], rel=1e-12)
        counters = joint_state_counters(harness, 'analyzer')
        assert int(counters['malformed']) >= 4, counters
        assert_clean_exit(proc, signal.SIGTERM)
    assert 'Traceback' not in proc.stderr


def _summary_steps(t):
    """Subscribe to the analyzer's summaries; return the set of (run_id, step) analysed."""
    from diagnostic_msgs.msg import DiagnosticStatus
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    steps = set()
    t.wait_for_publishers(t.node.create_subscription(
        DiagnosticStatus, topics.ANALYSIS_SUMMARY.name,
        lambda m: steps.add((int(kv(m)['run_id']), int(kv(m)['step']))),
        QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)))
    return steps


def test_node_list_is_simulator_and_analyzer():
    """The running pair is exactly two nodes, and /joint_states is read by /analyzer itself."""
    with ros_helpers.start_node('rimless_simulator', {'real_time_factor': 1.0}) as sim, \
            start_analyzer() as ana, ros_helpers.TestNode('names_probe') as t:
        def names():
            return {f'{ns.rstrip("/")}/{n}' for n, ns in t.node.get_node_names_and_namespaces()
                    } - {'/names_probe'}
        t.spin_until(lambda: {i.node_name for i in t.node.get_subscriptions_info_by_topic(
            topics.JOINT_STATES.name)} == {'analyzer'}, TIMEOUT, '/analyzer on /joint_states')
        t.spin_until(lambda: names() == {'/simulator', '/analyzer'}, TIMEOUT,
                     f'exactly /simulator and /analyzer (have {sorted(names())})')
        assert sim.poll() is None and ana.poll() is None, sim.output() + ana.output()
        assert_clean_exit(ana, signal.SIGINT)


FLOOD = 20_000
"""Junk records published at once on /rimless/impact/history (as fast as rclpy publishes)."""


def test_junk_flood_is_counted_and_every_real_impact_is_analysed(run):
    """A flood of foreign and malformed records: all counted; impacts 1..N all analysed."""
    from rclpy.duration import Duration
    from sensor_msgs.msg import JointState
    from std_srvs.srv import SetBool
    p, impacts, _ = run
    with ros_helpers.start_node('rimless_simulator',
                                {'real_time_factor': 4.0, 'start_paused': True}) as sim, \
            start_analyzer(params={'use_sim_time': True}) as ana, \
            ros_helpers.TestNode('flooder') as t:
        pub = t.node.create_publisher(JointState, topics.IMPACT_HISTORY.name,
                                      topics.IMPACT_HISTORY.qos())
        run_id = []  # the simulator's, from its first impact
        real = [(0, 0)]  # (step, source timestamp [ns, system clock]) of the simulator's
        numbered = []  # whether rclpy gives the publisher gid (rclpy >= 9, Kilted)

        def on_record(msg, info):
            record = wire.parse_impact(msg)
            run_id[:] = run_id or [record.run_id]
            real.append((record.impact.step, info['source_timestamp']))
            numbered[:] = numbered or ['publisher_gid' in info]
        # The simulator's records from /rimless/impact (the same records, not flooded).
        t.wait_for_publishers(t.node.create_subscription(
            JointState, topics.IMPACT.name, on_record, topics.IMPACT.reader_qos()))
        analysed = _summary_steps(t)  # matched before the run starts: no summary missed
        t.spin_until(lambda: pub.get_subscription_count() >= 1, TIMEOUT,
                     'the analyzer matched to the flooder')
        pause = t.node.create_client(SetBool, '/simulator/pause')
        assert t.call(pause, SetBool.Request(data=False)).success
        t.spin_until(lambda: run_id and (run_id[0], 1) in analysed, TIMEOUT,
                     'the analysis of the first real impact')
        foreign = wire.build_impact(ImpactRecord(impact=impacts[0], mass=p.mass,
                                                 leg_length=p.leg_length, gravity=p.gravity,
                                                 model=MODEL, run_id=run_id[0] + 1))
        short = JointState(name=list(wire.IMPACT_FIELDS), position=[1.0])
        # The flooder's baseline: one record, acknowledged before the flood.  The writer can
        # match the analyzer's reader before that reader matches the writer; what the writer
        # sends in between the reader never sees, nor hears of as lost, and a publisher's
        # drops before its first received record are no gap (sequence_gaps).  The ack says
        # the reader has the writer and its record 1: every later drop is a jump after it.
        pub.publish(foreign)
        assert pub.wait_for_all_acked(Duration(seconds=TIMEOUT)), 'the baseline acknowledged'
        sent = 1
        for k in range(FLOOD):
            try:  # a reliable writer whose history is full refuses (junk, not the point)
                pub.publish(foreign if k % 2 else short)
                sent += 1
            except Exception:  # noqa: B902 (rclpy's RCLError has no public name)
                pass
        assert sent > 0
        # Every junk record is in the analyzer's history (or lost) once the flooder's writer
        # has all acknowledged; the simulator's later records come after them in that history.
        assert pub.wait_for_all_acked(Duration(seconds=TIMEOUT)), 'the flood acknowledged'
        acked = time.time_ns()
        t.spin_until(lambda: real[-1][1] > acked, TIMEOUT, 'a real impact after the flood')
        n = real[-1][0] + 2
        t.spin_until(lambda: real[-1][0] >= n, TIMEOUT, f'real impact {n}')
        t.spin_until(lambda: {(run_id[0], k) for k in range(1, n + 1)} <= analysed, TIMEOUT * 3,
                     f'the analysis of real impacts 1..{n}')
        # Junk is refused (malformed), held back or refused (foreign run), or dropped before
        # delivery (the flooder's own KEEP_LAST writer, or the reader's history): the jumps
        # of the flooder's sequence numbers, which include what DDS reports lost.  Without
        # the publisher gid (Jazzy) no jump is counted; there only what DDS reports lost adds
        # to the count, a lower bound (the reader's own history drops without a report).
        keys = ('malformed_impact', 'foreign_run', 'impacts_held', 'impacts_dropped')
        counts = joint_state_counters(None, 'analyzer', t)
        counted = sum(int(counts[k]) for k in keys)
        print(f'junk counted: {counted} of {sent} sent',
              {k: counts[k] for k in keys + ('impacts_lost', 'impacts_unchecked')})
        assert int(counts['malformed_impact']) > 0, counts
        assert int(counts['foreign_run']) + int(counts['impacts_held']) > 0, counts
        assert int(counts['run_impacts_dropped']) == 0, counts  # no real impact lost
        if numbered[0]:
            assert counted == sent and int(counts['impacts_unchecked']) == 0, counts
            assert int(counts['impacts_lost']) <= int(counts['impacts_dropped']), counts
        else:
            assert int(counts['impacts_dropped']) == 0, counts
            assert 0 < counted + int(counts['impacts_lost']) <= sent, counts
            assert int(counts['impacts_unchecked']) >= counted, counts  # every one received
        assert sim.poll() is None and ana.poll() is None, sim.output() + ana.output()
        assert_clean_exit(ana, signal.SIGINT)


RUN_BURST = 5000
"""Records of the announced run sent while the analyzer is stopped (SIGSTOP)."""


def test_records_of_the_analysed_run_dropped_before_delivery_are_real_loss(harness):
    """
    A writer of depth 1 sends 5000 records of the run while the analyzer is stopped.

    The transport holds some (about 70 here) and the writer only its last one: the rest
    never reach the analyzer.  On Kilted each record sent is analysed or counted in
    ``run_impacts_dropped`` (all of ``impacts_dropped``), level WARN; on Jazzy (no
    publisher gid) only ``impacts_lost`` counts them, a lower bound.
    """
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    p = WheelParams(ALPHA, PHI)
    impacts = simulation.simulate(p, MODEL, RUN_BURST + 3).impacts
    assert len(impacts) == RUN_BURST + 3
    pub = harness.tn.node.create_publisher(JointState, topics.IMPACT_HISTORY.name, QoSProfile(
        depth=1, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    numbered = []  # whether rclpy gives the publisher gid (rclpy >= 9, Kilted)
    harness.tn.node.create_subscription(JointState, topics.IMPACT_HISTORY.name,
                                        lambda msg, info: numbered.append('publisher_gid' in info),
                                        topics.IMPACT_HISTORY.reader_qos())

    def send(batch):
        for imp in batch:
            pub.publish(wire.build_impact(ImpactRecord(
                impact=imp, mass=p.mass, leg_length=p.leg_length, gravity=p.gravity,
                model=MODEL, run_id=RUN_ID)))
    with start_analyzer() as proc:
        harness.wait_for_analyzer('analyzer')
        harness.tn.spin_until(lambda: pub.get_subscription_count() >= 2, TIMEOUT, 'matched')
        harness.publish_status(p)
        send(impacts[:2])
        harness.wait_summary_step(2)
        os.kill(proc.pid, signal.SIGSTOP)
        try:
            send(impacts[2:-1])
        finally:
            os.kill(proc.pid, signal.SIGCONT)
        assert pub.wait_for_all_acked(Duration(seconds=TIMEOUT)), 'the burst acknowledged'
        send(impacts[-1:])  # after the burst in the analyzer's history
        harness.wait_summary_step(RUN_BURST + 3)
        analysed = set(harness.summary_steps())
        counts = joint_state_counters(harness, 'analyzer')
        print(f'{len(analysed)} of {RUN_BURST + 3} analysed',
              {k: counts[k] for k in ('impacts_lost', 'impacts_dropped', 'run_impacts_dropped',
                                      'impacts_unchecked')})
        assert analysed <= set(range(1, RUN_BURST + 4)) and {1, 2, RUN_BURST + 3} <= analysed
        missing = RUN_BURST + 3 - len(analysed)
        assert missing > 0, 'nothing was dropped: the case is not tested'
        if numbered[0]:
            assert int(counts['run_impacts_dropped']) == missing, counts
            assert int(counts['impacts_dropped']) == missing, counts
            assert int(counts['impacts_lost']) <= missing, counts
        else:
            assert int(counts['run_impacts_dropped']) == 0, counts
            assert int(counts['impacts_lost']) <= missing, counts
        assert 'real data loss' in proc.output() or not numbered[0], proc.output()
        levels = []
        harness.tn.node.create_subscription(
            DiagnosticArray, topics.DIAGNOSTICS.name, lambda m: levels.extend(
                st.level for st in m.status if st.name == 'rimless analyzer joint states'), 10)
        harness.tn.spin_until(lambda: levels, TIMEOUT, 'the /diagnostics level')
        warn = DiagnosticStatus.WARN if numbered[0] else DiagnosticStatus.OK
        assert levels[-1] == warn, (levels, counts)  # no joint state missing: OK on Jazzy
        assert proc.poll() is None, proc.output()
        assert_clean_exit(proc, signal.SIGINT)


def test_summary_stays_strict_json_after_huge_foreign_rates(harness, run):
    """Rates near 1e300 overflow K and the errors: ~/summary has null (with the reason), no NaN."""
    import dataclasses

    from std_srvs.srv import Trigger
    p, impacts, _ = run
    with start_analyzer() as proc:
        harness.wait_for_analyzer('analyzer')
        harness.publish_status(p)
        harness.publish_impacts(impacts[:3], p)
        harness.wait_summary_step(3)
        huge = dataclasses.replace(impacts[3], theta_dot_minus=1e300,
                                   theta_dot_plus=math.cos(2 * p.alpha) * 1e300)
        harness.publish_impacts([huge], p)
        harness.wait_summary_step(4)
        client = harness.tn.node.create_client(Trigger, '/analyzer/summary')
        text = harness.tn.call(client, Trigger.Request()).message

        def refuse(token):
            raise AssertionError(f'{token} in the summary JSON: {text}')
        segments = json.loads(text, parse_constant=refuse)
        assert segments[-1]['last_step'] == 4
        assert any(s.get('not_finite') for s in segments), segments
        assert proc.poll() is None, proc.output()
        assert_clean_exit(proc, signal.SIGINT)

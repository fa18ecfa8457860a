"""
Adversarial inputs, per class: messages, loss, parameters, bags, memory (issue 8).

Messages are fuzzed in-process through the one decode+validate layer the
analyzer node and ``rimless replay`` share (:mod:`rimless_ros.ros.inputs`):
whatever a seeded generator puts in a JointState, an impact record or a
DiagnosticStatus, the decoders raise only ``InputError`` (counted per kind),
and what they accept runs through the pipeline without an exception.  Live
tests (real nodes over DDS) show that a latched bad status and a negative
/clock do not kill the analyzer, also across a restart; that joint states
lost while the analyzer is stopped (SIGSTOP) are counted exactly; that the
simulator runs at publish_rate / real_time_factor 1e-300 and answers services
within 100 ms at burst_limit 100000.  Bags: decompression bombs and recursive
message definitions exit 2 with one line, within seconds.
"""

import math
import os
import random
import signal
import struct
import subprocess
import sys
import time
import tracemalloc
from types import SimpleNamespace

import numpy as np
import pytest
from rimless_ros.analysis.pipeline import AnalysisPipeline, MAX_IMPACT_HISTORY
from rimless_ros.analysis.records import ImpactRecord
from rimless_ros.analysis.sample_loss import GridLossDetector
from rimless_ros.analysis.step_analysis import MAX_SEGMENTS
from rimless_ros.model import hybrid
from rimless_ros.model import simulation
from rimless_ros.model.params import WheelParams
from rimless_ros.ros import inputs
from rimless_ros.ros import topics
from rimless_ros.ros import wire
from rimless_ros.ros.joint_state_buffer import JointStateBuffer
import ros_helpers  # noqa: I100 - test/ helper module

ALPHA, PHI, MODEL, RUN_ID = math.pi / 6, 0.1, 'linear', 4242
P = WheelParams(ALPHA, PHI)
TIMEOUT = 20.0
NASTY = (math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, 0.0, -0.0, 1e400, 2.0 ** 63,
         -1.0, 5.0, 1e-300)
NASTY_TEXT = ('inf', '-inf', 'nan', '1e400', '-1e400', '', 'abc', '1e308', '-1', '0', '5',
              '2e53', '9007199254740993', '0x10', ' 1 ', '1_0', 'None', 'True', '\x00',
              'x' * 5000)


@pytest.fixture(scope='module')
def sim():
    result = simulation.simulate(P, MODEL, 40)
    assert len(result.impacts) == 40
    return result


def js(name, position, velocity, t=0.0, stamp=None):
    if stamp is None:
        stamp = SimpleNamespace()
        stamp.sec, stamp.nanosec = wire.seconds_to_stamp_fields(t)
    return SimpleNamespace(name=name, position=position, velocity=velocity,
                           header=SimpleNamespace(stamp=stamp))


def impact_msg(impact, **override):
    rec = ImpactRecord(impact=impact, mass=1.0, leg_length=1.0, gravity=9.81,
                       model=MODEL, run_id=RUN_ID)
    values = dict(zip(wire.IMPACT_FIELDS, wire.impact_values(rec)))
    values.update(override)
    return SimpleNamespace(name=list(values), position=list(values.values()))


def status_msg(**values):
    base = {'status': 'walking', 'alpha': repr(ALPHA), 'phi': repr(PHI), 'mass': '1.0',
            'leg_length': '1.0', 'gravity': '9.81', 'model': MODEL, 'run_id': str(RUN_ID),
            'time': '0.0', 'step': '0'}
    base.update(values)
    return SimpleNamespace(message='walking', values=[SimpleNamespace(key=k, value=v)
                                                      for k, v in base.items()])


# -- messages: fuzzed in-process through the shared decoders -----------------

def test_fuzz_joint_states_live_and_replay_agree():
    """Random JointStates: only InputError; the buffer (live) keeps exactly what replay does."""
    rng = random.Random(8)
    names_pool = ['stance_leg', 'wheel', 'elbow', '', 'stance_leg ', 'STANCE_LEG']
    msgs = []
    for i in range(3000):
        n = rng.choice([0, 1, 2, 2, 2, 3, 65, 200])
        names = [rng.choice(names_pool) for _ in range(n)]
        if rng.random() < 0.5 and names:
            names[0] = 'stance_leg'

        def arr():
            m = rng.choice([n, n, n, 0, max(0, n - 1), n + 1])
            return [rng.choice(NASTY) if rng.random() < 0.2 else rng.uniform(-2, 2)
                    for _ in range(m)]
        stamp = SimpleNamespace(sec=i // 100, nanosec=(i % 100) * 10_000_000)
        if rng.random() < 0.1:  # any int32 sec, any uint32 nanosec
            stamp = SimpleNamespace(sec=rng.choice([-1, -2 ** 31, 2 ** 31 - 1]),
                                    nanosec=rng.choice([0, 999_999_999, 2 ** 32 - 1]))
        msgs.append(js(names, arr(), arr(), stamp=stamp))
    replayed, counts = [], inputs.InputCounts()
    for m in msgs:
        try:
            replayed.append(inputs.decode_joint_state(m))
        except inputs.InputError as exc:
            counts.add(exc)
    buf = JointStateBuffer()
    for m in msgs:
        buf.append(m)
    batch = buf.take()
    live = list(zip(batch.t.tolist(), batch.theta.tolist(), batch.wheel.tolist(),
                    batch.theta_dot.tolist()))
    assert len(live) == len(replayed) > 100
    assert all(a[:2] == b[:2] and a[3] == b[3] for a, b in zip(live, replayed))
    assert buf.layout == counts.counts['joint_state_layout'] > 100
    assert buf.malformed == counts.counts['joint_state_nonfinite'] > 10
    pipe = AnalysisPipeline()
    pipe.on_status(inputs.decode_status(status_msg()))
    for sample in replayed:
        out = pipe.on_joint_state(*sample)
        # Finite energies unless theta_dot**2 overflows (such a value is not published).
        assert np.isfinite(out['kinetic']) or abs(sample[3]) > 1e150


def test_fuzz_impacts(sim):
    """Every field set to a nasty value, lengths cut and padded: refused or analysed."""
    rng = random.Random(88)
    pipe = AnalysisPipeline()
    counts = inputs.InputCounts()
    accepted = 0
    for i in range(2000):
        imp = sim.impacts[i % len(sim.impacts)]
        msg = impact_msg(imp, **{f: rng.choice(NASTY) for f in rng.sample(
            wire.IMPACT_FIELDS, rng.choice([0, 1, 1, 2, 3]))})
        cut = rng.random()
        if cut < 0.1:
            msg.position = msg.position[:rng.randrange(len(msg.position))]
        elif cut < 0.15:
            msg.name = msg.name * 10
            msg.position = msg.position * 10
        try:
            record = inputs.decode_impact(msg)
        except inputs.InputError as exc:
            counts.add(exc)
            continue
        accepted += 1
        # None only where the closed forms overflow (l = 1e308 passes WheelParams): counted.
        pipe.on_impact(record)
    assert accepted - pipe.rejected > 200 and pipe.rejected < 0.1 * accepted
    assert counts.counts['malformed_impact'] > 100 and counts.counts['invalid_impact'] > 100


@pytest.mark.parametrize('field,value', [
    ('alpha', 5.0), ('alpha', 0.0), ('alpha_next', math.pi / 2), ('phi', 1.5),
    ('gravity', -9.81), ('leg_length', 0.0), ('mass', -1.0), ('gravity_next', 0.0),
    ('period', -0.1), ('time', -1.0), ('step', -1.0), ('step', 2.0 ** 60),
    ('run_id', 2.0 ** 60), ('theta_dot_minus', 1e400)])
def test_physically_invalid_impacts_are_refused(sim, field, value):
    """The same validation as the parameters (WheelParams), plus state and index ranges."""
    with pytest.raises(inputs.InputError) as info:
        inputs.decode_impact(impact_msg(sim.impacts[3], **{field: value}))
    assert info.value.key in ('invalid_impact', 'malformed_impact')
    assert field.replace('_next', '') in str(info.value) or 'non-finite' in str(info.value)


def test_fuzz_status():
    """Any text in any key: only InputError; an accepted status never breaks the pipeline."""
    rng = random.Random(888)
    pipe = AnalysisPipeline()
    seen = set()
    for _ in range(3000):
        keys = rng.sample(inputs.STATUS_NUMBERS + ('model', 'paused', 'reason', 'junk'),
                          rng.randrange(1, 5))
        msg = status_msg(**{k: rng.choice(NASTY_TEXT) for k in keys})
        try:
            status = inputs.decode_status(msg)
        except inputs.InputError as exc:
            seen.add(exc.key)
            continue
        pipe.on_status(status)
    assert seen == {'malformed_status', 'invalid_status'}
    for text in NASTY_TEXT:  # the pipeline itself survives undecoded values too
        pipe.on_status({'run_id': text, 'time': text, 'alpha': text})


@pytest.mark.parametrize('run_id', ['inf', '1e400', 'nan', '-1', '2e60', '1.5'])
def test_status_run_id_overflow_is_refused(run_id):
    with pytest.raises(inputs.InputError) as info:
        inputs.decode_status(status_msg(run_id=run_id))
    assert info.value.key == 'malformed_status' and 'run_id' in str(info.value)


# -- loss --------------------------------------------------------------------

def _grid(rate, k0, k1):
    return np.arange(k0, k1) / rate


def test_loss_detector_counts_each_gap_exactly():
    det = GridLossDetector()
    stamps = np.concatenate([_grid(100, 0, 50), _grid(100, 53, 80), _grid(100, 180, 200)])
    det.feed(stamps[:60])
    det.feed(stamps[60:])
    det.flush()
    assert (det.missing, det.gap_count) == (3 + 100, 2)  # k = 50..52 and 80..179
    assert [g.missing for g in det.gaps] == [3, 100]
    # A publish_rate change (to 20 Hz, then 1000 Hz) and a reset are not losses.
    det2 = GridLossDetector()
    t_last = 0.49
    for batch in (_grid(100, 0, 50), t_last + np.arange(1, 30) / 20,
                  t_last + 29 / 20 + np.arange(1, 100) / 1000, _grid(100, 0, 10)):
        det2.feed(batch)
    det2.flush()
    assert det2.missing == 0


def test_pipeline_reports_loss_and_incomplete_stance(sim):
    """Samples dropped in-process: counted in total and per gap, the stance marked, sink told."""
    events = []

    class Sink:
        def log_joint_states(self, *a):
            pass

        def log_impact(self, *a):
            pass

        def log_event(self, t, text, level='INFO'):
            events.append(text)

        def log_sample_loss(self, t, missing, total):
            events.append(('loss', missing, total))

    pipe = AnalysisPipeline(sink=Sink())
    rate = 1000.0
    imp = sim.impacts
    kept = 0
    for k in range(int(imp[5].time * rate)):
        t = k / rate
        if k % 700 in range(10, 17):  # 7 lost every 700 samples
            continue
        pipe.on_joint_state(t, 0.1, 0.1, 1.0)
        kept += 1
        for i in imp:
            if i.time <= t < i.time + 1 / rate:
                pipe.on_impact(ImpactRecord(impact=i, mass=1.0, leg_length=1.0,
                                            gravity=9.81, model=MODEL, run_id=RUN_ID))
    total = int(imp[5].time * rate)
    expected = total - kept
    assert pipe.loss.missing == expected and pipe.loss.gap_count == expected // 7
    assert [e for e in events if isinstance(e, tuple)][-1] == ('loss', 7, expected)
    assert pipe.stances_incomplete >= 1
    assert any('is incomplete' in e for e in events if isinstance(e, str))


# -- memory ------------------------------------------------------------------

def test_pipeline_memory_is_bounded(sim):
    """Thousands of impacts and segments: the kept history stops growing (documented bounds)."""
    pipe = AnalysisPipeline()
    base = sim.impacts

    def feed(n0, n1):
        for n in range(n0, n1):
            i = base[n % len(base)]
            imp = hybrid.Impact(**{**i.__dict__, 'step': n + 1, 'time': 10.0 * n + i.time})
            # a parameter change every 3 impacts: a new segment each time
            mass = 1.0 + (n // 3) % 100
            pipe.on_impact(ImpactRecord(impact=imp, mass=mass, leg_length=1.0,
                                        gravity=9.81, model=MODEL, run_id=RUN_ID))
    feed(0, 4000)
    tracemalloc.start()
    feed(4000, 8000)  # every kept segment and impact replaced once: the level is reached
    mid = tracemalloc.get_traced_memory()[0]
    feed(8000, 12000)
    end = tracemalloc.get_traced_memory()[0]
    tracemalloc.stop()
    assert len(pipe._times) == MAX_IMPACT_HISTORY
    assert len(pipe.summaries()) == MAX_SEGMENTS and pipe.analyzer.segments > 3000
    assert end - mid < 200_000, (mid, end)  # 4000 more impacts: < 50 B each (was ~600 B)


# -- bags ----------------------------------------------------------------------

def _record(op, body):
    return bytes([op]) + struct.pack('<Q', len(body)) + body


def _text(x):
    b = x.encode()
    return struct.pack('<I', len(b)) + b


def write_bomb(path, declared=None, size=2 ** 30):
    """Write a ~33 kB MCAP whose one zstd chunk expands to ``size`` bytes of zeros."""
    from backports import zstd
    comp = zstd.ZstdCompressor()
    block = b'\0' * 2 ** 20
    data = b''.join([comp.compress(block) for _ in range(size // 2 ** 20)] + [comp.flush()])
    chunk = _record(0x06, struct.pack('<QQQI', 0, 1, size if declared is None else declared, 0)
                    + _text('zstd') + struct.pack('<Q', len(data)) + data)
    with open(path, 'wb') as f:
        f.write(b'\x89MCAP0\r\n' + _record(0x01, _text('ros2') + _text('x')) + chunk
                + _record(0x0F, struct.pack('<I', 0))
                + _record(0x02, struct.pack('<QQI', 0, 0, 0)) + b'\x89MCAP0\r\n')
    return os.path.getsize(path)


def write_recursive(path, truncate=False):
    from mcap.writer import CompressionType, Writer
    sep = b'=' * 80 + b'\n'
    text = (b'std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\n'
            b'float64[] effort\nsensor_msgs/JointState child\n' + sep
            + b'MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n' + sep
            + b'MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n')
    with open(path, 'wb') as f:
        w = Writer(f, compression=CompressionType.NONE)
        w.start('ros2', 'x')
        sid = w.register_schema('sensor_msgs/msg/JointState', 'ros2msg', text)
        cid = w.register_channel(topics.IMPACT.name, 'cdr', sid)
        w.add_message(cid, log_time=1, data=b'\0\1\0\0' + b'\0' * 16, publish_time=1)
        w.finish()
    if truncate:
        data = open(path, 'rb').read()
        open(path, 'wb').write(data[:-40])


def _replay(bag, tmp_path):
    start = time.monotonic()
    proc = subprocess.run([sys.executable, '-m', 'rimless_ros.cli.main', 'replay', str(bag),
                           '--rrd', str(tmp_path / 'out.rrd'), '--quiet'],
                          capture_output=True, text=True, timeout=120)
    return proc, time.monotonic() - start


@pytest.mark.parametrize('declared', [None, 2 ** 20, 1000])
def test_decompression_bomb_is_refused(tmp_path, declared):
    bag = tmp_path / 'bomb.mcap'
    assert write_bomb(bag, declared) < 40_000
    proc, seconds = _replay(bag, tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and 'decompression bomb' in proc.stderr
    assert seconds < 30.0  # about 2 s here, mostly the interpreter start-up
    assert not (tmp_path / 'out.rrd').exists()


@pytest.mark.parametrize('truncate', [False, True])
def test_recursive_message_definition_exit_2(tmp_path, truncate):
    bag = tmp_path / 'rec.mcap'
    write_recursive(bag, truncate)
    proc, seconds = _replay(bag, tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert 'recursive' in proc.stderr and 'Traceback' not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and seconds < 30.0


def test_replay_counts_refused_messages_like_live(tmp_path, sim):
    """A bag with a bad latched status, NaN joint states and invalid impacts: counted."""
    from rimless_ros.bags.writer import BagWriter
    from rimless_ros.bags.replay import replay_bag
    from rosbags.typesys import get_typestore, Stores
    store = get_typestore(Stores.ROS2_HUMBLE)
    msgs = store.types
    JS, DS, KV = (msgs['sensor_msgs/msg/JointState'], msgs['diagnostic_msgs/msg/DiagnosticStatus'],
                  msgs['diagnostic_msgs/msg/KeyValue'])
    Header, Time = msgs['std_msgs/msg/Header'], msgs['builtin_interfaces/msg/Time']

    def jsm(t, names, pos, vel):
        s, n = wire.seconds_to_stamp_fields(t)
        return JS(header=Header(stamp=Time(sec=s, nanosec=n), frame_id=''), name=names,
                  position=np.array(pos, dtype=float), velocity=np.array(vel, dtype=float),
                  effort=np.array([], dtype=float))

    def st(**kw):
        m = status_msg(**kw)
        return DS(level=0, name='x', message=m.message, hardware_id='',
                  values=[KV(key=v.key, value=v.value) for v in m.values])
    path = tmp_path / 'bag'
    w = BagWriter(str(path))
    ns = 1
    try:
        def put(topic, msgtype, msg):
            nonlocal ns
            if not w.has_topic(topic):
                w.add_topic(topic, msgtype)
            w.write(topic, store.serialize_cdr(msg, msgtype), ns)
            ns += 1
        put(topics.STATUS.name, topics.MSG_DIAGNOSTIC_STATUS, st(run_id='1e400'))
        put(topics.STATUS.name, topics.MSG_DIAGNOSTIC_STATUS, st(gravity='-1'))
        put(topics.STATUS.name, topics.MSG_DIAGNOSTIC_STATUS, st())
        for k in range(50):
            if k not in (20, 21, 22):
                put(topics.JOINT_STATES.name, topics.MSG_JOINT_STATE,
                    jsm(k / 100, ['stance_leg', 'wheel'], [0.1, 0.1], [1.0, 1.0]))
        put(topics.JOINT_STATES.name, topics.MSG_JOINT_STATE,
            jsm(0.5, ['stance_leg', 'wheel'], [math.nan, 0.1], [1.0, 1.0]))
        put(topics.JOINT_STATES.name, topics.MSG_JOINT_STATE, jsm(0.5, ['elbow'], [1.0], [1.0]))
        for n, imp in enumerate(sim.impacts[:10]):
            m = impact_msg(imp, alpha=5.0) if n == 4 else impact_msg(imp)
            put(topics.IMPACT.name, topics.MSG_JOINT_STATE,
                JS(header=Header(stamp=Time(sec=0, nanosec=0), frame_id=''), name=m.name,
                   position=np.array(m.position), velocity=np.array([], dtype=float),
                   effort=np.array([], dtype=float)))
    finally:
        w.close()
    result = replay_bag(str(path))
    assert result.refused == {'joint_state_layout': 1, 'joint_state_nonfinite': 1,
                              'malformed_impact': 0, 'invalid_impact': 1,
                              'malformed_status': 1, 'invalid_status': 1}
    assert (result.samples_missing, result.sample_gaps) == (3, 1)
    assert result.impacts == 9 and result.summary()['refused']['invalid_impact'] == 1


# -- live nodes ----------------------------------------------------------------

def _counters(tn, node_name='analyzer', pred=lambda c: True):
    from diagnostic_msgs.msg import DiagnosticArray
    got = []
    sub = tn.node.create_subscription(
        DiagnosticArray, topics.DIAGNOSTICS.name,
        lambda m: got.extend({kv.key: kv.value for kv in s.values} for s in m.status
                             if s.name == 'rimless analyzer joint states'), 10)
    try:
        tn.spin_until(lambda: got and pred(got[-1]), TIMEOUT, f'{node_name} /diagnostics')
    finally:
        tn.node.destroy_subscription(sub)
    return got[-1]


def _analyzer(params=None):
    return ros_helpers.NodeProcess(ros_helpers.executable_command('rimless_analyzer')
                                   + ros_helpers.ros_args(params))


@pytest.mark.ros
def test_latched_bad_status_and_negative_clock_do_not_kill_the_analyzer():
    """A latched status with run_id 1e400 (and a /clock with sec < 0): alive, also restarted."""
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
    from rosgraph_msgs.msg import Clock
    with ros_helpers.TestNode('adversary') as tn:
        pub = tn.node.create_publisher(DiagnosticStatus, topics.STATUS.name,
                                       topics.STATUS.qos())
        clock = tn.node.create_publisher(Clock, topics.CLOCK.name, topics.CLOCK.qos())
        bad = DiagnosticStatus(message='walking', values=[
            KeyValue(key=k.key, value=k.value) for k in status_msg(run_id='1e400').values])
        pub.publish(bad)  # latched: every (re)started analyzer receives it
        for attempt in range(2):
            with _analyzer() as proc:
                c = _counters(tn, pred=lambda c: int(c['malformed_status']) >= 1)
                tn.wait_for_subscribers(clock)
                neg = Clock()
                neg.clock.sec = -5
                clock.publish(neg)
                c = _counters(tn, pred=lambda c: int(c['callback_errors']) >= 1)
                assert proc.poll() is None, proc.output()
                assert int(c['malformed_status']) == 1
                rc = proc.stop(signal.SIGINT)
                assert rc == 0 and 'Traceback' not in proc.stderr, proc.output()


@pytest.mark.ros
def test_sigstop_loss_is_counted_exactly():
    """Analyzer stopped 3 s at 1 kHz, real time: the grid holes equal the samples missed."""
    sim_params = {'publish_rate': 1000.0, 'real_time_factor': 1.0}
    with ros_helpers.TestNode('loss_test') as tn, \
            ros_helpers.start_node('rimless_simulator', sim_params) as sim_proc, \
            _analyzer({'energy_publish_rate': 10.0}) as proc:
        _counters(tn, pred=lambda c: int(c['received']) > 500)
        os.kill(proc.pid, signal.SIGSTOP)
        try:
            time.sleep(3.0)  # the stall itself, not a synchronisation
        finally:
            os.kill(proc.pid, signal.SIGCONT)
        c = _counters(tn, pred=lambda c: int(c['samples_missing']) > 0
                      and int(c['stances_incomplete']) >= 1)
        from std_srvs.srv import SetBool
        client = tn.node.create_client(SetBool, '/simulator/pause')
        assert tn.call(client, SetBool.Request(data=True)).success
        last = {}

        def settled(c):  # two diagnostics in a row with the same count: all delivered
            done = int(c['buffered']) == 0 and c['received'] == last.get('received')
            last.update(c)
            return done
        c = _counters(tn, pred=settled)
        # 3000 samples due during the stall; DDS holds at most about 1100 of them.
        assert 1000 <= int(c['samples_missing']) <= 4500, c
        assert int(c['sample_gaps']) >= 1 and 'samples before' in c['last_gap']
        assert int(c['stances_incomplete']) >= 1
        assert proc.poll() is None and sim_proc.poll() is None


@pytest.mark.ros
@pytest.mark.parametrize('params', [
    {'publish_rate': 1e-300, 'real_time_factor': 1.0},
    {'publish_rate': 100.0, 'real_time_factor': 1e-300},
    {'publish_rate': 1e-300, 'real_time_factor': 0.0, 'burst_limit': 100000},
    {'publish_rate': 10000.0, 'real_time_factor': 0.0, 'burst_limit': 100000},
    {'publish_rate': 10000.0, 'real_time_factor': 1e6, 'burst_limit': 100000},
])
def test_simulator_answers_within_100_ms(params):
    """Extreme documented values run, and services/parameter calls answer within 100 ms."""
    from std_srvs.srv import SetBool
    with ros_helpers.TestNode('latency_test') as tn, \
            ros_helpers.start_node('rimless_simulator', params) as proc:
        client = tn.node.create_client(SetBool, '/simulator/pause')
        tn.wait_for_service(client, TIMEOUT)
        tn.spin_for(1.0)  # let it run (and learn its tick cost)
        latencies = []
        for k in range(6):
            start = time.monotonic()
            if k % 2:
                ros_helpers.get_parameters(tn, 'simulator', ['alpha'])
            else:
                assert tn.call(client, SetBool.Request(data=False)).success
            latencies.append(time.monotonic() - start)
        assert proc.poll() is None, proc.output()
        # Median: one call can meet a scheduler hiccup of the shared 2-core machine.
        assert sorted(latencies)[len(latencies) // 2] < 0.1, (latencies, os.getloadavg())
        assert 'Traceback' not in proc.stderr


def test_schedule_bounds_ticks_at_extreme_rates():
    """1e-300 rates give a finite timer period; bursts fit TICK_BUDGET; one spike is ignored."""
    from rimless_ros.ros import sample_schedule as ss
    for rate, rtf in ((1e-300, 1.0), (100.0, 1e-300), (1e-300, 1e-300), (1e4, 1e6)):
        period = ss.SampleSchedule(rate, rtf, 10).tick_period()
        assert ss.TICK_PERIOD <= period <= ss.MAX_TICK_PERIOD
    s = ss.SampleSchedule(1e4, 0.0, 100000)
    assert s.burst() == ss.FIRST_BURST  # before any measurement
    s.record_tick(100, 100 * 20e-6)  # 20 us per sample
    assert s.burst() == int(ss.TICK_BUDGET / (100 * 20e-6 / 100))
    s.record_tick(1, 0.5)  # one descheduled tick
    assert s.burst() == int(ss.TICK_BUDGET / (100 * 20e-6 / 100))
    assert ss.SampleSchedule(1e4, 0.0, 10).burst() == 10  # the default is untouched
    s.record_tick(1, 1e9)
    assert s.burst() >= 1


# ---------------------------------------------------------------------------
# a publish that DDS refuses (rmw 'cannot publish data' under load)
# ---------------------------------------------------------------------------

@pytest.mark.ros
def test_simulator_survives_refused_publishes():
    """Every publish of /joint_states and /rimless/impact fails: the simulator goes on, counts."""
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from rimless_ros.ros.simulator_node import SimulatorNode
    context = Context()
    rclpy.init(args=[], context=context)
    node = SimulatorNode(context=context, parameter_overrides=[
        Parameter('real_time_factor', value=0.0), Parameter('publish_rate', value=100.0)])

    class Refuses:
        def publish(self, msg):
            raise RuntimeError('Failed to publish: cannot publish data')

    try:
        node._pub_js = node._pub_impact = Refuses()
        steps = node._sim.step_index
        for _ in range(5):
            st = node._sim.stance
            node._advance(st.t_end + 1e-9, math.floor((st.t_end + 1e-9) * 100.0))
        assert node._sim.step_index == steps + 5  # the walk went on
        # every refused message counted: 5 impacts and each grid sample up to the last one
        samples = math.floor(node._run.sim_time * 100.0) + 1
        assert node._publish_failures == 5 + samples
    finally:
        node.destroy_node()
        context.try_shutdown()

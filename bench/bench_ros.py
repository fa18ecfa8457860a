"""
ROS benchmark of the simulator -> analyzer pipeline (a script, not a test).

1. Throughput at max speed (real_time_factor 0): /joint_states samples the
   analyzer analysed per second (its 'analysed' counter on /diagnostics,
   read once it has drained, over the wall time between resume and pause),
   next to a raw rclpy JointState publisher -> subscriber pair (separate
   processes) measured in the same run; the ratio, the share of published
   samples the analyzer received, and the impacts it lost (must be 0).
2. Real time (publish_rate 200 Hz, real_time_factor 1): CPU share of each
   node (/proc/<pid>/stat utime + stime over wall time) and the stamp error:
   lag = receive time (time.monotonic() in this process) - header.stamp (sim
   time) of the same sample; its median is the constant offset (clock origin
   + transport latency) and is removed.  std is taken around the mean, p99/max
   of |lag - median|; drift = median lag of the last 50 samples minus that of
   the first 50 (sim time falling behind wall time shows as positive drift).
   The lag includes this process's own receive path (DDS + executor), so it
   bounds the simulator's timing error from above; a reference 200 Hz rclpy
   timer publisher stamped at publish, measured the same way, shows the floor.

The load average (1 min) is printed before and after: other processes on the
machine inflate the jitter.

Run: ROS_DOMAIN_ID=<n> .venv/bin/python bench/bench_ros.py (loopback-only profile forced)
"""

import argparse
import json
import os
import statistics
import sys
import time

from rimless_ros.cli.processes import Child, node_command, ros_param_args, stop_all
from rimless_ros.ros import dds_profile
from rimless_ros.ros import topics
from rimless_ros.ros import wire

DURATION = 8.0
TIMEOUT = 30.0
REAL_TIME_RATE = 200.0
REFERENCE_TOPIC = '/rimless_bench/reference'


def _clk_tck():
    return os.sysconf(os.sysconf_names['SC_CLK_TCK'])


def cpu_seconds(pid):
    """Return utime + stime [s] of ``pid`` from /proc/<pid>/stat."""
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / _clk_tck()


# -- raw pair (sub-modes of this script) -----------------------------------

def raw_publisher(duration):
    """Publish JointState in a tight loop for ``duration`` s once matched."""
    import rclpy
    from sensor_msgs.msg import JointState
    rclpy.init()
    node = rclpy.create_node('raw_pub')
    pub = node.create_publisher(JointState, '/raw_joint_states', topics.JOINT_STATES.qos())
    deadline = time.monotonic() + TIMEOUT
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    end = time.monotonic() + duration
    k = 0
    while time.monotonic() < end:
        pub.publish(wire.build_joint_state(k / 100.0, 0.1, 0.2, 0.3))
        k += 1
    print(json.dumps({'sent': k}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def raw_subscriber(duration):
    """Count /raw_joint_states for ``duration`` s after the first message."""
    import rclpy
    from sensor_msgs.msg import JointState
    rclpy.init()
    node = rclpy.create_node('raw_sub')
    count = [0, None]

    def on_msg(msg):
        count[0] += 1
        if count[1] is None:
            count[1] = time.monotonic()
    node.create_subscription(JointState, '/raw_joint_states', on_msg, 10)
    deadline = time.monotonic() + TIMEOUT
    while (count[1] is None or time.monotonic() < count[1] + duration) and (
            time.monotonic() < deadline + duration):
        rclpy.spin_once(node, timeout_sec=0.05)
    print(json.dumps({'received': count[0], 'rate': count[0] / duration}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def reference_publisher(duration):
    """
    Publish /rimless_bench/reference JointState from a plain 200 Hz steady rclpy timer.

    Stamp = time.monotonic() at publish: the receiver's lag is then the receive
    path alone, the floor of what the real-time measurement can resolve.
    """
    import rclpy
    from rclpy.clock import Clock, ClockType
    from sensor_msgs.msg import JointState
    rclpy.init()
    node = rclpy.create_node('rimless_bench_reference')
    pub = node.create_publisher(JointState, REFERENCE_TOPIC, topics.JOINT_STATES.qos())

    def tick():
        pub.publish(wire.build_joint_state(time.monotonic(), 0.1, 0.2, 0.3))
    node.create_timer(1.0 / REAL_TIME_RATE, tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
    end = time.monotonic() + TIMEOUT + duration + 10.0
    try:
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def _self_cmd(mode, duration):
    return [sys.executable, os.path.abspath(__file__), mode, '--duration', str(duration)]


def measure_raw(duration):
    sub = Child('raw_sub', _self_cmd('--raw-sub', duration))
    pub = Child('raw_pub', _self_cmd('--raw-pub', duration))
    try:
        sub.proc.wait(timeout=TIMEOUT + 2 * duration)
        pub.proc.wait(timeout=TIMEOUT)
        sub._out.seek(0)
        return json.loads(sub._out.read().decode().strip().splitlines()[-1])
    finally:
        stop_all([sub, pub])


# -- the pipeline ----------------------------------------------------------

class Bench:
    """A client node for the pipeline measurements."""

    def __init__(self):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        rclpy.init()
        self.rclpy = rclpy
        self.node = rclpy.create_node('rimless_bench')
        self.ex = SingleThreadedExecutor()
        self.ex.add_node(self.node)

    def spin_until(self, pred, timeout, what):
        deadline = time.monotonic() + timeout
        while not pred():
            if time.monotonic() > deadline:
                raise RuntimeError(f'timed out waiting for {what}')
            self.ex.spin_once(timeout_sec=0.02)

    def call(self, client, request):
        self.spin_until(client.service_is_ready, TIMEOUT, client.srv_name)
        fut = client.call_async(request)
        self.spin_until(fut.done, TIMEOUT, client.srv_name)
        return fut.result()

    def close(self):
        self.node.destroy_node()
        self.rclpy.try_shutdown()


def start_pipeline(sim_params):
    sim = Child('rimless_simulator', node_command('rimless_simulator',
                                                  'rimless_ros.ros.simulator_node')
                + ros_param_args(dict(sim_params, start_paused=True)))
    ana = Child('rimless_analyzer', node_command('rimless_analyzer',
                                                 'rimless_ros.ros.analyzer_node')
                + ros_param_args({'use_sim_time': True}))
    return sim, ana


COUNTERS = 'rimless analyzer joint states'
"""Name of the analyzer's /diagnostics status with its joint-state counters."""


def measure_pipeline_max(b, duration, burst):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from std_srvs.srv import SetBool, Trigger
    sim, ana = start_pipeline({'real_time_factor': 0.0, 'burst_limit': burst})
    try:
        got = {'counters': [], 'status': None}

        def on_diag(msg):
            for s in msg.status:
                if s.name == COUNTERS:
                    got['counters'].append({kv.key: kv.value for kv in s.values})
        sub = b.node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS.name, on_diag,
                                         topics.DIAGNOSTICS.qos())
        st = b.node.create_subscription(DiagnosticStatus, topics.STATUS.name,
                                        lambda m: got.__setitem__('status', wire.parse_status(m)),
                                        topics.STATUS.qos())
        b.spin_until(lambda: got['counters'] and st.get_publisher_count() >= 1
                     and b.node.count_subscribers(topics.JOINT_STATES.name) >= 1,
                     TIMEOUT, 'pipeline')
        pause = b.node.create_client(SetBool, '/simulator/pause')
        summary = b.node.create_client(Trigger, '/analyzer/summary')
        b.call(pause, SetBool.Request(data=False))
        t0 = time.monotonic()
        c0 = {p.name: cpu_seconds(p.pid) for p in (sim, ana)}
        b.spin_until(lambda: time.monotonic() > t0 + duration, duration + 5, 'run')
        cpu = {k: (cpu_seconds(p.pid) - c0[k]) / (time.monotonic() - t0) for k, p in
               (('rimless_simulator', sim), ('rimless_analyzer', ana))}
        b.call(pause, SetBool.Request(data=True))
        wall = time.monotonic() - t0
        b.spin_until(lambda: got['status'] and got['status']['paused'] == 'True', TIMEOUT,
                     'paused')
        steps = int(got['status']['step'])
        sim_time = float(got['status']['time'])
        # Wait for the analyzer to drain, then compare its impacts with the simulator's.
        analysed = 0
        deadline = time.monotonic() + TIMEOUT
        while time.monotonic() < deadline:
            segs = json.loads(b.call(summary, Trigger.Request()).message or '[]')
            analysed = sum(s['impacts'] for s in segs)
            gaps = sum(s.get('gap_before') or 0 for s in segs)
            if analysed >= steps:
                break
            poll_end = time.monotonic() + 0.2
            b.spin_until(lambda: time.monotonic() > poll_end, 1.0, 'poll')
        # Paused: the counters stop; two equal ones in a row (1 Hz) are final.
        n0 = len(got['counters'])
        b.spin_until(lambda: len(got['counters']) >= n0 + 2
                     and got['counters'][-1] == got['counters'][-2], TIMEOUT, 'counters')
        counters = got['counters'][-1]
        published = round(sim_time * 100.0) + 1
        b.node.destroy_subscription(sub)
        b.node.destroy_subscription(st)
        return {'received_rate': int(counters['analysed']) / wall, 'published': published,
                'received_share': int(counters['received']) / published,
                'energy_rate': int(counters['energy_messages']) / wall,
                'published_rate': published / wall, 'steps': steps, 'analysed': analysed,
                'lost': steps - analysed, 'gaps': gaps, 'cpu': cpu}
    finally:
        stop_all([sim, ana])


def lag_statistics(lags, wall):
    """Return rate, jitter std/p99/max [ms] and drift [ms] of lags [s] (first 10 dropped)."""
    rel = lags[10:]
    base = statistics.median(rel)
    dev = sorted(abs(x - base) * 1e3 for x in rel)
    return {'samples': len(rel), 'rate': len(rel) / wall,
            'jitter_std_ms': statistics.pstdev(rel) * 1e3,
            'jitter_p99_ms': dev[int(0.99 * (len(dev) - 1))], 'jitter_max_ms': dev[-1],
            'drift_ms': (statistics.median(rel[-50:]) - statistics.median(rel[:50])) * 1e3}


def collect_lags(b, topic, duration, ready, start=None):
    """Collect receive-minus-stamp lags [s] on ``topic`` for ``duration`` s -> (lags, wall)."""
    from sensor_msgs.msg import JointState
    lags = []
    sub = b.node.create_subscription(
        JointState, topic,
        lambda m: lags.append(time.monotonic() - wire.stamp_to_seconds(m.header.stamp)), 100)
    try:
        b.spin_until(lambda: sub.get_publisher_count() >= 1 and ready(), TIMEOUT, topic)
        if start is not None:
            start()
        b.spin_until(lambda: len(lags) > 10, TIMEOUT, 'first samples')
        t0 = time.monotonic()
        b.spin_until(lambda: time.monotonic() > t0 + duration, duration + 5, 'run')
        return lags, time.monotonic() - t0
    finally:
        b.node.destroy_subscription(sub)


def measure_reference(b, duration):
    ref = Child('reference', _self_cmd('--ref-pub', duration))
    try:
        lags, wall = collect_lags(b, REFERENCE_TOPIC, duration, lambda: True)
        return lag_statistics(lags, wall)
    finally:
        stop_all([ref])


def measure_real_time(b, duration):
    from std_srvs.srv import SetBool
    sim, ana = start_pipeline({'real_time_factor': 1.0, 'publish_rate': REAL_TIME_RATE})
    try:
        pause = b.node.create_client(SetBool, '/simulator/pause')
        c0 = {}

        def start():
            b.call(pause, SetBool.Request(data=False))
            c0.update({p.name: (cpu_seconds(p.pid), time.monotonic()) for p in (sim, ana)})
        lags, wall = collect_lags(
            b, topics.JOINT_STATES.name, duration,
            lambda: b.node.count_subscribers(topics.JOINT_STATES.name) >= 2, start)
        out = lag_statistics(lags, wall)
        out['cpu'] = {p.name: (cpu_seconds(p.pid) - c0[p.name][0])
                      / (time.monotonic() - c0[p.name][1]) for p in (sim, ana)}
        return out
    finally:
        stop_all([sim, ana])


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--raw-pub', action='store_true', help=argparse.SUPPRESS)
    parser.add_argument('--raw-sub', action='store_true', help=argparse.SUPPRESS)
    parser.add_argument('--ref-pub', action='store_true', help=argparse.SUPPRESS)
    parser.add_argument('--duration', type=float, default=DURATION)
    parser.add_argument('--burst', type=int, action='append', default=None,
                        help='burst_limit values to measure (default: the parameter default)')
    parser.add_argument('--real-time-only', action='store_true',
                        help='skip the raw pair and the max-speed cases')
    args = parser.parse_args()
    os.environ.update(dds_profile.ros_env(os.environ))  # loopback-only, children too
    os.environ.pop('ROS_STATIC_PEERS', None)
    if args.raw_pub:
        return raw_publisher(args.duration)
    if args.raw_sub:
        return raw_subscriber(args.duration)
    if args.ref_pub:
        return reference_publisher(args.duration)
    from rimless_ros.ros.parameters import SPECS
    load_before = os.getloadavg()[0]
    raw = None if args.real_time_only else measure_raw(args.duration)
    b = Bench()
    try:
        rows = [] if args.real_time_only else [
            (burst, measure_pipeline_max(b, args.duration, burst))
            for burst in (args.burst or [SPECS['burst_limit'].default])]
        rt = measure_real_time(b, args.duration)
        ref = measure_reference(b, args.duration)
    finally:
        b.close()
    load_after = os.getloadavg()[0]
    print(f'load average (1 min; {os.cpu_count()} cores): {load_before:.2f} before, '
          f'{load_after:.2f} after')
    if raw is not None:
        print_max(raw, rows)
    print()
    print('real time (publish_rate 200 Hz, real_time_factor 1); reference = a plain 200 Hz '
          'rclpy timer publisher stamped at publish (the floor of the measurement):')
    print('| source | samples/s | sim CPU | analyzer CPU | jitter std [ms] | jitter p99 [ms] | '
          'jitter max [ms] | drift over run [ms] |')
    print('|---|---|---|---|---|---|---|---|')
    for name, r in (('simulator', rt), ('reference', ref)):
        cpu = r.get('cpu', {})
        sim_cpu = f'{cpu["rimless_simulator"]:.1%}' if cpu else '-'
        ana_cpu = f'{cpu["rimless_analyzer"]:.1%}' if cpu else '-'
        print(f'| {name} | {r["rate"]:.1f} | {sim_cpu} | {ana_cpu} | '
              f'{r["jitter_std_ms"]:.3f} | {r["jitter_p99_ms"]:.3f} | '
              f'{r["jitter_max_ms"]:.3f} | {r["drift_ms"]:.2f} |')
    return 0


def print_max(raw, rows):
    """Print the raw pair and the max-speed table."""
    print(f'raw rclpy JointState pub -> sub: {raw["rate"]:.0f} msg/s received')
    print('| burst_limit | sim published [msg/s] | analyzer processed [msg/s] | ratio to raw '
          '| received / published | energy msgs [msg/s] | impacts | lost | sim CPU '
          '| analyzer CPU |')
    print('|---|---|---|---|---|---|---|---|---|---|')
    for burst, r in rows:
        print(f'| {burst} | {r["published_rate"]:.0f} | {r["received_rate"]:.0f} | '
              f'{r["received_rate"] / raw["rate"]:.2f} | {r["received_share"]:.3f} | '
              f'{r["energy_rate"]:.0f} | {r["steps"]} | {r["lost"]} '
              f'(gaps {r["gaps"]}) | {r["cpu"]["rimless_simulator"]:.0%} | '
              f'{r["cpu"]["rimless_analyzer"]:.0%} |')


if __name__ == '__main__':
    sys.exit(main())

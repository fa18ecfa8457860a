"""
DDS discovery on loopback: time to the first match with and without the loopback profile.

A script, not a test.  Per configuration and run (fresh processes each time):

1. a subscriber process creates its node and a reliable std_msgs/Float64
   subscription and says READY;
2. ``gap`` seconds later (``--gaps``, default 0 and 1 s: processes that come up
   together, and one that comes up after the other's initial announcements
   ended, as the demo's nodes under load) a publisher process starts: t0 just
   before ``rclpy.init`` (the participant), t_created after ``create_publisher``;
   it publishes every 5 ms and notes t_matched when ``get_subscription_count() >= 1``;
3. the subscriber notes the arrival of its first message.

All times are ``time.monotonic()`` (CLOCK_MONOTONIC, one clock for all
processes of the host).  Printed per configuration, min / median / max over
the runs: ``match`` = t_matched - t_created (publisher created -> subscriber
matched), ``first`` = first message - t_created, ``init`` = t_created - t0.

Configurations: ``localhost`` = no profile, ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
(the previous default); ``profile`` = config/fastdds_loopback.xml as shipped;
variants of the profile (VARIANTS: other initial announcements ``count`` x
``period``, periodic ``leaseAnnouncement``, no shared memory) and
``fastdds-default`` = the profile without its discovery timing (Fast DDS's
5 x 0.1 s, then every 3 s).  The 1-min load average is printed next to each row.

Run: ROS_DOMAIN_ID=<n> .venv/bin/python bench/bench_discovery.py [--runs 10] [--only NAME]
"""

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET

from rimless_ros.ros import dds_profile

TIMEOUT = 30.0
TOPIC = '/rimless_bench/discovery'
NS = 'http://www.eprosima.com'
VARIANTS = {
    'fastdds-default (5 x 0.1 s, 3 s)': (None, None, None),
    '40 x 0.01 s': (40, 0.01, None),
    'lease announcement 0.5 s': (None, None, 0.5),
    '30 x 0.1 s, lease announcement 1 s': (30, 0.1, 1.0),
    '30 x 0.1 s, no SHM': (30, 0.1, None, False),
}
"""Profile variants: (initial announcements count, period [s], lease announcement [s],
shared memory)."""


def _child_sub():
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64
    rclpy.init()
    node = rclpy.create_node('bench_discovery_sub')
    got = []
    node.create_subscription(Float64, TOPIC, lambda msg: got.append(time.monotonic()),
                             QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    print('READY', flush=True)
    deadline = time.monotonic() + TIMEOUT
    while not got and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.01)
    print(json.dumps({'first': got[0] if got else None}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def _child_pub():
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64
    t0 = time.monotonic()
    rclpy.init()
    node = rclpy.create_node('bench_discovery_pub')
    pub = node.create_publisher(Float64, TOPIC,
                                QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    t_created = time.monotonic()
    t_matched = None
    deadline = t_created + TIMEOUT
    while time.monotonic() < deadline:  # until the parent stops us
        if t_matched is None and pub.get_subscription_count() >= 1:
            t_matched = time.monotonic()
            print(json.dumps({'t0': t0, 'created': t_created, 'matched': t_matched}), flush=True)
        pub.publish(Float64(data=1.0))
        time.sleep(0.005)
    node.destroy_node()
    rclpy.try_shutdown()


def _start(mode, env, err):
    return subprocess.Popen(
        [sys.executable, os.path.abspath(__file__), '--child', mode], env=env,
        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=err, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def _stop(proc):
    try:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        pass
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()


def _read_json(proc):
    line = proc.stdout.readline()
    return json.loads(line) if line.strip() else None


def _fail(what, err):
    err.seek(0)
    tail = [line for line in err.read().decode('utf-8', 'replace').splitlines() if line.strip()]
    print(f'  run failed: {what}' + (f' ({tail[-1]})' if tail else ''), file=sys.stderr)


def one_run(env, gap):
    """
    Return (init, match, first) [s] of one subscriber/publisher pair (None on failure).

    The publisher starts ``gap`` [s] after the subscriber is ready.
    """
    pub = None
    with tempfile.TemporaryFile() as err:
        sub = _start('sub', env, err)
        try:
            if sub.stdout.readline().strip() != 'READY':
                return _fail('subscriber not ready', err)
            time.sleep(gap)  # the scenario: the second process comes up this much later
            pub = _start('pub', env, err)
            times = _read_json(pub)
            if not times:
                return _fail(f'publisher unmatched after {TIMEOUT:g} s', err)
            first = _read_json(sub)
            if not first or first['first'] is None:
                return _fail(f'no message after {TIMEOUT:g} s', err)
            return (times['created'] - times['t0'], times['matched'] - times['created'],
                    first['first'] - times['created'])
        finally:
            for proc in (pub, sub):
                if proc is not None:
                    _stop(proc)


def _duration(parent, tag, seconds):
    elem = ET.SubElement(parent, f'{{{NS}}}{tag}')
    ET.SubElement(elem, f'{{{NS}}}sec').text = str(int(seconds))
    ET.SubElement(elem, f'{{{NS}}}nanosec').text = str(round((seconds % 1) * 1e9))


def profile_variant(path, count, period, lease_announcement=None, shm=True):
    """
    Write a copy of the profile with other discovery timing or without shared memory.

    ``count`` x ``period`` [s] initial announcements (count None: Fast DDS's
    default), ``lease_announcement`` [s] the periodic announcement (None: default 3 s),
    ``shm`` False: UDP on loopback only.
    """
    ET.register_namespace('', NS)
    tree = ET.parse(dds_profile.profile_path())
    rtps = tree.getroot().find(f'.//{{{NS}}}participant/{{{NS}}}rtps')
    if not shm:
        user = rtps.find(f'{{{NS}}}userTransports')
        for tid in list(user):
            if 'shm' in tid.text:
                user.remove(tid)
    builtin = rtps.find(f'{{{NS}}}builtin')
    disc = builtin.find(f'{{{NS}}}discovery_config')
    if disc is not None:
        builtin.remove(disc)
    disc = ET.SubElement(builtin, f'{{{NS}}}discovery_config')
    if lease_announcement is not None:
        _duration(disc, 'leaseAnnouncement', lease_announcement)
    if count is not None:
        ann = ET.SubElement(disc, f'{{{NS}}}initialAnnouncements')
        ET.SubElement(ann, f'{{{NS}}}count').text = str(count)
        _duration(ann, 'period', period)
    tree.write(path, xml_declaration=True, encoding='UTF-8')
    return path


def configurations(tmp):
    """Yield (name, environment) of each configuration; variant profiles go to ``tmp``."""
    base = dict(os.environ, PYTHONUNBUFFERED='1')
    localhost = dict(base, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    for key in dds_profile.PROFILE_VARS + ('ROS_STATIC_PEERS',):
        localhost.pop(key, None)
    yield 'localhost (no profile)', localhost
    yield 'profile (shipped)', dds_profile.ros_env(base)
    for k, (name, timing) in enumerate(VARIANTS.items()):
        env = dds_profile.ros_env(base)
        path = profile_variant(os.path.join(tmp, f'variant{k}.xml'), *timing)
        for key in dds_profile.PROFILE_VARS:
            if key in env:
                env[key] = path
        yield 'profile ' + name, env


def _fmt(values):
    if not values:
        return '-'
    return (f'{min(values):6.3f} {statistics.median(values):6.3f} {max(values):6.3f}')


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--runs', type=int, default=10)
    parser.add_argument('--gaps', type=float, nargs='+', default=[0.0, 1.0],
                        help='seconds between subscriber ready and publisher start')
    parser.add_argument('--only', action='append', default=[],
                        help='run only configurations whose name contains this (repeatable)')
    parser.add_argument('--child', choices=('sub', 'pub'))
    args = parser.parse_args()
    if args.child == 'sub':
        return _child_sub()
    if args.child == 'pub':
        return _child_pub()
    print(f'{args.runs} runs per configuration; times [s] min median max')
    print(f'{"configuration":38s} {"gap":>4s} {"load":>5s} | {"init":^20s} | '
          f'{"match":^20s} | {"first message":^20s} | failed')
    with tempfile.TemporaryDirectory(prefix='rimless-bench-discovery-') as tmp:
        for name, env in configurations(tmp):
            if args.only and not any(text in name for text in args.only):
                continue
            for gap in args.gaps:
                load = os.getloadavg()[0]
                rows = [one_run(env, gap) for _ in range(args.runs)]
                ok = [r for r in rows if r is not None]
                print(f'{name:38s} {gap:4.1f} {load:5.2f} | {_fmt([r[0] for r in ok])} | '
                      f'{_fmt([r[1] for r in ok])} | {_fmt([r[2] for r in ok])} | '
                      f'{len(rows) - len(ok)}', flush=True)


if __name__ == '__main__':
    sys.exit(main())

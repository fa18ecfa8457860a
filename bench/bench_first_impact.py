"""
``rimless demo``: wall time from start to the first analysed impact (a script, not a test).

Per run (fresh processes each time): this script's own node subscribes
``/rimless/analysis/summary`` (the analyzer's per-impact result) and is up
before the run starts; t0 = ``time.monotonic()`` just before ``rimless demo
--steps N`` is started; the first summary message received (step 1, else
the run is flagged) ends the measurement.  The demo then finishes its run
and must print its table (exit status 0).  Printed: min / median / max over
the runs of start -> first analysed impact (runs whose first summary seen is
not step 1 are left out: this node matched the analyzer late), the demo's
whole wall time, and
in the same run the reference ``python -c "import rclpy, numpy, scipy.special"``
(the start-up floor of any of the three Python processes), with the 1-min
load average before each run.

Run: ROS_DOMAIN_ID=<n> .venv/bin/python bench/bench_first_impact.py [--runs 10]
"""

import argparse
import os
import statistics
import subprocess
import sys
import time

from rimless_ros.ros import dds_profile
from rimless_ros.ros import topics

TIMEOUT = 60.0


def _rimless():
    path = os.path.join(os.path.dirname(sys.executable), 'rimless')
    return [path] if os.path.isfile(path) else [sys.executable, '-m', 'rimless_ros.cli.main']


def reference_start():
    """Return the wall time [s] of ``python -c "import rclpy, numpy, scipy.special"``."""
    t0 = time.monotonic()
    subprocess.run([sys.executable, '-c', 'import rclpy, numpy, scipy.special'], check=True)
    return time.monotonic() - t0


def one_run(steps):
    """
    Return (first analysed impact [s], its step, demo wall [s], table printed).

    This script's participant is created with the demo's (a new context per
    run): a participant that came up long before discovers the new ones only
    at its next announcement, and would see the first impacts late.
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from diagnostic_msgs.msg import DiagnosticStatus
    seen = []

    def on_summary(msg):
        if not seen:
            values = {kv.key: kv.value for kv in msg.values}
            seen.append((time.monotonic(), values.get('step')))
    t0 = time.monotonic()
    demo = subprocess.Popen(_rimless() + ['demo', '--steps', str(steps)],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                            stdin=subprocess.DEVNULL, text=True)
    context = Context()
    rclpy.init(context=context)
    node = None
    try:
        executor = SingleThreadedExecutor(context=context)
        node = rclpy.create_node('rimless_bench_first_impact', context=context)
        executor.add_node(node)
        node.create_subscription(DiagnosticStatus, topics.ANALYSIS_SUMMARY.name, on_summary,
                                 topics.ANALYSIS_SUMMARY.qos())
        while demo.poll() is None and time.monotonic() < t0 + TIMEOUT:
            executor.spin_once(timeout_sec=0.002)
        out = demo.communicate(timeout=TIMEOUT)[0]
    finally:
        if demo.poll() is None:
            demo.kill()
            demo.wait()
        if node is not None:
            node.destroy_node()
        context.try_shutdown()
    wall = time.monotonic() - t0
    ok = demo.returncode == 0 and 'segment 0' in out and 'eigenvalue' in out
    if not seen:
        return None, None, wall, ok
    return seen[0][0] - t0, seen[0][1], wall, ok


def _fmt(values):
    return (f'{min(values):.3f} / {statistics.median(values):.3f} / {max(values):.3f}'
            if values else '-')


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--runs', type=int, default=10)
    parser.add_argument('--steps', type=int, default=50,
                        help='--steps of the demo (50, its default)')
    args = parser.parse_args()
    os.environ.update(dds_profile.ros_env(os.environ))  # the demo's own profile
    os.environ.pop('ROS_STATIC_PEERS', None)
    import rclpy  # noqa: F401 - imported before the runs, not during the first one
    from diagnostic_msgs.msg import DiagnosticStatus  # noqa: F401
    firsts, walls, refs = [], [], []
    print('| run | load | reference start [s] | first analysed impact [s] | step | '
          'demo wall [s] | table ok |')
    print('|---|---|---|---|---|---|---|')
    for k in range(args.runs):
        load = os.getloadavg()[0]
        ref = reference_start()
        first, step, wall, ok = one_run(args.steps)
        refs.append(ref)
        walls.append(wall)
        if first is not None and step == '1':
            firsts.append(first)
        shown = '-' if first is None else f'{first:.3f}'
        print(f'| {k + 1} | {load:.2f} | {ref:.3f} | {shown} | {step} | {wall:.3f} | '
              f'{"yes" if ok else "NO"} |', flush=True)
    print(f'\nmin / median / max over {args.runs} runs: first analysed impact '
          f'{_fmt(firsts)} s (target median <= 1.5 s; {len(firsts)} runs saw step 1 first); '
          f'demo wall {_fmt(walls)} s; reference start {_fmt(refs)} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""
``rimless demo`` fails when a node does not stop cleanly: its outputs may be incomplete.

The analyzer closes its .rrd last, at its shutdown; one that is killed (it did
not exit within the stop timeouts) leaves a recording without its end (no RRD
footer), and the demo must not then report success.  Real child processes, no
ROS node: one exits 0 on SIGINT, one ignores SIGINT and SIGTERM and is killed.
"""

import argparse
import functools
import signal
import sys
import time

import pytest
from rimless_ros.cli import demo
from rimless_ros.ros import processes
from rimless_ros.ros.processes import Child

CLEAN = 'import time\ntry:\n    time.sleep(60)\nexcept KeyboardInterrupt:\n    pass\n'
STUBBORN = ('import pathlib, signal, sys, time\n'
            'signal.signal(signal.SIGINT, signal.SIG_IGN)\n'
            'signal.signal(signal.SIGTERM, signal.SIG_IGN)\n'
            'pathlib.Path(sys.argv[1]).touch()\n'
            'time.sleep(60)\n')


class _Proc:
    def __init__(self, returncode):
        self.returncode = returncode


class _Done:
    def __init__(self, name, returncode):
        self.name, self.proc = name, _Proc(returncode)


def test_unclean_exit_names_the_node_and_the_recording():
    """Exit 0 is clean; a kill or a status names the node, and the .rrd if it is the analyzer's."""
    assert demo.unclean_exit([_Done('rimless_simulator', 0), _Done('rimless_analyzer', 0)],
                             'a.rrd') is None
    text = demo.unclean_exit([_Done('rimless_simulator', 0),
                              _Done('rimless_analyzer', -signal.SIGKILL)], 'a.rrd')
    assert text == ('rimless_analyzer was killed by SIGKILL when the demo stopped it; '
                    'the recording a.rrd may be incomplete')
    text = demo.unclean_exit([_Done('rimless_simulator', 1)], 'a.rrd')
    assert text == 'rimless_simulator exited with status 1 when the demo stopped it'
    assert demo.unclean_exit([_Done('rimless_analyzer', -200)], None) == (
        'rimless_analyzer was killed by signal 200 when the demo stopped it')


def test_demo_run_fails_when_the_analyzer_is_killed(monkeypatch, capsys, tmp_path):
    """run(): the stop escalates to SIGKILL on a stubborn analyzer; DemoError, not success."""
    children = []
    ready = tmp_path / 'handlers_set'

    def start(args, max_steps):
        children.append(Child('rimless_simulator', [sys.executable, '-c', CLEAN]))
        children.append(Child('rimless_analyzer',
                              [sys.executable, '-c', STUBBORN, str(ready)]))
        return children

    def drive(args, changes, kids, terrain):
        # The stubborn child has set its handlers before the demo stops it.
        deadline = time.monotonic() + 30.0
        while not ready.exists():
            assert time.monotonic() < deadline, 'the stubborn child did not start'
            time.sleep(0.01)
        return [], {}

    from rimless_ros.ros import demo_driver
    monkeypatch.setattr(demo, '_start_children', start)
    monkeypatch.setattr(demo, '_validate', lambda args: [])
    monkeypatch.setattr(demo_driver, 'drive', drive)
    monkeypatch.setattr(demo, 'stop_all', functools.partial(processes.stop_all, timeout=0.5))
    args = argparse.Namespace(steps=5, rrd='walk.rrd', json=False)
    monkeypatch.setattr(demo.terrain_demo, 'enabled', lambda a: False)
    with pytest.raises(demo.DemoError) as err:
        demo.run(args)
    assert str(err.value) == ('rimless_analyzer was killed by SIGKILL when the demo stopped '
                              'it; the recording walk.rrd may be incomplete')
    assert [c.proc.returncode for c in children] == [0, -signal.SIGKILL]
    assert capsys.readouterr().out == ''  # no table: the run is not reported as done

"""
The process helpers of the tests are the package's (rimless_ros.cli.processes), no DDS.

``ros_helpers.NodeProcess`` is a :class:`rimless_ros.cli.processes.Child`; the
``ros_processes`` fixture stops what it started with ``processes.stop_all``.
The children here are plain Python processes, so no ROS is involved.
"""

import signal
import sys
import time

from rimless_ros.cli import processes
import ros_helpers

IGNORE_SIGINT = ('import signal, sys, time\n'
                 'signal.signal(signal.SIGINT, signal.SIG_IGN)\n'
                 'print("ready", flush=True)\n'
                 'time.sleep(60)\n')


def _wait_for_output(proc, text, timeout=30.0):
    ros_helpers.wait_until(lambda: text in proc.stdout, timeout, f'{text!r} on stdout')


def test_node_process_is_the_package_child():
    assert issubclass(ros_helpers.NodeProcess, processes.Child)
    assert ros_helpers.executable_command('rimless_simulator') == processes.node_command(
        'rimless_simulator', 'rimless_ros.ros.simulator_node')
    assert ros_helpers.console_module('rimless') == 'rimless_ros.cli.main'


def test_stop_escalates_to_sigterm_and_keeps_the_output():
    """A child that ignores SIGINT is ended by SIGTERM; its output survives the close."""
    with ros_helpers.NodeProcess([sys.executable, '-c', IGNORE_SIGINT]) as proc:
        _wait_for_output(proc, 'ready')
        start = time.monotonic()
        code = proc.stop(signal.SIGINT, timeout=1.0)
    assert code == -signal.SIGTERM
    assert time.monotonic() - start < 10.0
    assert proc.stdout == 'ready\n' and proc.returncode == code


def test_ros_processes_fixture_stops_everything(ros_processes):
    """stop_all: SIGINT to all; a child ignoring it gets SIGTERM; output stays readable."""
    polite = ros_processes.command([sys.executable, '-c',
                                    'import time; print("up", flush=True); time.sleep(60)'])
    stubborn = ros_processes.command([sys.executable, '-c', IGNORE_SIGINT])
    _wait_for_output(polite, 'up')
    _wait_for_output(stubborn, 'ready')
    processes.stop_all(ros_processes.started, timeout=2.0)
    assert polite.poll() is not None and stubborn.poll() == -signal.SIGTERM
    assert polite.stdout == 'up\n' and 'KeyboardInterrupt' in polite.stderr
    ros_processes.stop_all()  # the fixture's teardown again: idempotent


def test_rimless_cli_fixture_runs_the_command(rimless_cli):
    proc = rimless_cli('theory', '--alpha', 0.5, '--phi', 0.1, '--json')
    assert proc.returncode == 0 and proc.stdout.startswith('{'), proc.stderr

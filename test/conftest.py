"""
Session-wide safety net: keep every ROS process of the tests on this host.

Even a bare ``pytest`` (without ``make test``) gets the loopback-only DDS
profile (forced: rimless_ros.ros.dds_profile.ros_env, docs/network.md; it drops
ROS_STATIC_PEERS), a random ROS domain for the session, a
private ROS log dir and an ament index that points at the running
interpreter's prefix.  ROS_DOMAIN_ID, ROS_LOG_DIR and AMENT_PREFIX_PATH are
kept when already set.  This runs at import time, i.e. before any test module
can import ``rclpy``; child processes inherit ``os.environ``.

Fixtures (the processes are started and stopped with the package's own
helpers, :mod:`rimless_ros.ros.processes`, through ``ros_helpers``):

* ``rimless_cli`` -- ``rimless_cli('theory', '--json')`` runs the ``rimless``
  command to completion and returns the ``subprocess.CompletedProcess``;
* ``ros_processes`` -- ``ros_processes.node('rimless_simulator', {'alpha': 0.4})``
  or ``ros_processes.command(['rimless', 'record', ...])`` start a
  :class:`ros_helpers.NodeProcess`; every one still running at the end of the
  test is stopped by ``processes.stop_all`` (SIGINT to all, then SIGTERM, SIGKILL).

A test without the ``ros`` marker cannot start a node, in the test process or
in a child (:func:`nodes_only_in_ros_tests`), so ``make test-fast``
(``-m "not ros and not slow"``) starts none.

The markers (``linter``, ``ros``, ``slow``) are registered in setup.cfg, and
setup.cfg's ``pythonpath = test`` makes ``ros_helpers``/``rrd_reader`` importable.
"""

import errno
import io
import os
import random
import sys
import tempfile
from typing import Any, Dict, Iterator, List, Optional, Sequence

import pytest

from rimless_ros.output import files
from rimless_ros.ros import dds_profile  # pure: no rclpy

os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(1, 100)))
if not os.environ.get('ROS_LOG_DIR'):
    os.environ['ROS_LOG_DIR'] = tempfile.mkdtemp(prefix='rimless-roslog-')
if not os.environ.get('AMENT_PREFIX_PATH'):
    os.environ['AMENT_PREFIX_PATH'] = sys.prefix
# Never let a test node discover (or be reached by) other hosts: loopback-only profile.
_loopback = dds_profile.ros_env(os.environ)
for _key in set(os.environ) - set(_loopback):
    del os.environ[_key]
os.environ.update(_loopback)


def pytest_report_header(config):
    """Show the ROS isolation settings in the pytest header."""
    keys = ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'FASTDDS_DEFAULT_PROFILES_FILE', 'ROS_DOMAIN_ID',
            'ROS_LOG_DIR',
            'AMENT_PREFIX_PATH')
    return ['ros env: ' + ' '.join('%s=%s' % (k, os.environ.get(k)) for k in keys)]


class RosProcesses:
    """Starts node executables and commands; :meth:`stop_all` ends every one still running."""

    def __init__(self) -> None:
        """Start with no process."""
        self.started: List[Any] = []

    def node(self, executable: str, params: Optional[Dict[str, Any]] = None,
             **kwargs: Any) -> Any:
        """Start console script ``executable`` with ``-p`` parameters (ros_helpers.start_node)."""
        import ros_helpers
        proc = ros_helpers.start_node(executable, params, **kwargs)
        self.started.append(proc)
        return proc

    def command(self, command: Sequence[str], env: Optional[Dict[str, str]] = None) -> Any:
        """Start ``command``; a first word ``rimless*`` is the console script of this install."""
        import ros_helpers
        command = list(command)
        if command and command[0].startswith('rimless') and os.sep not in command[0]:
            command = ros_helpers.executable_command(command[0]) + command[1:]
        proc = ros_helpers.NodeProcess(command, env=env)
        self.started.append(proc)
        return proc

    def stop_all(self) -> None:
        """Stop every started process in parallel (processes.stop_all), keeping the output."""
        from rimless_ros.ros.processes import stop_all
        stop_all(self.started)


NO_NODE_DOMAIN = '250'
"""ROS_DOMAIN_ID of a test without the ``ros`` marker: beyond Fast DDS's 232, so any node
that test starts, here or in a child process (which inherits it), fails to start."""


@pytest.fixture(autouse=True)
def nodes_only_in_ros_tests(request: Any, monkeypatch: Any) -> None:
    """Make a test without the ``ros`` marker fail if it starts a ROS node."""
    if request.node.get_closest_marker('ros') is not None:
        return
    monkeypatch.setenv('ROS_DOMAIN_ID', NO_NODE_DOMAIN)
    node_module = sys.modules.get('rclpy.node')
    if node_module is not None:
        def refuse(*args: Any, **kwargs: Any) -> None:
            raise AssertionError('this test starts a ROS node: mark it with @pytest.mark.ros')
        monkeypatch.setattr(node_module.Node, '__init__', refuse)


@pytest.fixture
def rimless_cli():
    """Return ``run(*args, timeout=120, cwd=None, env=None)``: the ``rimless`` command."""
    import ros_helpers
    return ros_helpers.run_rimless


@pytest.fixture
def ros_processes() -> Iterator[RosProcesses]:
    """Yield a :class:`RosProcesses`; every process it started is stopped afterwards."""
    processes = RosProcesses()
    try:
        yield processes
    finally:
        processes.stop_all()


class _FullDisk(io.FileIO):
    """A file whose disk fills after ``room`` bytes: the rest of a write fails with ENOSPC."""

    room = 0

    def write(self, data):
        with memoryview(data) as view:
            n = min(len(view), _FullDisk.room)
            _FullDisk.room -= n
            if n == 0:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            return super().write(view[:n])


@pytest.fixture
def full_disk(monkeypatch):
    """
    Make ``files.replacing``'s files fill up after a given number of bytes.

    Returns the file class: set its ``room`` [bytes] (test_sweep_output.py,
    test_figures_full_disk.py).
    """
    real_fdopen = os.fdopen

    def fdopen(fd, mode='r', *args, **kwargs):
        if mode != 'wb':
            return real_fdopen(fd, mode, *args, **kwargs)
        return io.BufferedWriter(_FullDisk(fd, 'wb'))
    monkeypatch.setattr(files.os, 'fdopen', fdopen)
    return _FullDisk

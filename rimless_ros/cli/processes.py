"""
Start and stop the node executables as child processes (demo, benchmarks).

The children get the loopback-only DDS environment
(:func:`rimless_ros.ros.dds_profile.ros_env`, docs/network.md: the project never
discovers other hosts, and no other host reaches the children) and write their output to temporary
files, so a full pipe can never block them.  :meth:`Child.stop` sends
SIGINT, waits, then escalates to SIGTERM and SIGKILL: nothing is left behind.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from typing import Dict, List, Optional, Sequence

from rimless_ros.ros import dds_profile

STOP_TIMEOUT = 10.0
"""Seconds a child gets to exit after SIGINT (and again after SIGTERM)."""


def node_command(executable: str, module: str) -> List[str]:
    """
    Return the command of console script ``executable``.

    The script next to ``sys.executable`` (the venv's bin) is used when it
    exists, else ``python -m module``.
    """
    path = os.path.join(os.path.dirname(sys.executable), executable)
    if os.path.isfile(path) and os.access(path, os.X_OK):
        return [path]
    return [sys.executable, '-m', module]


def child_env(extra: Optional[Dict[str, str]] = None) -> Dict[str, str]:
    """Return the environment of a ROS child: loopback-only DDS profile, unbuffered output."""
    env = dds_profile.ros_env(os.environ)
    env['PYTHONUNBUFFERED'] = '1'
    if extra:
        env.update(extra)
    return env


def ros_param_args(params: Dict[str, object]) -> List[str]:
    """Return ``--ros-args -p name:=value ...`` (floats keep their decimal point)."""
    out = ['--ros-args']
    for key, value in params.items():
        if isinstance(value, bool):
            text = 'true' if value else 'false'
        elif isinstance(value, float):
            text = repr(value)
        else:
            text = str(value)
        out += ['-p', f'{key}:={text}']
    return out


class Child:
    """One child process with its output in temporary files."""

    def __init__(self, name: str, command: Sequence[str],
                 env: Optional[Dict[str, str]] = None) -> None:
        """Start ``command``; ``name`` is used in messages."""
        self.name = name
        self.command = list(command)
        self._out = tempfile.TemporaryFile()
        self._err = tempfile.TemporaryFile()
        self.proc = subprocess.Popen(self.command, env=child_env(env), stdin=subprocess.DEVNULL,
                                     stdout=self._out, stderr=self._err)
        self.pid = self.proc.pid

    def poll(self) -> Optional[int]:
        """Return the exit status, or None while running."""
        return self.proc.poll()

    def stderr_tail(self, lines: int = 1) -> str:
        """Return the last ``lines`` non-empty lines of the child's stderr."""
        if self._err.closed:
            return ''
        self._err.flush()
        self._err.seek(0)
        text = self._err.read().decode('utf-8', 'replace')
        tail = [line for line in text.splitlines() if line.strip()][-lines:]
        return '\n'.join(tail)

    def stop(self, timeout: float = STOP_TIMEOUT,
             signals: Sequence[int] = (signal.SIGINT, signal.SIGTERM)) -> int:
        """
        Send ``signals`` in turn, ``timeout`` [s] each, then SIGKILL; return the status.

        The SIGKILL is in a ``finally``: even an exception while waiting (a
        KeyboardInterrupt) leaves no child behind.
        """
        try:
            for sig in signals:
                if self.proc.poll() is not None:
                    break
                try:
                    self.proc.send_signal(sig)
                    self.proc.wait(timeout=timeout)
                except subprocess.TimeoutExpired:
                    continue
                except OSError:
                    break  # already gone
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait()
        return self.proc.wait()

    def close(self, timeout: float = STOP_TIMEOUT,
              signals: Sequence[int] = (signal.SIGINT, signal.SIGTERM)) -> None:
        """Stop the child (if needed, see :meth:`stop`) and drop its output files."""
        try:
            self.stop(timeout, signals)
        finally:
            self._out.close()
            self._err.close()


def stop_all(children: Sequence[Child], timeout: float = STOP_TIMEOUT) -> None:
    """
    Stop every child: SIGINT to all (they shut down in parallel), then escalate.

    The children share one ``timeout`` [s] after SIGINT; a child still running
    then gets SIGTERM (``timeout`` again) and SIGKILL.  Each child is stopped
    in its own guard, so an exception (e.g. a KeyboardInterrupt) while
    waiting for one still stops all the others; the first one is re-raised.
    """
    error: Optional[BaseException] = None
    try:
        for child in children:
            if child.poll() is None:
                try:
                    child.proc.send_signal(signal.SIGINT)
                except OSError:
                    pass
        deadline = time.monotonic() + timeout
        for child in children:
            try:
                child.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
    except BaseException as exc:  # noqa: B902 - re-raised below, after the escalation
        error = exc
    for child in children:
        try:
            child.close(timeout, signals=(signal.SIGTERM,))
        except BaseException as exc:  # noqa: B902 - every child is stopped first
            error = error or exc
    if error is not None:
        raise error

"""
The real ``ros2`` command-line tools in the tests: found or set up once per session.

Where the tools come from (:func:`find_tools`, first match wins):

1. a distro's ``ros2`` on ``PATH`` (outside this checkout): used as it is, in the
   environment of the test run; if ``ros2 pkg prefix rimless_ros`` does not find the
   package, it is built with the distro's colcon into a temporary install space;
2. ``$RIMLESS_ROS2CLI_ENV``: the ``env.sh`` of an earlier run of the shared setup script
   (saves its ~20-70 s when running the tests repeatedly);
3. ``../shared/tools/ros2cli/setup.sh`` beside the checkout (or ``$RIMLESS_ROS2CLI_SETUP``,
   e.g. from a git worktree elsewhere), run once per session with ``WORK`` in a temporary
   directory.  It pip-installs ros2cli, launch and launch_ros
   into the checkout's Kilted ``.venv`` and builds the package with colcon, so it is run
   only when the tests run on that venv; under ``.venv-jazzy`` the tools would run the
   nodes on Kilted again, so those tests are skipped there with that reason;
4. otherwise every test that needs the tools is skipped, with the reason.

A setup script that exists but fails is an error, not a skip.

Every command gets the environment of ``env.sh`` (or the distro's) plus the session's
``ROS_DOMAIN_ID``, a private ``ROS_LOG_DIR`` and ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``.
The ``ros2`` daemon of the session's domain is stopped at the start and at the end of the
session.  Long-running commands (:class:`Background`) get their own process group with
SIGINT at its default action (a background job of a non-interactive shell inherits SIGINT
ignored), so that a test can press Ctrl-C the way a terminal does (SIGINT to the whole
group) or signal one process; :meth:`Background.kill` (in ``finally``) kills what is left.
"""

from __future__ import annotations

import atexit
from dataclasses import dataclass
import os
from pathlib import Path
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from typing import Callable, Dict, List, Optional, Sequence, Tuple, Union

import psutil
import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
SESSION_ENV = dict(os.environ)
"""The environment when this module is imported (collection time), the base of every
command's.  The tools may be set up from inside a test (test_launch_file.py), whose
monkeypatched variables must not reach them: conftest gives a test without the ``ros``
marker a ROS_DOMAIN_ID (250) on which no participant can start."""
SETUP_OVERRIDE = 'RIMLESS_ROS2CLI_SETUP'
SHARED_SETUP = Path(os.environ.get(SETUP_OVERRIDE)
                    or REPO.parent / 'shared' / 'tools' / 'ros2cli' / 'setup.sh')
ENV_OVERRIDE = 'RIMLESS_ROS2CLI_ENV'
SETUP_TIMEOUT = 900.0
"""Seconds the shared setup script may take (pip and colcon on a loaded CI machine)."""
COMMAND_TIMEOUT = 60.0
"""Seconds a short ``ros2`` command may take (Python start-up, discovery, a reply)."""
DISCOVERY_TIMEOUT = 30.0
"""Seconds to retry a graph query until it shows what a test waits for."""
STOP_TIMEOUT = 30.0
"""Seconds a stopped process (group) gets to exit before it is killed."""


@dataclass
class Result:
    """Exit status and output of one finished command."""

    args: List[str]
    returncode: Optional[int]
    stdout: str
    stderr: str
    elapsed: float
    timed_out: bool = False

    @property
    def output(self) -> str:
        """Return stdout and stderr together (ros2 prints failures on stderr)."""
        return self.stdout + self.stderr

    def describe(self) -> str:
        """Return the command, its exit status and its output, for assertion messages."""
        status = 'timed out' if self.timed_out else f'exit {self.returncode}'
        return (f'$ {" ".join(self.args)}  ({status}, {self.elapsed:.1f} s)\n'
                f'--- stdout\n{self.stdout}--- stderr\n{self.stderr}')


def _default_sigint() -> None:
    """Child pre-exec: SIGINT at its default action (a terminal's Ctrl-C must work)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _live(proc: psutil.Process) -> bool:
    try:
        return proc.status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def group_members(pgid: int) -> List[psutil.Process]:
    """Return the live (non-zombie) processes of process group ``pgid``."""
    members = []
    for proc in psutil.process_iter():
        try:
            if os.getpgid(proc.pid) == pgid and _live(proc):
                members.append(proc)
        except (ProcessLookupError, psutil.NoSuchProcess):
            continue
    return members


def pid_alive(pid: int) -> bool:
    """Return True if process ``pid`` exists and is not a zombie."""
    try:
        return _live(psutil.Process(pid))
    except psutil.NoSuchProcess:
        return False


class Background:
    """A long-running command in its own process group, output in a temporary file."""

    def __init__(self, args: Sequence[str], env: Dict[str, str], cwd: Path,
                 name: str = 'ros2') -> None:
        """Start ``args`` (group leader = the command; SIGINT default; no stdin)."""
        self.args = list(args)
        self._log = tempfile.NamedTemporaryFile(prefix=f'rimless-{name}-', suffix='.log',
                                                delete=False)
        self.started = time.monotonic()
        self.proc = subprocess.Popen(
            self.args, env=env, cwd=str(cwd), stdin=subprocess.DEVNULL, stdout=self._log,
            stderr=subprocess.STDOUT, start_new_session=True, preexec_fn=_default_sigint)
        self.pid = self.proc.pid
        self.pgid = self.pid

    def output(self) -> str:
        """Return everything the command printed so far (stdout and stderr)."""
        with open(self._log.name, errors='replace') as f:
            return f.read()

    def wait_for_output(self, pattern: str, timeout: float = DISCOVERY_TIMEOUT,
                        count: int = 1) -> List[re.Match]:
        """Wait until regex ``pattern`` matched ``count`` times; return the matches."""
        deadline = time.monotonic() + timeout
        while True:
            matches = list(re.finditer(pattern, self.output(), re.MULTILINE))
            if len(matches) >= count:
                return matches
            if self.proc.poll() is not None or time.monotonic() > deadline:
                raise AssertionError(
                    f'{pattern!r} not printed {count} times within {timeout:g} s by '
                    f'{" ".join(self.args)} (exit {self.proc.poll()}):\n{self.output()}')
            time.sleep(0.1)

    def descendants(self) -> List[int]:
        """Return the PIDs of the command's child processes (recursively)."""
        try:
            return [p.pid for p in psutil.Process(self.pid).children(recursive=True)]
        except psutil.NoSuchProcess:
            return []

    def interrupt_group(self) -> None:
        """Press Ctrl-C as a terminal does: SIGINT to every process of the group."""
        os.killpg(self.pgid, signal.SIGINT)

    def interrupt(self) -> None:
        """``kill -INT <pid>``: SIGINT to the command only."""
        os.kill(self.pid, signal.SIGINT)

    def wait(self, timeout: float = STOP_TIMEOUT) -> Optional[int]:
        """Wait for the command to exit; return its status (None if still running)."""
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return None

    def wait_group_gone(self, timeout: float = STOP_TIMEOUT) -> List[psutil.Process]:
        """Wait until no live process is left in the group; return what is left."""
        deadline = time.monotonic() + timeout
        while True:
            left = group_members(self.pgid)
            if not left or time.monotonic() > deadline:
                return left
            time.sleep(0.1)

    def kill(self) -> None:
        """Kill whatever is left of the group (SIGKILL), reap the command, drop the log."""
        for proc in group_members(self.pgid):
            try:
                proc.kill()
            except psutil.NoSuchProcess:
                pass
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()
        self._log.close()
        try:
            os.unlink(self._log.name)
        except OSError:
            pass


@dataclass
class Ros2Tools:
    """The ``ros2`` command of the session and the environment to run it in."""

    origin: str
    env: Dict[str, str]

    def run(self, *args: str, timeout: float = COMMAND_TIMEOUT, shell: bool = False) -> Result:
        """Run one command (``shell``: ``args[0]`` is a bash script) and wait for it."""
        argv = ['bash', '-c', args[0]] if shell else list(args)
        start = time.monotonic()
        proc = subprocess.Popen(argv, env=self.env, cwd=str(REPO), stdin=subprocess.DEVNULL,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                start_new_session=True, preexec_fn=_default_sigint)
        try:
            out, err = proc.communicate(timeout=timeout)
            timed_out = False
        except subprocess.TimeoutExpired:
            timed_out = True
            for member in group_members(proc.pid):
                member.kill()
            proc.kill()
            out, err = proc.communicate()
        return Result(list(argv), proc.returncode, out, err, time.monotonic() - start,
                      timed_out)

    def ros2(self, *args: str, timeout: float = COMMAND_TIMEOUT) -> Result:
        """Run ``ros2 ARGS...``."""
        return self.run('ros2', *args, timeout=timeout)

    def retry(self, args: Sequence[str], until: Callable[[Result], bool],
              timeout: float = DISCOVERY_TIMEOUT, shell: bool = False) -> Result:
        """
        Repeat a command until ``until(result)`` holds; fail with its last output.

        Graph queries can miss nodes and topics while discovery is in progress, and
        ``ros2 param``/``service`` say "Node not found" then: they are repeated, never
        preceded by a fixed sleep.
        """
        deadline = time.monotonic() + timeout
        while True:
            result = self.run(*args, shell=shell)
            if until(result):
                return result
            if time.monotonic() > deadline:
                raise AssertionError(f'no success within {timeout:g} s:\n{result.describe()}')
            time.sleep(0.3)

    def start(self, *args: str, name: str = 'ros2') -> Background:
        """Start a long-running command (see :class:`Background`)."""
        return Background(args, self.env, REPO, name)

    def package_share(self) -> Path:
        """Return ``<prefix>/share/rimless_ros`` as ``ros2 pkg prefix`` reports it."""
        result = self.ros2('pkg', 'prefix', 'rimless_ros')
        assert result.returncode == 0, result.describe()
        return Path(result.stdout.strip()) / 'share' / 'rimless_ros'


def _env_of_script(script: str, base: Dict[str, str]) -> Dict[str, str]:
    """Return the environment after ``source script`` in bash."""
    out = subprocess.run(['bash', '-c', f'source "{script}" >/dev/null && env -0'], env=base,
                         stdout=subprocess.PIPE, check=True, timeout=COMMAND_TIMEOUT).stdout
    env = {}
    for item in out.decode().split('\0'):
        if '=' in item:
            key, value = item.split('=', 1)
            env[key] = value
    env.pop('_', None)
    return env


def _isolate(env: Dict[str, str]) -> Dict[str, str]:
    """Add the session's domain, a private log dir and localhost-only discovery."""
    env = dict(env)
    env['ROS_DOMAIN_ID'] = SESSION_ENV.get('ROS_DOMAIN_ID', '0')
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.pop('ROS_STATIC_PEERS', None)
    env.pop('ROS_LOCALHOST_ONLY', None)
    env['ROS_LOG_DIR'] = tempfile.mkdtemp(prefix='rimless-ros2cli-log-')
    env['PYTHONUNBUFFERED'] = '1'
    env.pop('PYTEST_CURRENT_TEST', None)
    return env


def _temp_dir(prefix: str) -> str:
    path = tempfile.mkdtemp(prefix=prefix)
    atexit.register(shutil.rmtree, path, True)
    return path


def _distro_tools(ros2: str) -> Ros2Tools:
    """Use a distro's ``ros2``; build the package with colcon if it is not found."""
    env = dict(SESSION_ENV)
    tools = Ros2Tools(f'distro ros2 ({ros2})', _isolate(env))
    if tools.ros2('pkg', 'prefix', 'rimless_ros').returncode == 0:
        return tools
    colcon = shutil.which('colcon')
    if colcon is None:
        pytest.fail(f'{ros2} does not find rimless_ros and colcon is not on PATH')
    work = _temp_dir('rimless-ros2cli-colcon-')
    build = subprocess.run(
        [colcon, '--log-base', f'{work}/log', 'build', '--base-paths', str(REPO),
         '--build-base', f'{work}/build', '--install-base', f'{work}/install'],
        cwd=work, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        timeout=SETUP_TIMEOUT)
    if build.returncode != 0:
        pytest.fail(f'colcon build of rimless_ros failed:\n{build.stdout[-4000:]}')
    env = _env_of_script(f'{work}/install/setup.bash', env)
    return Ros2Tools(f'distro ros2 ({ros2}), package built by colcon in {work}',
                     _isolate(env))


def _shared_tools() -> Union[Ros2Tools, str]:
    """Run the shared setup script (or reuse ``$RIMLESS_ROS2CLI_ENV``)."""
    kilted_venv = REPO / '.venv'
    if Path(sys.prefix).resolve() != kilted_venv.resolve():
        return (f'the ros2 CLI tests need a distro ros2 on PATH or the shared tools, which '
                f'{SHARED_SETUP.name} installs into the Kilted venv {kilted_venv} only; this '
                f'run uses {sys.prefix} (the Jazzy suite covers the nodes with rclpy clients)')
    reuse = os.environ.get(ENV_OVERRIDE)
    if reuse:
        if not Path(reuse).is_file():
            pytest.fail(f'{ENV_OVERRIDE}={reuse} is not a file')
        return Ros2Tools(f'{ENV_OVERRIDE}={reuse}', _isolate(_env_of_script(reuse,
                                                                            dict(SESSION_ENV))))
    if not SHARED_SETUP.is_file():
        return (f'no ros2 command: no distro ros2 on PATH and no {SHARED_SETUP} '
                f'(../shared/tools/ros2cli beside the checkout)')
    work = _temp_dir('rimless-ros2cli-work-')
    env = dict(SESSION_ENV)
    env['WORK'] = work
    # The script runs the project's `make venv`; keep the make of `make test` out of it.
    for key in ('MAKEFLAGS', 'MAKELEVEL', 'MFLAGS'):
        env.pop(key, None)
    setup = subprocess.run(['bash', str(SHARED_SETUP), '', str(REPO)], env=env,
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                           timeout=SETUP_TIMEOUT)
    if setup.returncode != 0:
        pytest.fail(f'{SHARED_SETUP} failed (exit {setup.returncode}):\n'
                    f'{setup.stdout[-4000:]}')
    env_sh = Path(work) / 'env.sh'
    return Ros2Tools(f'{SHARED_SETUP} (WORK={work})',
                     _isolate(_env_of_script(str(env_sh), dict(SESSION_ENV))))


def find_tools() -> Union[Ros2Tools, str]:
    """Return the session's tools, or the reason why there are none (see the module doc)."""
    ros2 = shutil.which('ros2')
    if ros2 is not None and REPO not in Path(ros2).resolve().parents:
        return _distro_tools(ros2)
    return _shared_tools()


_SESSION: Dict[str, Union[Ros2Tools, str]] = {}


def session_tools() -> Union[Ros2Tools, str]:
    """
    Return :func:`find_tools` of this process, computed once.

    The fixture may be imported into several test modules: the setup still runs once.
    """
    if 'tools' not in _SESSION:
        tools = find_tools()
        if isinstance(tools, Ros2Tools):
            tools.ros2('daemon', 'stop')  # no daemon of an earlier run on this domain
            atexit.register(tools.ros2, 'daemon', 'stop')
        _SESSION['tools'] = tools
    return _SESSION['tools']


@pytest.fixture(scope='session')
def ros2_tools() -> Ros2Tools:
    """Session fixture: the ``ros2`` tools, or a skip naming why they are missing."""
    tools = session_tools()
    if isinstance(tools, str):
        pytest.skip(f'ros2 CLI: {tools}')
    sys.stderr.write(f'\nros2 CLI tests use {tools.origin}\n')
    yield tools
    tools.ros2('daemon', 'stop')


# ---------------------------------------------------------------------------
# rimless graph helpers shared by test_ros2cli.py and test_ros2cli_pending.py
# ---------------------------------------------------------------------------

NODE_OF_EXECUTABLE = {'rimless_simulator': '/simulator', 'rimless_analyzer': '/analyzer'}
"""Default node name of each console script."""

LAUNCH_PID = r'\[INFO\] \[(rimless_\w+)-\d+\]: process started with pid \[(\d+)\]'
"""What ros2 launch prints for every node it starts."""


LOST_REPORT = re.compile(
    r'A message was lost!!!\n\ttotal count change:\d+\n\ttotal count: \d+---\n')
"""What ``ros2 topic echo`` prints between messages when the middleware reports a loss."""


def first_message(text: str) -> Optional[Dict]:
    """Return the first message in ``ros2 topic echo`` output (YAML up to ``---``)."""
    import yaml
    text = LOST_REPORT.sub('', text)
    if '\n---' not in text:
        return None
    return yaml.safe_load(text.split('\n---', 1)[0])


def parse_echo(result: Result) -> Dict:
    """Return the first message ``ros2 topic echo`` printed; fail if there is none."""
    msg = first_message(result.stdout) if result.returncode == 0 else None
    assert msg is not None, result.describe()
    return msg


def echo_once(tools: Ros2Tools, topic: str, timeout: float = 20.0, *extra: str) -> Dict:
    """``ros2 topic echo --once --timeout T TOPIC``: the first message, parsed."""
    result = tools.ros2('topic', 'echo', '--once', '--timeout', f'{timeout:g}', topic, *extra,
                        timeout=timeout + COMMAND_TIMEOUT)
    return parse_echo(result)


def status(tools: Ros2Tools) -> Dict[str, str]:
    """Return ``/rimless/status`` (latched) as key -> value text, plus 'message'."""
    msg = echo_once(tools, '/rimless/status')
    out = {kv['key']: kv['value'] for kv in msg['values']}
    out['message'] = msg['message']
    return out


def wait_status(tools: Ros2Tools, predicate: Callable[[Dict[str, str]], bool],
                timeout: float = DISCOVERY_TIMEOUT) -> Dict[str, str]:
    """Read ``/rimless/status`` until ``predicate`` holds; return it (fail on timeout)."""
    deadline = time.monotonic() + timeout
    while True:
        current = status(tools)
        if predicate(current):
            return current
        if time.monotonic() > deadline:
            raise AssertionError(f'/rimless/status never satisfied the condition within '
                                 f'{timeout:g} s; last: {current}')
        time.sleep(0.2)


def param_get(tools: Ros2Tools, node: str, name: str) -> str:
    """Return the text after 'value is: ' of ``ros2 param get NODE NAME``."""
    result = tools.retry(['ros2', 'param', 'get', node, name],
                         until=lambda r: r.returncode == 0 and 'value is:' in r.stdout)
    return result.stdout.split('value is:', 1)[1].strip()


def wait_node(tools: Ros2Tools, node: str, name: str = 'use_sim_time',
              value: Optional[str] = None, timeout: float = DISCOVERY_TIMEOUT) -> None:
    """
    Wait until ``node`` answers ``ros2 param get`` (of ``name``, showing ``value``).

    A parameter service round trip proves a live node; ``ros2 node list`` of the daemon
    can still show a node that has just exited.
    """
    def ok(result: Result) -> bool:
        if result.returncode != 0 or 'value is:' not in result.stdout:
            return False
        return value is None or result.stdout.split('value is:', 1)[1].strip() == value
    tools.retry(['ros2', 'param', 'get', node, name], until=ok, timeout=timeout)


def start_launch(tools: Ros2Tools, *launch_args: str, shell_prefix: str = ''
                 ) -> Tuple[Background, Dict[str, int]]:
    """
    Start ``ros2 launch rimless_ros rimless.launch.py ARGS`` and wait for both nodes.

    Returns the process and {executable: pid} of its nodes.  Waits until the simulator
    answers with the launch's alpha (if given), so that a node of an earlier test cannot
    pass for it.
    """
    cmd = ['ros2', 'launch', 'rimless_ros', 'rimless.launch.py', *launch_args]
    if shell_prefix:
        launch = tools.start('bash', '-c', f'{shell_prefix}; exec {" ".join(cmd)}',
                             name='launch')
    else:
        launch = tools.start(*cmd, name='launch')
    try:
        matches = launch.wait_for_output(LAUNCH_PID, count=2)
        pids = {m.group(1): int(m.group(2)) for m in matches}
        assert set(pids) == set(NODE_OF_EXECUTABLE), launch.output()
        alpha = dict(a.split(':=', 1) for a in launch_args).get('alpha')
        wait_node(tools, '/simulator', 'alpha', None if alpha is None else repr(float(alpha)))
        wait_node(tools, '/analyzer')
    except BaseException:
        launch.kill()
        raise
    return launch, pids


def assert_stopped_cleanly(proc: Background, node_pids: Sequence[int], what: str) -> None:
    """Exit status 0, no traceback in the output, no process of the group or node left."""
    code = proc.wait()
    left = proc.wait_group_gone()
    alive = [pid for pid in node_pids if pid_alive(pid)]
    output = proc.output()
    assert code == 0, f'{what}: exit status {code}, expected 0\n{output}'
    for word in ('Traceback', 'KeyboardInterrupt'):
        assert word not in output, f'{what}: {word!r} in the output\n{output}'
    assert not alive, f'{what}: node processes {alive} still alive\n{output}'
    assert not left, f'{what}: processes left in the group: {left}\n{output}'


LATE_JOINER_SECONDS = 5.0
"""A late joiner's wait [s] in ``ros2 topic echo --once --timeout``: matching the publisher
can take ~2.6 s under load, so the tests that use it pause the publisher first and then
only a latched (transient_local) message can arrive: the condition, not a latency."""
ATTEMPTS = 2
"""Tries of an echo: only a try that prints nothing is repeated (discovery under load)."""
LOG_WARN = 30
"""rcl_interfaces/msg/Log level WARN."""


def echo_within(tools: Ros2Tools, topic: str,
                seconds: float = LATE_JOINER_SECONDS) -> Optional[Dict]:
    """
    Return the first message of ``ros2 topic echo --once --timeout SECONDS`` (or None).

    The echo's timer starts once it has created its subscription (type and QoS from
    the daemon, which has seen the publishers), so ``SECONDS`` is the late joiner's wait.
    """
    for _ in range(ATTEMPTS):
        result = tools.ros2('topic', 'echo', '--once', '--timeout', f'{seconds:g}', topic)
        assert result.returncode == 0, result.describe()
        msg = first_message(result.stdout)
        if msg is not None:
            return msg
    return None


def rosout_records(proc: Background) -> List[Tuple[int, str]]:
    """Return (level, msg) of every /rosout record a ``ros2 topic echo`` printed so far."""
    records = []
    for doc in proc.output().split('\n---\n'):
        try:
            msg = yaml.safe_load(doc)
        except yaml.YAMLError:
            continue
        if isinstance(msg, dict) and 'msg' in msg:
            records.append((msg['level'], str(msg['msg'])))
    return records


def wait_record(proc: Background, predicate: Callable[[int, str], bool], after: int,
                what: str, timeout: float = 15.0) -> Tuple[int, str]:
    """Wait for a /rosout record past index ``after`` that satisfies ``predicate``."""
    deadline = time.monotonic() + timeout
    while True:
        records = rosout_records(proc)
        found = [r for r in records[after:] if predicate(*r)]
        if found:
            return found[0]
        if time.monotonic() > deadline:
            raise AssertionError(f'no /rosout record of the simulator {what} within '
                                 f'{timeout:g} s; got {records[after:]}')
        time.sleep(0.2)

"""
Issue 11's new behaviour, driven with the real ``ros2`` tools: these tests fail today.

Each test states the behaviour the issue asks for ("Outcomes"); they pass once it is
implemented (then the lead merges them into test_ros2cli.py):

* a terminal's Ctrl-C of ``ros2 launch`` (SIGINT to the whole process group): exit 0,
  no traceback, no process left;
* a late joiner sees the present: ``ros2 topic echo --once`` of ``/rimless/impact`` after
  a reset prints the current run's latest impact, and the gain topics answer in a
  converged gait, both within 1 s of subscribing;
* /rosout tells the story: status changes, parameter changes when they take effect (at
  which impact), a warning naming phi_min/phi_max for slopes outside the forming
  condition; ``ros2 param describe`` of alpha and phi states those bounds;
* integers for double parameters are accepted, or the reason says what to write;
  ``start_paused`` (read at start-up only) is read-only.
"""

import math
import re
import time

import pytest
from rimless_ros.core import theory
from rimless_ros.core.step_analysis import REL_FLOOR
from rimless_ros.ros import topics
from ros2cli_env import (assert_stopped_cleanly, DISCOVERY_TIMEOUT, first_message,
                         NODE_OF_EXECUTABLE, param_get, REPO, ros2_tools, Ros2Tools,
                         start_launch, status, wait_node, wait_status)
import yaml

pytestmark = [pytest.mark.ros, pytest.mark.slow]

__all__ = ['ros2_tools']  # the session fixture, imported for pytest

SIM_CONFIG = yaml.safe_load((REPO / 'config' / 'rimless.yaml').read_text())[
    'simulator']['ros__parameters']
ALPHA = SIM_CONFIG['alpha']
PHI = SIM_CONFIG['phi']
MODEL = SIM_CONFIG['model']
LATE_JOINER_SECONDS = 1.0
"""Issue 11: ``ros2 topic echo --once`` answers within a second (after subscribing)."""
ATTEMPTS = 3
"""Tries of a 1 s echo: only a try that prints nothing is repeated (discovery under load)."""
GAINS = ('r_bar', 'q_bar', 'eigenvalue')
LOG_WARN = 30
"""rcl_interfaces/msg/Log level WARN."""


def echo_within(tools: Ros2Tools, topic: str, seconds: float = LATE_JOINER_SECONDS):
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


def test_launch_stopped_by_terminal_ctrl_c(ros2_tools):
    """Ctrl-C in the terminal of ``ros2 launch``: SIGINT to the whole group, exit 0."""
    launch, pids = start_launch(ros2_tools, 'alpha:=0.4', 'phi:=0.12')
    try:
        launch.interrupt_group()
        assert_stopped_cleanly(launch, list(pids.values()), 'Ctrl-C (SIGINT to the group)')
    finally:
        launch.kill()


def test_startup_integer_for_double(ros2_tools):
    """``-p mass:=1`` at start-up: accepted as 1.0, or an exit-2 line saying to write 1.0."""
    proc = ros2_tools.start('ros2', 'run', 'rimless_ros', 'rimless_simulator', '--ros-args',
                            '-r', '__node:=simulator_integer', '-p', 'mass:=1',
                            '-p', 'start_paused:=true', name='sim-int')
    try:
        deadline = time.monotonic() + DISCOVERY_TIMEOUT
        while proc.proc.poll() is None and time.monotonic() < deadline:
            result = ros2_tools.ros2('param', 'get', '/simulator_integer', 'mass')
            if 'value is:' in result.stdout:
                assert result.stdout.split('value is:', 1)[1].strip() == '1.0'
                return
        code = proc.wait()
        output = proc.output()
        assert code != 0, f'exit {code} without starting:\n{output}'
        assert '1.0' in output and 'Traceback' not in output, output
    finally:
        proc.kill()


@pytest.fixture(scope='class')
def graph(ros2_tools):
    """Both nodes via ``ros2 run`` with the installed params file; killed at the end."""
    params_file = ros2_tools.package_share() / 'config' / 'rimless.yaml'
    procs = [ros2_tools.start('ros2', 'run', 'rimless_ros', exe, '--ros-args',
                              '--params-file', str(params_file), name=exe)
             for exe in NODE_OF_EXECUTABLE]
    try:
        for node in NODE_OF_EXECUTABLE.values():
            wait_node(ros2_tools, node)
        ros2_tools.retry(['ros2', 'topic', 'list'],
                         until=lambda r: topics.ANALYSIS_PREFIX + 'q_bar' in r.stdout)
        yield procs
    finally:
        for proc in procs:
            proc.kill()


@pytest.fixture(scope='class')
def rosout(ros2_tools, graph):
    """
    ``ros2 topic echo /rosout`` of the simulator's records, running for the class.

    Today the simulator logs nothing after start-up, so the echo's subscription is
    confirmed in the graph (``ros2 node info`` of its node), not by a record.
    """
    proc = ros2_tools.start('ros2', 'topic', 'echo', '--full-length', '-n', 'rosout_probe',
                            '/rosout', 'rcl_interfaces/msg/Log',
                            '--filter', "m.name == 'simulator'", name='rosout')
    try:
        ros2_tools.retry(['ros2', 'node', 'info', '/rosout_probe'],
                         until=lambda r: re.search(r'Subscribers:\n(\s+/\S+: .*\n)*'
                                                   r'\s+/rosout: rcl_interfaces/msg/Log',
                                                   r.stdout))
        yield proc
    finally:
        proc.kill()


def rosout_records(proc):
    """Return (level, msg) of every /rosout record the echo printed so far."""
    records = []
    for doc in proc.output().split('\n---\n'):
        try:
            msg = yaml.safe_load(doc)
        except yaml.YAMLError:
            continue
        if isinstance(msg, dict) and 'msg' in msg:
            records.append((msg['level'], str(msg['msg'])))
    return records


def wait_record(proc, predicate, after, what, timeout=15.0):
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


def _set(tools, name, value):
    return tools.retry(['ros2', 'param', 'set', '/simulator', name, value],
                       until=lambda r: 'Node not found' not in r.output)


@pytest.mark.usefixtures('graph')
class TestIssue11:
    """One ``ros2 run`` graph for the late-joiner, /rosout and parameter tests."""

    def test_impact_echo_after_reset_is_latest(self, ros2_tools):
        """
        After a reset, ``echo --once /rimless/impact`` prints this run's latest impact.

        The simulator is paused a few impacts into the new run, so "latest" is exact:
        the impact of the status's step.  (Today the echo gets the transient_local
        history, oldest first: a record of the previous run or several steps old.)
        """
        reset = ros2_tools.ros2('service', 'call', '/simulator/reset', 'std_srvs/srv/Trigger')
        match = re.search(r'run_id (\d+)', reset.stdout)
        assert match, reset.describe()
        run_id = int(match.group(1))
        wait_status(ros2_tools, lambda s: s['run_id'] == str(run_id) and int(s['step']) >= 6)
        try:
            pause = ros2_tools.ros2('service', 'call', '/simulator/pause',
                                    'std_srvs/srv/SetBool', '{data: true}')
            assert "message='paused'" in pause.stdout, pause.describe()
            latest = wait_status(ros2_tools, lambda s: s['paused'] == 'True')
            msg = echo_within(ros2_tools, topics.IMPACT.name)
        finally:
            ros2_tools.ros2('service', 'call', '/simulator/pause', 'std_srvs/srv/SetBool',
                            '{data: false}')
        assert msg is not None, f'no impact within {LATE_JOINER_SECONDS:g} s'
        values = dict(zip(msg['name'], msg['position']))
        assert (values['run_id'], values['step']) == (run_id, int(latest['step'])), (
            f'impact of run {values["run_id"]:.0f} step {values["step"]:.0f}; the latest is '
            f'run {run_id} step {latest["step"]} (paused)')

    @pytest.mark.parametrize('gain', GAINS)
    def test_gain_echo_in_converged_gait(self, ros2_tools, gain):
        """In a converged gait ``echo --once /rimless/analysis/<gain>`` answers in 1 s."""
        # Errors shrink by about the eigenvalue cos^2(alpha) per step (linearised map,
        # eq. 2.10 and Q-bar ~ cos alpha); from a start error below 1 (relative) they are
        # under the analyzer's noise floor after n steps; wait for 3 n (margin for the
        # nonlinear model), at 20x real time, then watch the gait at real time.
        n = math.ceil(math.log(REL_FLOOR) / math.log(math.cos(ALPHA) ** 2))
        try:
            _set(ros2_tools, 'real_time_factor', '20.0')
            wait_status(ros2_tools, lambda s: int(s['step']) >= 3 * n, timeout=120.0)
        finally:
            _set(ros2_tools, 'real_time_factor', '1.0')
        assert float(param_get(ros2_tools, '/simulator', 'real_time_factor')) == 1.0
        assert status(ros2_tools)['status'] == 'walking'
        msg = echo_within(ros2_tools, topics.ANALYSIS_PREFIX + gain)
        assert msg is not None, (f'{topics.ANALYSIS_PREFIX}{gain}: nothing within '
                                 f'{LATE_JOINER_SECONDS:g} s in the converged gait')
        assert math.isfinite(msg['data'])
        if gain == 'r_bar':
            assert msg['data'] == pytest.approx(math.cos(ALPHA), abs=1e-6)

    def test_integer_for_double_parameter(self, ros2_tools):
        """``ros2 param set /simulator alpha 1``: accepted as 1.0, or says to write 1.0."""
        result = _set(ros2_tools, 'alpha', '1')
        try:
            if 'Set parameter successful' in result.stdout:
                assert param_get(ros2_tools, '/simulator', 'alpha') == '1.0'
            else:
                assert 'Setting parameter failed' in result.stderr, result.describe()
                assert '1.0' in result.stderr, (
                    f'the reason does not say what to write (1.0): {result.stderr}')
        finally:
            _set(ros2_tools, 'alpha', repr(ALPHA))
        assert float(param_get(ros2_tools, '/simulator', 'alpha')) == ALPHA

    def test_start_paused_is_read_only(self, ros2_tools):
        """start_paused is read at start-up only: read-only in describe, set rejected."""
        describe = ros2_tools.ros2('param', 'describe', '/simulator', 'start_paused')
        assert 'Read only: true' in describe.stdout, describe.describe()
        result = _set(ros2_tools, 'start_paused', 'true')
        assert 'Setting parameter failed' in result.stderr, result.describe()
        assert param_get(ros2_tools, '/simulator', 'start_paused') == 'False'

    @pytest.mark.parametrize('name', ['alpha', 'phi'])
    def test_describe_states_forming_bounds(self, ros2_tools, name):
        """``ros2 param describe`` of alpha and phi names phi_min and phi_max."""
        result = ros2_tools.ros2('param', 'describe', '/simulator', name)
        assert result.returncode == 0, result.describe()
        for bound in ('phi_min', 'phi_max'):
            assert bound in result.stdout, f'{bound} not in:\n{result.stdout}'

    def test_rosout_tells_the_story(self, ros2_tools, rosout):
        """/rosout: parameter change at impact N, pause, resume, reset (with its run_id)."""
        start = len(rosout_records(rosout))
        try:
            result = _set(ros2_tools, 'alpha', '0.55')
            assert 'Set parameter successful' in result.stdout, result.describe()
            level, text = wait_record(
                rosout, lambda lv, m: 'alpha' in m and '0.55' in m
                and re.search(r'\b(impact|step)\D{0,3}\d+', m), start,
                'saying alpha = 0.55 took effect at impact N')
            mark = len(rosout_records(rosout))
            ros2_tools.ros2('service', 'call', '/simulator/pause', 'std_srvs/srv/SetBool',
                            '{data: true}')
            wait_record(rosout, lambda lv, m: 'paused' in m.lower(), mark, 'about the pause')
            mark = len(rosout_records(rosout))
            ros2_tools.ros2('service', 'call', '/simulator/pause', 'std_srvs/srv/SetBool',
                            '{data: false}')
            wait_record(rosout, lambda lv, m: re.search(r'resum|running', m.lower()), mark,
                        'about resuming')
            mark = len(rosout_records(rosout))
            reset = ros2_tools.ros2('service', 'call', '/simulator/reset',
                                    'std_srvs/srv/Trigger')
            run_id = re.search(r'run_id (\d+)', reset.stdout).group(1)
            wait_record(rosout, lambda lv, m: 'reset' in m.lower() and run_id in m, mark,
                        f'about the reset to run_id {run_id}')
        finally:
            _set(ros2_tools, 'alpha', repr(ALPHA))

    @pytest.mark.parametrize('bound', ['phi_max', 'phi_min'])
    def test_rosout_warns_outside_forming_condition(self, ros2_tools, rosout, bound):
        """A slope beyond phi_max (lift-off) or below phi_min: a WARN naming the bound."""
        limit = theory.phi_max(ALPHA) if bound == 'phi_max' else theory.phi_min(ALPHA, MODEL)
        phi = 2.0 * limit if bound == 'phi_max' else 0.5 * limit
        mark = len(rosout_records(rosout))
        try:
            result = _set(ros2_tools, 'phi', repr(phi))
            assert 'Set parameter successful' in result.stdout, result.describe()
            wait_record(rosout, lambda lv, m: lv >= LOG_WARN and bound in m, mark,
                        f'warning that phi = {phi:.4f} crosses {bound} = {limit:.4f}')
            if bound == 'phi_max':
                wait_record(rosout, lambda lv, m: 'flight' in m, mark,
                            'logging the status change to flight')
        finally:
            _set(ros2_tools, 'phi', repr(PHI))
            ros2_tools.ros2('service', 'call', '/simulator/reset', 'std_srvs/srv/Trigger')
        wait_status(ros2_tools, lambda s: s['status'] == 'walking' and float(s['phi']) == PHI)

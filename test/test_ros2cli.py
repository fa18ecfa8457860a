"""
The nodes driven with the real ``ros2`` command-line tools, as a ROS user drives them.

The tools come from :mod:`ros2cli_env` (a distro's ``ros2``, else the shared setup
script beside the checkout; skipped with the reason otherwise).  Covered: every command
of the README's ROS 2 section run literally; ``ros2 run`` of both nodes with the installed
params file; ``ros2 node list/info``; ``ros2 topic list -t``, ``echo --once`` on every
topic of ``rimless_ros/ros/topics.py`` and ``hz``; ``ros2 param describe/get/set/dump/load``
including rejected values; ``ros2 service list/call`` of reset and pause; ``ros2 launch``
with arguments.  The user-facing behaviour (the class ``TestIssue11``): a late
joiner sees the present (``echo --once`` of a paused simulator gets the latched
latest impact after a reset, the gains in a converged gait); /rosout tells the story
(state and parameter changes, forming-condition warnings); integers for doubles;
read-only ``start_paused``; ``describe`` names phi_min and phi_max; a terminal's Ctrl-C
of ``ros2 launch`` (SIGINT to the whole group) and ``kill -INT`` of launch.

Every wait is a retry of a command or a wait for output, with a timeout, never a fixed
sleep (the graph queries can miss nodes during discovery).
"""

import math
from pathlib import Path
import re
import shlex
import time

import pytest
from rimless_ros.analysis.step_analysis import REL_FLOOR
from rimless_ros.model import theory
from rimless_ros.ros import analyzer_node
from rimless_ros.ros import parameters as ros_params
from rimless_ros.ros import topics
from rimless_ros.ros import wire
from ros2cli_env import (assert_stopped_cleanly, DISCOVERY_TIMEOUT, echo_once, echo_within,
                         first_message, LATE_JOINER_SECONDS, LOG_WARN, NODE_OF_EXECUTABLE,
                         param_get, parse_echo, REPO, ros2_tools, Ros2Tools, rosout_records,
                         start_launch, status, wait_node, wait_record, wait_status)
import yaml

pytestmark = [pytest.mark.ros, pytest.mark.slow]

__all__ = ['ros2_tools']  # the session fixture, imported for pytest

CONFIG = REPO / 'config' / 'rimless.yaml'
README = REPO / 'README.md'
SIM_CONFIG = yaml.safe_load(CONFIG.read_text())['simulator']['ros__parameters']
ALPHA = SIM_CONFIG['alpha']
PHI = SIM_CONFIG['phi']
MODEL = SIM_CONFIG['model']

GAINS = ('r_bar', 'q_bar', 'eigenvalue')
ECHO_TOPICS = {spec.name: spec.msgtype for spec in topics.SIMULATOR_TOPICS
               if spec not in (topics.PARAMETER_EVENTS, topics.PUSH)}
ECHO_TOPICS.update({topics.ANALYSIS_PREFIX + name: topics.MSG_FLOAT64
                    for name in topics.ANALYSIS_VALUES})
ECHO_TOPICS[topics.ANALYSIS_SUMMARY.name] = topics.ANALYSIS_SUMMARY.msgtype
"""Every topic of the graph (topics.py) except rclpy's /parameter_events and /rimless/push
(a message only after a ``~/push``) -> type."""

ROUND_OFF = 1e-12
"""Relative tolerance of identities that hold to round-off (eq. 2.10)."""
GAIN_TOLERANCE = 1e-6
"""Absolute tolerance of the published R-bar against cos(alpha): the ratio of two rate
errors above the analyzer's noise floor (1e-9 relative), so round-off <= 1e-7."""
RATE_TOLERANCE = 0.10
"""Relative tolerance of `ros2 topic hz` against publish_rate (real_time_factor 1)."""


class Graph:
    """Simulator and analyzer started with ``ros2 run ... --params-file``."""

    def __init__(self, tools: Ros2Tools, params_file: Path) -> None:
        """Start both nodes, each in its own process group."""
        self.tools = tools
        self.procs = {exe: tools.start('ros2', 'run', 'rimless_ros', exe, '--ros-args',
                                       '--params-file', str(params_file), name=exe)
                      for exe in NODE_OF_EXECUTABLE}

    def kill(self) -> None:
        """Kill whatever is left (teardown)."""
        for proc in self.procs.values():
            proc.kill()


@pytest.fixture(scope='class')
def graph(ros2_tools):
    """Both nodes via ``ros2 run`` with ``<share>/config/rimless.yaml``; killed at the end."""
    share = ros2_tools.package_share()
    params_file = share / 'config' / 'rimless.yaml'
    assert params_file.is_file(), f'{params_file} is not installed'
    g = Graph(ros2_tools, params_file)
    try:
        for node in NODE_OF_EXECUTABLE.values():
            wait_node(ros2_tools, node)
        yield g
    finally:
        g.kill()


@pytest.fixture(scope='class')
def echoes(ros2_tools, graph):
    """
    ``ros2 topic echo --once`` on every topic at once, started right after a reset.

    (The gains in a converged gait:
    ``TestLateJoinersRosoutParameters.test_gain_echo_in_converged_gait``.)
    """
    ros2_tools.retry(['ros2', 'topic', 'list'],
                     until=lambda r: set(ECHO_TOPICS) <= set(r.stdout.split()))
    reset = ros2_tools.ros2('service', 'call', '/simulator/reset', 'std_srvs/srv/Trigger')
    assert 'success=True' in reset.stdout, reset.describe()
    procs = {topic: ros2_tools.start('ros2', 'topic', 'echo', '--once', '--timeout', '60',
                                     topic, name='echo') for topic in ECHO_TOPICS}
    try:
        out = {}
        for topic, proc in procs.items():
            code = proc.wait(timeout=90)
            out[topic] = (code, proc.output())
        for topic, (code, _) in out.items():
            if code is not None and code < 0:
                # An echo killed by a signal at exit (seen once: SIGSEGV in the DDS
                # teardown of ros2cli after printing the message, 17 echoes at once
                # on 2 loaded cores): a tool crash, not the node's; one sequential retry.
                again = ros2_tools.ros2('topic', 'echo', '--once', '--timeout', '60', topic,
                                        timeout=120.0)
                out[topic] = (again.returncode, again.stdout)
        return out
    finally:
        for proc in procs.values():
            proc.kill()


def _lines(result):
    assert result.returncode == 0, result.describe()
    return [line.strip() for line in result.stdout.splitlines()]


def _set(tools, node, name, value):
    """Run ``ros2 param set NODE NAME VALUE`` (retried while the node is not found)."""
    return tools.retry(['ros2', 'param', 'set', node, name, value],
                       until=lambda r: 'Node not found' not in r.output)


def _section(text, title):
    """Return the lines of ``ros2 node info`` below ``title:`` up to the next title."""
    out = []
    inside = False
    for line in text.splitlines():
        if re.match(r'^  \S.*:$', line):
            inside = line.strip() == f'{title}:'
        elif inside and line.strip():
            out.append(line.strip())
    return out


@pytest.mark.usefixtures('graph')
class TestRos2Run:
    """One ``ros2 run`` graph shared by the tests of this class (run in file order)."""

    def test_node_list(self, ros2_tools):
        """``ros2 node list`` shows /simulator and /analyzer."""
        result = ros2_tools.retry(
            ['ros2', 'node', 'list'],
            until=lambda r: {'/simulator', '/analyzer'} <= set(r.stdout.split()))
        assert {'/simulator', '/analyzer'} <= set(_lines(result))

    def test_node_info(self, ros2_tools):
        """``ros2 node info``: the simulator's publishers and services, the analyzer's I/O."""
        sim = ros2_tools.retry(['ros2', 'node', 'info', '/simulator'],
                               until=lambda r: '/rimless/impact' in r.stdout)
        publishers = _section(sim.stdout, 'Publishers')
        for spec in topics.SIMULATOR_TOPICS:
            assert f'{spec.name}: {spec.msgtype}' in publishers, sim.describe()
        servers = _section(sim.stdout, 'Service Servers')
        assert '/simulator/reset: std_srvs/srv/Trigger' in servers, sim.describe()
        assert '/simulator/pause: std_srvs/srv/SetBool' in servers, sim.describe()
        ana = ros2_tools.retry(['ros2', 'node', 'info', '/analyzer'],
                               until=lambda r: topics.ANALYSIS_SUMMARY.name in r.stdout)
        subscribers = _section(ana.stdout, 'Subscribers')
        for spec in (topics.JOINT_STATES, topics.IMPACT_HISTORY, topics.STATUS):
            assert f'{spec.name}: {spec.msgtype}' in subscribers, ana.describe()
        publishers = _section(ana.stdout, 'Publishers')
        for name in topics.ANALYSIS_VALUES:
            assert f'{topics.ANALYSIS_PREFIX}{name}: {topics.MSG_FLOAT64}' in publishers

    def test_topic_list_types(self, ros2_tools):
        """``ros2 topic list -t`` lists every topic of topics.py with its type."""
        expected = {f'{name} [{msgtype}]' for name, msgtype in ECHO_TOPICS.items()}
        expected.add(f'{topics.PARAMETER_EVENTS.name} [{topics.PARAMETER_EVENTS.msgtype}]')
        result = ros2_tools.retry(['ros2', 'topic', 'list', '-t'],
                                  until=lambda r: expected <= set(_lines(r)))
        assert expected <= set(_lines(result))

    @pytest.mark.parametrize('topic', sorted(ECHO_TOPICS))
    def test_topic_echo_once(self, echoes, topic):
        """Each topic prints a message of the documented layout (docs/ros.md)."""
        code, text = echoes[topic]
        msg = first_message(text) if code == 0 else None
        assert msg is not None, f'echo --once {topic}: exit {code}\n{text}'
        if topic == topics.JOINT_STATES.name:
            assert msg['name'] == list(wire.JOINT_NAMES)
            assert len(msg['position']) == 2 and len(msg['velocity']) == 2
        elif topic == topics.CLOCK.name:
            assert msg['clock']['sec'] >= 0 and 0 <= msg['clock']['nanosec'] < 10 ** 9
        elif topic in (topics.IMPACT.name, topics.IMPACT_HISTORY.name):
            assert msg['name'] == list(wire.IMPACT_LABELS)
            values = {wire.field_of_label(n): v for n, v in zip(msg['name'], msg['position'])}
            assert values['direction'] in (1.0, -1.0)
            # eq. 2.10: theta_dot+ = cos(alpha) theta_dot-, alpha of the stance that ended
            assert values['theta_dot_plus'] == pytest.approx(
                math.cos(values['alpha']) * values['theta_dot_minus'], rel=ROUND_OFF)
        elif topic == topics.STATUS.name:
            assert msg['name'] == 'rimless simulator'
            assert [kv['key'] for kv in msg['values']] == list(wire.STATUS_KEYS)
        elif topic == topics.DIAGNOSTICS.name:
            assert msg['status'] and all(s['name'] and s['values'] for s in msg['status'])
        elif topic == topics.ANALYSIS_SUMMARY.name:
            keys = [kv['key'] for kv in msg['values']]
            assert set(analyzer_node.SUMMARY_KEYS) <= set(keys), keys
        elif topic == topics.MARKERS.name:
            assert msg['markers'] and {m['header']['frame_id'] for m in msg['markers']} == {
                'world'}
        else:
            value = msg['data']
            assert math.isfinite(value), msg
            name = topic[len(topics.ANALYSIS_PREFIX):]
            if name == 'r_bar':
                # Delta theta_dot+ / Delta theta_dot- = cos(alpha) exactly (eq. 2.10)
                assert value == pytest.approx(math.cos(ALPHA), abs=GAIN_TOLERANCE)
            elif name in ('q_bar', 'eigenvalue'):
                assert 0.0 < value < 1.0, f'{name} = {value}: the gait is stable'
            elif name in ('step_period', 'energy_kinetic'):
                assert value > 0.0

    def test_topic_hz_joint_states(self, ros2_tools):
        """``ros2 topic hz /joint_states`` is publish_rate within 10 % (real time)."""
        rate = float(param_get(ros2_tools, '/simulator', 'publish_rate'))
        assert float(param_get(ros2_tools, '/simulator', 'real_time_factor')) == 1.0
        hz = ros2_tools.start('ros2', 'topic', 'hz', '/joint_states', name='hz')
        try:
            hz.wait_for_output(r'average rate: ([0-9.]+)\n.*window: ([3-9]\d\d|\d{4,})',
                               timeout=60)
            hz.interrupt_group()
            hz.wait()
            measured = [float(x) for x in re.findall(r'average rate: ([0-9.]+)', hz.output())]
        finally:
            hz.kill()
        assert measured[-1] == pytest.approx(rate, rel=RATE_TOLERANCE), measured

    def test_param_describe(self, ros2_tools):
        """``ros2 param describe``: type, description, unit, range as in parameters.py."""
        names = [spec.name for spec in ros_params.SIMULATOR_PARAMETERS]
        result = ros2_tools.retry(['ros2', 'param', 'describe', '/simulator', *names],
                                  until=lambda r: r.returncode == 0)
        blocks = re.split(r'^Parameter name: ', result.stdout, flags=re.MULTILINE)[1:]
        described = {block.split('\n', 1)[0].strip(): block for block in blocks}
        assert set(described) == set(names), result.describe()
        for spec in ros_params.SIMULATOR_PARAMETERS:
            block = described[spec.name]
            assert f'Type: {spec.kind}' in block, block
            assert spec.description in block, block
            if spec.unit and spec.unit != '-':
                assert f'[{spec.unit}]' in block, block
            assert f'Additional constraints: {spec.constraints}' in block, block
            # A finite range is a descriptor range (rqt_reconfigure's slider): the
            # closed range just inside the bounds object's interval.
            closed = spec.bounds.closed() if spec.bounds is not None else None
            if closed is None:
                assert 'Min value' not in block, block
                continue
            found = dict(re.findall(r'(Min|Max) value: (\S+)', block))
            assert float(found['Min']) == pytest.approx(closed[0], rel=1e-12, abs=1e-300)
            assert float(found['Max']) == pytest.approx(closed[1], rel=1e-12), block

    def test_param_get_and_dump(self, ros2_tools):
        """``ros2 param get``/``dump`` give the params file's values; theta_dot0 its default."""
        result = ros2_tools.retry(['ros2', 'param', 'dump', '/simulator'],
                                  until=lambda r: r.returncode == 0)
        dumped = yaml.safe_load(result.stdout)['/simulator']['ros__parameters']
        for name, value in SIM_CONFIG.items():
            assert dumped[name] == value, name
        startup = ros_params.startup_theta_dot0({**SIM_CONFIG})
        assert dumped['theta_dot0'] == pytest.approx(startup, rel=ROUND_OFF)
        assert dumped['use_sim_time'] is False
        assert float(param_get(ros2_tools, '/simulator', 'alpha')) == ALPHA
        assert param_get(ros2_tools, '/simulator', 'model') == SIM_CONFIG['model']
        assert int(param_get(ros2_tools, '/simulator', 'burst_limit')) == \
            SIM_CONFIG['burst_limit']

    def test_param_set_accepted(self, ros2_tools):
        """Accepted changes: frame_id at once on /joint_states, alpha at the next impact."""
        try:
            result = _set(ros2_tools, '/simulator', 'frame_id', 'base_link')
            assert 'Set parameter successful' in result.stdout, result.describe()
            assert param_get(ros2_tools, '/simulator', 'frame_id') == 'base_link'
            deadline = time.monotonic() + 20.0
            while echo_once(ros2_tools, '/joint_states')['header']['frame_id'] != 'base_link':
                assert time.monotonic() < deadline, 'frame_id never reached /joint_states'
            result = _set(ros2_tools, '/simulator', 'alpha', '0.55')
            assert 'Set parameter successful' in result.stdout, result.describe()
            assert float(param_get(ros2_tools, '/simulator', 'alpha')) == 0.55
            wait_status(ros2_tools, lambda s: float(s['alpha']) == 0.55)
        finally:
            _set(ros2_tools, '/simulator', 'frame_id', "''")
            _set(ros2_tools, '/simulator', 'alpha', repr(ALPHA))
        assert param_get(ros2_tools, '/simulator', 'frame_id') == ''
        assert float(param_get(ros2_tools, '/simulator', 'alpha')) == ALPHA

    @pytest.mark.parametrize('name, value, words', [
        ('alpha', '2.0', ['alpha', 'out of range', '2.0']),
        ('alpha', '.nan', ['alpha', 'nan']),
        ('alpha', 'abc', ['alpha', 'string', 'double']),
        ('alpha', '0.0', ['alpha', 'out of range', '0.0']),
        ('phi', '1.4', ['phi', '1.4', 'pi/2 - alpha/2']),
        ('mass', '-1.0', ['mass', 'out of range', '-1.0']),
        ('alpha', 'true', ['alpha', 'bool', 'double']),
        ('burst_limit', '2.5', ['burst_limit', 'integer', '2.5', 'write 2 or 3']),
        ('burst_limit', '0', ['burst_limit', '0', '1']),
        ('model', 'walking', ['model', 'walking', 'nonlinear', 'linear']),
        ('publish_rate', '0.0', ['publish_rate', '0.0']),
    ])
    def test_param_set_rejected(self, ros2_tools, name, value, words):
        """
        A rejected value: "Setting parameter failed" + a reason; the value unchanged.

        Outside a descriptor range rclpy refuses with its own "out of range" text; what a
        range cannot express (a type, phi with alpha, a model name) the node explains.
        """
        before = str(SIM_CONFIG[name])  # as `ros2 param get` prints it (earlier tests restore)
        result = _set(ros2_tools, '/simulator', name, value)
        # ros2 param set exits 0 even when the node rejects the value: read the output.
        assert 'Setting parameter failed: ' in result.stderr, result.describe()
        reason = result.stderr.split('Setting parameter failed: ', 1)[1]
        for word in words:
            assert word in reason, f'{word!r} not in the reason: {reason}'
        assert param_get(ros2_tools, '/simulator', name) == before

    def test_param_load(self, ros2_tools, tmp_path):
        """``ros2 param load``: good values applied, a bad one rejected and left unchanged."""
        path = tmp_path / 'params.yaml'
        path.write_text(yaml.safe_dump({'/simulator': {'ros__parameters': {
            'frame_id': 'loaded_frame', 'mass': -1.0}}}))
        try:
            result = ros2_tools.retry(['ros2', 'param', 'load', '/simulator', str(path)],
                                      until=lambda r: 'Node not found' not in r.output)
            assert 'Set parameter frame_id successful' in result.stdout, result.describe()
            assert 'Set parameter mass failed' in result.stderr, result.describe()
            assert param_get(ros2_tools, '/simulator', 'frame_id') == 'loaded_frame'
            assert float(param_get(ros2_tools, '/simulator', 'mass')) == SIM_CONFIG['mass']
        finally:
            _set(ros2_tools, '/simulator', 'frame_id', "''")
        assert param_get(ros2_tools, '/simulator', 'frame_id') == ''

    def test_service_list(self, ros2_tools):
        """``ros2 service list -t``: the simulator's and analyzer's own services."""
        expected = {'/simulator/reset [std_srvs/srv/Trigger]',
                    '/simulator/pause [std_srvs/srv/SetBool]',
                    '/analyzer/reset [std_srvs/srv/Trigger]',
                    '/analyzer/summary [std_srvs/srv/Trigger]'}
        result = ros2_tools.retry(['ros2', 'service', 'list', '-t'],
                                  until=lambda r: expected <= set(_lines(r)))
        assert expected <= set(_lines(result))

    def test_service_reset(self, ros2_tools):
        """``ros2 service call /simulator/reset``: new run_id on the status, the clock goes on."""
        before = _clock_seconds(ros2_tools)
        result = ros2_tools.ros2('service', 'call', '/simulator/reset', 'std_srvs/srv/Trigger')
        match = re.search(r"success=True, message='reset: run_id (\d+)'", result.stdout)
        assert match, result.describe()
        run_id = match.group(1)
        wait_status(ros2_tools, lambda s: s['run_id'] == run_id)
        # A reset starts a new run at the current sim time: /clock never goes back.
        assert _clock_seconds(ros2_tools) >= before

    def test_service_pause(self, ros2_tools):
        """``ros2 service call /simulator/pause``: status paused, /clock frozen; resume."""
        def pause(data):
            return ros2_tools.ros2('service', 'call', '/simulator/pause',
                                   'std_srvs/srv/SetBool', f'{{data: {data}}}')

        def clock():
            c = echo_once(ros2_tools, '/clock')['clock']
            return (c['sec'], c['nanosec'])
        try:
            result = pause('true')
            assert "success=True, message='paused'" in result.stdout, result.describe()
            wait_status(ros2_tools, lambda s: s['paused'] == 'True' and s['reason'] == 'paused')
            assert clock() == clock()
        finally:
            result = pause('false')
        assert "success=True, message='running'" in result.stdout, result.describe()
        wait_status(ros2_tools, lambda s: s['paused'] == 'False')
        first = clock()
        deadline = time.monotonic() + 20.0
        while clock() == first:
            assert time.monotonic() < deadline, '/clock does not advance after resume'

    def test_ctrl_c_stops_ros2_run(self, graph):
        """Ctrl-C in the terminals of both ``ros2 run``: exit 0, no traceback, none left."""
        nodes = {exe: proc.descendants() for exe, proc in graph.procs.items()}
        for proc in graph.procs.values():
            proc.interrupt_group()
        for exe, proc in graph.procs.items():
            assert nodes[exe], f'ros2 run {exe} has no child process'
            assert_stopped_cleanly(proc, nodes[exe], f'ros2 run {exe}')


# ---------------------------------------------------------------------------
# README and launch
# ---------------------------------------------------------------------------

SHELL_ENV = ('export ', 'unset ')
"""README lines that set the environment of the later commands (run as their prefix)."""


def readme_ros2_commands():
    """Return the command lines of the README's ROS 2 section (```bash blocks)."""
    text = README.read_text()
    section = text.split('\n## ROS 2\n', 1)[1].split('\n## ', 1)[0]
    # The distro subsection (ros2 on PATH); the venv one is test_outside_make's.
    section = section.split('\n### With a ROS 2 distro', 1)[1].split('\n### ', 1)[0]
    commands = []
    for block in re.findall(r'```bash\n(.*?)```', section, re.DOTALL):
        for line in block.splitlines():
            line = re.sub(r'\s+#\s.*$', '', line).strip()
            if line and not line.startswith('#'):
                commands.append(line)
    return commands


def _readme_ok(words):
    """Return the success test of a short README command."""
    if words[:3] == ['ros2', 'param', 'set']:
        return lambda r: 'Set parameter successful' in r.stdout
    if words[:3] == ['ros2', 'service', 'call']:
        return lambda r: r.returncode == 0 and 'success=True' in r.stdout
    return lambda r: r.returncode == 0


def test_readme_ros2_section(ros2_tools):
    """
    Every command of the README's ROS 2 section, run literally from the checkout's root.

    Only what cannot run as written is changed: ``ros2 run`` and ``ros2 launch`` run in
    the background until the later commands are done (stopped by Ctrl-C resp.
    ``kill -INT``), ``ros2 topic echo`` gets ``--once``.  The ``export`` and ``unset``
    lines apply to every later command, as in one shell.
    """
    commands = readme_ros2_commands()
    assert any(c.startswith('ros2 run ') for c in commands), commands
    exports = [c for c in commands if c.startswith(SHELL_ENV)]
    prefix = '; '.join(exports) or 'true'
    running = []
    try:
        for command in commands:
            if command.startswith(SHELL_ENV):
                continue
            words = shlex.split(command)
            script = f'{prefix}; exec {command}'
            if words[:2] == ['ros2', 'run']:
                proc = ros2_tools.start('bash', '-c', script, name='readme-run')
                running.append((command, proc))
                wait_node(ros2_tools, NODE_OF_EXECUTABLE[words[3]])
            elif words[:3] == ['ros2', 'topic', 'echo'] and '--once' not in words:
                result = ros2_tools.run(f'{script} --once', shell=True)
                msg = parse_echo(result)
                if words[3] == topics.IMPACT.name:
                    assert msg['name'] == list(wire.IMPACT_LABELS), result.describe()
            elif words[:2] == ['ros2', 'launch']:
                for earlier, proc in running:  # Ctrl-C the earlier terminals first
                    nodes = proc.descendants()
                    proc.interrupt_group()
                    assert_stopped_cleanly(proc, nodes, earlier)
                running.clear()
                launch, pids = start_launch(ros2_tools, *words[4:], shell_prefix=prefix)
                running.append((command, launch))
                for arg in words[4:]:
                    name, value = arg.split(':=', 1)
                    if name in ('alpha', 'phi'):
                        assert float(param_get(ros2_tools, '/simulator', name)) == \
                            float(value), command
                launch.interrupt()
                assert_stopped_cleanly(launch, list(pids.values()), command)
                running.clear()
            else:
                result = ros2_tools.retry([script], until=_readme_ok(words), shell=True)
                if words[:3] == ['ros2', 'param', 'set'] and words[4] in ('alpha', 'phi'):
                    # "takes effect at the next impact": the status shows it then
                    node, name, value = words[3:6]
                    assert float(param_get(ros2_tools, node, name)) == float(value)
                    wait_status(ros2_tools, lambda s: float(s[name]) == float(value))
    finally:
        for _, proc in running:
            proc.kill()


# ------------------------------------------------- late joiners, /rosout, parameters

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
                assert result.stdout.split('value is:', 1)[0].strip() == 'Double'
                assert result.stdout.split('value is:', 1)[1].strip() == '1.0'
                return
        raise AssertionError(f'-p mass:=1 did not start (exit {proc.proc.poll()}):\n'
                             f'{proc.output()}')
    finally:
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


@pytest.mark.usefixtures('graph')
class TestLateJoinersRosoutParameters:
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
        """In a converged gait, paused, ``echo --once /rimless/analysis/<gain>`` gets the latch."""
        # Errors shrink by about the eigenvalue cos^2(alpha) per step (linearised map,
        # eq. 2.10 and Q-bar ~ cos alpha); from a start error below 1 (relative) they are
        # under the analyzer's noise floor after n steps; wait for 3 n (margin for the
        # nonlinear model), at 20x real time, then watch the gait at real time.
        n = math.ceil(math.log(REL_FLOOR) / math.log(math.cos(ALPHA) ** 2))
        try:
            _set(ros2_tools, '/simulator', 'real_time_factor', '20.0')
            wait_status(ros2_tools, lambda s: int(s['step']) >= 3 * n, timeout=120.0)
        finally:
            _set(ros2_tools, '/simulator', 'real_time_factor', '1.0')
        assert float(param_get(ros2_tools, '/simulator', 'real_time_factor')) == 1.0
        assert status(ros2_tools)['status'] == 'walking'
        # Paused, nothing is published: only the latched estimate can reach the joiner.
        try:
            pause = ros2_tools.ros2('service', 'call', '/simulator/pause',
                                    'std_srvs/srv/SetBool', '{data: true}')
            assert "message='paused'" in pause.stdout, pause.describe()
            msg = echo_within(ros2_tools, topics.ANALYSIS_PREFIX + gain)
        finally:
            ros2_tools.ros2('service', 'call', '/simulator/pause', 'std_srvs/srv/SetBool',
                            '{data: false}')
        assert msg is not None, (f'{topics.ANALYSIS_PREFIX}{gain}: nothing latched within '
                                 f'{LATE_JOINER_SECONDS:g} s in the converged gait')
        assert math.isfinite(msg['data'])
        if gain == 'r_bar':
            assert msg['data'] == pytest.approx(math.cos(ALPHA), abs=1e-6)

    def test_integer_for_double_parameter(self, ros2_tools):
        """``ros2 param set /simulator alpha 1``: accepted as 1.0, or says to write 1.0."""
        result = _set(ros2_tools, '/simulator', 'alpha', '1')
        try:
            assert 'Set parameter successful' in result.stdout, result.describe()
            assert param_get(ros2_tools, '/simulator', 'alpha') == '1.0'
        finally:
            _set(ros2_tools, '/simulator', 'alpha', repr(ALPHA))
            # phi < phi_min(1.0): the wheel may have come to rest; a new run for the rest
            ros2_tools.ros2('service', 'call', '/simulator/reset', 'std_srvs/srv/Trigger')
        assert float(param_get(ros2_tools, '/simulator', 'alpha')) == ALPHA
        wait_status(ros2_tools, lambda s: s['status'] == 'walking' and float(s['alpha']) == ALPHA)

    def test_start_paused_is_read_only(self, ros2_tools):
        """start_paused is read at start-up only: read-only in describe, set rejected."""
        describe = ros2_tools.ros2('param', 'describe', '/simulator', 'start_paused')
        assert 'Read only: true' in describe.stdout, describe.describe()
        result = _set(ros2_tools, '/simulator', 'start_paused', 'true')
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
            result = _set(ros2_tools, '/simulator', 'alpha', '0.55')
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
            _set(ros2_tools, '/simulator', 'alpha', repr(ALPHA))

    @pytest.mark.parametrize('bound', ['phi_max', 'phi_min'])
    def test_rosout_warns_outside_forming_condition(self, ros2_tools, rosout, bound):
        """A slope beyond phi_max (lift-off) or below phi_min: a WARN naming the bound."""
        limit = theory.phi_max(ALPHA) if bound == 'phi_max' else theory.phi_min(ALPHA, MODEL)
        phi = 2.0 * limit if bound == 'phi_max' else 0.5 * limit
        mark = len(rosout_records(rosout))
        try:
            result = _set(ros2_tools, '/simulator', 'phi', repr(phi))
            assert 'Set parameter successful' in result.stdout, result.describe()
            wait_record(rosout, lambda lv, m: lv >= LOG_WARN and bound in m, mark,
                        f'warning that phi = {phi:.4f} crosses {bound} = {limit:.4f}')
            if bound == 'phi_max':
                wait_record(rosout, lambda lv, m: 'flight' in m, mark,
                            'logging the status change to flight')
        finally:
            _set(ros2_tools, '/simulator', 'phi', repr(PHI))
            ros2_tools.ros2('service', 'call', '/simulator/reset', 'std_srvs/srv/Trigger')
        wait_status(ros2_tools, lambda s: s['status'] == 'walking' and float(s['phi']) == PHI)


def test_launch_stopped_by_terminal_ctrl_c(ros2_tools):
    """Ctrl-C in the terminal of ``ros2 launch``: SIGINT to the whole group, exit 0."""
    launch, pids = start_launch(ros2_tools, 'alpha:=0.4', 'phi:=0.12')
    try:
        launch.interrupt_group()
        assert_stopped_cleanly(launch, list(pids.values()), 'Ctrl-C (SIGINT to the group)')
    finally:
        launch.kill()


def test_launch_stopped_by_kill_int(ros2_tools):
    """``ros2 launch ... alpha:= phi:=`` then ``kill -INT <launch pid>``: clean exit."""
    launch, pids = start_launch(ros2_tools, 'alpha:=0.4', 'phi:=0.12')
    try:
        assert float(param_get(ros2_tools, '/simulator', 'phi')) == 0.12
        wait_status(ros2_tools, lambda s: float(s['alpha']) == 0.4 and float(s['phi']) == 0.12)
        launch.interrupt()
        assert_stopped_cleanly(launch, list(pids.values()), 'kill -INT <launch pid>')
    finally:
        launch.kill()


# ------------------------------------------------------- viewers, sim time, launch

def _clock_seconds(tools):
    """Return ``/clock`` [s] as ``ros2 topic echo --once /clock`` prints it."""
    clock = echo_once(tools, topics.CLOCK.name)['clock']
    return clock['sec'] + 1e-9 * clock['nanosec']


@pytest.mark.usefixtures('graph')
class TestViewersAndSimTime:
    """The marker topic, /clock across a reset and the parameter ranges, by the ros2 CLI."""

    def test_marker_topic_listed_and_echoed_in_its_frame(self, ros2_tools):
        """``ros2 topic list -t`` shows the MarkerArray; ``echo --once`` has frame world."""
        listed = ros2_tools.retry(['ros2', 'topic', 'list', '-t'],
                                  until=lambda r: topics.MARKERS.name in r.stdout)
        assert f'{topics.MARKERS.name} [{topics.MSG_MARKER_ARRAY}]' in _lines(listed)
        msg = echo_once(ros2_tools, topics.MARKERS.name)
        frames = {m['header']['frame_id'] for m in msg['markers']}
        assert frames == {'world'}, frames

    def test_clock_never_goes_back_across_a_reset(self, ros2_tools):
        """``/clock`` after ``~/reset`` is at least ``/clock`` before it (a new run_id)."""
        before_status = status(ros2_tools)
        before = _clock_seconds(ros2_tools)
        assert before > 0.0
        reset = ros2_tools.ros2('service', 'call', '/simulator/reset', 'std_srvs/srv/Trigger')
        run_id = re.search(r'run_id (\d+)', reset.stdout).group(1)
        assert run_id != before_status['run_id'], reset.describe()
        wait_status(ros2_tools, lambda s: s['run_id'] == run_id)
        after = _clock_seconds(ros2_tools)
        assert after >= before, f'/clock went back from {before} s to {after} s at the reset'

    @pytest.mark.parametrize('name', ['alpha', 'phi', 'mass', 'publish_rate',
                                      'real_time_factor', 'terrain_sigma'])
    def test_describe_shows_the_range(self, ros2_tools, name):
        """``ros2 param describe`` gives Min/Max values: the parameter's bounds object."""
        result = ros2_tools.ros2('param', 'describe', '/simulator', name)
        assert result.returncode == 0, result.describe()
        low, high = ros_params.SPECS[name].bounds.closed()
        found = dict(re.findall(r'(Min|Max) value: (\S+)', result.stdout))
        assert set(found) == {'Min', 'Max'}, result.stdout
        assert float(found['Min']) == pytest.approx(low, rel=1e-12, abs=1e-300)
        assert float(found['Max']) == pytest.approx(high, rel=1e-12)


def test_launch_show_args_lists_every_parameter(ros2_tools):
    """``ros2 launch --show-args``: every simulator and analyzer parameter, and the extras."""
    result = ros2_tools.ros2('launch', 'rimless_ros', 'rimless.launch.py', '--show-args')
    assert result.returncode == 0, result.describe()
    shown = set(re.findall(r"^\s+'([a-z_0-9]+)':", result.stdout, re.M))
    wanted = {spec.name for specs in ros_params.node_parameters().values() for spec in specs}
    wanted |= {'namespace', 'params_file', 'rviz'}
    assert wanted <= shown, f'missing: {sorted(wanted - shown)}'


def test_two_wheels_in_two_namespaces(ros2_tools):
    """Two launches with ``namespace:=w1`` / ``w2`` run side by side, each with its alpha."""
    launches = []
    try:
        for ns, alpha in (('w1', '0.5'), ('w2', '0.4')):
            launches.append(ros2_tools.start('ros2', 'launch', 'rimless_ros',
                                             'rimless.launch.py', f'namespace:={ns}',
                                             f'alpha:={alpha}', name=f'launch-{ns}'))
        for ns, alpha in (('w1', '0.5'), ('w2', '0.4')):
            wait_node(ros2_tools, f'/{ns}/simulator', 'alpha', repr(float(alpha)))
            wait_node(ros2_tools, f'/{ns}/analyzer')
            msg = echo_once(ros2_tools, f'/{ns}{topics.STATUS.name}')
            values = {kv['key']: kv['value'] for kv in msg['values']}
            assert float(values['alpha']) == float(alpha), values
        nodes = ros2_tools.retry(
            ['ros2', 'node', 'list'],
            until=lambda r: {'/w1/simulator', '/w2/simulator', '/w1/analyzer',
                             '/w2/analyzer'} <= set(r.stdout.split()))
        assert nodes.returncode == 0
    finally:
        for launch in launches:
            launch.interrupt()
        for launch in launches:
            launch.wait()
            launch.kill()

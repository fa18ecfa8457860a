"""
launch/rimless.launch.py: arguments generated from the ParamSpec tables, nodes, namespaces.

The launch file is imported and its description generated with the ``launch`` API
(``launch``/``launch_ros`` are not on PyPI: the Kilted venv has them from the ros2cli
tools; elsewhere these tests skip).  Whatever the tables hold is covered: every
simulator and analyzer parameter is an argument with the spec's default and
description.  The live tests (marker ``ros``) run two wheels side by side: two
simulators with the launch file's namespace and remappings, and two launches of the
launch file itself (``LaunchService`` in a child process; the executables are found
through a temporary ament prefix whose lib/rimless_ros/ runs this venv's scripts).
"""

import ast
import importlib.util
import math
import os
from pathlib import Path
import sys

from conftest import NO_NODE_DOMAIN
import pytest
from rimless_ros.ros import parameters as ros_params
from rimless_ros.ros import topics
import ros2cli_env  # test/ helper module: sets up the shared launch tools
import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LAUNCH = os.path.join(ROOT, 'launch', 'rimless.launch.py')
CONFIG = os.path.join(ROOT, 'config', 'rimless.yaml')
BUILTIN = {'use_sim_time'}
EXTRA = {'namespace', 'params_file', 'rviz'}


def need_launch_ros() -> None:
    """
    Import launch_ros, skip where it is not installed.

    In a fresh clone the shared ros2cli tools (launch and launch_ros included) are set
    up into the Kilted venv by the first test that asks for them; this file sorts before
    test_ros2cli.py, so it asks first when launch_ros is missing (once per session; on
    Jazzy no setup runs and these tests skip with the reason).
    """
    if importlib.util.find_spec('launch_ros') is None:
        ros2cli_env.session_tools()
        importlib.invalidate_caches()  # the setup pip-installed into this interpreter's venv
    pytest.importorskip('launch_ros')


def test_tools_set_up_inside_a_test_use_the_sessions_domain():
    """
    Tools first asked for in a test without the ``ros`` marker run on the session's domain.

    Not on this test's ROS_DOMAIN_ID (conftest's NO_NODE_DOMAIN, where no participant
    starts): every ros2 command then failed with "port number is too high".
    """
    assert os.environ['ROS_DOMAIN_ID'] == NO_NODE_DOMAIN  # conftest's, for a test without nodes
    tools = ros2cli_env.session_tools()
    if isinstance(tools, str):
        pytest.skip(f'ros2 CLI: {tools}')
    assert tools.env['ROS_DOMAIN_ID'] == ros2cli_env.SESSION_ENV.get('ROS_DOMAIN_ID', '0')
    assert tools.env['ROS_DOMAIN_ID'] != NO_NODE_DOMAIN


def load_launch():
    """Import the launch file as a module (skip where launch_ros is not installed)."""
    need_launch_ros()
    spec = importlib.util.spec_from_file_location('rimless_launch', LAUNCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def console_scripts():
    """Return {script: 'module:function'} from setup.py's entry_points."""
    with open(os.path.join(ROOT, 'setup.py')) as f:
        tree = ast.parse(f.read())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values):
                if isinstance(key, ast.Constant) and key.value == 'console_scripts':
                    entries = [ast.literal_eval(e) for e in value.elts]
                    return {e.split('=')[0].strip(): e.split('=')[1].strip() for e in entries}
    raise AssertionError('no console_scripts in setup.py')


def arguments(module):
    """Return name -> DeclareLaunchArgument of the generated description."""
    from launch.actions import DeclareLaunchArgument
    entities = module.generate_launch_description().entities
    return {e.name: e for e in entities if isinstance(e, DeclareLaunchArgument)}


def text(substitutions):
    return ''.join(s.text for s in substitutions)


def test_every_parameter_is_an_argument_with_its_default_and_description():
    """Simulator + analyzer tables -> arguments (default, description), plus the extras."""
    module = load_launch()
    args = arguments(module)
    specs = [s for table in ros_params.node_parameters().values() for s in table]
    names = [s.name for s in specs]
    assert len(set(names)) == len(names), 'a parameter name is in both tables'
    assert set(args) == set(names) | EXTRA
    for spec in specs:
        arg = args[spec.name]
        want = '' if spec.default is None else ros_params.launch_default(spec)
        assert text(arg.default_value) == want, spec.name
        assert arg.description == ros_params.launch_description(spec), spec.name
    assert text(args['rviz'].default_value) == 'false'
    assert text(args['namespace'].default_value) == ''
    assert text(args['params_file'].default_value).endswith(os.path.join('config',
                                                                         'rimless.yaml'))


def test_only_changed_arguments_override_the_params_file():
    """At their defaults nothing is passed; a changed value is passed with the spec's type."""
    module = load_launch()
    defaults = {name: text(arg.default_value) for name, arg in arguments(module).items()}
    assert module.overrides(defaults) == {'simulator': {}, 'analyzer': {}}
    changed = dict(defaults, alpha='0.4', mass='2', max_steps='7', start_paused='true',
                   model='linear', rerun='file', theta_dot0='1.5')
    out = module.overrides(changed)
    assert out['simulator'] == {'alpha': 0.4, 'mass': 2.0, 'max_steps': 7,
                                'start_paused': True, 'model': 'linear', 'theta_dot0': 1.5}
    assert type(out['simulator']['mass']) is float
    assert out['analyzer'] == {'rerun': 'file'}


def test_nodes_namespace_remappings_and_executables():
    """Both nodes are console scripts; every wheel topic is remapped to its relative name."""
    module = load_launch()
    from launch_ros.actions import Node
    scripts = console_scripts()

    class Context:
        launch_configurations = {'namespace': 'w1', 'rviz': 'false'}
    actions = module.launch_nodes(Context())
    nodes = [a for a in actions if isinstance(a, Node)]
    assert [n.node_executable for n in nodes] == ['rimless_simulator', 'rimless_analyzer']
    assert all(n.node_package == 'rimless_ros' and n.node_executable in scripts for n in nodes)
    pairs = dict(module.remappings())
    assert set(pairs) == set(topics.WHEEL_TOPICS)
    assert topics.MARKERS.name in pairs and '/parameter_events' not in pairs
    assert all(dst == src[1:] for src, dst in pairs.items())


def test_rviz_is_skipped_with_a_message_where_rviz2_is_missing(monkeypatch):
    """rviz:=true without rviz2 on PATH logs why; with it, rviz2 gets rviz/rimless.rviz."""
    module = load_launch()
    from launch.actions import LogInfo
    from launch_ros.actions import Node
    assert module.rviz_actions('false', '') == []
    monkeypatch.setattr(module.shutil, 'which', lambda name: None)
    (log,) = module.rviz_actions('true', '')
    assert isinstance(log, LogInfo) and 'rviz2 is not on PATH' in text(log.msg)
    monkeypatch.setattr(module.shutil, 'which', lambda name: '/opt/ros/bin/' + name)
    (rviz,) = module.rviz_actions('true', 'w1')
    assert isinstance(rviz, Node) and rviz.node_executable == 'rviz2'
    assert os.path.isfile(os.path.join(ROOT, 'rviz', 'rimless.rviz'))


def test_config_names_only_declared_parameters():
    """config/rimless.yaml has simulator/analyzer sections with declared parameters only."""
    with open(CONFIG) as f:
        data = yaml.safe_load(f)
    params = {node: {s.name for s in specs} | BUILTIN
              for node, specs in ros_params.node_parameters().items()}
    assert set(data) == {'simulator', 'analyzer'}
    for node, section in data.items():
        values = section['ros__parameters']
        assert set(values) <= params[node], (node, set(values) - params[node])
    assert data['analyzer']['ros__parameters']['use_sim_time'] is True


@pytest.mark.ros
def test_two_namespaces_run_side_by_side():
    """The launch file's namespace + remappings: two wheels, each on its own topics."""
    from diagnostic_msgs.msg import DiagnosticStatus
    from rimless_ros.ros import wire
    from ros_helpers import start_node, TestNode
    remaps = {name: name.lstrip('/') for name in topics.WHEEL_TOPICS}
    alphas = {'/w1': math.pi / 6.0, '/w2': 0.4}
    procs = [start_node('rimless_simulator', {'alpha': alpha, 'start_paused': True},
                        remaps=dict(remaps, __ns=ns)) for ns, alpha in alphas.items()]
    try:
        with TestNode() as t:
            got = {}
            for ns in alphas:
                t.collect(DiagnosticStatus, ns + topics.STATUS.name, topics.STATUS.qos(),
                          lambda m, ns=ns: got.setdefault(ns, wire.parse_status(m)))
            t.spin_until(lambda: len(got) == 2, 20.0, 'the status of both wheels')
            for ns, alpha in alphas.items():
                assert float(got[ns]['alpha']) == pytest.approx(alpha, rel=1e-12), got[ns]
            names = {n for n, _ in t.node.get_topic_names_and_types()}
            assert topics.STATUS.name not in names  # nothing left on the global name
    finally:
        for p in procs:
            p.close()


LAUNCH_RUNNER = """
import sys
from launch import LaunchDescription, LaunchService
from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
args = dict(a.split(':=', 1) for a in sys.argv[2:])
service = LaunchService()
service.include_launch_description(LaunchDescription([IncludeLaunchDescription(
    PythonLaunchDescriptionSource(sys.argv[1]), launch_arguments=args.items())]))
sys.exit(service.run())
"""
"""What ``ros2 launch FILE ARGS`` does (``ros2 launch`` itself needs the ros2cli tools)."""


def ament_prefix(tmp_path: Path) -> Path:
    """Return an ament prefix with rimless_ros: this source tree's share, the venv's scripts."""
    from ros_helpers import executable_command
    prefix = tmp_path / 'prefix'
    index = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages'
    index.mkdir(parents=True)
    (index / 'rimless_ros').write_text('')
    share = prefix / 'share' / 'rimless_ros'
    share.mkdir()
    for name in ('package.xml', 'config', 'launch', 'rviz', 'foxglove'):
        (share / name).symlink_to(os.path.join(ROOT, name))
    lib = prefix / 'lib' / 'rimless_ros'
    lib.mkdir(parents=True)
    for script in ('rimless_simulator', 'rimless_analyzer'):
        command = ' '.join(f"'{part}'" for part in executable_command(script))
        (lib / script).write_text(f'#!/bin/sh\nexec {command} "$@"\n')
        (lib / script).chmod(0o755)
    return prefix


@pytest.mark.ros
def test_two_launches_in_two_namespaces(tmp_path):
    """Two launches (namespace:=w1, w2 alpha:=0.4): two wheels, each analysed on its own."""
    need_launch_ros()
    from diagnostic_msgs.msg import DiagnosticStatus
    from rimless_ros.ros import wire
    from ros_helpers import NodeProcess, TestNode
    from std_msgs.msg import Float64
    env = {'AMENT_PREFIX_PATH': os.pathsep.join(
        [str(ament_prefix(tmp_path)), os.environ.get('AMENT_PREFIX_PATH', '')])}
    alphas = {'/w1': math.pi / 6.0, '/w2': 0.4}
    launches = [NodeProcess([sys.executable, '-c', LAUNCH_RUNNER, LAUNCH,
                             f'namespace:={ns[1:]}', f'alpha:={alpha!r}',
                             'real_time_factor:=4.0'], env=env)
                for ns, alpha in alphas.items()]
    try:
        with TestNode() as t:
            status, periods = {}, {}
            period = topics.ANALYSIS['step_period']
            for ns in alphas:
                t.collect(DiagnosticStatus, ns + topics.STATUS.name, topics.STATUS.qos(),
                          lambda m, ns=ns: status.__setitem__(ns, wire.parse_status(m)))
                t.collect(Float64, ns + period.name, period.qos(),
                          lambda m, ns=ns: periods.setdefault(ns, []).append(m.data))
            t.spin_until(lambda: len(periods) == 2 and len(status) == 2, 30.0,
                         'a step period analysed in both namespaces: ' + ' | '.join(
                             p.output()[-2000:] for p in launches))
            for ns, alpha in alphas.items():
                assert float(status[ns]['alpha']) == pytest.approx(alpha, rel=1e-12)
    finally:
        for p in launches:
            p.close()
    for p in launches:
        assert 'Traceback' not in p.output(), p.output()

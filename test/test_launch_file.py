"""
Static checks of launch/rimless.launch.py and config/rimless.yaml (no launch import).

``launch``/``launch_ros`` are not on PyPI, so the launch file cannot run
here; instead its AST is checked against setup.py's console scripts and the
parameters the nodes declare.
"""

import ast
import os

from rimless_ros.ros import analyzer_node
from rimless_ros.ros import parameters as ros_params
import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LAUNCH = os.path.join(ROOT, 'launch', 'rimless.launch.py')
CONFIG = os.path.join(ROOT, 'config', 'rimless.yaml')
BUILTIN = {'use_sim_time'}


def _parse(path):
    with open(path) as f:
        return ast.parse(f.read(), path)


def console_scripts():
    """Return {script: 'module:function'} from setup.py's entry_points."""
    for node in ast.walk(_parse(os.path.join(ROOT, 'setup.py'))):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values):
                if isinstance(key, ast.Constant) and key.value == 'console_scripts':
                    entries = [ast.literal_eval(e) for e in value.elts]
                    return {e.split('=')[0].strip(): e.split('=')[1].strip() for e in entries}
    raise AssertionError('no console_scripts in setup.py')


def analyzer_parameters():
    """Return the names the analyzer declares (its ``analyzer_node.PARAMETERS`` table)."""
    names = {p.name for p in analyzer_node.PARAMETERS}
    assert names, 'analyzer_node.PARAMETERS is empty'
    return names


def declared():
    """Return node name -> parameter names it accepts."""
    return {'simulator': set(ros_params.PARAMETERS['simulator']) | BUILTIN,
            'analyzer': analyzer_parameters() | BUILTIN}


def launch_nodes():
    """Return the keyword arguments (AST nodes) of every Node(...) call of the launch file."""
    calls = []
    for node in ast.walk(_parse(LAUNCH)):
        if isinstance(node, ast.Call) and getattr(node.func, 'id', None) == 'Node':
            calls.append({k.arg: k.value for k in node.keywords})
    return calls


def test_launch_executables_exist():
    """Every executable of the launch file is a console script of setup.py."""
    scripts = console_scripts()
    nodes = launch_nodes()
    assert {ast.literal_eval(n['executable']) for n in nodes} == {
        'rimless_simulator', 'rimless_analyzer'}
    for n in nodes:
        assert ast.literal_eval(n['package']) == 'rimless_ros'
        assert ast.literal_eval(n['executable']) in scripts


def test_launch_parameters_are_declared():
    """Inline parameters of each Node are declared by that node; the config file is passed."""
    params = declared()
    for n in launch_nodes():
        name = ast.literal_eval(n['name'])
        items = n['parameters'].elts
        assert any(isinstance(i, ast.Name) and i.id == 'config' for i in items), name
        for item in items:
            if isinstance(item, ast.Dict):
                keys = {ast.literal_eval(k) for k in item.keys}
                assert keys <= params[name], (name, keys - params[name])


def test_launch_arguments():
    """The launch arguments alpha, phi, model are declared and used."""
    source = open(LAUNCH).read()
    args = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Call) and getattr(node.func, 'id', None) in (
                'DeclareLaunchArgument', 'LaunchConfiguration'):
            args.add((node.func.id, ast.literal_eval(node.args[0])))
    for name in ('alpha', 'phi', 'model'):
        assert ('DeclareLaunchArgument', name) in args
        assert ('LaunchConfiguration', name) in args


def test_config_names_only_declared_parameters():
    """config/rimless.yaml has simulator/analyzer sections with declared parameters only."""
    with open(CONFIG) as f:
        data = yaml.safe_load(f)
    params = declared()
    assert set(data) == {'simulator', 'analyzer'}
    for node, section in data.items():
        values = section['ros__parameters']
        assert set(values) <= params[node], (node, set(values) - params[node])
    sim = data['simulator']['ros__parameters']
    # The values themselves pass the node's validation (theta_dot0 left to its default).
    full = {p.name: p.default for p in ros_params.SIMULATOR_PARAMETERS}
    full.update(sim)
    full['theta_dot0'] = ros_params.startup_theta_dot0(full)
    ros_params.validate(full)
    for key, value in sim.items():
        spec = ros_params.SPECS[key]
        expected = {'double': float, 'integer': int, 'string': str, 'bool': bool}[spec.kind]
        assert type(value) is expected, (key, value)
    assert data['analyzer']['ros__parameters']['use_sim_time'] is True

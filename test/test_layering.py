"""
The layers import only downward: core < visualization < ros < cli.

Each layer is imported in a fresh interpreter with the forbidden packages
blocked by a ``sys.meta_path`` finder that raises ImportError for them, and
every module of the layer is imported (found with :mod:`pkgutil`, so a new
module is covered without touching this file).  A blocked import is recorded
even when the importing code catches the ImportError, so an optional-import
fallback cannot hide a violation.  A second, static check reads every
``import`` statement of the layer (also those inside functions, which the
import-time check cannot see).

The rules:

* ``rimless_ros.core``: no ROS (rclpy, ``*_msgs``/``*_srvs``/``*_interfaces``,
  rosidl), no rerun, no ``rimless_ros.visualization``/``ros``/``cli``;
* ``rimless_ros.visualization``: no ROS, no ``rimless_ros.ros``/``cli``;
* ``rimless_ros.ros``: no ``rimless_ros.cli``;
* ``rimless_ros.cli``: anything.

The self-checks at the end build a throw-away package with a violation and
show that both checks report it (file and imported name).

Run as a script, ``python test/test_layering.py PACKAGE FORBIDDEN...`` is the
subprocess side of :func:`import_layer`: it prints one JSON object.
"""

from __future__ import annotations

import ast
import fnmatch
import importlib
import importlib.abc
import json
import os
import pkgutil
import subprocess
import sys
import traceback
from typing import Dict, List, Optional, Sequence, Tuple

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGE = 'rimless_ros'

ROS = ('rclpy', 'rosidl*', '*_msgs', '*_srvs', '*_interfaces')
"""ROS client library and message packages (``*`` = any characters)."""
RERUN = ('rerun', 'rerun_bindings')

LAYERS: Dict[str, Tuple[str, ...]] = {
    'core': ROS + RERUN + tuple(f'{PACKAGE}.{up}' for up in ('visualization', 'ros', 'cli')),
    'visualization': ROS + tuple(f'{PACKAGE}.{up}' for up in ('ros', 'cli')),
    'ros': (f'{PACKAGE}.cli',),
    'cli': (),
}
"""Layer (subpackage of rimless_ros) -> the packages it must not import."""

KNOWN_STATIC_VIOLATIONS: Dict[str, str] = {}
"""File -> why it is expected to fail the static check (strict xfail: remove when fixed)."""


def matches(name: str, pattern: str) -> bool:
    """Return whether module ``name`` is ``pattern`` or inside it (``*`` in the top name)."""
    if '*' in pattern:
        return fnmatch.fnmatchcase(name.split('.')[0], pattern)
    return name == pattern or name.startswith(pattern + '.')


class Blocker(importlib.abc.MetaPathFinder):
    """A meta path finder that refuses the forbidden packages and records who asked."""

    def __init__(self, forbidden: Sequence[str]) -> None:
        """Block every module matching one of ``forbidden`` (see :func:`matches`)."""
        self.forbidden = tuple(forbidden)
        self.blocked: List[Dict[str, str]] = []

    def find_spec(self, fullname: str, path: object, target: object = None) -> None:
        """Raise ImportError for a forbidden module; let every other one through."""
        rule = next((p for p in self.forbidden if matches(fullname, p)), None)
        if rule is None:
            return None
        where = _importer()
        self.blocked.append({'module': fullname, 'rule': rule, 'where': where})
        raise ModuleNotFoundError(
            f'layering: {fullname} is forbidden here ({rule}), imported at {where}',
            name=fullname)


def _importer() -> str:
    """Return 'file:line' of the first frame outside importlib and this file."""
    here = os.path.abspath(__file__)
    for frame in reversed(traceback.extract_stack()):
        name = frame.filename
        if name.startswith('<frozen') or 'importlib' in name or os.path.abspath(name) == here:
            continue
        return f'{os.path.relpath(name, ROOT)}:{frame.lineno}'
    return '?'


def walk_modules(package: str) -> List[str]:
    """Import ``package`` and return it and all its submodules (recursively)."""
    pkg = importlib.import_module(package)
    names = [package]
    for info in pkgutil.walk_packages(pkg.__path__, prefix=package + '.'):
        names.append(info.name)
    return names


def run_check(package: str, forbidden: Sequence[str]) -> Dict[str, object]:
    """
    Import ``package`` and every module in it with ``forbidden`` blocked.

    Runs in the subprocess.  Returns {'modules': [...], 'errors': {module:
    message}, 'blocked': [{'module', 'rule', 'where'}], 'preloaded': [...]}.
    """
    blocker = Blocker(forbidden)
    preloaded = sorted(n for n in sys.modules
                       if n.split('.')[0] == package.split('.')[0]
                       or any(matches(n, p) for p in forbidden))
    sys.meta_path.insert(0, blocker)
    errors: Dict[str, str] = {}
    modules: List[str] = []
    try:
        modules = walk_modules(package)
    except Exception as exc:  # noqa: B902 - reported, the parent test fails on it
        errors[package] = f'{type(exc).__name__}: {exc}'
    for name in modules:
        try:
            importlib.import_module(name)
        except Exception as exc:  # noqa: B902 - reported, the parent test fails on it
            errors[name] = f'{type(exc).__name__}: {exc}'
    return {'modules': modules, 'errors': errors, 'blocked': blocker.blocked,
            'preloaded': preloaded}


def import_layer(package: str, forbidden: Sequence[str],
                 extra_path: Optional[str] = None) -> Dict[str, object]:
    """Run :func:`run_check` in a fresh interpreter (``extra_path`` first on sys.path)."""
    env = dict(os.environ)
    if extra_path:
        env['PYTHONPATH'] = os.pathsep.join([extra_path] + [
            p for p in [env.get('PYTHONPATH')] if p])
    proc = subprocess.run([sys.executable, os.path.abspath(__file__), package, *forbidden],
                          capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def violations(report: Dict[str, object]) -> List[str]:
    """Return one line per violation of an :func:`import_layer` report."""
    out = [f"{b['where']}: imports {b['module']} (forbidden: {b['rule']})"
           for b in report['blocked']]
    out += [f'{name} failed to import: {msg}' for name, msg in report['errors'].items()
            if not any(b['module'] in msg for b in report['blocked'])]
    out += [f'{name} was imported before the blocker' for name in report['preloaded']]
    return out


def static_imports(path: str) -> List[Tuple[int, str]]:
    """Return (line, module) of every import statement in ``path`` (functions included)."""
    with open(path) as f:
        tree = ast.parse(f.read(), path)
    found: List[Tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append((node.lineno, node.module))
            # 'from rimless_ros import ros' imports the subpackage rimless_ros.ros.
            found += [(node.lineno, f'{node.module}.{alias.name}') for alias in node.names]
    return found


def static_violations(path: str, forbidden: Sequence[str]) -> List[str]:
    """Return 'file:line imports X' for each forbidden import statement in ``path``."""
    rel = os.path.relpath(path, ROOT)
    found: Dict[Tuple[int, str], str] = {}
    for line, name in static_imports(path):
        for rule in forbidden:
            if matches(name, rule):
                found.setdefault((line, rule), f'{rel}:{line}: imports {name} (forbidden: {rule})')
    return list(found.values())


def layer_files(root: str, package: str) -> List[str]:
    """Return the .py files of package directory ``root/package`` (recursively)."""
    base = os.path.join(root, *package.split('.'))
    return sorted(os.path.join(d, f) for d, _, files in os.walk(base)
                  for f in files if f.endswith('.py'))


# ----------------------------------------------------------------------- the tests

def _layer_params():
    import pytest
    return [pytest.param(layer, id=layer) for layer in LAYERS]


def _static_params():
    import pytest
    params = []
    for layer, forbidden in LAYERS.items():
        for path in layer_files(ROOT, f'{PACKAGE}.{layer}'):
            rel = os.path.relpath(path, ROOT)
            marks = ([pytest.mark.xfail(reason=KNOWN_STATIC_VIOLATIONS[rel], strict=True)]
                     if rel in KNOWN_STATIC_VIOLATIONS else [])
            params.append(pytest.param(path, forbidden, id=rel, marks=marks))
    return params


if __name__ != '__main__':
    import pytest

    @pytest.mark.parametrize('layer', _layer_params())
    def test_layer_imports_only_downward(layer):
        """Every module of the layer imports with the higher layers and libraries blocked."""
        report = import_layer(f'{PACKAGE}.{layer}', LAYERS[layer])
        assert len(report['modules']) > 1, report  # the walk found the modules
        assert not violations(report), '\n'.join(violations(report))

    @pytest.mark.parametrize('path, forbidden', _static_params())
    def test_no_forbidden_import_statement(path, forbidden):
        """No import statement of the layer (at top or in a function) names a higher layer."""
        found = static_violations(path, forbidden)
        assert not found, '\n'.join(found)

    def test_every_subpackage_is_a_layer():
        """A new subpackage of rimless_ros must get its rules here."""
        subpackages = {info.name for info in pkgutil.iter_modules(
            [os.path.join(ROOT, PACKAGE)]) if info.ispkg}
        assert subpackages == set(LAYERS)

    # -- the checks can fail: a throw-away package 'fakepkg' with one bad module.

    BAD = {
        'rclpy': ('bad.py', 'import rclpy\n'),
        'rclpy_caught': ('bad.py', 'try:\n    import rclpy\nexcept ImportError:\n'
                                   '    rclpy = None\n'),
        'message': ('bad.py', 'from sensor_msgs.msg import JointState\n'),
        'rerun': ('bad.py', 'import rerun as rr\n'),
        'higher_layer': ('bad.py', 'from fakepkg.ros import node\n'),
        'higher_via_parent': ('bad.py', 'from fakepkg import cli\n'),
        'nested': ('sub/bad.py', 'import fakepkg.cli.main\n'),
    }
    """Kind of violation -> (file in fakepkg/core, its source)."""

    def _fake_package(tmp_path, relpath, source):
        for sub in ('core', 'core/sub', 'ros', 'cli'):
            (tmp_path / 'fakepkg' / sub).mkdir(parents=True, exist_ok=True)
            (tmp_path / 'fakepkg' / sub / '__init__.py').write_text('')
        (tmp_path / 'fakepkg' / '__init__.py').write_text('')
        (tmp_path / 'fakepkg' / 'core' / 'good.py').write_text('import math\n')
        (tmp_path / 'fakepkg' / 'ros' / 'node.py').write_text('')
        (tmp_path / 'fakepkg' / 'cli' / 'main.py').write_text('')
        (tmp_path / 'fakepkg' / 'core' / relpath).write_text(source)
        return tmp_path

    FAKE_RULES = ROS + RERUN + ('fakepkg.ros', 'fakepkg.cli')

    @pytest.mark.parametrize('kind', sorted(BAD))
    def test_self_check_catches_a_violation(tmp_path, kind):
        """The import-time check reports a bad module of a fake core layer, naming the file."""
        relpath, source = BAD[kind]
        root = _fake_package(tmp_path, relpath, source)
        report = import_layer('fakepkg.core', FAKE_RULES, extra_path=str(root))
        found = violations(report)
        assert found, report
        assert any(relpath in line for line in found), found
        path = str(tmp_path / 'fakepkg' / 'core' / relpath)
        assert static_violations(path, FAKE_RULES), source
        assert 'fakepkg.core.good' in report['modules']

    def test_self_check_passes_a_clean_layer(tmp_path):
        """Without a bad module the same fake layer passes (the check is not always red)."""
        root = _fake_package(tmp_path, 'bad.py', 'import math\n')
        report = import_layer('fakepkg.core', FAKE_RULES, extra_path=str(root))
        assert violations(report) == []

    def test_self_check_static_sees_function_level_imports(tmp_path):
        """The static check finds an import inside a function, which import-time cannot."""
        path = tmp_path / 'lazy.py'
        path.write_text('def f():\n    from fakepkg.cli import main\n    return main\n')
        assert static_violations(str(path), FAKE_RULES) == [
            f'{os.path.relpath(str(path), ROOT)}:2: imports fakepkg.cli (forbidden: fakepkg.cli)']
        path.write_text('def f():\n    import json\n')
        assert static_violations(str(path), FAKE_RULES) == []


if __name__ == '__main__':
    print(json.dumps(run_check(sys.argv[1], sys.argv[2:])))


def test_readme_layout_lists_every_module():
    """The README's layout section names every module of the package (one line each)."""
    readme = open(os.path.join(ROOT, 'README.md'), encoding='utf-8').read()
    layout = readme[readme.index('## Layout'):]
    missing = []
    for layer in LAYERS:
        folder = os.path.join(ROOT, 'rimless_ros', layer)
        start = layout.index(f'rimless_ros/{layer}/')
        end = layout.find('\nrimless_ros/', start + 1)
        section = layout[start:end if end > 0 else len(layout)]
        for name in sorted(os.listdir(folder)):
            if name.endswith('.py') and name != '__init__.py' and f'  {name} ' not in section:
                missing.append(f'rimless_ros/{layer}/{name}')
    assert not missing, f'not in the README layout: {missing}'

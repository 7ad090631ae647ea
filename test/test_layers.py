"""
The layers are the subpackages: each imports only those below it, the pure ones no ROS.

The order, bottom to top: ``core`` < ``identification`` < ``config`` < ``node`` < ``tools`` <
``demo``. A module may import its own layer and the layers below; ``core``, ``identification``
and ``config`` import no ROS module; no module imports a cycle. The rule is read from the
package tree itself (every module, every import, function-level ones included), so a new
module is checked the day it is added.
"""

import ast
import json
import os
import subprocess
import sys

import pytest

PACKAGE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'peis_ros')
LAYERS = ('core', 'identification', 'config', 'node', 'tools', 'demo')
PURE_LAYERS = ('core', 'identification', 'config')
# Modules of ROS (rclpy and the message packages); none may be imported by the pure layers.
ROS_PREFIXES = ('rclpy', 'rcl_interfaces', 'rpyutils', 'builtin_interfaces', 'std_msgs',
                'sensor_msgs', 'geometry_msgs', 'diagnostic_msgs', 'rosgraph_msgs',
                'trajectory_msgs', 'control_msgs', 'action_msgs', 'ament_index_python')


def package_modules(root):
    """Return ``{dotted name: path}`` of every module below the package folder ``root``."""
    top = os.path.basename(root)
    out = {}
    for folder, _, files in os.walk(root):
        for name in files:
            if name.endswith('.py'):
                rel = os.path.relpath(os.path.join(folder, name), os.path.dirname(root))
                dotted = rel[:-3].replace(os.sep, '.')
                if dotted.endswith('.__init__'):
                    dotted = dotted[:-len('.__init__')]
                out[dotted] = os.path.join(folder, name)
    assert top in out, f'{root} is not a package'
    return out


def imports_of(path, dotted, modules):
    """Return what ``path`` imports: package modules resolved to modules, others as named."""
    tree = ast.parse(open(path).read(), path)
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ''
            if node.level:
                parts = dotted.split('.')
                if not path.endswith('__init__.py'):
                    parts = parts[:-1]
                parts = parts[:len(parts) - node.level + 1]
                base = '.'.join(parts + ([base] if base else []))
            for alias in node.names:
                child = f'{base}.{alias.name}'
                found.add(child if child in modules else base)
    return found


def layer_of(dotted):
    """Return the layer of a package module (``None`` for the package's own __init__)."""
    parts = dotted.split('.')
    return parts[1] if len(parts) > 1 else None


def violations(root):
    """Return every broken rule of the package tree ``root`` as a line of text."""
    modules = package_modules(root)
    top = os.path.basename(root)
    graph = {}
    problems = []
    for dotted, path in sorted(modules.items()):
        imported = imports_of(path, dotted, modules)
        graph[dotted] = {m for m in imported if m in modules and m != dotted}
        layer = layer_of(dotted)
        if layer is not None and layer not in LAYERS:
            problems.append(f'{dotted}: {layer!r} is not a layer ({", ".join(LAYERS)})')
            continue
        for other in sorted(imported):
            if other.split('.')[0] in ROS_PREFIXES and layer in PURE_LAYERS:
                problems.append(f'{dotted} ({layer}) imports ROS module {other}')
            if other.split('.')[0] != top or other not in modules:
                continue
            below = layer_of(other)
            if layer is None or below is None:
                continue
            if below in LAYERS and LAYERS.index(below) > LAYERS.index(layer):
                problems.append(f'{dotted} ({layer}) imports {other} ({below}), a layer above')
    problems.extend(f'import cycle: {" -> ".join(cycle)}' for cycle in cycles(graph))
    return problems


def cycles(graph):
    """Return one cycle (a list of modules, first repeated last) per cyclic component."""
    found, state = [], {}

    def visit(node, stack):
        state[node] = 'open'
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 'open':
                found.append(stack[stack.index(nxt):] + [nxt])
            elif nxt not in state:
                visit(nxt, stack)
        stack.pop()
        state[node] = 'done'

    for node in sorted(graph):
        if node not in state:
            visit(node, [])
    return found


def test_the_package_tree_keeps_its_layers():
    assert violations(PACKAGE) == []


def test_every_layer_is_a_subpackage():
    found = {layer_of(m) for m in package_modules(PACKAGE)} - {None}
    assert found == set(LAYERS)


def _write(root, files):
    for rel, text in files.items():
        path = os.path.join(root, rel)
        os.makedirs(os.path.dirname(path), exist_ok=True)
        with open(path, 'w') as f:
            f.write(text)


@pytest.mark.parametrize('files, expected', [
    ({'core/a.py': 'import rclpy\n'}, 'pkg.core.a (core) imports ROS module rclpy'),
    ({'config/a.py': 'def f():\n    from std_msgs.msg import Float64\n'},
     'pkg.config.a (config) imports ROS module std_msgs.msg'),
    ({'core/a.py': 'from pkg.node import b\n', 'node/b.py': ''},
     'pkg.core.a (core) imports pkg.node.b (node), a layer above'),
    ({'config/a.py': 'from ..node.b import x\n', 'node/b.py': 'x = 1\n'},
     'pkg.config.a (config) imports pkg.node.b (node), a layer above'),
    ({'core/a.py': 'from pkg.core import b\n', 'core/b.py': 'def f():\n    import pkg.core.a\n'},
     'import cycle: pkg.core.a -> pkg.core.b -> pkg.core.a'),
    ({'misc/a.py': ''}, "pkg.misc.a: 'misc' is not a layer"),
])
def test_the_layer_rule_catches(tmp_path, files, expected):
    root = tmp_path / 'pkg'
    base = {'__init__.py': '', **{f'{layer}/__init__.py': '' for layer in LAYERS}}
    _write(str(root), {**base, **files})
    found = violations(str(root))
    assert any(line.startswith(expected) for line in found), found


def test_the_layer_rule_passes_a_clean_tree(tmp_path):
    root = tmp_path / 'pkg'
    base = {'__init__.py': '', **{f'{layer}/__init__.py': '' for layer in LAYERS}}
    _write(str(root), {**base, 'core/a.py': 'import numpy\n',
                       'node/b.py': 'import rclpy\nfrom pkg.core import a\n',
                       'demo/c.py': 'from pkg.node import b\nfrom pkg.tools import d\n',
                       'tools/d.py': 'from ..config import e\n', 'config/e.py': ''})
    assert violations(str(root)) == []


def _ros_modules_after(code):
    """Run ``code`` in a fresh interpreter; return the ROS modules it left in sys.modules."""
    probe = (f'{code}\nimport json, sys\n'
             f'print(json.dumps(sorted(m for m in sys.modules if m.split(".")[0] in '
             f'{ROS_PREFIXES!r})))')
    done = subprocess.run([sys.executable, '-c', probe], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_pure_layers_load_no_ros():
    """Importing every module of the pure layers (and what they import) loads no ROS."""
    pure = sorted(m for m in package_modules(PACKAGE) if layer_of(m) in PURE_LAYERS)
    assert _ros_modules_after('\n'.join(f'import {m}' for m in pure)) == []


def test_the_design_worker_designs_without_ros():
    """A design through the worker process: neither this process nor the worker loads ROS."""
    code = """
import sys
sys.path.insert(0, TEST_DIR)
from peis_ros.config.plan import ShaperConfig
from worker_helpers import worker_on_the_cpu, WORKER_WAIT_S
with worker_on_the_cpu() as worker:
    train = worker.design(ShaperConfig.defaults(humps=3))
    assert train is not None and train.name == 'pei3', train
    ros = worker._pool.submit(eval, "sorted(m for m in __import__('sys').modules "
                              "if m.split('.')[0] in %r)" % (ROS_NAMES,)).result(WORKER_WAIT_S)
    assert ros == [], ros  # the worker's modules
""".replace('ROS_NAMES', repr(ROS_PREFIXES)).replace(
        'TEST_DIR', repr(os.path.dirname(os.path.abspath(__file__))))
    assert _ros_modules_after(code) == []

"""The package seams: what each core may load, and facts written in one place only.

- The planner core and node load no controller module (and so no MuJoCo); the controller
  imports nothing of the planner; the planner imports nothing of the controller.
- The training rollout and environment load no ROS message package and no rclpy; nothing
  under training/ edits sys.path, and its scripts only call a gaitnet_training main().
- The default policy name and the planner period are literals in one module each.
- No import cycles among the project's modules (lazy imports in functions included).
"""

from __future__ import annotations

import ast
import json
from pathlib import Path
import re
import subprocess
import sys

from gaitnet_planner.registry import DEFAULT_POLICY
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
SRC = ROOT / 'ros2_ws' / 'src'
TRAINING = ROOT / 'training'
# Python files of the project itself (tests aside: they may name a policy to run it).
SOURCE_DIRS = (SRC, TRAINING, ROOT / 'bench')


def loaded_modules(code: str, cwd: Path = ROOT) -> list[str]:
    """sys.modules after running `code` in a fresh interpreter."""
    probe = f'{code}\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))'
    out = subprocess.run([sys.executable, '-c', probe], cwd=cwd, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def top_level(modules: list[str], names: tuple[str, ...]) -> list[str]:
    return [m for m in modules if m.split('.')[0] in names]


def python_files() -> list[Path]:
    files = []
    for d in SOURCE_DIRS:
        files += [f for f in d.rglob('*.py') if 'build' not in f.relative_to(ROOT).parts[:2]]
    return sorted(files)


def imports_of(path: Path) -> set[str]:
    """Every absolute module a file imports, lazy imports in functions included."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module)
    return out


def test_planner_loads_no_controller_module() -> None:
    loaded = loaded_modules('import gaitnet_planner.policies, gaitnet_planner.node')
    assert 'gaitnet_planner.node' in loaded
    assert top_level(loaded, ('gaitnet_control', 'mujoco')) == []


@pytest.mark.parametrize('importer, imported', [('gaitnet_planner', 'gaitnet_control'),
                                                ('gaitnet_control', 'gaitnet_planner')])
def test_packages_do_not_import_each_other(importer: str, imported: str) -> None:
    found = [f'{f.relative_to(SRC)} imports {m}' for f in sorted((SRC / importer).rglob('*.py'))
             for m in sorted(imports_of(f)) if m.split('.')[0] == imported]
    assert found == []


def test_training_rollout_and_env_load_no_ros() -> None:
    loaded = loaded_modules('import gaitnet_training.rollout, gaitnet_training.env')
    assert 'gaitnet_training.env' in loaded and 'gaitnet_training.rollout' in loaded
    ros = ('rclpy', 'gaitnet_msgs', 'builtin_interfaces', 'geometry_msgs', 'std_msgs')
    assert top_level(loaded, ros) == []


def sys_path_edits(path: Path) -> list[int]:
    """Lines that change sys.path: a call of a sys.path method or an assignment to it."""
    def is_sys_path(n: ast.AST) -> bool:
        return (isinstance(n, ast.Attribute) and n.attr == 'path'
                and isinstance(n.value, ast.Name) and n.value.id == 'sys')

    lines = []
    for n in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if (isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute)
                and is_sys_path(n.func.value)):
            lines.append(n.lineno)
        elif isinstance(n, (ast.Assign, ast.AugAssign)):
            targets = n.targets if isinstance(n, ast.Assign) else [n.target]
            if any(is_sys_path(t) or (isinstance(t, ast.Subscript) and is_sys_path(t.value))
                   for t in targets):
                lines.append(n.lineno)
    return sorted(lines)


def test_training_edits_no_sys_path() -> None:
    files = sorted(TRAINING.glob('*.py')) + sorted((SRC / 'gaitnet_training').rglob('*.py'))
    assert len(files) > 10
    found = [f'{f.relative_to(ROOT)}:{line}' for f in files for line in sys_path_edits(f)]
    assert found == []


def test_the_sys_path_scan_finds_each_form(tmp_path: Path) -> None:
    f = tmp_path / 'm.py'
    f.write_text('import sys\nsys.path.insert(0, "x")\nsys.path.append("y")\n'
                 'sys.path[:0] = ["z"]\nsys.path += ["w"]\nprint(sys.path)\n')
    assert sys_path_edits(f) == [2, 3, 4, 5]


def test_training_scripts_are_thin() -> None:
    """Each training/ script only runs the main() of a gaitnet_training module."""
    for f in sorted(TRAINING.glob('*.py')):
        tree = ast.parse(f.read_text(), filename=str(f))
        imports = imports_of(f) - {'sys'}
        assert len(imports) == 1 and next(iter(imports)).startswith('gaitnet_training.'), f
        assert sum(isinstance(n, (ast.FunctionDef, ast.ClassDef)) for n in tree.body) == 0, f


def test_the_scan_sees_lazy_imports(tmp_path: Path) -> None:
    f = tmp_path / 'm.py'
    f.write_text('def g():\n    from gaitnet_control.kinematics import Kinematics\n')
    assert imports_of(f) == {'gaitnet_control.kinematics'}


# ------------------------------------------------------------------------ import cycles
def project_modules(roots: list[Path]) -> dict[str, Path]:
    """Dotted module name -> file for every package under each root (a folder holding
    package folders, as ros2_ws/src/<pkg>/)."""
    mods: dict[str, Path] = {}
    for root in roots:
        for init in sorted(root.glob('*/*/__init__.py')):
            pkg_dir = init.parent
            for f in sorted(pkg_dir.rglob('*.py')):
                parts = f.relative_to(pkg_dir.parent).with_suffix('').parts
                name = '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)
                mods[name] = f
    return mods


def import_graph(mods: dict[str, Path]) -> dict[str, set[str]]:
    """module -> the project modules it imports (`from pkg import mod` counts as pkg.mod)."""
    graph: dict[str, set[str]] = {}
    for name, path in mods.items():
        edges: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                edges.update(a.name for a in node.names if a.name in mods)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                subs = {f'{node.module}.{a.name}' for a in node.names} & mods.keys()
                edges.update(subs or ({node.module} & mods.keys()))
        graph[name] = edges - {name}
    return graph


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected groups of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    groups: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                groups.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(groups)


def test_no_import_cycles() -> None:
    mods = project_modules([SRC])
    assert {'gaitnet_planner.policies', 'gaitnet_tools.ros2cli',
            'gaitnet_training.env'} <= mods.keys()
    assert import_cycles(import_graph(mods)) == []


def test_the_cycle_scan_finds_a_lazy_cycle(tmp_path: Path) -> None:
    pkg = tmp_path / 'src' / 'p' / 'p'
    pkg.mkdir(parents=True)
    (pkg / '__init__.py').write_text('')
    (pkg / 'a.py').write_text('from p.b import f\n')
    (pkg / 'b.py').write_text('def f():\n    from p import c\n')
    (pkg / 'c.py').write_text('import p.a\n')
    (pkg / 'd.py').write_text('from p import a\n')
    graph = import_graph(project_modules([tmp_path / 'src']))
    assert graph['p.d'] == {'p.a'}
    assert import_cycles(graph) == [['p.a', 'p.b', 'p.c']]


# ------------------------------------------------------------------- facts in one place
def string_literals(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(), filename=str(path))
    return [(n.lineno, n.value) for n in ast.walk(tree)
            if isinstance(n, ast.Constant) and isinstance(n.value, str)]


def test_default_policy_name_is_written_once() -> None:
    where = sorted({str(f.relative_to(ROOT)) for f in python_files()
                    for _, s in string_literals(f) if s == DEFAULT_POLICY})
    assert where == ['ros2_ws/src/gaitnet_planner/gaitnet_planner/registry.py']
    params = yaml.safe_load((SRC / 'gaitnet_planner/config/planner.yaml').read_text())
    assert 'policy' not in params['planner']['ros__parameters']


# A name for the planner period: the rate, its period in s or in physics ticks.
PERIOD_NAME = re.compile(r'(planner|decision|heightmap)_?(rate|dt|period|ticks)|^period_ticks$',
                         re.IGNORECASE)
# Literals of the period in files the planner-period refactor could not edit yet:
# (file, name). Each must still be there (else remove it from this list).
CONSTANTS = 'ros2_ws/src/gaitnet_common/gaitnet_common/constants.py'
PENDING: set[tuple[str, str]] = set()


def numeric_period_literals(path: Path) -> list[tuple[str, int]]:
    """(name, line) of each planner-period-like name given a number literal: assignments,
    dataclass fields, keyword arguments, function defaults and dict entries."""
    out: list[tuple[str, int]] = []

    def number(v: ast.AST | None) -> bool:
        if isinstance(v, ast.UnaryOp):
            v = v.operand
        return (isinstance(v, ast.Constant) and isinstance(v.value, (int, float))
                and not isinstance(v.value, bool))

    def add(name: str, value: ast.AST | None, line: int) -> None:
        if PERIOD_NAME.search(name) and number(value):
            out.append((name, line))

    for n in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(n, ast.Assign):
            for t in n.targets:
                if isinstance(t, (ast.Name, ast.Attribute)):
                    add(t.id if isinstance(t, ast.Name) else t.attr, n.value, n.lineno)
        elif isinstance(n, ast.AnnAssign) and isinstance(n.target, (ast.Name, ast.Attribute)):
            t = n.target
            add(t.id if isinstance(t, ast.Name) else t.attr, n.value, n.lineno)
        elif isinstance(n, ast.keyword) and n.arg:
            add(n.arg, n.value, n.value.lineno)
        elif isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)):
            args = n.args.posonlyargs + n.args.args
            for a, d in zip(args[len(args) - len(n.args.defaults):], n.args.defaults):
                add(a.arg, d, d.lineno)
            for a, d in zip(n.args.kwonlyargs, n.args.kw_defaults):
                add(a.arg, d, a.lineno)
        elif isinstance(n, ast.Dict):
            for k, v in zip(n.keys, n.values):
                if isinstance(k, ast.Constant) and isinstance(k.value, str):
                    add(k.value, v, k.lineno)
    return out


def test_planner_period_is_written_once() -> None:
    found = {(str(f.relative_to(ROOT)), name, line) for f in python_files()
             for name, line in numeric_period_literals(f)}
    pending_files = {p for p, _ in PENDING}
    assert {p for p, _, _ in found} - pending_files == {CONSTANTS}, sorted(found)
    for path, name in sorted(PENDING):
        assert any(p == path and n == name for p, n, _ in found), (
            f'{path}: {name} no longer a literal: remove it from PENDING')


def test_the_period_scan_finds_each_form(tmp_path: Path) -> None:
    f = tmp_path / 'm.py'
    f.write_text('PLANNER_RATE_HZ = 25.0\nclass C:\n    period_ticks: int = 40\n'
                 'def f(planner_rate_hz=25.0, *, decision_dt=0.04): ...\n'
                 "d = {'planner_rate_hz': 25.0}\nC(decision_ticks=40)\nx = 25.0\n"
                 'period_ticks = PLANNER_PERIOD_TICKS\n')
    names = [n for n, _ in numeric_period_literals(f)]
    assert sorted(names) == sorted(['PLANNER_RATE_HZ', 'period_ticks', 'planner_rate_hz',
                                    'decision_dt', 'planner_rate_hz', 'decision_ticks'])


GEOMETRY = 'ros2_ws/src/gaitnet_common/gaitnet_common/geometry.py'
SHARED_GEOMETRY = ('quat_to_mat', 'mat_to_rpy', 'yaw_of', 'yaw_rotation', 'nominal_foot_world',
                   'support_margins', 'heightmap_cells')
# Module-level copies the geometry refactor could not remove yet (file, function); each must
# still be there (else remove it from this list).
PENDING_GEOMETRY: set[tuple[str, str]] = set()


def test_shared_geometry_is_defined_once() -> None:
    defined = {(str(f.relative_to(ROOT)), n.name) for f in python_files()
               for n in ast.parse(f.read_text(), filename=str(f)).body
               if isinstance(n, ast.FunctionDef) and n.name in SHARED_GEOMETRY}
    assert defined - PENDING_GEOMETRY == {(GEOMETRY, name) for name in SHARED_GEOMETRY}
    assert PENDING_GEOMETRY <= defined, 'a pending copy is gone: remove it from the list'

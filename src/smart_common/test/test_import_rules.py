"""The package import rules of docs/architecture.md, checked on the source (ast, nothing imported).

- Only smart_bt_bridge imports smart_bt_bridge (the serial links are the bridge's own).
- The pure packages (smart_common, smart_petri, smart_sim) import no ROS: no
  rclpy, no rosidl, no ``*_msgs`` / ``*_srvs`` / ``*_interfaces`` package;
  ament_index_python only inside a try block (an optional share-folder
  lookup that works without it).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[2]
PURE = ('smart_common', 'smart_petri', 'smart_sim')
PRIVATE = {'smart_bt_bridge'}


def ros_module(top: str) -> bool:
    """True for a top-level module name that belongs to ROS 2."""
    return (top in ('rclpy', 'rosidl_runtime_py', 'rosidl_parser', 'rosbag2_py', 'launch', 'launch_ros')
            or top.startswith('rosidl') or top.endswith(('_msgs', '_srvs', '_interfaces')))


def imports(path: Path) -> list[tuple[int, str, bool]]:
    """(line, top-level module, inside a try block) of every absolute import of a file."""
    tree = ast.parse(path.read_text(encoding='utf-8'), str(path))
    guarded: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Try):
            for child in node.body:
                guarded.update(id(n) for n in ast.walk(child))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name.split('.')[0], id(node) in guarded) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.append((node.lineno, node.module.split('.')[0], id(node) in guarded))
    return out


def package_files() -> list[tuple[str, Path]]:
    files = []
    for pkg in sorted(p for p in SRC.iterdir() if (p / 'package.xml').is_file()):
        files += [(pkg.name, f) for f in sorted(pkg.rglob('*.py')) if 'build' not in f.parts]
    return files


FILES = package_files()


def test_the_source_tree_is_seen():
    names = {pkg for pkg, _ in FILES}
    assert set(PURE) | PRIVATE | {'smart_control', 'smart_vision'} <= names
    assert len(FILES) > 50


def test_only_the_bridge_imports_the_bridge():
    bad = [f'{path.relative_to(SRC)}:{line} imports {mod}'
           for pkg, path in FILES for line, mod, _ in imports(path) if mod in PRIVATE and pkg not in PRIVATE]
    assert not bad, 'smart_bt_bridge is private to its package:\n' + '\n'.join(bad)


@pytest.mark.parametrize('package', PURE)
def test_pure_packages_import_no_ros(package):
    bad = []
    for pkg, path in FILES:
        if pkg != package:
            continue
        for line, mod, guarded in imports(path):
            if ros_module(mod) or (mod == 'ament_index_python' and not guarded):
                bad.append(f'{path.relative_to(SRC)}:{line} imports {mod}')
    assert not bad, f'{package} is pure (no ROS):\n' + '\n'.join(bad)


def test_the_checker_sees_a_violation(tmp_path):
    bad = tmp_path / 'bad.py'
    bad.write_text('import os\ntry:\n    import ament_index_python\nexcept ImportError:\n    pass\n'
                   'def f():\n    from rclpy.node import Node\n    from smart_msgs.msg import WorldState\n')
    found = imports(bad)
    assert (3, 'ament_index_python', True) in found
    assert [m for _, m, _ in found if ros_module(m)] == ['rclpy', 'smart_msgs']

"""The house rules of docs/architecture.md, measured on the source (ast, nothing imported).

- No class in ``src/`` has more than 25 methods, no function more than 80 lines
  (tests are not counted); a failure lists every offender with its size.
- No two modules of a package import each other, directly or through others
  (an import circle): the lower file never imports the upper one.
- Names that were removed as dead or test-only stay gone from the product.
- No ROS interface name is written as a string literal outside
  ``smart_common/topics.py`` (docstrings and comments may name them).
"""

from __future__ import annotations

import ast
from pathlib import Path
import re

SRC = Path(__file__).resolve().parents[2]
MAX_METHODS = 25
MAX_LINES = 80

#: Removed in issue 28: dead code, test-only helpers and aliases that must not come back into src/.
REMOVED = ('stamp_to_ns', 'marker_pose', 'for_joint', 'channel_joint', 'remove_case_listener',
           'frames_dropped', 'label_name', 'load_task_net', 'fire_named', 'add_case_listener', 'case_state',
           'keepalives_sent', 'save_map', 'parse_primitive', 'best_start_phase', 'feet_in_body', 'unproject',
           'docs_table', 'load_nets', 'TASK_CLASSES')


def product_files() -> list[Path]:
    """Every Python file of a package under src/, without its tests and build output."""
    out = []
    for pkg in sorted(p for p in SRC.iterdir() if (p / 'package.xml').is_file()):
        out += [f for f in sorted(pkg.rglob('*.py'))
                if 'test' not in f.relative_to(pkg).parts and 'build' not in f.parts and f.name != 'setup.py']
    return out


FILES = product_files()
TREES = {f: ast.parse(f.read_text(encoding='utf-8'), str(f)) for f in FILES}


def _where(f: Path, node: ast.AST) -> str:
    return f'{f.relative_to(SRC)}:{node.lineno}'


def test_the_product_is_seen():
    assert len(FILES) > 100
    assert any(f.name == 'supervisor_node.py' for f in FILES)


def test_no_class_over_25_methods_and_no_function_over_80_lines():
    offenders = []
    for f, tree in TREES.items():
        for node in ast.walk(tree):
            if isinstance(node, ast.ClassDef):
                n = sum(isinstance(b, ast.FunctionDef | ast.AsyncFunctionDef) for b in node.body)
                if n > MAX_METHODS:
                    offenders.append(f'{_where(f, node)} class {node.name}: {n} methods')
            elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_LINES:
                    offenders.append(f'{_where(f, node)} def {node.name}: {n} lines')
    assert not offenders, 'over the size rule:\n' + '\n'.join(offenders)


def _module_name(f: Path) -> str:
    rel = f.relative_to(SRC).parts[1:]  # drop the package folder (src/<pkg>/<pkg>/...)
    name = '.'.join(rel)[:-3]
    return name[:-len('.__init__')] if name.endswith('.__init__') else name


def _imported_modules(f: Path, tree: ast.Module, known: set[str]) -> set[str]:
    """The modules of ``known`` that ``f`` imports at module level or in functions (relative imports resolved)."""
    here = _module_name(f).split('.')
    package = here if f.name == '__init__.py' else here[:-1]
    out: set[str] = set()
    for node in ast.walk(tree):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ''
            if node.level:
                parent = package[:len(package) - node.level + 1]
                base = '.'.join([*parent, base] if base else parent)
            names = [base] + [f'{base}.{a.name}' for a in node.names]
        for name in names:
            while name and name not in known:
                name = name.rpartition('.')[0]
            if name and name != _module_name(f):
                out.add(name)
    return out


def test_no_import_circles():
    known = {_module_name(f) for f in FILES}
    edges = {_module_name(f): _imported_modules(f, t, known) for f, t in TREES.items()}
    # A package's __init__ re-exporting its modules is not a circle of files.
    edges = {m: {d for d in deps if not (m.startswith(d + '.') and d in known)} for m, deps in edges.items()}
    circles: list[list[str]] = []
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for d in sorted(edges.get(m, ())):
            if state.get(d) == 1:
                circles.append([*stack[stack.index(d):], d])
            elif d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(edges):
        if m not in state:
            visit(m)
    assert not circles, 'import circles:\n' + '\n'.join(' -> '.join(c) for c in circles)


def test_removed_names_stay_gone():
    found = []
    for f, tree in TREES.items():
        for node in ast.walk(tree):
            name = None
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                name = node.name
            elif isinstance(node, ast.Name):
                name = node.id
            elif isinstance(node, ast.Attribute):
                name = node.attr
            if name in REMOVED:
                found.append(f'{_where(f, node)} {name}')
    assert not found, 'removed names are back:\n' + '\n'.join(found)


def _docstring_nodes(tree: ast.Module) -> set[int]:
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                out.add(id(first.value))
    return out


def test_interface_names_come_from_smart_common_topics():
    name = re.compile(r'^/(smart/[a-z_]+(/[a-z_]+)*|diagnostics|clock)$')
    found = []
    for f, tree in TREES.items():
        if f.name == 'topics.py' and f.parent.name == 'smart_common':
            continue
        docs = _docstring_nodes(tree)
        for node in ast.walk(tree):
            if (isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs
                    and name.match(node.value)):
                found.append(f'{_where(f, node)} {node.value!r}')
    assert not found, 'interface names written out (use smart_common.topics):\n' + '\n'.join(found)

"""The supervisor's layers: tasks see a narrow TaskContext; nothing below the core imports it (no cycle)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from smart_control.supervisor import context, core

PACKAGE = Path(core.__file__).resolve().parent

#: The supervisor package bottom-up: a module imports only modules before it (anywhere in the file, also
#: for type checking), so there is no import circle and the parts never reach up into the core.
LAYERS = ('exceptions', 'model', 'world_cdr', 'geometry', 'walking', 'config', 'cases', 'plan_language', 'builtin_nets',
          'replies', 'context', 'monitors', 'fleet', 'safety', 'dispatch', 'catalog', 'tasks', 'net_tasks',
          'casebook', 'core')


def supervisor_imports(module: str) -> set[str]:
    """The modules of the supervisor package that ``module`` imports (anywhere in the file)."""
    tree = ast.parse((PACKAGE / f'{module}.py').read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level == 1:
                out.update([node.module] if node.module else [a.name for a in node.names])
            elif node.module and node.module.startswith('smart_control.supervisor.'):
                out.add(node.module.rsplit('.', 1)[1])
        elif isinstance(node, ast.Import):
            out.update(a.name.rsplit('.', 1)[1] for a in node.names if a.name.startswith('smart_control.supervisor.'))
    return out


def test_every_module_of_the_package_has_its_layer():
    modules = {p.stem for p in PACKAGE.glob('*.py')} - {'__init__'}
    assert modules == set(LAYERS)


@pytest.mark.parametrize('module', LAYERS)
def test_a_module_imports_only_the_layers_below_it(module):
    below = set(LAYERS[:LAYERS.index(module)])
    imports = supervisor_imports(module)
    assert imports <= below, f'{module} imports {sorted(imports - below)} (above it or itself)'
    assert not any(i.startswith('supervisor_node') for i in imports)


def test_the_tasks_see_the_supervisor_and_their_case_only_through_the_context():
    # The library of actions and guards does not import the case runner (which imports it): no circle.
    assert 'net_tasks' not in supervisor_imports('tasks')
    assert 'context' in supervisor_imports('tasks') and 'context' in supervisor_imports('net_tasks')
    assert 'core' not in supervisor_imports('casebook')


def test_the_context_exposes_no_mutable_state():
    from kinematic_world import KinematicWorld, default_specs

    from smart_control.supervisor.model import Pose

    world = KinematicWorld(default_specs(), {1: Pose(0.3, 0.3, 0.0), 2: Pose(0.3, 1.2, 0.0)})
    world.advance(0.3)
    ctx = world.sup.context
    public = {n for n in dir(ctx) if not n.startswith('_')}
    # Exactly the TaskContext protocol, nothing more (no Supervisor, no tables).
    protocol = {n for n in dir(context.TaskContext) if not n.startswith('_')}
    assert public == protocol
    with pytest.raises(TypeError):
        ctx.robots[1] = None  # a read-only view
    with pytest.raises(AttributeError):
        ctx.world = None
    # The supervisor's own tables are read-only views for the shell.
    sup = world.sup
    for view in (sup.fleet.links, sup.fleet.robots, sup.cases.tasks, sup.cases.holds, sup.dispatch.keepalives,
                 sup.catalog.builtin, sup.catalog.users):
        with pytest.raises(TypeError):
            view[99] = None

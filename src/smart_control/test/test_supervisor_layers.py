"""The supervisor's layers: tasks see a narrow TaskContext; nothing below the core imports it (no cycle)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from smart_control.supervisor import context, core

PACKAGE = Path(core.__file__).resolve().parent

#: Modules the tasks are made of; none may import the core (or the ROS node), even for type checking.
BELOW_CORE = ('tasks', 'net_tasks', 'context', 'cases', 'plan_language', 'builtin_nets', 'walking', 'monitors',
              'geometry', 'model', 'config', 'exceptions')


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


@pytest.mark.parametrize('module', BELOW_CORE)
def test_no_module_below_the_core_imports_it(module):
    imports = supervisor_imports(module)
    assert 'core' not in imports, f'{module} imports core'
    assert not any(i.startswith('supervisor_node') for i in imports)


def test_the_core_imports_the_tasks_one_way():
    assert {'tasks', 'net_tasks', 'builtin_nets', 'context'} <= supervisor_imports('core')
    # The library and the case runner see the supervisor only through the context.
    assert 'context' in supervisor_imports('tasks') and 'context' in supervisor_imports('net_tasks')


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
    for name in ('links', 'tasks', 'holds', 'keepalives', 'robots', 'nets'):
        view = getattr(world.sup, name)
        with pytest.raises(TypeError):
            view[99] = None

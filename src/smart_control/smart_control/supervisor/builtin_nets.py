"""The built-in task nets: goto, free_ride, collision, clear_path, example1 (PNML in the plan language).

They are checked like users' nets (:func:`.plan_language.check_plan`) and run
by the same :class:`.net_tasks.NetTask`. Each promises the names of its
transitions: clients, the dashboard, tests and docs/supervisor.md read them
(``plan``, ``planned``, ``arrived`` of goto; ``survey``, ``push`` ... of
clear_path), so a net edited in WoPeD that drops or renames one is refused
at load.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from smart_common.paths import data_dir

from .exceptions import NetLoadError
from .plan_language import PlanError, PlanNet, check_plan


@dataclass(frozen=True)
class BuiltinNet:
    """A built-in task: its net's name, roles (in the order a request gives the robots) and transition names."""

    name: str
    roles: tuple[str, ...]
    transitions: tuple[str, ...]
    runnable: bool = False  # /smart/run_task may start it (the others have their own service or the monitor)

    def handler_names(self) -> set[str]:
        """The transition names the net must have (no more, no fewer)."""
        return set(self.transitions)


BUILTINS: dict[str, BuiltinNet] = {b.name: b for b in (
    BuiltinNet('goto', ('R',), ('plan', 'planned', 'no_path', 'wait', 'retry', 'arrived', 'send_move', 'step_done',
                                'step_timeout', 'blocked', 'pause', 'resume', 'give_up', 'collision', 'release'),
               runnable=True),
    BuiltinNet('free_ride', ('R',), ('send_move', 'done', 'link_lost', 'step_timeout')),
    BuiltinNet('collision', ('H', 'L'), ('stop', 'replan', 'wait', 'clear')),
    BuiltinNet('clear_path', ('A', 'B'), ('survey', 'corridor_free', 'helper_go', 'helper_ready', 'helper_failed',
                                          'push', 'pushed', 'push_failed', 'reposition', 'back_off', 'backed_off',
                                          'plan', 'arrived', 'failed'), runnable=True),
    BuiltinNet('example1', (), ('start', 'T1', 'T2', 'T3', 'T4', 'T5', 'T6', 'T7', 'T8', 'no_order', 'order_sent',
                                'shutdown')),
)}


def default_nets_dir() -> Path:
    """The shipped task nets: smart_control's ``nets/`` data folder (source tree, else share/)."""
    return data_dir('smart_control', 'nets')


def load_builtin_nets(nets_dir: Path | str) -> dict[str, PlanNet]:
    """Load and check every built-in net (refusing a missing, unsound or mislabelled one, or one whose
    transition names or roles are not the ones its task promises)."""
    nets = {}
    for name, b in BUILTINS.items():
        path = Path(nets_dir) / f'{name}.pnml'
        if not path.exists():
            raise NetLoadError(f'{path}: task net missing')
        try:
            plan = check_plan(path, name=name)
        except PlanError as err:
            raise NetLoadError(f'{path}: {err}') from err
        names, want = {plan.name_of(tid) for tid in plan.net.transitions}, b.handler_names()
        if names != want:
            raise NetLoadError(f'{path}: transitions {", ".join(sorted(names - want)) or "-"} unknown, '
                               f'{", ".join(sorted(want - names)) or "-"} missing for task {name}')
        if plan.roles != b.roles:
            raise NetLoadError(f'{path}: task {name} binds roles {", ".join(b.roles) or "none"}, '
                               f'the net declares {", ".join(plan.roles) or "none"}')
        nets[name] = plan
    return nets

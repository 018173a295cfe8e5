"""The task nets the supervisor runs, each with where it came from: built-in, shipped example, task folder, loaded.

The built-in nets (:mod:`.builtin_nets`) are fixed at start; users' nets
come from the task folders (the shipped examples first) and from
``/smart/load_task`` at run time. Each keeps its origin from the moment it
is added, so the listing on ``/smart/task_nets`` says it as it was, never
guessed again from a path.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from types import MappingProxyType

from smart_common.reasons import Reason
from smart_common.records import NET_ORIGINS, NetListing

from .builtin_nets import BUILTINS, default_nets_dir, load_builtin_nets
from .plan_language import PlanError, PlanNet, check_plan
from .replies import Reply, refuse

#: Tasks /smart/run_task may start (the rest start through their own service or by the supervisor).
RUNNABLE = tuple(sorted(name for name, b in BUILTINS.items() if b.runnable))


def default_examples_dir() -> Path:
    """The shipped example task nets users can copy (``nets/examples``)."""
    return default_nets_dir() / 'examples'


def load_plans(dirs: Sequence[Path | str]) -> tuple[dict[str, PlanNet], list[str]]:
    """Check every ``*.pnml`` of the task folders: (nets by name, one verdict line per refused file).

    A later folder's net replaces an earlier one of the same name; a name of a
    built-in task is refused.
    """
    plans: dict[str, PlanNet] = {}
    refused: list[str] = []
    for folder in dirs:
        for path in sorted(Path(folder).glob('*.pnml')):
            try:
                plan = check_plan(path)
            except PlanError as err:
                refused.append(f'{path}: {err}')
                continue
            if plan.name in BUILTINS:
                refused.append(f'{path}: the name {plan.name!r} is a built-in task')
                continue
            plans[plan.name] = plan
    return plans, refused


def load_catalog(nets_dir: Path, task_dirs: Sequence[Path]) -> tuple[NetCatalog, list[str]]:
    """The built-in nets of ``nets_dir`` (a bad one raises NetLoadError), its ``examples`` folder added as
    'example' and the task folders as 'task_dir' (a folder that does not exist is skipped); with one
    verdict line per refused file."""
    catalog = NetCatalog(load_builtin_nets(nets_dir))
    refused = [*catalog.add_folders([d for d in [Path(nets_dir) / 'examples'] if d.is_dir()], 'example'),
               *catalog.add_folders([d for d in task_dirs if Path(d).is_dir()], 'task_dir')]
    return catalog, refused


class NetCatalog:
    """The built-in task nets by name, and users' nets by name with their origin (``NET_ORIGINS``)."""

    def __init__(self, builtin: Mapping[str, PlanNet]) -> None:
        self._builtin = dict(builtin)
        self.builtin: Mapping[str, PlanNet] = MappingProxyType(self._builtin)
        self._users: dict[str, PlanNet] = {}
        self.users: Mapping[str, PlanNet] = MappingProxyType(self._users)  # users' nets (checked) by name
        self._origins: dict[str, str] = {}

    def add(self, plan: PlanNet, origin: str) -> bool:
        """Add (or replace) a user's net under its name; whether it replaced one."""
        if origin not in NET_ORIGINS or origin == 'built-in':
            raise ValueError(f'origin of a user net must be one of {NET_ORIGINS[1:]}, not {origin!r}')
        replaced = plan.name in self._users
        self._users[plan.name] = plan
        self._origins[plan.name] = origin
        return replaced

    def add_folders(self, dirs: Sequence[Path | str], origin: str) -> list[str]:
        """Add every net of the task folders that passes the checks; one verdict line per refused file."""
        plans, refused = load_plans(dirs)
        for plan in plans.values():
            self.add(plan, origin)
        return refused

    def runnable(self, name: str) -> PlanNet | None:
        """The net /smart/run_task starts under ``name`` (a user's, or a runnable built-in), or None."""
        if name in self._users:
            return self._users[name]
        return self._builtin[name] if name in RUNNABLE else None

    def task_names(self) -> list[str]:
        """Every task /smart/run_task starts: the runnable built-ins, then users' nets by name."""
        return [*RUNNABLE, *sorted(self._users)]

    def load(self, pnml: str, path: str, running: Callable[[str], list[str]]) -> Reply:
        """Check a user's net (PNML text, or a file) and add it as 'loaded'; a refused net changes nothing.

        ``running(name)``: the ids of the live cases of the net called ``name`` (a net with running cases
        is not replaced). The reply's message is the verdict (element id and reason, the counterexample
        if unsound).
        """
        if bool(pnml) == bool(path):
            return refuse(Reason.BAD_ARGUMENT, 'give either the PNML text or a path')
        try:
            plan = check_plan(pnml if pnml else Path(path))
        except PlanError as err:
            return refuse(Reason.INVALID_NET, f'refused: {err}')
        if plan.name in BUILTINS:
            return refuse(Reason.BAD_ARGUMENT, f'refused: the name {plan.name!r} is a built-in task; rename the net')
        live = running(plan.name)
        if live:
            return refuse(Reason.BUSY, f'refused: task {plan.name} has running cases ({", ".join(live)}); '
                                       'stop them before replacing the net')
        replaced = self.add(plan, 'loaded')
        return Reply(True, f'{"replaced" if replaced else "loaded"} {plan.summary}', name=plan.name)

    def listing(self) -> list[NetListing]:
        """Every task net (built-in first, then users' by name) with its origin, summary and PNML."""
        out = [NetListing(name, 'built-in', plan.summary, plan.pnml) for name, plan in self._builtin.items()]
        out.extend(NetListing(name, self._origins[name], self._users[name].summary, self._users[name].pnml)
                   for name in sorted(self._users))
        return out

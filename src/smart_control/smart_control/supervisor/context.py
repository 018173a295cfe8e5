"""What a running task sees of the supervisor (:class:`TaskContext`), and what an action sees of its case.

The actions and guards of the library (:mod:`.tasks`) and the case runner
(:mod:`.net_tasks`) are written against these interfaces only: a read-only
view of the world, links and configuration, path requests, robot commands,
the clock, publishing, collision holds, and starting a child case. The
supervisor's parts implement :class:`TaskContext` (``Supervisor.context``);
:class:`.net_tasks.NetTask` implements :class:`CaseView`. Nothing here
imports the core or the case runner, so the dependencies run one way
(core → net_tasks → tasks → context).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, Protocol

from smart_common.records import LinkState

from .config import RobotSpec, SupervisorConfig
from .model import PathResult, Primitive, TaskStateData, World


class WalkView(Protocol):
    """What other cases may know of a robot's walk (the collision monitor, the step guard, guards)."""

    goal: tuple[float, float]
    held: bool  # it has stopped for a collision case (its give_way action runs)
    failures: int  # failed plans since the last path (> 0: it waits to replan)

    @property
    def moving(self) -> bool: ...

    def heading_towards(self, x: float, y: float) -> bool: ...


class Child(Protocol):
    """A child case as its parent's action sees it."""

    task_id: str

    @property
    def final(self) -> bool: ...

    @property
    def state(self) -> Any: ...

    @property
    def message(self) -> str: ...

    @property
    def reason(self) -> Any: ...

    def cancel(self, reason: str, code: Any = ...) -> None: ...


class TaskContext(Protocol):
    """The supervisor as a task sees it."""

    @property
    def config(self) -> SupervisorConfig: ...

    @property
    def world(self) -> World | None:
        """The newest WorldState (immutable)."""

    @property
    def events(self) -> Any:
        """The live system events the example1 net counts (:class:`.tasks.SystemEvents`)."""

    @property
    def robots(self) -> Mapping[int, RobotSpec]: ...

    def now(self) -> float: ...

    def link(self, robot_id: int) -> LinkState | None: ...

    def link_up(self, robot_id: int) -> bool:
        """Whether the robot's last RobotLink says connected (none yet: not connected)."""

    def safety_reason(self, robot_id: int) -> str | None:
        """Why motion for the robot must pause now ('world stale', 'robot not visible', 'link down'), or None."""

    # paths and commands
    def request_path(self, robot_id: int, goal: tuple[float, float],
                     callback: Callable[[PathResult], None]) -> None: ...

    def send_motion(self, task: object, robot_id: int, primitive: Primitive, steps: int, world: World | None) -> int:
        """Publish a motion on behalf of ``task`` (its driver); the sequence, 0 if refused."""

    def stop_robot(self, robot_id: int) -> None: ...

    def publish_path(self, robot_id: int, points: list[tuple[float, float]]) -> None: ...

    def publish_task(self, state: TaskStateData) -> None: ...

    # other cases
    def hold(self, robot_id: int, task: object) -> None: ...

    def unhold(self, robot_id: int, task: object) -> None: ...

    def holder(self, robot_id: int) -> str | None:
        """The task id of the collision case holding the robot, if any."""

    def walk_of(self, robot_id: int) -> WalkView | None:
        """The walk of the live case driving the robot (None: nothing walks it)."""

    def moving(self, robot_id: int) -> bool:
        """Whether the robot's driving case has a command being played."""

    def driven(self, robot_id: int) -> bool:
        """Whether a live case drives the robot."""

    def start_child(self, parent: object, net: str, robot_ids: list[int], params: dict[str, object],
                    **options: object) -> Child:
        """Start a case of a built-in net (``goto``, ``free_ride``, ``clear_path``) on behalf of ``parent``."""


class CaseView(Protocol):
    """A running case as its actions and guards see it (:class:`.net_tasks.NetTask`)."""

    ctx: TaskContext
    task_id: str
    plan: Any  # the case's :class:`.plan_language.PlanNet`
    robot_ids: list[int]
    options: dict[str, object]  # how a built-in case was started (initial_path, straight, reverse)
    walkers: dict[int, Any]  # the goto net's walking state per robot (:class:`.tasks.Walker`)
    survey: Any  # clear_path's survey (:class:`.tasks.Survey`), None before one
    marked_since: dict[str, float]  # place id → when it got its token
    case: Any  # the token run (:class:`.cases.Case`): ``note``, ``state``, ``message``

    @property
    def final(self) -> bool: ...

    def say(self, state: Any, message: str) -> None:
        """Report RUNNING/PAUSED and a message (published when it changed)."""

    def pose(self, robot_id: int) -> Any:
        """The robot's pose in the newest fresh world if it is visible there, else None."""

    def held_for(self, tid: str, atom: Any, holds: bool, seconds: float) -> bool:
        """``holds`` has been true for ``seconds`` without a break (per transition and guard atom)."""

    def inputs(self, tid: str) -> list[Any]:
        """The action runs of the transition's preset."""

    def fired_count(self, name: str) -> int: ...

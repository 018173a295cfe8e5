"""The supervisor's ROS 2 actions: ``/smart/navigate`` (Navigate) and ``/smart/task`` (RunTask).

Each goal is one case of the supervisor, started with the core's public
requests (``move_to``, ``run_task``) as the services start them; its feedback
comes from the case's TaskStates (the node hands every published TaskState
and path to :meth:`SupervisorActions.on_task` / :meth:`on_path`), its result
from how the case ended. Cancelling a goal stops its robots (``stop``: the
case ends CANCELLED). A newer goal, service request or task for one of its
robots preempts the case: the goal ends ABORTED with reason PREEMPTED.

Nothing here blocks the executor: the execute callbacks are coroutines in a
reentrant callback group that await futures completed by the case's
TaskStates (STYLE.md).
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field
import inspect
import math
from typing import Any

from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.task import Future

from smart_common import topics
from smart_common.reasons import Reason
from smart_control.goals import Ending, GoalTrack, end_reason, ending, marking_text, turn_steps
from smart_control.supervisor.model import CaseState, Primitive, TaskStateData
from smart_msgs.action import Navigate
from smart_msgs.action import RunTask as RunTaskAction

#: Ended cases remembered for a goal whose request's answer comes after its case's end.
_RECENT = 64


def reply_reason(reply: Any) -> Reason:
    """The Reason of a core Reply; OK when the core gives none (a core from before typed refusals)."""
    try:
        return Reason(int(getattr(reply, 'reason', 0)))
    except ValueError:
        return Reason.OK


@dataclass
class _Goal:
    """One accepted action goal and the case that carries it."""

    kind: str  # 'navigate' or 'task'
    handle: Any  # rclpy ServerGoalHandle
    track: GoalTrack
    ended: Future = field(default_factory=Future)


class SupervisorActions:
    """The action servers of the supervisor node, on the node's :class:`Supervisor` (``sup``).

    Actions: ``/smart/navigate`` (smart_msgs/action/Navigate) and
    ``/smart/task`` (smart_msgs/action/RunTask). Every goal is accepted; a
    request the supervisor refuses ends the goal at once (ABORTED) with the
    refusal's reason and message in the result.
    """

    def __init__(self, node: Node, sup: Any) -> None:
        self._node = node
        self._sup = sup
        self._goals: dict[str, _Goal] = {}  # task id → live goal
        self._pending: dict[bytes, _Goal] = {}  # goal id → goal waiting for the supervisor's answer
        self._recent: OrderedDict[str, TaskStateData] = OrderedDict()  # task id → final state
        self._turning: dict[bytes, _Goal] = {}  # goal id → navigate goal turning to its final heading
        self._world_waiters: list[tuple[float, Future]] = []  # (capture stamp to beat, future of the world)
        self._takes_parameters = 'parameters' in inspect.signature(sup.run_task).parameters
        group = ReentrantCallbackGroup()
        self._servers = [
            ActionServer(node, Navigate, topics.NAVIGATE, execute_callback=self._navigate_callback,
                         goal_callback=self._goal_callback, cancel_callback=self._cancel_callback,
                         callback_group=group),
            ActionServer(node, RunTaskAction, topics.TASK, execute_callback=self._task_callback,
                         goal_callback=self._goal_callback, cancel_callback=self._cancel_callback,
                         callback_group=group),
        ]

    def destroy(self) -> None:
        for server in self._servers:
            server.destroy()
        self._servers = []

    @property
    def busy(self) -> bool:
        """A goal is live, waits for the supervisor's answer, turns or waits for a fresh world."""
        return bool(self._goals or self._pending or self._turning or self._world_waiters)

    # ------------------------------------------------------------ from the node's ports
    def on_task(self, state: TaskStateData) -> None:
        """Every TaskState the supervisor publishes (the node's ``publish_task``)."""
        if state.state in (CaseState.DONE, CaseState.FAILED, CaseState.CANCELLED):
            self._recent[state.task_id] = state
            while len(self._recent) > _RECENT:
                self._recent.popitem(last=False)
        goal = self._goals.get(state.task_id)
        if goal is not None:
            self._update(goal, state)

    def on_path(self, robot_id: int, points: list[tuple[float, float]]) -> None:
        """Every path the supervisor publishes for a robot (the node's ``publish_path``)."""
        for goal in self._goals.values():
            if goal.kind == 'navigate' and robot_id in goal.track.robot_ids:
                goal.track.on_path(points)

    # ------------------------------------------------------------ action callbacks
    def _goal_callback(self, _request: Any) -> GoalResponse:
        return GoalResponse.ACCEPT  # refusals end the goal with their reason (a rejection carries none)

    def _cancel_callback(self, handle: Any) -> CancelResponse:
        key = bytes(handle.goal_id.uuid)
        goal = self._pending.get(key) or next((g for g in self._goals.values() if g.handle is handle), None)
        turning = self._turning.get(key)  # arrived, turning to its heading
        if turning is not None:
            turning.track.cancel_requested = True  # no further turn
        if goal is None or goal.track.final:
            # Unknown, or its case ended already (the result is on its way); between two turns: no more turns.
            return CancelResponse.ACCEPT if turning is not None else CancelResponse.REJECT
        goal.track.cancel_requested = True
        if goal.track.task_id:
            self._stop_robots(goal)
        return CancelResponse.ACCEPT

    def _pull_world(self) -> None:
        """The newest world before a goal is decided (the node samples it while nothing moves)."""
        pull = getattr(self._node, 'pull_world', None)
        if pull is not None:
            pull()

    async def _navigate_callback(self, handle: Any) -> Navigate.Result:
        self._pull_world()
        req = handle.request
        rid = int(req.robot_id)
        spec = self._sup.robots.get(rid)
        speed = spec.gait.step_length / spec.cycle_time if spec is not None and spec.cycle_time > 0 else 0.0
        goal = _Goal('navigate', handle, GoalTrack([rid], (float(req.x), float(req.y)), speed))
        if req.use_heading and not math.isfinite(req.theta):
            return self._refused(goal, Navigate.Result(), Reason.BAD_ARGUMENT, f'heading not finite: {req.theta}')
        answer: Future = Future()
        key = bytes(handle.goal_id.uuid)
        self._pending[key] = goal
        self._sup.move_to(rid, float(req.x), float(req.y), answer.set_result)
        reply = await answer
        self._pending.pop(key, None)
        if not reply.accepted:
            return self._refused(goal, Navigate.Result(), reply_reason(reply), reply.message)
        self._start(goal, reply.task_id)
        await goal.ended
        if req.use_heading and goal.track.state == CaseState.DONE and not goal.track.cancel_requested:
            await self._turn_to(goal, float(req.theta))
        return self._finish(goal, Navigate.Result())

    async def _turn_to(self, goal: _Goal, theta: float) -> None:
        """After arrival: turn on the spot (free-ride turns, on a pose seen after each) towards ``theta``.

        Each round turns by whole gait cycles from the pose in a world captured after the previous
        turn ended; it stops when the heading is within half a cycle's turn, after three rounds,
        or when a turn does not end DONE (its state and reason become the goal's).
        """
        rid = goal.track.robot_ids[0]
        spec = self._sup.robots[rid]
        self._goals.pop(goal.track.task_id, None)  # its case ended: a cancel now belongs to the turn
        key = bytes(goal.handle.goal_id.uuid)
        self._turning[key] = goal
        try:
            await self._turns(goal, rid, spec, theta)
        finally:
            self._turning.pop(key, None)

    async def _turns(self, goal: _Goal, rid: int, spec: Any, theta: float) -> None:
        for _ in range(3):
            if goal.track.cancel_requested:
                return
            pose = await self._fresh_pose(rid)
            if pose is None:
                return
            direction, cycles = turn_steps(pose.theta, theta, spec.gait.turn_angle)
            if cycles == 0:
                return
            prim = Primitive.TURN_LEFT if direction > 0 else Primitive.TURN_RIGHT
            reply = self._sup.free_ride(rid, int(prim), cycles)
            if not reply.accepted:
                t = goal.track
                t.state, t.message = CaseState.FAILED, f'turning to the heading: {reply.message}'
                t.reason = int(reply_reason(reply)) or int(Reason.TASK_FAILED)
                return
            turn = _Goal('navigate', goal.handle, GoalTrack([rid], goal.track.goal, goal.track.speed))
            turn.track.cancel_requested = goal.track.cancel_requested
            self._start(turn, reply.task_id)
            await turn.ended
            self._goals.pop(reply.task_id, None)
            goal.track.cancel_requested = turn.track.cancel_requested
            if turn.track.state != CaseState.DONE:
                goal.track.state, goal.track.message = turn.track.state, turn.track.message
                goal.track.reason = turn.track.reason
                goal.track.task_id = turn.track.task_id
                return

    async def _fresh_pose(self, robot_id: int) -> Any:
        """The robot's pose in the first world captured after now (None if it is not seen within 5 s)."""
        after = self._node.get_clock().now().nanoseconds * 1e-9
        future: Future = Future()
        self._world_waiters.append((after, future))
        world = await future
        if world is None:
            return None
        r = world.robots.get(robot_id)
        return r.pose if r is not None and r.visible else None

    def on_world(self, world: Any) -> None:
        """Every world the supervisor takes (the node's world callback): wakes the turns waiting for one."""
        now = self._node.get_clock().now().nanoseconds * 1e-9
        keep = []
        for after, future in self._world_waiters:
            if world.stamp > after:
                future.set_result(world)
            elif now - after > 5.0:
                future.set_result(None)
            else:
                keep.append((after, future))
        self._world_waiters = keep

    async def _task_callback(self, handle: Any) -> RunTaskAction.Result:
        self._pull_world()
        req = handle.request
        robots = [int(r) for r in req.robot_ids]
        goal = _Goal('task', handle, GoalTrack(robots))
        if list(req.parameters) and not self._takes_parameters:
            return self._refused(goal, RunTaskAction.Result(), Reason.BAD_ARGUMENT,
                                 'this supervisor takes no task parameters')
        args = (req.name, robots, float(req.x), float(req.y))
        reply = self._sup.run_task(*args, list(req.parameters)) if self._takes_parameters else \
            self._sup.run_task(*args)
        if not reply.accepted:
            return self._refused(goal, RunTaskAction.Result(), reply_reason(reply), reply.message)
        self._start(goal, reply.task_id)
        await goal.ended
        return self._finish(goal, RunTaskAction.Result())

    # ------------------------------------------------------------ goal life
    def _start(self, goal: _Goal, task_id: str) -> None:
        goal.track.task_id = task_id
        self._goals[task_id] = goal
        ended = self._recent.get(task_id)
        if ended is not None:  # the case ended before the answer reached us
            self._update(goal, ended)
        elif goal.handle.is_cancel_requested or goal.track.cancel_requested:
            goal.track.cancel_requested = True
            self._stop_robots(goal)
        else:
            self._feedback(goal)

    def _update(self, goal: _Goal, state: TaskStateData) -> None:
        if goal.track.on_task(state.state, state.marking, state.last_transition, state.message,
                              int(getattr(state, 'reason', 0))):
            self._feedback(goal)
        if goal.track.final and not goal.ended.done():
            goal.ended.set_result(True)

    def _stop_robots(self, goal: _Goal) -> None:
        for rid in goal.track.robot_ids:
            if rid in self._sup.robots:
                self._sup.stop(rid)

    def _feedback(self, goal: _Goal) -> None:
        t = goal.track
        if goal.kind == 'navigate':
            fb = Navigate.Feedback()
            fb.task_id = t.task_id
            fb.distance_remaining = float(t.distance_remaining(self._sup.world))
            fb.time_remaining = float(t.time_remaining(fb.distance_remaining))
            fb.state = int(t.state)
            fb.marking = marking_text(t.marking)
            fb.replans = int(t.replans)
        else:
            fb = RunTaskAction.Feedback()
            fb.task_id = t.task_id
            fb.state = int(t.state)
            fb.places = [p for p, n in t.marking.items() if n]
            fb.tokens = [int(n) for n in t.marking.values() if n]
            fb.last_transition = t.last_transition
        goal.handle.publish_feedback(fb)

    def _taken_over(self, goal: _Goal) -> bool:
        """Whether another live case now drives one of the goal's robots (it was preempted)."""
        for rid in goal.track.robot_ids:
            drv = self._sup.cases.driver(rid)
            while drv is not None and drv.parent is not None:
                drv = drv.parent
            if drv is not None and drv.task_id != goal.track.task_id and not drv.final:
                return True
        return False

    def _finish(self, goal: _Goal, result: Any) -> Any:
        t = goal.track
        self._goals.pop(t.task_id, None)
        cancel = t.cancel_requested and goal.handle.is_cancel_requested
        reason = end_reason(t.state, t.reason, cancel, self._taken_over(goal))
        how = ending(t.state, cancel)
        self._end(goal.handle, how)
        result.outcome = int(t.state)
        result.reason = int(reason)
        result.message = t.message
        result.task_id = t.task_id
        if goal.kind == 'navigate':
            result.final_error = float(t.final_error(self._sup.world))
        return result

    def _refused(self, goal: _Goal, result: Any, reason: Reason, message: str) -> Any:
        self._end(goal.handle, Ending.ABORTED)
        result.outcome = int(CaseState.FAILED)
        # A refusal is never OK, even from a supervisor that gives no reason.
        result.reason = int(reason) if reason != Reason.OK else int(Reason.TASK_FAILED)
        result.message = message
        result.task_id = ''
        if goal.kind == 'navigate':
            result.final_error = float(goal.track.final_error(self._sup.world))
        return result

    @staticmethod
    def _end(handle: Any, how: Ending) -> None:
        if not handle.is_active:
            return
        if how is Ending.SUCCEEDED:
            handle.succeed()
        elif how is Ending.CANCELED:
            handle.canceled()
        else:
            handle.abort()

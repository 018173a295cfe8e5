"""The supervisor's actions in-process: /smart/navigate and /smart/task with rclpy's ActionClient.

The real SupervisorNode on the fake vision, bridge and planner of
test_supervisor_node; refusal reasons through a stand-in core that refuses
with each reason.
"""

from __future__ import annotations

from dataclasses import dataclass
import importlib.util
import itertools
import math
from pathlib import Path

from action_msgs.msg import GoalStatus
import pytest
from rclpy.action import ActionClient

from smart_common.reasons import Reason
from smart_control.actions import SupervisorActions
from smart_msgs.action import Navigate, RunTask
from smart_msgs.msg import MotionCommand, TaskState

# The fake vision, bridge and planner of the node tests (pytest's importlib mode: load the sibling by path).
_spec = importlib.util.spec_from_file_location('_node_tests', Path(__file__).with_name('test_supervisor_node.py'))
_node_tests = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_node_tests)
_start = _node_tests._start


class Goal:
    """One goal sent with an ActionClient: its handle, feedback and result."""

    def __init__(self, ros, client: ActionClient, request) -> None:
        self.ros = ros
        self.feedback: list = []
        ros.spin_until(client.server_is_ready, 10, f'the action server of {client._action_name}')
        sent = client.send_goal_async(request, feedback_callback=lambda m: self.feedback.append(m.feedback))
        self.handle = ros.spin_until(lambda: sent.done() and sent.result(), 10, 'the goal response')
        assert self.handle.accepted
        self._result = self.handle.get_result_async()

    def result(self, timeout: float = 30.0):
        res = self.ros.spin_until(lambda: self._result.done() and self._result.result(), timeout, 'the result')
        return res.status, res.result

    def cancel(self) -> None:
        fut = self.handle.cancel_goal_async()
        self.ros.spin_until(fut.done, 10, 'the cancel response')


def navigate(ros, robot_id: int, x: float, y: float) -> Goal:
    client = ActionClient(ros.node, Navigate, '/smart/navigate')
    return Goal(ros, client, Navigate.Goal(robot_id=robot_id, x=x, y=y))


def test_navigate_feedback_and_success(ros):
    _node, fake = _start(ros)
    goal = navigate(ros, 1, 0.8, 0.7)
    status, result = goal.result()
    assert status == GoalStatus.STATUS_SUCCEEDED, result
    assert (result.outcome, result.reason) == (TaskState.DONE, Reason.OK)
    assert result.task_id.startswith('goto-')
    assert 0.0 <= result.final_error <= 0.03
    assert result.final_error == pytest.approx(fake.poses[1].distance_to(0.8, 0.7), abs=0.02)
    distances = [f.distance_remaining for f in goal.feedback if f.distance_remaining >= 0]
    assert len(distances) >= 3 and distances[0] > 0.3 and distances[-1] < 0.06
    assert all(b <= a + 0.01 for a, b in itertools.pairwise(distances))  # never grows by more than noise
    assert all(f.task_id == result.task_id for f in goal.feedback)
    assert all(f.time_remaining >= 0 for f in goal.feedback if f.distance_remaining >= 0)
    assert goal.feedback[-1].replans == 0 and goal.feedback[-1].marking.startswith('[')


def test_navigate_cancel_stops_the_robot(ros):
    _node, fake = _start(ros)
    goal = navigate(ros, 1, 1.4, 0.5)
    ros.spin_until(lambda: len([m for m in fake.moves[1] if m.primitive]) >= 2, 10, 'walking')
    goal.cancel()
    status, result = goal.result()
    assert status == GoalStatus.STATUS_CANCELED
    assert (result.outcome, result.reason) == (TaskState.CANCELLED, Reason.CANCELLED)
    assert fake.moves[1][-1].primitive == MotionCommand.STOP
    assert fake.last_task(result.task_id).state == TaskState.CANCELLED
    assert fake.poses[1].distance_to(1.4, 0.5) > 0.5


def test_a_new_goal_for_the_robot_preempts_the_old_one(ros):
    _node, fake = _start(ros)
    first = navigate(ros, 1, 1.4, 0.5)
    ros.spin_until(lambda: any(m.primitive for m in fake.moves[1]), 10, 'walking')
    second = navigate(ros, 1, 0.7, 0.3)
    status, result = first.result()
    assert status == GoalStatus.STATUS_ABORTED
    assert (result.outcome, result.reason) == (TaskState.CANCELLED, Reason.PREEMPTED)
    status, result2 = second.result()
    assert status == GoalStatus.STATUS_SUCCEEDED and result2.task_id != result.task_id


def test_a_service_request_preempts_a_goal_and_stop_cancels_one(ros):
    _node, fake = _start(ros)
    goal = navigate(ros, 1, 1.4, 0.5)
    ros.spin_until(lambda: any(m.primitive for m in fake.moves[1]), 10, 'walking')
    assert fake.call('free_ride', robot_id=1, primitive=MotionCommand.TURN_LEFT, steps=2).accepted
    status, result = goal.result()
    assert status == GoalStatus.STATUS_ABORTED and result.reason == Reason.PREEMPTED
    goal = navigate(ros, 2, 0.9, 1.0)
    ros.spin_until(lambda: any(m.primitive for m in fake.moves[2]), 10, 'walking')
    assert fake.call('stop', robot_id=2).ok
    status, result = goal.result()
    assert status == GoalStatus.STATUS_ABORTED
    assert (result.outcome, result.reason) == (TaskState.CANCELLED, Reason.CANCELLED)


def test_run_task_action_feedback_per_marking_and_success(ros):
    _node, fake = _start(ros)
    client = ActionClient(ros.node, RunTask, '/smart/task')
    goal = Goal(ros, client, RunTask.Goal(name='goto', robot_ids=[2], x=0.7, y=1.1))
    status, result = goal.result()
    assert status == GoalStatus.STATUS_SUCCEEDED, result
    assert (result.outcome, result.reason) == (TaskState.DONE, Reason.OK)
    assert len(goal.feedback) >= 3
    assert all(len(f.places) == len(f.tokens) and f.task_id == result.task_id for f in goal.feedback)
    marks = [(tuple(f.places), tuple(f.tokens), f.last_transition) for f in goal.feedback]
    assert all(a != b for a, b in itertools.pairwise(marks))  # one feedback per change, no repeats
    assert fake.poses[2].distance_to(0.7, 1.1) <= 0.03


# ---------------------------------------------------------------- refusals, with a stand-in core


@dataclass(frozen=True)
class FakeReply:
    accepted: bool
    message: str
    task_id: str = ''
    reason: int = 0


class RefusingCore:
    """A supervisor core that refuses every request with ``reason`` (what the real core returns per path)."""

    def __init__(self, reason: Reason) -> None:
        self.reason = reason
        self.robots: dict = {}
        self.world = None
        self.requests: list = []

    def _reply(self) -> FakeReply:
        return FakeReply(False, f'refused: {self.reason.label}', reason=int(self.reason))

    def move_to(self, robot_id, x, y, reply):
        self.requests.append(('move_to', robot_id, x, y))
        reply(self._reply())

    def run_task(self, name, robot_ids, x, y, parameters=None):
        self.requests.append(('run_task', name, list(robot_ids), x, y, parameters))
        return self._reply()

    def stop(self, robot_id):
        raise AssertionError('a refused goal stops nothing')


REFUSALS = [Reason.UNKNOWN_ROBOT, Reason.OUT_OF_ARENA, Reason.GOAL_IN_OBSTACLE, Reason.NO_PATH, Reason.NOT_VISIBLE,
            Reason.LINK_DOWN, Reason.WORLD_STALE, Reason.BUSY, Reason.BAD_ARGUMENT, Reason.UNKNOWN_TASK,
            Reason.NOT_READY]


@pytest.mark.parametrize('reason', REFUSALS, ids=lambda r: r.name)
def test_refused_goals_end_aborted_with_the_reason(ros, reason):
    core = RefusingCore(reason)
    actions = SupervisorActions(ros.node, core)
    try:
        status, result = navigate(ros, 3, 0.5, 0.5).result(10)
        assert status == GoalStatus.STATUS_ABORTED
        assert (result.outcome, result.reason, result.task_id) == (TaskState.FAILED, reason, '')
        assert result.message == f'refused: {reason.label}' and result.final_error == -1.0
        client = ActionClient(ros.node, RunTask, '/smart/task')
        goal = Goal(ros, client, RunTask.Goal(name='patrol', robot_ids=[1, 2], parameters=['laps=2']))
        status, result = goal.result(10)
        assert status == GoalStatus.STATUS_ABORTED and (result.outcome, result.reason) == (TaskState.FAILED, reason)
        assert core.requests == [('move_to', 3, 0.5, 0.5), ('run_task', 'patrol', [1, 2], 0.0, 0.0, ['laps=2'])]
    finally:
        actions.destroy()


@pytest.mark.parametrize('theta', [1.2, -2.0])
def test_a_final_heading_turns_the_robot_on_the_spot(ros, theta):
    node, fake = _start(ros)
    client = ActionClient(ros.node, Navigate, '/smart/navigate')
    goal = Goal(ros, client, Navigate.Goal(robot_id=1, x=0.8, y=0.7, use_heading=True, theta=theta))
    status, result = goal.result(60)
    assert status == GoalStatus.STATUS_SUCCEEDED, result
    assert result.final_error <= 0.03 and result.task_id.startswith('goto-')
    half_turn = node.sup.robots[1].gait.turn_angle / 2
    assert abs(math.remainder(fake.poses[1].theta - theta, math.tau)) <= half_turn + 0.02, fake.poses[1]
    turns = [m.primitive for m in fake.moves[1] if m.primitive in (MotionCommand.TURN_LEFT, MotionCommand.TURN_RIGHT)]
    assert turns, 'it turned on the spot'
    assert any(f.task_id.startswith('free_ride-') for f in goal.feedback)  # feedback while turning


def test_a_heading_that_is_not_finite_is_a_bad_argument(ros):
    _node, fake = _start(ros)
    client = ActionClient(ros.node, Navigate, '/smart/navigate')
    status, result = Goal(ros, client, Navigate.Goal(robot_id=1, x=0.8, y=0.7, use_heading=True,
                                                     theta=math.nan)).result()
    assert status == GoalStatus.STATUS_ABORTED and result.reason == Reason.BAD_ARGUMENT
    assert not [m for m in fake.moves[1] if m.primitive]

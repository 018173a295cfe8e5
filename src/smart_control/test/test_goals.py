"""smart_control.goals: distance along a path, marking text, how a goal ends and why (no ROS)."""

from __future__ import annotations

import math

import pytest

from smart_common.reasons import Reason
from smart_control.goals import Ending, GoalTrack, end_reason, ending, marking_text, path_remaining, turn_steps
from smart_control.supervisor.model import CaseState, Pose, RobotView, World

L_PATH = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)]


def test_path_remaining_follows_the_path_from_the_nearest_point():
    assert path_remaining((0.0, 0.0), L_PATH, (1.0, 1.0)) == pytest.approx(2.0)
    assert path_remaining((0.5, 0.1), L_PATH, (1.0, 1.0)) == pytest.approx(0.1 + 0.5 + 1.0)
    assert path_remaining((1.0, 0.5), L_PATH, (1.0, 1.0)) == pytest.approx(0.5)
    assert path_remaining((1.0, 1.0), L_PATH, (1.0, 1.0)) == pytest.approx(0.0)
    # beyond the start: the way back to the path counts
    assert path_remaining((-0.3, 0.0), L_PATH, (1.0, 1.0)) == pytest.approx(2.3)


def test_path_remaining_without_a_path_is_the_straight_distance():
    assert path_remaining((0.0, 0.0), [], (0.3, 0.4)) == pytest.approx(0.5)
    assert path_remaining((0.0, 0.0), [(0.6, 0.8)], (0.3, 0.4)) == pytest.approx(1.0)


def test_marking_text_is_multiset_notation():
    assert marking_text({'walking': 1}) == '[walking]'
    assert marking_text({'a': 1, 'b': 2, 'c': 0}) == '[a, 2·b]'
    assert marking_text({}) == '[]'


@pytest.mark.parametrize(('state', 'case_reason', 'cancel', 'taken', 'expected'), [
    (CaseState.DONE, 0, False, False, Reason.OK),
    (CaseState.DONE, 0, True, False, Reason.OK),
    (CaseState.CANCELLED, 0, True, True, Reason.CANCELLED),
    (CaseState.CANCELLED, 0, False, True, Reason.PREEMPTED),
    (CaseState.CANCELLED, 0, False, False, Reason.CANCELLED),
    (CaseState.FAILED, 0, False, False, Reason.TASK_FAILED),
    (CaseState.FAILED, int(Reason.NO_PATH), False, False, Reason.NO_PATH),
    (CaseState.CANCELLED, int(Reason.PREEMPTED), False, False, Reason.PREEMPTED),
    (CaseState.FAILED, 250, False, False, Reason.TASK_FAILED),
])
def test_end_reason(state, case_reason, cancel, taken, expected):
    assert end_reason(state, case_reason, cancel, taken) is expected


def test_ending():
    assert ending(CaseState.DONE, True) is Ending.SUCCEEDED
    assert ending(CaseState.CANCELLED, True) is Ending.CANCELED
    assert ending(CaseState.CANCELLED, False) is Ending.ABORTED
    assert ending(CaseState.FAILED, True) is Ending.ABORTED


def test_turn_steps():
    assert turn_steps(0.0, 1.0, 0.25) == (1, 4)
    assert turn_steps(0.0, -1.0, 0.25) == (-1, 4)
    assert turn_steps(3.0, -3.0, 0.1) == (1, 3)  # across ±pi: the short way, left
    assert turn_steps(0.0, 0.1, 0.25) == (1, 0)


def _world(x: float, y: float, visible: bool = True) -> World:
    return World(0.0, {1: RobotView(1, Pose(x, y), visible)})


def test_track_feedback_values_and_replans():
    t = GoalTrack([1], (1.0, 1.0), speed=0.02)
    assert t.distance_remaining(_world(0.0, 1.0)) == pytest.approx(1.0)
    t.on_path([(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)])
    assert t.replans == 0
    assert t.distance_remaining(_world(0.0, 0.0)) == pytest.approx(2.0)
    assert t.time_remaining(2.0) == pytest.approx(100.0)
    t.on_path([(0.5, 0.0), (1.0, 1.0)])
    t.on_path([])  # the path cleared at the end is no replan
    assert t.replans == 1
    assert t.distance_remaining(_world(0.0, 0.0, visible=False)) == -1.0
    assert t.final_error(_world(1.0, 0.97)) == pytest.approx(0.03)
    assert t.final_error(None) == -1.0
    assert t.time_remaining(-1.0) == -1.0


def test_track_changes_and_end():
    t = GoalTrack([1], None)
    assert t.on_task(CaseState.RUNNING, {'i': 1}, '', '')
    assert not t.on_task(CaseState.RUNNING, {'i': 1}, '', 'a message only')
    assert t.on_task(CaseState.RUNNING, {'p': 1}, 'plan', '')
    assert t.on_task(CaseState.CANCELLED, {'o': 1}, '', 'stopped', int(Reason.CANCELLED))
    assert t.final and t.reason == Reason.CANCELLED and t.message == 'stopped'
    assert not t.on_task(CaseState.RUNNING, {'x': 1}, 'late', '')  # nothing after the end
    assert t.distance_remaining(_world(0.0, 0.0)) == -1.0  # a task net goal has no point
    assert math.isclose(t.time_remaining(1.0), -1.0)

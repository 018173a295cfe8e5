"""Whole graph on the simulated arena: /smart/navigate with rclpy's ActionClient (feedback, result, cancel).

The robots walk in real time (about 2-3 cm/s), so the goals are short. Truth
comes from the simulator's GET /state.
"""

from __future__ import annotations

from itertools import pairwise
import math
import time

from action_msgs.msg import GoalStatus
import pytest
from rclpy.action import ActionClient
from test_supervisor_graph import report, start_graph

from smart_common.reasons import Reason
from smart_msgs.action import Navigate
from smart_msgs.msg import TaskState

pytestmark = pytest.mark.graph


def send(g, ros, x: float, y: float, timeout: float = 30.0):
    """Send a Navigate goal for robot 1 until it starts a case; (goal handle, feedback list, result future).

    A goal refused at once (no case: the world went stale for a frame under load, vision lost the
    robot for a moment) changed nothing, so it is sent again until the deadline.
    """
    client = ActionClient(ros.node, Navigate, '/smart/navigate')
    ros.spin_until(client.server_is_ready, 30, '/smart/navigate')
    deadline = time.monotonic() + timeout
    while True:
        feedback: list = []
        sent = client.send_goal_async(Navigate.Goal(robot_id=1, x=x, y=y),
                                      feedback_callback=lambda m, fb=feedback: fb.append(m.feedback))
        handle = ros.spin_until(lambda sent=sent: sent.done() and sent.result(), 30, 'the goal response')
        assert handle.accepted
        result = handle.get_result_async()
        ros.spin_until(lambda fb=feedback, r=result: fb or r.done(), 30, 'a first feedback or the result')
        if feedback:
            return handle, feedback, result
        refused = result.result().result
        assert not refused.task_id and time.monotonic() < deadline, f'refused: {refused}'
        pause = time.monotonic() + 0.5
        ros.spin_until(lambda pause=pause: time.monotonic() > pause, 2, 'a short pause')


def test_navigate_reaches_the_goal_with_decreasing_distance(graph, ros, tmp_path):
    g = start_graph(graph, ros, tmp_path, 'empty')
    g.place(robot=1, x=0.50, y=0.50, theta=0.0)
    g.place(robot=2, x=1.50, y=1.00, theta=0.0)
    g.settle()
    goal = (0.62, 0.50)
    t0 = time.monotonic()
    _handle, feedback, result = send(g, ros, *goal)
    res = ros.spin_until(lambda: result.done() and result.result(), 180, 'the navigate result')
    took = time.monotonic() - t0
    assert res.status == GoalStatus.STATUS_SUCCEEDED, res.result
    assert (res.result.outcome, res.result.reason) == (TaskState.DONE, Reason.OK)
    truth = g.truth(1)
    error = math.hypot(truth['x'] - goal[0], truth['y'] - goal[1])
    assert error <= 0.03 and 0.0 <= res.result.final_error <= 0.03, (error, res.result.final_error)
    distances = [f.distance_remaining for f in feedback if f.distance_remaining >= 0.0]
    assert len(distances) >= 3, feedback
    assert distances[-1] < distances[0] - 0.06  # it walked most of the 12 cm
    assert all(b <= a + 0.02 for a, b in pairwise(distances))  # never grows beyond noise
    report('navigate 12 cm', seconds=f'{took:.1f}', feedbacks=len(feedback), final_error_m=f'{error:.4f}',
           first_distance=f'{distances[0]:.3f}', last_distance=f'{distances[-1]:.3f}')


def test_cancel_mid_walk_stops_the_robot(graph, ros, tmp_path):
    g = start_graph(graph, ros, tmp_path, 'empty')
    g.place(robot=1, x=0.50, y=0.50, theta=0.0)
    g.place(robot=2, x=1.50, y=1.00, theta=0.0)
    g.settle()
    handle, feedback, result = send(g, ros, 0.90, 0.50)
    start = g.truth(1)['x']

    def walked() -> bool:
        assert not result.done(), f'the goal ended before the cancel: {result.result().result}'
        return g.truth(1)['x'] > start + 0.03

    ros.spin_until(walked, 120, 'robot 1 to walk 3 cm (truth)')
    cancel = handle.cancel_goal_async()
    ros.spin_until(cancel.done, 30, 'the cancel response')
    assert cancel.result().goals_canceling, 'the server accepted the cancel'
    res = ros.spin_until(lambda: result.done() and result.result(), 30, 'the navigate result')
    assert res.status == GoalStatus.STATUS_CANCELED
    assert (res.result.outcome, res.result.reason) == (TaskState.CANCELLED, Reason.CANCELLED)
    # The robot finishes at most the gait cycle it is in, then stands still (truth).
    ros.spin_until(lambda: not g.truth(1)['moving'], 10, 'robot 1 to stop moving (truth)')
    rest = g.truth(1)
    until = time.monotonic() + 4.0  # two gait cycles: a robot still walking would move 4 cm or more
    while time.monotonic() < until:
        now = g.truth(1)
        assert math.hypot(now['x'] - rest['x'], now['y'] - rest['y']) < 0.005, (rest, now)
        assert not now['moving']
        ros.executor.spin_once(timeout_sec=0.2)
    assert rest['x'] < 0.85, 'it stopped short of the goal'
    report('navigate cancelled', walked_m=f'{rest["x"] - start:.3f}', feedbacks=len(feedback))

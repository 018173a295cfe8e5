"""Typed refusals: every refusal path of the supervisor core answers with its own Reason constant."""

from __future__ import annotations

from kinematic_world import KinematicWorld, default_specs
import pytest

from smart_common.reasons import Reason
from smart_common.records import Obstacle
from smart_control.supervisor.catalog import default_examples_dir
from smart_control.supervisor.model import CaseState, PathResult, Pose, Primitive
from smart_control.supervisor.replies import Reply


@pytest.fixture
def world() -> KinematicWorld:
    w = KinematicWorld(default_specs(), {1: Pose(0.3, 0.3, 0.0), 2: Pose(0.3, 1.2, 0.0)},
                       obstacles=[Obstacle(7, 1.0, 0.75, 0.0, 0.2, 0.2)])
    w.sup.catalog.add_folders([default_examples_dir()], 'example')
    w.advance(0.3)
    return w


def move(world: KinematicWorld, rid: int, x: float, y: float) -> Reply:
    replies: list[Reply] = []
    world.sup.move_to(rid, x, y, replies.append)
    world.run_until(lambda: replies, 5, 'the move_to reply')
    return replies[0]


def refused_with(reply: Reply, reason: Reason) -> None:
    assert not reply.accepted and reply.reason == reason, (reply.reason, reply.message)
    assert reply.message and reply.task_id == ''


def test_unknown_robot(world):
    refused_with(move(world, 5, 1.0, 1.0), Reason.UNKNOWN_ROBOT)
    refused_with(world.sup.stop(9), Reason.UNKNOWN_ROBOT)
    refused_with(world.sup.free_ride(8, Primitive.FORWARD, 2), Reason.UNKNOWN_ROBOT)


def test_out_of_arena(world):
    refused_with(move(world, 1, 2.5, 0.5), Reason.OUT_OF_ARENA)


def test_goal_in_obstacle(world):
    refused_with(move(world, 1, 1.0, 0.8), Reason.GOAL_IN_OBSTACLE)


def test_no_path(world):
    world.planner = lambda *a: PathResult(False, 'goal unreachable')
    refused_with(move(world, 1, 1.5, 0.3), Reason.NO_PATH)


def test_not_visible(world):
    world.robots[2].visible = False
    world.advance(0.5)
    refused_with(move(world, 2, 1.0, 1.2), Reason.NOT_VISIBLE)


def test_link_down(world):
    world.set_link(1, False)
    refused_with(world.sup.free_ride(1, Primitive.FORWARD, 2), Reason.LINK_DOWN)


def test_world_stale(world):
    world.stale = True
    world.advance(0.3)
    refused_with(world.sup.run_task('goto', [1], 1.0, 0.3), Reason.WORLD_STALE)


def test_camera_not_calibrated(world):
    world.world_reason = Reason.CAMERA_NOT_CALIBRATED
    world.advance(0.3)
    refused_with(move(world, 1, 1.0, 0.3), Reason.CAMERA_NOT_CALIBRATED)
    refused_with(world.sup.run_task('goto', [1], 1.0, 0.3), Reason.CAMERA_NOT_CALIBRATED)


def test_busy(world):
    r = world.sup.run_task('patrol', [1], 0, 0, ['points=0.5,0.3'])
    assert r.accepted, r.message
    text = (default_examples_dir() / 'patrol.pnml').read_text()
    refused_with(world.sup.load_task(pnml=text), Reason.BUSY)


def test_bad_argument(world):
    refused_with(world.sup.free_ride(1, Primitive.FORWARD, 300), Reason.BAD_ARGUMENT)
    refused_with(world.sup.free_ride(1, 9, 2), Reason.BAD_ARGUMENT)
    refused_with(world.sup.run_task('clear_path', [1], 1, 1), Reason.BAD_ARGUMENT)
    refused_with(move(world, 1, float('nan'), 0.5), Reason.BAD_ARGUMENT)


def test_unknown_task(world):
    refused_with(world.sup.run_task('dance', [1], 1, 1), Reason.UNKNOWN_TASK)
    refused_with(world.sup.cancel('goto-999'), Reason.UNKNOWN_TASK)


def test_invalid_net(world):
    refused_with(world.sup.load_task(pnml='<pnml><net id="x"></net></pnml>'), Reason.INVALID_NET)


def test_not_ready():
    w = KinematicWorld(default_specs(), {1: Pose(0.3, 0.3, 0.0), 2: Pose(0.3, 1.2, 0.0)})
    refused_with(w.sup.run_task('goto', [1], 1.0, 0.3), Reason.NOT_READY)  # no world yet
    w.advance(0.3)
    w.planner = lambda *a: PathResult(False, 'planner not available (/smart/plan_path)', answered=False)
    refused_with(move(w, 1, 1.0, 0.3), Reason.NOT_READY)


def test_cases_record_why_they_ended(world):
    first = move(world, 1, 1.5, 0.3)
    second = move(world, 1, 0.6, 0.3)
    assert first.accepted and second.accepted
    ended = world.states_of(first.task_id)[-1]
    assert ended.state == CaseState.CANCELLED and ended.reason == Reason.PREEMPTED
    assert world.sup.cancel(second.task_id).accepted
    assert world.states_of(second.task_id)[-1].reason == Reason.CANCELLED
    done = move(world, 2, 0.5, 1.2)
    world.run_until(lambda: world.states_of(done.task_id)[-1].state == CaseState.DONE, 120, 'the walk')
    assert world.states_of(done.task_id)[-1].reason == Reason.OK

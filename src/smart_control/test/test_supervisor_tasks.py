"""Task cases on a kinematic world with fake camera, bridge and planner (simulated time)."""

from __future__ import annotations

import math

from kinematic_world import KinematicWorld, default_specs, grid_planner
import pytest

from smart_common.reasons import Reason
from smart_common.records import Obstacle
from smart_control.supervisor.config import SupervisorConfig
from smart_control.supervisor.model import CaseState, PathResult, Pose, Primitive

FINAL = (CaseState.DONE, CaseState.FAILED, CaseState.CANCELLED)


def make(poses=None, **kw) -> KinematicWorld:
    world = KinematicWorld(default_specs(), poses or {1: Pose(0.3, 0.3, 0.0), 2: Pose(0.3, 1.2, 0.0)}, **kw)
    world.advance(0.3)
    return world


def move(world: KinematicWorld, rid: int, x: float, y: float):
    replies = []
    world.sup.move_to(rid, x, y, replies.append)
    world.run_until(lambda: replies, 5, 'the move_to reply')
    return replies[0]


def final_state(world: KinematicWorld, task_id: str, timeout: float = 300):
    world.run_until(lambda: world.last_state(task_id).state in FINAL, timeout, f'{task_id} to end')
    return world.last_state(task_id)


def only_known_robots(world: KinematicWorld) -> None:
    assert {m.robot_id for m in world.motions} <= set(world.specs)


@pytest.mark.parametrize('rid', [1, 2], ids=['robot4l', 'robot3l'])
def test_goto_walks_around_an_obstacle_to_within_3_cm(rid):
    box = Obstacle(1, 0.9, 0.75, 0.0, 0.2, 0.4)
    start = {1: Pose(0.35, 0.75, 0.0), 2: Pose(0.35, 0.2, 0.0)} if rid == 1 else \
        {2: Pose(0.35, 0.75, 0.0), 1: Pose(0.35, 0.2, 0.0)}
    world = make(start, obstacles=[box], planner=grid_planner, step_noise=0.1)
    r = move(world, rid, 1.45, 0.75)
    assert r.accepted, r.message
    assert world.paths[rid], 'the path is published'
    end = final_state(world, r.task_id)
    assert end.state == CaseState.DONE, end.message
    pose = world.robots[rid].pose
    assert pose.distance_to(1.45, 0.75) <= 0.03
    net_states = world.states_of(r.task_id)
    fired = [s.last_transition for s in net_states]
    assert fired[:2] == ['', 'plan'] and 'planned' in fired and fired[-1] == 'arrived'
    assert world.paths[rid] == []  # cleared at the end
    only_known_robots(world)
    # Every walking decision was taken on a world captured after the previous step ended.
    assert world.sup.dispatch.latency_stats()[0] >= 10


def test_refusals_answer_at_once_with_the_reason():
    box = Obstacle(7, 1.0, 0.75, 0.0, 0.2, 0.2)
    world = make(obstacles=[box], planner=grid_planner)
    assert 'unknown robot' in move(world, 5, 1.0, 1.0).message
    assert 'goal outside the arena' in move(world, 1, 2.5, 0.5).message
    assert 'goal inside an obstacle' in move(world, 1, 1.0, 0.8).message
    world.planner = lambda *a: PathResult(False, 'goal unreachable')
    r = move(world, 1, 1.5, 0.3)
    assert not r.accepted and r.message.startswith('no path') and r.task_id == ''
    world.robots[2].visible = False
    world.advance(0.5)
    assert 'robot not visible' in move(world, 2, 1.0, 1.2).message
    world.set_link(1, False)
    assert 'link down' in move(world, 1, 1.5, 0.3).message
    assert 'unknown robot' in world.sup.free_ride(8, Primitive.FORWARD, 2).message
    assert 'link down' in world.sup.free_ride(1, Primitive.FORWARD, 2).message
    assert 'unknown task' in world.sup.run_task('dance', [1], 1, 1).message
    assert 'needs 2' in world.sup.run_task('clear_path', [1], 1, 1).message
    assert not world.motions, 'a refused request never moves a robot'


def test_a_new_command_preempts_the_running_case():
    world = make()
    first = move(world, 1, 1.5, 0.3)
    world.advance(6)
    assert world.last_state(first.task_id).state == CaseState.RUNNING
    second = move(world, 1, 0.4, 0.9)
    assert second.accepted
    end1 = world.last_state(first.task_id)
    assert end1.state == CaseState.CANCELLED and 'preempted' in end1.message and end1.marking == {'o': 1}
    assert final_state(world, second.task_id).state == CaseState.DONE
    ride = world.sup.free_ride(1, Primitive.TURN_LEFT, 2)
    assert ride.accepted
    assert final_state(world, ride.task_id).state == CaseState.DONE
    assert world.robots[1].steps_done == 2


def test_stale_world_pauses_and_stops_then_resumes():
    world = make()
    r = move(world, 1, 1.3, 0.3)
    world.advance(5)
    world.stale = True
    world.run_until(lambda: world.last_state(r.task_id).state == CaseState.PAUSED, 3, 'pause')
    assert world.last_state(r.task_id).message == 'world stale'
    assert world.motions[-1].primitive == Primitive.STOP
    n = len(world.motions)
    world.advance(4)
    assert len(world.motions) == n, 'no motion while the world is stale'
    world.stale = False
    assert final_state(world, r.task_id).state == CaseState.DONE
    assert world.robots[1].pose.distance_to(1.3, 0.3) <= 0.03


def test_a_world_vision_cannot_place_robots_in_stops_them_with_its_reason():
    # Vision marks the world CAMERA_NOT_CALIBRATED (a bumped camera, an uncalibrated lens): frames still come, so
    # the world is not stale, but no pose may be followed. The walk pauses and stops; it gives up with that code.
    world = make(config=SupervisorConfig(pause_timeout=4.0))
    r = move(world, 1, 1.3, 0.3)
    world.advance(3)
    world.world_reason = Reason.CAMERA_NOT_CALIBRATED
    world.run_until(lambda: world.last_state(r.task_id).state == CaseState.PAUSED, 3, 'pause')
    assert world.last_state(r.task_id).message == 'camera not calibrated'
    assert world.motions[-1].primitive == Primitive.STOP
    n = len(world.motions)
    world.advance(2)
    assert len(world.motions) == n, 'no motion while vision cannot place the robots'
    end = final_state(world, r.task_id, timeout=10)
    assert end.state == CaseState.FAILED and end.reason == Reason.CAMERA_NOT_CALIBRATED, (end.message, end.reason)


def test_a_walk_paused_for_the_calibration_resumes_once_it_is_right_again():
    world = make()
    r = move(world, 1, 1.3, 0.3)
    world.advance(3)
    world.world_reason = Reason.CAMERA_NOT_CALIBRATED
    world.run_until(lambda: world.last_state(r.task_id).state == CaseState.PAUSED, 3, 'pause')
    world.world_reason = Reason.OK  # recalibrated (vision's ~/calibrate)
    assert final_state(world, r.task_id).state == CaseState.DONE
    assert world.robots[1].pose.distance_to(1.3, 0.3) <= 0.03


def test_frozen_camera_fails_the_case_after_the_pause_timeout():
    world = make(config=SupervisorConfig(pause_timeout=3.0))
    r = move(world, 1, 1.3, 0.3)
    world.advance(4)
    world.camera_frozen = True  # no WorldState at all any more
    end = final_state(world, r.task_id, timeout=10)
    assert end.state == CaseState.FAILED and 'world stale' in end.message and 'more than 3 s' in end.message
    assert world.motions[-1].primitive == Primitive.STOP


@pytest.mark.parametrize('fault', ['link', 'invisible'])
def test_link_down_or_robot_unseen_pauses_with_the_reason(fault):
    world = make()
    r = move(world, 2, 1.2, 1.2)
    world.advance(5)
    if fault == 'link':
        world.set_link(2, False)
        reason = 'link down'
    else:
        world.robots[2].visible = False
        reason = 'robot not visible'
    world.run_until(lambda: world.last_state(r.task_id).state == CaseState.PAUSED, 3, 'pause')
    assert world.last_state(r.task_id).message == reason
    world.advance(2)
    if fault == 'link':
        world.set_link(2, True)
    else:
        world.robots[2].visible = True
    assert final_state(world, r.task_id).state == CaseState.DONE


def test_a_pause_says_what_holds_now_and_gives_up_with_that_code():
    # Under load the world can go stale just as a link drops: the pause starts as 'world stale', and must
    # say 'link down' once frames come again, and give up with LINK_DOWN, not WORLD_STALE.
    world = make(config=SupervisorConfig(pause_timeout=6.0))
    r = move(world, 1, 1.3, 0.3)
    world.advance(4)
    world.stale = True
    world.run_until(lambda: world.last_state(r.task_id).state == CaseState.PAUSED, 3, 'pause')
    assert world.last_state(r.task_id).message == 'world stale'
    world.set_link(1, False)
    world.stale = False
    world.run_until(lambda: world.last_state(r.task_id).message == 'link down', 3, "the reason to follow")
    assert world.last_state(r.task_id).state == CaseState.PAUSED
    end = final_state(world, r.task_id, timeout=10)
    assert end.state == CaseState.FAILED and end.message.startswith('link down for more than'), end.message
    assert end.reason == Reason.LINK_DOWN


def test_crossing_robots_never_come_closer_than_the_safety_distance():
    cfg = SupervisorConfig()
    world = make({1: Pose(0.35, 0.35, 0.4), 2: Pose(0.35, 1.15, -0.4)}, planner=grid_planner, config=cfg)
    r1 = move(world, 1, 1.65, 1.15)
    r2 = move(world, 2, 1.65, 0.35)
    assert r1.accepted and r2.accepted
    world.run_until(lambda: all(world.last_state(t).state in FINAL for t in (r1.task_id, r2.task_id)), 400,
                    'both robots to arrive')
    assert world.last_state(r1.task_id).state == CaseState.DONE, world.last_state(r1.task_id).message
    assert world.last_state(r2.task_id).state == CaseState.DONE, world.last_state(r2.task_id).message
    assert world.min_distance >= cfg.safety_distance
    collisions = [s for s in world.tasks if s.net == 'collision']
    assert collisions, 'the crossing started a collision case'
    assert collisions[-1].state == CaseState.DONE
    assert [s.last_transition for s in collisions if s.task_id == collisions[0].task_id][-1] == 'clear'


def test_collision_case_stops_both_and_the_lower_priority_robot_waits():
    # Head on, on one line.
    world = make({1: Pose(0.7, 0.75, 0.0), 2: Pose(1.3, 0.75, math.pi)}, planner=grid_planner)
    r1 = move(world, 1, 1.8, 0.75)
    r2 = move(world, 2, 0.2, 0.75)
    assert r1.accepted and r2.accepted, (r1.message, r2.message)
    world.run_until(lambda: any(s.net == 'collision' for s in world.tasks), 120, 'a collision case')
    cid = next(s.task_id for s in world.tasks if s.net == 'collision')
    world.run_until(lambda: world.last_state(r2.task_id).state == CaseState.PAUSED, 5, 'robot 2 held')
    assert 'collision' in world.last_state(r2.task_id).message
    # While robot 2 is held, it gets no walking command.
    held_from = len(world.motions)
    world.run_until(lambda: world.last_state(cid).state in FINAL, 200, 'the collision case to end')
    during = [m for m in world.motions[held_from:] if m.robot_id == 2 and m.primitive != Primitive.STOP]
    assert not during
    world.run_until(lambda: all(world.last_state(t).state in FINAL for t in (r1.task_id, r2.task_id)), 400,
                    'both to arrive')
    assert world.last_state(r1.task_id).state == CaseState.DONE
    assert world.last_state(r2.task_id).state == CaseState.DONE
    assert world.min_distance >= world.config.safety_distance


def test_stop_cancels_everything_and_stops_every_robot():
    world = make()
    r1 = move(world, 1, 1.5, 0.3)
    r2 = move(world, 2, 1.5, 1.2)
    world.advance(3)
    reply = world.sup.stop(0)
    assert reply.accepted
    for t in (r1.task_id, r2.task_id):
        assert world.last_state(t).state == CaseState.CANCELLED
    stops = {m.robot_id for m in world.motions[-4:] if m.primitive == Primitive.STOP}
    assert stops == {1, 2}
    assert not world.sup.stop(6).accepted


def test_clear_path_helper_pushes_the_box_out_of_the_gap_and_a_gets_through():
    wall = [Obstacle(1, 1.0, 0.275, 0.0, 0.10, 0.55), Obstacle(2, 1.0, 1.225, 0.0, 0.10, 0.55)]
    box = Obstacle(3, 1.0, 0.75, 0.0, 0.12, 0.30)
    world = make({2: Pose(0.30, 0.75, 0.0), 1: Pose(0.55, 0.35, 0.0)}, obstacles=[*wall, box], movable={3},
                 planner=grid_planner)
    r = world.sup.run_task('clear_path', [2, 1], 1.70, 0.75)
    assert r.accepted, r.message
    end = final_state(world, r.task_id, timeout=600)
    assert end.state == CaseState.DONE, end.message
    assert world.robots[2].pose.distance_to(1.70, 0.75) <= 0.03
    moved = world.obstacles[-1]
    assert moved.x > 1.3, 'the box left the gap'
    assert abs(moved.y - 0.75) > 0.19 + 0.15, "and A's corridor"
    fired = [s.last_transition for s in world.states_of(r.task_id)]
    for name in ('survey', 'helper_go', 'helper_ready', 'push', 'pushed', 'reposition', 'back_off', 'backed_off',
                 'plan', 'arrived'):
        assert name in fired
    # The helper's walks are child goto cases, all ended.
    children = {s.task_id for s in world.tasks if s.net == 'goto'}
    assert len(children) >= 4 and all(world.last_state(c).state in FINAL for c in children)


def test_clear_path_with_a_free_corridor_just_walks_a():
    world = make({2: Pose(0.30, 0.75, 0.0), 1: Pose(0.55, 0.3, 0.0)}, planner=grid_planner)
    r = world.sup.run_task('clear_path', [2, 1], 1.0, 0.75)
    end = final_state(world, r.task_id)
    assert end.state == CaseState.DONE
    fired = [s.last_transition for s in world.states_of(r.task_id)]
    assert 'corridor_free' in fired and 'helper_go' not in fired


def test_example1_system_case_follows_the_live_events():
    world = make()
    r = move(world, 1, 0.6, 0.3)
    final_state(world, r.task_id)
    sys_states = world.states_of('system')
    assert sys_states and sys_states[0].net == 'example1'
    fired = set(world.sup.cases.system.case.history)
    assert {'start', 'T1', 'T2', 'T3', 'T4', 'T5', 'T6', 'T7', 'T8', 'order_sent', 'no_order'} <= fired
    # One camera token and one kernel token at all times (P-invariants of the net).
    m = world.sup.cases.system.case.marking
    assert m['P1'] + m['P2'] + m['P3'] == 1
    assert sum(m[p] for p in ('P3', 'P4', 'P5', 'P6', 'P7', 'P8', 'P9')) == 1
    world.sup.shutdown()
    assert world.sup.cases.system.case.state == CaseState.DONE


def test_motion_only_for_robots_of_the_yaml():
    world = make()
    from smart_common.records import LinkState

    world.sup.on_link(LinkState(7, True))
    assert 7 not in world.sup.fleet.links
    world.sup.context.stop_robot(7)
    assert world.sup.dispatch.send(world.sup.cases.system, 7, Primitive.FORWARD, 1, None) == 0
    only_known_robots(world)
    assert not world.motions

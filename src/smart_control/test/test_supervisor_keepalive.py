"""Keep-alives: the supervisor republishes a walking command while it plays (kinematic world, simulated time)."""

from __future__ import annotations

import itertools

from kinematic_world import KinematicWorld, default_specs
import pytest

from smart_common.records import LinkState
from smart_control.supervisor.config import SupervisorConfig
from smart_control.supervisor.model import CaseState, Pose, Primitive

FINAL = (CaseState.DONE, CaseState.FAILED, CaseState.CANCELLED)


def make(**kw) -> KinematicWorld:
    world = KinematicWorld(default_specs(), {1: Pose(0.3, 0.3, 0.0), 2: Pose(0.3, 1.2, 0.0)}, **kw)
    world.advance(0.3)
    return world


def final_state(world: KinematicWorld, task_id: str, timeout: float = 120):
    world.run_until(lambda: world.last_state(task_id).state in FINAL, timeout, f'{task_id} to end')
    return world.last_state(task_id)


def test_free_ride_is_kept_alive_at_the_period_and_not_after_it_ends():
    world = make(max_silence=3.0)  # the bridge's default: without keep-alives the ride would stop after 3 s
    ride = world.sup.free_ride(1, Primitive.FORWARD, 10)  # 19.2 s on one command
    assert ride.accepted
    start = world.t
    end = final_state(world, ride.task_id)
    assert end.state == CaseState.DONE and world.robots[1].steps_done == 10 and world.robots[1].silence_stops == 0
    [cmd] = [m for m in world.motions if m.robot_id == 1 and m.primitive != Primitive.STOP]
    kas = [(t, m) for t, m in world.keepalives if m.robot_id == 1]
    # Same command, same sequence, about every keepalive_period (1 s; the timer ticks every 0.02 s here).
    assert all(m == cmd for _t, m in kas)
    times = [start] + [t for t, _m in kas]
    gaps = [b - a for a, b in itertools.pairwise(times)]
    assert all(0.99 <= g <= 1.05 for g in gaps), gaps
    assert len(kas) == pytest.approx(10 * 1.92, abs=1.5)
    # After the move ended: none any more.
    world.advance(5)
    assert len([1 for _t, m in world.keepalives if m.robot_id == 1]) == len(kas)
    assert 1 not in world.sup.dispatch.keepalives


def test_killed_supervisor_lets_the_bridge_stop_the_robot():
    world = make(max_silence=3.0)
    ride = world.sup.free_ride(1, Primitive.FORWARD, 20)
    assert ride.accepted
    world.advance(5)
    assert world.robots[1].busy
    world.supervisor_alive = False  # the process dies: no keep-alives, no STOP
    killed = world.t
    world.run_until(lambda: not world.robots[1].busy, 10, 'the silence watchdog')
    last_keepalive = world.keepalives[-1][0]
    assert last_keepalive <= killed
    assert world.t - last_keepalive <= 3.0 + 0.15  # run_until looks every 0.1 s
    assert world.robots[1].silence_stops == 1 and world.robots[1].steps_done < 20


def test_stop_and_preemption_end_the_keepalives_and_goto_steps_do_not_count_as_decisions():
    world = make(max_silence=3.0)
    ride = world.sup.free_ride(2, Primitive.TURN_LEFT, 10)
    world.advance(3.5)
    n = len(world.keepalives)
    assert n >= 3
    assert world.sup.stop(2).accepted
    assert final_state(world, ride.task_id).state == CaseState.CANCELLED
    world.advance(3)
    assert len(world.keepalives) == n and not world.sup.dispatch.keepalives
    # A goto of one-step commands (1.92 s each) is kept alive too, but keep-alives are no decisions.
    replies = []
    world.sup.move_to(1, 0.8, 0.3, replies.append)
    world.run_until(lambda: replies, 5, 'the reply')
    assert final_state(world, replies[0].task_id).state == CaseState.DONE
    walking = [m for m in world.motions if m.robot_id == 1 and m.primitive != Primitive.STOP]
    assert len([1 for _t, m in world.keepalives if m.robot_id == 1]) >= len(walking) - 1
    assert world.sup.dispatch.latency_stats()[0] == len(walking)


def test_period_zero_turns_keepalives_off():
    world = make(config=SupervisorConfig(keepalive_period=0.0))
    ride = world.sup.free_ride(1, Primitive.FORWARD, 3)
    assert final_state(world, ride.task_id).state == CaseState.DONE
    assert not world.keepalives


def test_a_restarted_supervisor_numbers_its_commands_above_the_bridges_last_sequence():
    # The bridge's latched RobotLink still shows the move of the supervisor that died (sequence 40,
    # played out). A restarted supervisor's first free ride used to be sequence 1 <= 40, so the ride
    # was DONE at once while the robot walked on (found by bench/soak.py: "TURN_LEFT x3: 2 of 2 steps
    # played", the robot turning for 3 s after its case ended).
    world = make(max_silence=3.0)
    world.sup.on_link(LinkState(1, True, sequence=40, primitive=int(Primitive.TURN_LEFT), steps_done=2,
                                steps_total=2, busy=False, stamp=world.t))
    ride = world.sup.free_ride(1, Primitive.FORWARD, 3)
    assert ride.accepted
    [cmd] = [m for m in world.motions if m.robot_id == 1 and m.primitive != Primitive.STOP]
    assert cmd.sequence > 40
    end = final_state(world, ride.task_id)
    assert end.state == CaseState.DONE
    assert world.robots[1].steps_done == 3, 'the case ended before the robot had played its steps'


def test_a_link_update_with_the_same_move_does_not_step_the_cases(monkeypatch):
    world = make()
    sup = world.sup
    runs = []
    real_run = sup.run
    monkeypatch.setattr(sup, 'run', lambda: (runs.append(1), real_run()))
    link = LinkState(1, True, sequence=4, primitive=int(Primitive.FORWARD), steps_done=1, steps_total=3, busy=True,
                     stamp=1.0)
    sup.on_link(link)
    assert len(runs) == 1
    sup.on_link(LinkState(1, True, sequence=4, primitive=int(Primitive.FORWARD), steps_done=1, steps_total=3,
                          busy=True, stamp=1.2))  # a counter of the bridge changed: the same move
    assert len(runs) == 1
    sup.on_link(LinkState(1, True, sequence=4, primitive=int(Primitive.FORWARD), steps_done=2, steps_total=3,
                          busy=True, stamp=1.4))  # a step done
    assert len(runs) == 2
    sup.on_link(LinkState(1, False, sequence=4, primitive=int(Primitive.FORWARD), steps_done=2, steps_total=3,
                          busy=True, stamp=1.6))  # the link dropped
    assert len(runs) == 3

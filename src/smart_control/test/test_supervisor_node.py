"""In-process tests of the supervisor node with a fake vision, bridge and planner on the same executor."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path as PathMsg
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from smart_common.reasons import Reason
from smart_control.supervisor.exceptions import SupervisorError
from smart_control.supervisor.model import Pose, Primitive
from smart_control.supervisor.walking import GaitParams, apply_step
from smart_control.supervisor_node import SupervisorNode
from smart_msgs.msg import MotionCommand, RobotLink, RobotState, TaskNets, TaskState, WorldState
from smart_msgs.srv import FreeRide, LoadTask, MoveTo, PlanPath, RunTask, Stop

ROOT = Path(__file__).resolve().parents[3]
GAIT = {1: GaitParams(0.05, 0.35), 2: GaitParams(0.04, 0.30)}
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


class FakeGraph:
    """Vision (WorldState at 20 Hz), bridge (steps of 0.1 s, RobotLink) and planner (straight line)."""

    def __init__(self, ros) -> None:
        self.ros = ros
        n = ros.node
        self.poses = {1: Pose(0.5, 0.5, 0.0), 2: Pose(0.5, 1.0, 0.0)}
        self.visible = {1: True, 2: True}
        self.stale = False
        self.silent = False  # no world at all (a vision that never gets to say "stale")
        self.connected = {1: True, 2: True}
        self.moves: dict[int, list] = {1: [], 2: []}
        self.keepalives: dict[int, list[tuple[float, MotionCommand]]] = {1: [], 2: []}
        self.busy: dict[int, tuple[MotionCommand, int, float] | None] = {1: None, 2: None}
        self.tasks: list[TaskState] = []
        self.paths: dict[int, PathMsg] = {}
        self.frame = 0
        self.world_pub = n.create_publisher(WorldState, '/smart/world', QoSProfile(depth=1))
        self.link_pubs = {r: n.create_publisher(RobotLink, f'/smart/robot_{r}/link', LATCHED) for r in (1, 2)}
        for r in (1, 2):
            n.create_subscription(MotionCommand, f'/smart/robot_{r}/motion', self._motion, 10)
            n.create_subscription(PathMsg, f'/smart/robot_{r}/path', lambda m, r=r: self.paths.__setitem__(r, m),
                                  LATCHED)
        n.create_subscription(TaskState, '/smart/tasks', self.tasks.append, 10)
        n.create_service(PlanPath, '/smart/plan_path', self._plan)
        n.create_timer(0.05, self._tick)
        self.clients = {
            'move_to': n.create_client(MoveTo, '/smart/move_to'),
            'stop': n.create_client(Stop, '/smart/stop'),
            'free_ride': n.create_client(FreeRide, '/smart/free_ride'),
            'run_task': n.create_client(RunTask, '/smart/run_task'),
            'load_task': n.create_client(LoadTask, '/smart/load_task'),
        }
        for r in (1, 2):
            self._link(r)

    def now(self) -> float:
        return self.ros.node.get_clock().now().nanoseconds * 1e-9

    def _link(self, r: int) -> None:
        msg = RobotLink()
        msg.header.stamp = self.ros.node.get_clock().now().to_msg()
        msg.robot_id = r
        msg.connected = self.connected[r]
        b = self.busy[r]
        last = self.moves[r][-1] if self.moves[r] else None
        msg.sequence = last.sequence if last else 0
        msg.busy = b is not None
        msg.primitive = b[0].primitive if b else 0
        msg.steps_total = b[0].steps if b else (last.steps if last else 0)
        msg.steps_done = b[1] if b else msg.steps_total
        self.link_pubs[r].publish(msg)

    def _motion(self, msg: MotionCommand) -> None:
        r = msg.robot_id
        last = self.moves[r][-1] if self.moves[r] else None
        if msg.sequence and msg.primitive and msg.steps and last is not None and last.sequence == msg.sequence:
            self.keepalives[r].append((self.now(), msg))  # like bt_bridge: never restarts the move
            return
        self.moves[r].append(msg)
        if msg.primitive == 0 or msg.steps == 0:
            self.busy[r] = None
        else:
            self.busy[r] = (msg, 0, self.now() + 0.1)
        self._link(r)

    def _tick(self) -> None:
        for r in (1, 2):
            b = self.busy[r]
            if b is not None and self.now() >= b[2]:
                msg, done, _ = b
                self.poses[r] = apply_step(self.poses[r], Primitive(msg.primitive), GAIT[r])
                done += 1
                self.busy[r] = None if done >= msg.steps else (msg, done, self.now() + 0.1)
                self._link(r)
        if self.silent:
            return
        self.frame += 1
        w = WorldState()
        w.header.stamp = self.ros.node.get_clock().now().to_msg()
        w.header.frame_id = 'arena'
        w.stale = self.stale
        w.arena_length, w.arena_width = 2.0, 1.5
        w.frame_number = self.frame
        for r in (1, 2):
            s = RobotState()
            s.id = r
            s.pose.x, s.pose.y, s.pose.theta = self.poses[r].x, self.poses[r].y, self.poses[r].theta
            s.visible = self.visible[r]
            w.robots.append(s)
        self.world_pub.publish(w)

    def _plan(self, req: PlanPath.Request, resp: PlanPath.Response) -> PlanPath.Response:
        p = self.poses[req.robot_id]
        if req.goal.y > 1.4:
            resp.success, resp.message = False, 'goal unreachable (test planner)'
            return resp
        resp.success, resp.message = True, 'straight'
        resp.path.header.frame_id = 'arena'
        for x, y in ((p.x, p.y), (req.goal.x, req.goal.y)):
            ps = PoseStamped()
            ps.pose.position.x, ps.pose.position.y = x, y
            resp.path.poses.append(ps)
        resp.length = math.hypot(req.goal.x - p.x, req.goal.y - p.y)
        return resp

    def call(self, service: str, timeout: float = 5.0, **fields):
        client = self.clients[service]
        self.ros.spin_until(client.service_is_ready, 10, f'{service} service')
        req = client.srv_type.Request()
        for k, v in fields.items():
            setattr(req, k, v)
        fut = client.call_async(req)
        self.ros.spin_until(fut.done, timeout, f'{service} reply')
        return fut.result()

    def last_task(self, task_id: str) -> TaskState | None:
        states = [t for t in self.tasks if t.task_id == task_id]
        return states[-1] if states else None


def _start(ros, **overrides) -> tuple[SupervisorNode, FakeGraph]:
    params = [Parameter('robots_file', value=str(ROOT / 'config' / 'robots.yaml')),
              Parameter('arena_file', value=str(ROOT / 'config' / 'arena.yaml')),
              Parameter('step_timeout', value=3.0)]
    params += [Parameter(k, value=v) for k, v in overrides.items()]
    node = SupervisorNode(context=ros.context, parameter_overrides=params)
    ros.add(node)
    fake = FakeGraph(ros)
    ros.spin_until(lambda: node.sup.world is not None and len(node.sup.fleet.links) == 2, 10, 'world and links')
    return node, fake


def test_move_to_walks_the_robot_and_publishes_path_tasks_and_latency(ros):
    node, fake = _start(ros)
    resp = fake.call('move_to', robot_id=1, x=0.8, y=0.7)
    assert resp.accepted, resp.message
    assert resp.task_id.startswith('goto-')
    ros.spin_until(lambda: 1 in fake.paths and len(fake.paths[1].poses) == 2, 5, 'the path')
    ros.spin_until(lambda: (t := fake.last_task(resp.task_id)) is not None and t.state == TaskState.DONE, 30,
                   'arrival')
    assert fake.poses[1].distance_to(0.8, 0.7) <= 0.03
    motions = [m for m in fake.moves[1] if m.primitive != MotionCommand.STOP]
    assert motions and all(m.steps == 1 for m in motions)
    seqs = [m.sequence for m in fake.moves[1]]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
    n, med, p95 = node.sup.dispatch.latency_stats()
    assert n == len(motions) and 0 <= med <= p95 < 0.5
    assert fake.last_task(resp.task_id).places == ['o']


def test_decision_log_has_a_line_per_command_decided_on_a_world(ros, tmp_path):
    log = tmp_path / 'decisions.csv'
    node, fake = _start(ros, decision_log=str(log))
    resp = fake.call('move_to', robot_id=1, x=0.8, y=0.7)
    assert resp.accepted, resp.message
    ros.spin_until(lambda: (t := fake.last_task(resp.task_id)) is not None and t.state == TaskState.DONE, 30,
                   'arrival')
    node.shutdown()
    lines = log.read_text().splitlines()
    assert lines[0] == 'robot_id,sequence,primitive,steps,world_frame,capture_stamp,decision_stamp'
    rows = [line.split(',') for line in lines[1:]]
    walking = [m for m in fake.moves[1] if m.primitive != MotionCommand.STOP]
    assert [(int(r[0]), int(r[1]), int(r[2]), int(r[3])) for r in rows] == [
        (1, m.sequence, m.primitive, m.steps) for m in walking]
    for r, m in zip(rows, walking, strict=True):
        decided = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
        assert float(r[6]) == pytest.approx(decided, abs=2e-6)  # the command's own stamp
        assert 0 < int(r[4]) <= fake.frame and 0 <= decided - float(r[5]) < 1.0


def test_a_decision_log_that_cannot_be_opened_is_a_clear_error(ros, tmp_path):
    bad = tmp_path / 'no such folder' / 'decisions.csv'
    with pytest.raises(SupervisorError, match=f'decision_log {bad}: cannot open: No such file'):
        SupervisorNode(context=ros.context, parameter_overrides=[
            Parameter('robots_file', value=str(ROOT / 'config' / 'robots.yaml')),
            Parameter('arena_file', value=str(ROOT / 'config' / 'arena.yaml')),
            Parameter('decision_log', value=str(bad))])


def test_refusals_are_immediate_and_name_the_reason(ros):
    node, fake = _start(ros)
    assert 'unknown robot' in fake.call('move_to', robot_id=7, x=1.0, y=1.0).message
    assert 'goal outside the arena' in fake.call('move_to', robot_id=1, x=3.0, y=1.0).message
    r = fake.call('move_to', robot_id=1, x=1.0, y=1.45)
    assert not r.accepted and r.message.startswith('no path') and r.task_id == ''
    fake.connected[2] = False
    fake._link(2)
    ros.spin_until(lambda: not node.sup.fleet.links[2].connected, 5, 'link down seen')
    assert 'link down' in fake.call('move_to', robot_id=2, x=1.0, y=1.0).message
    assert 'link down' in fake.call('free_ride', robot_id=2, primitive=1, steps=2).message
    fake.visible[1] = False
    ros.spin_until(lambda: node.sup.safety.reason(1) == 'robot not visible', 5, 'robot 1 unseen')
    assert 'robot not visible' in fake.call('move_to', robot_id=1, x=1.0, y=1.0).message
    assert not fake.call('stop', robot_id=9).ok
    assert 'unknown task' in fake.call('run_task', name='dance', robot_ids=[1], x=1.0, y=1.0).message
    assert not [m for r in (1, 2) for m in fake.moves[r] if m.primitive != MotionCommand.STOP]


USER_NET = '''<?xml version="1.0"?>
<pnml xmlns="http://www.pnml.org/version-2009/grammar/pnml">
  <net id="hop" type="http://www.pnml.org/version-2009/grammar/ptnet"><name><text>hop</text></name><page id="pg">
    <place id="i"><name><text>start; roles A; param to: point</text></name>
      <initialMarking><text>1</text></initialMarking></place>
    <place id="walk"><name><text>goto(A, $to)</text></name></place>
    <place id="o"><name><text>end</text></name></place>
    <transition id="t_go"><name><text>go</text></name></transition>
    <transition id="t_end"><name><text>there [done]</text></name></transition>
    <arc id="a1" source="i" target="t_go"/><arc id="a2" source="t_go" target="walk"/>
    <arc id="a3" source="walk" target="t_end"/><arc id="a4" source="t_end" target="o"/>
  </page></net>
</pnml>
'''


def test_task_dirs_load_task_and_run_task_with_parameters(ros, tmp_path):
    folder = tmp_path / 'tasks'
    folder.mkdir()
    (folder / 'hop.pnml').write_text(USER_NET)
    (folder / 'broken.pnml').write_text(USER_NET.replace('goto(A, $to)', 'goto(A, $to, 1)').replace('hop', 'broken'))
    node, fake = _start(ros, task_dirs=str(folder))
    users = node.sup.catalog.users
    assert 'hop' in users and 'patrol' in users and 'broken' not in users
    r = fake.call('run_task', name='hop', robot_ids=[1], parameters=['to=far'])
    assert not r.accepted and r.reason == Reason.BAD_ARGUMENT and 'point' in r.message
    r = fake.call('run_task', name='hop', robot_ids=[1], parameters=['to=0.8,0.5'])
    assert r.accepted and r.reason == Reason.OK, r.message
    ros.spin_until(lambda: (t := fake.last_task(r.task_id)) is not None and t.state == TaskState.DONE, 30,
                   'the hop to end')
    assert fake.poses[1].distance_to(0.8, 0.5) <= 0.03
    bad = fake.call('load_task', pnml=USER_NET.replace('goto(A, $to)', 'fly(A)'))
    assert not bad.accepted and bad.reason == Reason.INVALID_NET and "walk: unknown action 'fly'" in bad.message
    good = fake.call('load_task', path=str(folder / 'hop.pnml'))
    assert good.accepted and good.name == 'hop' and good.reason == Reason.OK
    assert fake.call('move_to', robot_id=7, x=1.0, y=1.0).reason == Reason.UNKNOWN_ROBOT
    assert fake.call('stop', robot_id=9).reason == Reason.UNKNOWN_ROBOT


def test_free_ride_preemption_and_stop(ros):
    _node, fake = _start(ros)
    ride = fake.call('free_ride', robot_id=2, primitive=MotionCommand.TURN_LEFT, steps=3)
    assert ride.accepted
    ros.spin_until(lambda: (t := fake.last_task(ride.task_id)) is not None and t.state == TaskState.DONE, 10,
                   'free ride done')
    assert fake.poses[2].theta == pytest.approx(0.9)
    go = fake.call('move_to', robot_id=2, x=1.2, y=1.0)
    ros.spin_until(lambda: len(fake.moves[2]) > 3, 5, 'walking')
    again = fake.call('move_to', robot_id=2, x=0.3, y=1.2)
    assert again.accepted
    ros.spin_until(lambda: fake.last_task(go.task_id).state == TaskState.CANCELLED, 5, 'preempted case')
    assert 'preempted' in fake.last_task(go.task_id).message
    stop = fake.call('stop', robot_id=0)
    assert stop.ok
    ros.spin_until(lambda: fake.last_task(again.task_id).state == TaskState.CANCELLED, 5, 'stopped case')
    ros.spin_until(lambda: fake.moves[1] and fake.moves[1][-1].primitive == MotionCommand.STOP, 5, 'STOP robot 1')
    assert fake.moves[2][-1].primitive == MotionCommand.STOP


def test_stale_world_pauses_and_resumes(ros):
    _node, fake = _start(ros)
    go = fake.call('move_to', robot_id=1, x=1.1, y=0.5)
    ros.spin_until(lambda: len(fake.moves[1]) >= 3, 5, 'walking')
    fake.stale = True
    ros.spin_until(lambda: fake.last_task(go.task_id).state == TaskState.PAUSED, 5, 'pause')
    assert fake.last_task(go.task_id).message == 'world stale'
    ros.spin_until(lambda: fake.moves[1][-1].primitive == MotionCommand.STOP, 5, 'STOP')
    fake.stale = False
    ros.spin_until(lambda: fake.last_task(go.task_id).state == TaskState.DONE, 30, 'arrival after resume')
    assert fake.poses[1].distance_to(1.1, 0.5) <= 0.03


def test_no_fresh_world_stops_walking_robots_without_visions_stale_flag(ros):
    # world_timeout far away: only the node's own freshness watchdog can stop the robot
    node, fake = _start(ros, world_timeout=60.0, fresh_timeout=0.25)
    go = fake.call('move_to', robot_id=1, x=1.1, y=0.5)
    ros.spin_until(lambda: len(fake.moves[1]) >= 3, 5, 'walking')
    fake.silent = True
    # within 5 s: well before world_timeout (60 s)
    ros.spin_until(lambda: fake.moves[1][-1].primitive == MotionCommand.STOP, 5, 'STOP')
    ros.spin_until(lambda: fake.last_task(go.task_id).state == TaskState.PAUSED, 5, 'pause')
    assert fake.last_task(go.task_id).message == 'world stale'
    assert node._world.freshness.outages == 1
    fake.silent = False
    ros.spin_until(lambda: fake.last_task(go.task_id).state == TaskState.DONE, 30, 'arrival after resume')
    assert node._world.freshness.outages == 1


def test_free_ride_keepalives_same_sequence_at_the_period_then_none(ros):
    period = 0.3
    node, fake = _start(ros, keepalive_period=period, timer_period=0.05)
    ride = fake.call('free_ride', robot_id=1, primitive=MotionCommand.FORWARD, steps=25)  # 2.5 s (fake steps)
    assert ride.accepted
    ros.spin_until(lambda: (t := fake.last_task(ride.task_id)) is not None and t.state == TaskState.DONE, 10,
                   'free ride done')
    [cmd] = fake.moves[1]
    kas = fake.keepalives[1]
    assert len(kas) >= 4
    for _t, m in kas:
        assert (m.robot_id, m.primitive, m.steps, m.sequence) == (cmd.robot_id, cmd.primitive, cmd.steps,
                                                                 cmd.sequence)
    gaps = sorted(b[0] - a[0] for a, b in itertools.pairwise(kas))
    median = gaps[len(gaps) // 2]
    assert period * 0.8 <= median <= period * 1.6, gaps
    # None after the ride ended (the robot is idle; the supervisor keeps spinning).
    ros.spin_until(lambda: not node.sup.dispatch.keepalives, 2, 'keep-alive disarmed')
    n = len(fake.keepalives[1])
    until = fake.now() + 3 * period
    ros.spin_until(lambda: fake.now() >= until, 5, 'three periods')
    assert len(fake.keepalives[1]) == n
    assert node.sup.dispatch.latency_stats()[0] == 0  # a free ride takes no world-based decision; keep-alives are none


def test_the_loaded_nets_are_latched_on_task_nets_and_again_after_a_load(ros):
    _node, fake = _start(ros)
    listings: list[TaskNets] = []
    ros.node.create_subscription(TaskNets, '/smart/task_nets', listings.append, LATCHED)  # joins late: latched
    ros.spin_until(lambda: listings, 10, 'the latched listing')
    first = listings[-1]
    assert first.names[:5] == ['goto', 'free_ride', 'collision', 'clear_path', 'example1']
    assert set(first.origins[:5]) == {'built-in'} and 'patrol' in first.names
    assert first.origins[first.names.index('patrol')] == 'example'
    assert all(len(a) == len(first.names) for a in (first.origins, first.summaries, first.pnml))
    assert '<pnml' in first.pnml[first.names.index('goto')] and 'decide(R)' in first.pnml[0]
    assert fake.call('load_task', pnml=USER_NET.replace('goto(A, $to)', 'fly(A)')).reason == Reason.INVALID_NET
    good = fake.call('load_task', pnml=USER_NET)
    assert good.accepted, good.message
    ros.spin_until(lambda: 'hop' in listings[-1].names, 10, 'the listing with the loaded net')
    last = listings[-1]
    k = last.names.index('hop')
    assert last.origins[k] == 'loaded' and last.pnml[k] == USER_NET and 'roles A' in last.summaries[k]
    assert len(listings) == 2, 'a refused net publishes nothing'


def test_a_quiet_supervisor_samples_the_world_and_takes_the_newest_for_a_request(ros):
    """Nothing moving: the world is not followed (sampled every system_publish_period); a request still
    decides on the newest world, and a walking case follows every world again (docs/supervisor.md)."""
    node, fake = _start(ros, follow_linger=0.2)
    ros.spin_until(lambda: not node._world.following, 10, 'the world no longer followed')
    seen: set[int] = set()
    first = fake.frame
    ros.spin_until(lambda: seen.add(node.sup.world.frame_number) or fake.frame - first >= 30, 10, '30 worlds')
    assert len(seen) <= 5, f'{len(seen)} of 30 worlds taken while quiet (sampled every 0.5 s: at most 5)'
    fake.stale = True  # vision says stale: a request must see it at once, not at the next sample
    ros.spin_until(lambda: fake.frame >= first + 32, 5, 'a stale world published')
    resp = fake.call('move_to', robot_id=1, x=0.8, y=0.7)
    assert not resp.accepted and resp.reason == Reason.WORLD_STALE, resp.message
    fake.stale = False
    ros.spin_until(lambda: fake.frame >= first + 34, 5, 'a fresh world published')
    resp = fake.call('move_to', robot_id=1, x=0.8, y=0.7)
    assert resp.accepted, resp.message
    ros.spin_until(lambda: node._world.following, 5, 'the world followed while the robot walks')
    ros.spin_until(lambda: (t := fake.last_task(resp.task_id)) is not None and t.state == TaskState.DONE, 30,
                   'arrival')
    assert fake.poses[1].distance_to(0.8, 0.7) <= 0.03
    ros.spin_until(lambda: not node._world.following, 10, 'quiet again: the world no longer followed')

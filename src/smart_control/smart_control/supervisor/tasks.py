"""The action and guard library of the task nets: what a label like ``decide(R)`` or ``[safe(R)]`` does.

Every task — the built-in ones (goto, free_ride, collision, clear_path,
example1, PNML in ``nets/``) and users' nets — is a net in the plan language
(:mod:`.plan_language`) run by :class:`.net_tasks.NetTask`; the net says the
order, the failure branches and the interrupts. This module is the library
the labels name:

- an :class:`ActionRun` per action (started when its place is marked,
  polled on every event, ending DONE or FAILED, stopped cleanly when an
  interrupt or the end of the case takes its token);
- :data:`GUARD_FUNCTIONS`, the conditions on transitions;
- :class:`Walker`, the walking state of one robot in a goto case (its path,
  the step being played, pauses), shared by the actions of the goto net
  (``plan``, ``decide``, ``step``, ``retry_wait``, ``pause``, ``give_way``);
- :class:`SystemEvents`, the live events the example1 net follows.

Actions and guards see the supervisor only through :class:`.context.TaskContext`,
and their case only through :class:`.context.CaseView` (this module does not
import the case runner, which imports it).
"""

from __future__ import annotations

from collections.abc import Callable
import dataclasses
from dataclasses import dataclass
import enum
import math

from smart_common.reasons import Reason

from . import geometry
from .context import CaseView, Child, TaskContext
from .model import CaseState, PathResult, Pose, Primitive, World, link_up
from .plan_language import Call
from .walking import Decision, Verdict, apply_step, decide

DIRECTION_PRIMITIVES = {'forward': Primitive.FORWARD, 'backward': Primitive.BACKWARD,
                        'left': Primitive.TURN_LEFT, 'right': Primitive.TURN_RIGHT}
PRIMITIVE_DIRECTIONS = {p: d for d, p in DIRECTION_PRIMITIVES.items()}

#: Actions that send walking commands for their robot (the case that runs them drives it).
MOTION_ACTIONS = frozenset({'step', 'play'})


class RunState(enum.Enum):
    RUNNING = 'running'
    DONE = 'done'
    FAILED = 'failed'


# ====================================================================== walker
class Walker:
    """One robot walking to a goal in a goto case: path, waypoint, the step being played, pause state."""

    def __init__(self, ctx: TaskContext, task: CaseView, robot_id: int, goal: tuple[float, float], *,
                 initial_path: PathResult | None = None, straight: bool = False, reverse: bool = False) -> None:
        self.ctx = ctx
        self.task = task
        self.robot_id = robot_id
        self.goal = goal
        self.spec = ctx.robots[robot_id]
        self.straight = straight
        self.reverse = reverse
        self.check_blocked = not straight
        self.initial_path = initial_path
        self.path_result: PathResult | None = None
        self.path_token = 0
        self.path_asked = -math.inf
        self.failures = 0  # failed plans since the last path
        self.last_failure = ''
        self.patient_until = 0.0  # after a collision stop the other robot's old path may still be reserved
        self.path: list[tuple[float, float, float]] = []
        self.index = 0
        self.hold_until = 0.0  # space-time coordination: stay at a waypoint until its planned time
        self.pending: Decision | None = None  # the move decided, for the step action
        self.arrived = False
        self.seq = 0  # the step being played (0 = none)
        self.sent_at = 0.0
        self.sent_steps = 0
        self.stopped = False  # the last command sent for the robot was a STOP
        self.fresh_after = -math.inf  # decisions need a world captured after this (ROS time)
        self.refused_by = ''
        self.held = False
        self.final_distance = math.nan
        self.decisions = 0

    @property
    def moving(self) -> bool:
        return bool(self.seq)

    # ---------------------------------------------------------------- planning
    def request_path(self) -> None:
        self.path_result = None
        self.path_token += 1
        token = self.path_token
        self.path_asked = self.ctx.now()

        def done(result: PathResult) -> None:
            if token == self.path_token and not self.task.final:
                self.path_result = result

        self.ctx.request_path(self.robot_id, self.goal, done)

    def may_retry(self) -> bool:
        return self.failures <= self.ctx.config.plan_retries or self.ctx.now() < self.patient_until

    def take_path(self, result: PathResult) -> None:
        self.failures = 0
        self.path = list(result.waypoints) or [(self.goal[0], self.goal[1], 0.0)]
        self.index = 0
        self.hold_until = 0.0
        self.ctx.publish_path(self.robot_id, [(x, y) for x, y, _ in self.path])

    # ---------------------------------------------------------------- deciding
    def fresh_world(self) -> World | None:
        w = self.ctx.world
        if w is None or w.stamp <= self.fresh_after or self.ctx.safety_reason(self.robot_id) is not None:
            return None
        return w

    def decision(self) -> Decision | None:
        """The walker's decision on the newest fresh pose (None without one, or while holding at a waypoint)."""
        w = self.fresh_world()
        if w is None or not self.path:
            return None
        now = self.ctx.now()
        if now < self.hold_until:
            return None
        pose = w.robots[self.robot_id].pose
        params = self.ctx.config.walk_params()
        while True:
            tx, ty, _t = self.path[self.index]
            final = self.index == len(self.path) - 1
            d = decide(pose, (tx, ty), self.spec.gait, params, final=final, reverse=self.reverse)
            if d.verdict is not Verdict.PASSED:
                return d
            self.index += 1
            # Space-time coordination: the planner's time at the next waypoint (0 = none) says when to leave.
            nx, ny, t_next = self.path[self.index]
            if t_next > 0.0:
                leave = t_next - math.hypot(nx - tx, ny - ty) / self.ctx.config.plan_speed
                if leave > now + 0.5:
                    self.hold_until = leave
                    self.task.say(CaseState.RUNNING, f'waiting at a waypoint for {leave - now:.1f} s (planner)')
                    return None

    def step_guard(self, d: Decision) -> str:
        """Why the step of decision ``d`` must not be taken ('' = it may): it would bring another robot too close."""
        if d.primitive not in (Primitive.FORWARD, Primitive.BACKWARD):
            return ''
        w = self.ctx.world
        pose = w.robots[self.robot_id].pose
        nxt = apply_step(pose, d.primitive, self.spec.gait, d.steps)
        robots = self.ctx.robots
        for rid, other in w.robots.items():
            if rid == self.robot_id or rid not in robots or not other.visible:
                continue
            # A robot that is playing a step may come one step closer meanwhile.
            allowance = robots[rid].gait.step_length if self.ctx.moving(rid) else 0.0
            limit = self.ctx.config.safety_distance + allowance
            d_now = pose.distance_to(other.pose.x, other.pose.y)
            d_next = nxt.distance_to(other.pose.x, other.pose.y)
            if d_next < limit and d_next < d_now:
                return f'robot {rid} in the way'
        return ''

    def replan_due(self, d: Decision | None = None) -> bool:
        """Blocked for ``replan_interval`` since the last plan: the step guard refuses, or the path is blocked.

        ``d``: this world's decision when the caller has it already (else it is made here).
        """
        if self.straight or self.ctx.now() - self.path_asked < self.ctx.config.replan_interval:
            return False
        if d is None:
            d = self.decision()
        if d is None or d.verdict is not Verdict.MOVE:
            return False
        if self.step_guard(d):
            return True
        return self.check_blocked and self.path_blocked()

    def path_blocked(self) -> bool:
        w = self.ctx.world
        pose = w.robots[self.robot_id].pose
        pts = [(pose.x, pose.y)]
        left = self.ctx.config.blocked_lookahead
        for x, y, _t in self.path[self.index:]:
            px, py = pts[-1]
            seg = math.hypot(x - px, y - py)
            if seg >= left:
                f = left / seg if seg > 0 else 0.0
                pts.append((px + (x - px) * f, py + (y - py) * f))
                break
            pts.append((x, y))
            left -= seg
        return geometry.polyline_blocked(pts, w.obstacles, self.ctx.config.blocked_clearance)

    def pose(self) -> Pose | None:
        w = self.ctx.world
        return None if w is None else w.robots[self.robot_id].pose

    def heading_towards(self, x: float, y: float) -> bool:
        """Whether the robot's way to its current waypoint has a component towards (x, y)."""
        pose = self.pose()
        if pose is None or not self.path or self.task.final:
            return False
        tx, ty, _t = self.path[min(self.index, len(self.path) - 1)]
        return (tx - pose.x) * (x - pose.x) + (ty - pose.y) * (y - pose.y) > 0.0

    # ---------------------------------------------------------------- commands
    def send(self, d: Decision) -> None:
        self.refused_by = ''
        self.decisions += 1
        self.seq = self.ctx.send_motion(self.task, self.robot_id, d.primitive, d.steps, self.ctx.world)
        self.stopped = False
        self.sent_at = self.ctx.now()
        self.sent_steps = d.steps

    def stop(self, force: bool = False) -> None:
        """STOP the robot (once: not again when the last command was a STOP, unless ``force``)."""
        if force or not self.stopped:
            self.ctx.stop_robot(self.robot_id)
            self.stopped = True
        self.seq = 0


# ====================================================================== actions
class ActionRun:
    """One running action of a case: started when its place is marked, polled, stopped on an interrupt."""

    #: Whether starting it shows ``place: action(...)`` as the case's message (the library's walking
    #: actions report their own state instead).
    ANNOUNCE = True

    def __init__(self, task: CaseView, place: str, call: Call, args: list[object]) -> None:
        self.task = task
        self.ctx: TaskContext = task.ctx
        self.place = place
        self.call = call
        self.args = args
        self.state = RunState.RUNNING
        self.message = ''
        self.reason = Reason.OK

    @property
    def robot(self) -> int | None:
        """The robot the action drives (None: several or none)."""
        return None

    @property
    def moving(self) -> bool:
        return False

    def start(self) -> None:
        """Begin the action (override)."""

    def poll(self) -> None:
        """Update ``state`` (override); called before the case's guards are evaluated."""

    def stop(self) -> None:
        """End the action early (an interrupt took its token, or the case ended)."""
        if self.state is RunState.RUNNING:
            self.state = RunState.DONE

    def _end(self, state: RunState, message: str = '', reason: Reason = Reason.OK) -> None:
        if self.state is RunState.RUNNING:
            self.state, self.message = state, message
            self.reason = reason if state is RunState.FAILED and reason != Reason.OK else (
                Reason.TASK_FAILED if state is RunState.FAILED else Reason.OK)


class ChildRun(ActionRun):
    """An action that runs child cases one after the other (a walk, a chain of walks, a sub-task)."""

    def __init__(self, *a, **kw) -> None:
        super().__init__(*a, **kw)
        self.child: Child | None = None
        self._chain: list[tuple[str, list[int], dict, dict]] = []  # cases still to start
        self.on_fail = ''  # prefix of the failure message

    def _start_chain(self, chain: list[tuple[str, list[int], dict, dict]]) -> None:
        self._chain = list(chain)
        self._next()

    def _next(self) -> None:
        net, robots, params, options = self._chain.pop(0)
        self.child = self.ctx.start_child(self.task, net, robots, params, **options)

    def child_done(self, child: Child) -> str:
        """The message the action ends DONE with (override)."""
        return child.message

    def poll(self) -> None:
        c = self.child
        if c is None or not c.final:
            return
        if c.state == CaseState.DONE:
            if self._chain:
                self._next()
                return
            self._end(RunState.DONE, self.child_done(c))
        else:
            self._end(RunState.FAILED, f'{self.on_fail}{c.message}', c.reason or Reason.TASK_FAILED)

    def stop(self) -> None:
        if self.child is not None and not self.child.final:
            self.child.cancel(f'{self.call} interrupted')
        super().stop()


def _walk(rid: int, goal: tuple[float, float], **options) -> tuple[str, list[int], dict, dict]:
    return ('goto', [rid], {'goal': goal}, options)


class GotoRun(ChildRun):
    """``goto(R, point | x, y | points)``: a goto case (plan and walk) to there, to each point in turn."""

    def start(self) -> None:
        rid, *rest = self.args
        if len(rest) == 2:
            points = [(float(rest[0]), float(rest[1]))]
        elif isinstance(rest[0], tuple) and rest[0] and isinstance(rest[0][0], tuple):
            points = list(rest[0])
        else:
            points = [rest[0]]
        self.on_fail = f'robot {rid} did not reach its goal: '
        self._start_chain([_walk(rid, p, purpose=str(self.call)) for p in points])

    def child_done(self, child: Child) -> str:
        return f'robot {self.args[0]} at its goal ({child.message})'


class RideRun(ChildRun):
    """``ride(R, direction, steps)``: a free_ride case (one basic move played ``steps`` times)."""

    def start(self) -> None:
        rid, direction, steps = self.args
        self._start_chain([('free_ride', [rid], {'direction': direction, 'steps': int(steps)}, {})])


class ClearPathRun(ChildRun):
    """``clear_path(A, B, goal)``: a clear_path case (B clears A's way, A goes)."""

    def start(self) -> None:
        a, b, *rest = self.args
        goal, _ = _point(rest)
        self._start_chain([('clear_path', [a, b], {'goal': goal}, {})])


class StopRun(ActionRun):
    """``stop(R)``: stop the robot now."""

    def start(self) -> None:
        self.ctx.stop_robot(self.args[0])
        self._end(RunState.DONE, f'robot {self.args[0]} stopped')


class WaitRun(ActionRun):
    """``wait(seconds)``."""

    def start(self) -> None:
        self.until = self.ctx.now() + float(self.args[0])

    def poll(self) -> None:
        if self.ctx.now() >= self.until:
            self._end(RunState.DONE)


class FollowRun(ChildRun):
    """``follow(B, A, d)``: B walks after A, stopping ``d`` metres short of it; runs until interrupted."""

    SLACK = 0.06  # m beyond d before B sets off again

    def start(self) -> None:
        self.poll()

    def poll(self) -> None:
        b, a, dist = self.args
        w = self.ctx.world
        if w is None or b not in w.robots or a not in w.robots:
            return
        pb, pa = w.robots[b].pose, w.robots[a].pose
        d = pb.distance_to(pa.x, pa.y)
        c = self.child
        if c is not None and not c.final:
            return
        if c is not None and c.state == CaseState.FAILED and c.reason != Reason.NO_PATH:
            self._end(RunState.FAILED, f'following robot {a}: {c.message}', c.reason)
            return
        if d > dist + self.SLACK:
            f = (d - dist) / d
            goal = (pb.x + (pa.x - pb.x) * f, pb.y + (pa.y - pb.y) * f)
            self._start_chain([_walk(b, goal, purpose=f'follow robot {a}')])


# ------------------------------------------------------------- the goto net's
class WalkerRun(ActionRun):
    """An action on the walk of its robot (the case's :class:`Walker`, made by ``plan``)."""

    ANNOUNCE = False

    @property
    def robot(self) -> int:
        return self.args[0]

    def walker(self) -> Walker | None:
        w = self.task.walkers.get(self.args[0])
        if w is None:
            self._end(RunState.FAILED, f'{self.call}: robot {self.args[0]} has no path (no plan() before)')
        return w


class PlanRun(WalkerRun):
    """``plan(R, goal)``: a path for R (the request's own path first, a straight line for straight walks)."""

    def start(self) -> None:
        rid, *rest = self.args
        goal, _ = _point(rest)
        w = self.task.walkers.get(rid)
        if w is None:
            o = self.task.options
            w = self.task.walkers[rid] = Walker(self.ctx, self.task, rid, goal, initial_path=o.get('initial_path'),
                                                straight=bool(o.get('straight')), reverse=bool(o.get('reverse')))
        w.goal = goal
        self.w = w
        if w.initial_path is not None:
            w.path_result, w.initial_path = w.initial_path, None
            w.path_asked = self.ctx.now()
        elif w.straight:
            w.path_result = PathResult(True, 'straight line', ((goal[0], goal[1], 0.0),))
        else:
            w.request_path()
        self.poll()

    def poll(self) -> None:
        w = self.w
        result = w.path_result
        if result is None:
            return
        w.path_result = None
        if result.success:
            w.take_path(result)
            if self.task.case.state == CaseState.RUNNING and self.task.case.message:
                self.task.say(CaseState.RUNNING, '')
            self._end(RunState.DONE)
        else:
            w.failures += 1
            w.last_failure = result.message
            self._end(RunState.FAILED, f'no path: {result.message}', Reason.NO_PATH)

    def stop(self) -> None:
        self.w.path_token += 1  # a late answer is not this walk's any more
        super().stop()


class DecideRun(WalkerRun):
    """``decide(R)``: on a fresh pose, the walker's next move (DONE) or arrival (DONE, ``arrived(R)``)."""

    def start(self) -> None:
        self.w = self.walker()
        if self.w is not None:
            self.w.arrived = False
            self.w.pending = None
            self.poll()

    def poll(self) -> None:
        w = self.w
        d = w.decision()
        if d is None:
            return
        if d.verdict is Verdict.ARRIVED:
            w.arrived = True
            w.final_distance = d.distance
            self._end(RunState.DONE, f'arrived {d.distance * 100:.1f} cm from the goal')
            return
        if d.verdict is not Verdict.MOVE or w.replan_due(d):
            return  # `blocked [replan_due(R)]` takes it
        why = w.step_guard(d)
        if why:
            if why != w.refused_by:
                w.refused_by = why
                self.task.say(CaseState.RUNNING, f'waiting: {why}')
            return
        w.pending = d
        self._end(RunState.DONE)


class StepRun(WalkerRun):
    """``step(R)``: send the decided move, DONE when the bridge reports it played (FAILED: not in time)."""

    @property
    def moving(self) -> bool:
        return self.w is not None and self.w.moving

    def start(self) -> None:
        self.w = self.walker()
        if self.w is None:
            return
        d = self.w.pending or self.w.decision()
        self.w.pending = None
        if d is None or d.verdict is not Verdict.MOVE:
            self._end(RunState.FAILED, f'{self.call}: no move decided')
            return
        self.w.send(d)
        if self.task.case.message and self.task.case.state == CaseState.RUNNING:
            self.task.say(CaseState.RUNNING, '')

    def poll(self) -> None:
        w = self.w
        now = self.ctx.now()
        if now - w.sent_at > self.ctx.config.move_deadline(w.spec.cycle_time, w.sent_steps):
            seq = w.seq
            w.stop(force=True)
            self._end(RunState.FAILED, f'the bridge did not report step {seq} done within {now - w.sent_at:.1f} s')
            return
        # Our sequence played out, or a later command (e.g. a STOP) superseded it.
        link = self.ctx.link(w.robot_id)
        if link_up(link) and link.sequence >= w.seq and not link.busy:
            w.fresh_after = max(link.stamp, w.sent_at)
            w.seq = 0
            self._end(RunState.DONE)

    def stop(self) -> None:
        if self.w is not None and self.w.seq:
            self.w.stop()
        super().stop()


class RetryWaitRun(WalkerRun):
    """``retry_wait(R)``: wait ``retry_delay`` before asking for a path again after the planner found none."""

    def start(self) -> None:
        self.w = self.walker()
        if self.w is not None:
            self.until = self.ctx.now() + self.ctx.config.retry_delay
            self.task.say(CaseState.RUNNING, f'waiting to replan ({self.w.last_failure})')

    def poll(self) -> None:
        if self.ctx.now() >= self.until:
            self._end(RunState.DONE)


_PAUSE_CODES = {'link down': Reason.LINK_DOWN, 'world stale': Reason.WORLD_STALE,
                'camera not calibrated': Reason.CAMERA_NOT_CALIBRATED}


class PauseRun(WalkerRun):
    """``pause(R)``: R stopped while unsafe; DONE when safe again, FAILED after ``pause_timeout``.

    The reason shown (and the code a give-up reports) follows what holds now: a pause that began
    as 'world stale' during a link drop says 'link down' once the world is fresh again.
    """

    def start(self) -> None:
        self.w = self.walker()
        if self.w is None:
            return
        self.why = self.ctx.safety_reason(self.robot) or 'unsafe'
        self.w.stop()
        self.since = self.ctx.now()
        self.task.say(CaseState.PAUSED, self.why)

    def poll(self) -> None:
        reason = self.ctx.safety_reason(self.robot)
        if reason is not None and reason != self.why:
            self.why = reason
            self.task.say(CaseState.PAUSED, reason)
        timeout = self.ctx.config.pause_timeout
        if self.ctx.now() - self.since > timeout:
            self._end(RunState.FAILED, f'{self.why} for more than {timeout:.0f} s',
                      _PAUSE_CODES.get(self.why, Reason.NOT_VISIBLE))
        elif reason is None:
            self.w.fresh_after = self.ctx.now()
            self.task.say(CaseState.RUNNING, '')
            self._end(RunState.DONE)


class GiveWayRun(WalkerRun):
    """``give_way(R)``: R stopped while a collision case holds it; DONE when released (then replan)."""

    def start(self) -> None:
        self.w = self.walker()
        if self.w is None:
            return
        self.w.stop()
        self.w.held = True
        self.task.say(CaseState.PAUSED, f'held by collision case {self.ctx.holder(self.robot) or "?"}')

    def poll(self) -> None:
        if self.ctx.holder(self.robot) is None:
            now = self.ctx.now()
            self.w.held = False
            self.w.fresh_after = now
            self.w.patient_until = now + self.ctx.config.pause_timeout
            self.task.say(CaseState.RUNNING, 'replanning after a collision stop')
            self._end(RunState.DONE)

    def stop(self) -> None:
        if self.w is not None:
            self.w.held = False
        super().stop()


# ------------------------------------------------------------- free_ride's
class PlayRun(ActionRun):
    """``play(R, direction, steps)``: send one basic move ``steps`` times (open loop); DONE when played."""

    ANNOUNCE = False

    @property
    def robot(self) -> int:
        return self.args[0]

    @property
    def moving(self) -> bool:
        return bool(self.seq)

    def start(self) -> None:
        rid, direction, steps = self.args
        self.primitive = DIRECTION_PRIMITIVES[direction]
        self.steps = int(steps)
        self.seq = self.ctx.send_motion(self.task, rid, self.primitive, self.steps, None)
        self.sent_at = self.ctx.now()

    def poll(self) -> None:
        rid = self.robot
        link = self.ctx.link(rid)
        if not link_up(link):
            self._halt()
            self._end(RunState.FAILED, 'link down', Reason.LINK_DOWN)
        elif self.ctx.now() - self.sent_at > self.ctx.config.move_deadline(self.ctx.robots[rid].cycle_time,
                                                                           self.steps):
            self._halt()
            self._end(RunState.FAILED, 'the bridge did not report the move done in time')
        elif link.sequence == self.seq and not link.busy:
            self.seq = 0
            self._end(RunState.DONE, f'{self.primitive.name} x{self.steps}: {link.steps_done} of '
                                     f'{link.steps_total} steps played')

    def _halt(self) -> None:
        if self.seq:
            self.ctx.stop_robot(self.robot)
            self.seq = 0

    def stop(self) -> None:
        self._halt()
        super().stop()


# ------------------------------------------------------------- collision's
class HoldRun(ActionRun):
    """``hold(R)``: hold R for this collision case and stop it; DONE once its walk has stopped for the hold."""

    ANNOUNCE = False

    def start(self) -> None:
        rid = self.args[0]
        self.ctx.hold(rid, self.task)
        self.ctx.stop_robot(rid)
        self.poll()

    def poll(self) -> None:
        walk = self.ctx.walk_of(self.args[0])
        if walk is None or walk.held or not walk.moving:
            self._end(RunState.DONE)


class StandRun(ActionRun):
    """``stand(R)``: hold and stop R, and ask the planner for a path "stay where you are" (so the planner's space-time
    reservations see it standing when the other robot replans); DONE when that plan is answered."""

    ANNOUNCE = False

    def start(self) -> None:
        rid = self.args[0]
        self.ctx.hold(rid, self.task)
        self.ctx.stop_robot(rid)
        w = self.ctx.world
        r = w.robots.get(rid) if w is not None else None
        if r is None or not r.visible:
            self._end(RunState.DONE)
        else:
            self.ctx.request_path(rid, (r.pose.x, r.pose.y), self._planned)

    def _planned(self, _result: PathResult) -> None:
        robots = ' and '.join(map(str, self.task.robot_ids))
        self._end(RunState.DONE)
        if not self.task.final:
            self.task.case.note(f'robots {robots} closer than {self.ctx.config.collision_distance:.2f} m')


class ReleaseRun(ActionRun):
    """``release(H, L)``: let H go on (it replans); DONE when H's case ended or H is far enough from L."""

    ANNOUNCE = False

    def start(self) -> None:
        self.ctx.unhold(self.args[0], self.task)
        self.poll()

    def poll(self) -> None:
        h, low = self.args
        done = not self.ctx.driven(h)
        w = self.ctx.world
        if not done and w is not None:
            a, b = w.robots[h], w.robots[low]
            done = a.pose.distance_to(b.pose.x, b.pose.y) >= self.ctx.config.release_distance
        if done:
            self._end(RunState.DONE, f'robot {h} went first, robot {low} waited')


# ------------------------------------------------------------- clear_path's
@dataclass
class Survey:
    """What ``survey`` found: the blocking obstacle and the pushes (``leg``: the next one)."""

    a: int
    b: int
    goal: tuple[float, float]
    pushes: geometry.ClearPathPushes | None  # None: the blocking obstacle cannot be pushed aside
    leg: int = 0

    @property
    def pushes_left(self) -> bool:
        return self.pushes is not None and self.leg < len(self.pushes.legs)

    def re_aim(self, w: World | None, helper_radius: float, clearance: float) -> str:
        """Plan the next push again from the obstacle's pose in ``w``; returns a note ('' when kept)."""
        if w is None or self.pushes is None:
            return ''
        seen = next((o for o in w.obstacles if o.id == self.pushes.obstacle.id), None)
        if seen is None:
            return ''
        old = self.pushes.legs[self.leg]
        leg = geometry.re_aim(old, seen, w.obstacles, helper_radius, clearance, (w.arena_length, w.arena_width))
        if leg is None or leg is old:
            return ''
        legs = list(self.pushes.legs)
        legs[self.leg] = leg
        self.pushes = dataclasses.replace(self.pushes, legs=tuple(legs))
        return (f'push {self.leg + 1} aimed again from the obstacle at ({seen.x:.2f}, {seen.y:.2f}): staging '
                f'({leg.staging[0]:.2f}, {leg.staging[1]:.2f}), {leg.distance:.2f} m')


class SurveyRun(ActionRun):
    """``survey(A, B, goal)``: on a safe world, the obstacle blocking A's corridor and B's pushes for it."""

    ANNOUNCE = False

    def start(self) -> None:
        self.poll()

    def poll(self) -> None:
        a, b, *rest = self.args
        goal, _ = _point(rest)
        w = self.ctx.world
        if w is None or self.ctx.safety_reason(a) is not None or self.ctx.safety_reason(b) is not None:
            return
        pa = w.robots[a].pose
        ra, rb = self.ctx.robots[a].footprint_radius, self.ctx.robots[b].footprint_radius
        cfg = self.ctx.config
        ob = geometry.blocking_obstacle((pa.x, pa.y), goal, w.obstacles, ra + cfg.clear_path_margin)
        pushes = None if ob is None else geometry.clear_path_pushes(
            (pa.x, pa.y), goal, ob, w.obstacles, ra, rb, (w.arena_length, w.arena_width),
            margin=cfg.clear_path_margin, clearance=cfg.clear_path_clearance, back_off=cfg.back_off_distance,
        )
        self.task.survey = Survey(a, b, goal, pushes)
        if ob is None:
            text = f"robot {a}'s corridor is free"
        elif pushes is None:
            text = (f'obstacle {ob.id} at ({ob.x:.2f}, {ob.y:.2f}) blocks robot {a} but cannot be '
                    f'pushed out of its corridor; robot {a} tries its own way')
        else:
            legs = '; '.join(f'{leg.distance:.2f} m towards ({leg.push_dir[0]:.2f}, {leg.push_dir[1]:.2f})'
                             for leg in pushes.legs)
            text = (f'obstacle {ob.id} at ({ob.x:.2f}, {ob.y:.2f}) blocks robot {a}: robot {b} '
                    f'pushes it {pushes.mode}: {legs}, to ({pushes.final.x:.2f}, {pushes.final.y:.2f})')
        self.task.case.note(text)
        self._end(RunState.DONE, text)


class SurveyedRun(ChildRun):
    """An action on the case's survey (``stage``, ``push``, ``retreat``): B's walks for the pushes."""

    ANNOUNCE = False

    def start(self) -> None:
        s = self.task.survey
        if s is None or s.pushes is None:
            self._end(RunState.FAILED, f'{self.call}: nothing to push (no survey() found a push before)')
            return
        self._start_chain(self.walks(s, self.args[0]))

    def walks(self, s: Survey, b: int) -> list:
        raise NotImplementedError

    def back_point(self, s: Survey, b: int, d: float) -> tuple[float, float]:
        """``d`` metres back from B (from the end of the last push when B is unseen), against that push."""
        w = self.ctx.world
        pb = w.robots[b].pose if w is not None and b in w.robots else None
        leg = s.pushes.legs[max(0, s.leg - 1)]
        start = (pb.x, pb.y) if pb is not None else leg.push_end
        return (start[0] - leg.push_dir[0] * d, start[1] - leg.push_dir[1] * d)


class StageRun(SurveyedRun):
    """``stage(B)``: B walks behind the obstacle for the next push (after a push: a step back first)."""

    def walks(self, s: Survey, b: int) -> list:
        self.on_fail = 'helper could not reach the obstacle: '
        if s.leg == 0:
            return [_walk(b, s.pushes.legs[0].staging, purpose='to the far side of the obstacle')]
        note = s.re_aim(self.ctx.world, self.ctx.robots[b].footprint_radius, self.ctx.config.clear_path_clearance)
        if note:
            self.task.case.note(note)
        staging = s.pushes.legs[s.leg].staging
        return [_walk(b, self.back_point(s, b, self.ctx.config.back_off_distance),
                      purpose='step back from the obstacle', straight=True, reverse=True),
                _walk(b, staging, purpose='round the obstacle to its side')]


class PushRun(SurveyedRun):
    """``push(B)``: B pushes the obstacle (a straight walk to the push's end); DONE moves to the next push."""

    def walks(self, s: Survey, b: int) -> list:
        self.on_fail = 'push failed: '
        return [_walk(b, s.pushes.legs[s.leg].push_end, purpose=f'push {s.leg + 1}', straight=True)]

    def child_done(self, child: Child) -> str:
        self.task.survey.leg += 1
        return child.message


class RetreatRun(SurveyedRun):
    """``retreat(B)``: B walks backwards out of A's corridor after the last push."""

    def walks(self, s: Survey, b: int) -> list:
        self.on_fail = 'back off: '
        return [_walk(b, self.back_point(s, b, s.pushes.back_off), purpose='back off out of the corridor',
                      straight=True, reverse=True)]


ACTION_RUNS: dict[str, type[ActionRun]] = {
    'goto': GotoRun, 'ride': RideRun, 'stop': StopRun, 'wait': WaitRun, 'follow': FollowRun,
    'clear_path': ClearPathRun,
    'plan': PlanRun, 'decide': DecideRun, 'step': StepRun, 'retry_wait': RetryWaitRun, 'pause': PauseRun,
    'give_way': GiveWayRun, 'play': PlayRun, 'hold': HoldRun, 'stand': StandRun, 'release': ReleaseRun,
    'survey': SurveyRun, 'stage': StageRun, 'push': PushRun, 'retreat': RetreatRun,
}


# ====================================================================== example1
class SystemEvents:
    """The live events the example1 net follows: frames, plan requests and answers, motions, shutdown."""

    def __init__(self) -> None:
        self.frame = 0
        self.plan_requested = 0
        self.plan_answered = 0
        self.motion = 0
        self.skipped_frames = 0
        self.stopping = False

    def new_frame(self) -> None:
        """A new frame; one not yet taken by the camera transition is skipped (the paper's busy camera)."""
        if self.frame:
            self.skipped_frames += 1
        self.frame = 1

    def consume(self, name: str) -> None:
        """A transition fired on the event ``name``: a frame or every motion so far; one plan request/answer."""
        if name in ('frame', 'motion'):
            setattr(self, name, 0)
        else:
            setattr(self, name, max(0, getattr(self, name) - 1))


# ====================================================================== guards
GuardFunction = Callable[[CaseView, str, Call, list[object]], bool]


def _point(args: list[object]) -> tuple[tuple[float, float], list[object]]:
    if isinstance(args[0], tuple):
        return args[0], args[1:]
    return (float(args[0]), float(args[1])), args[2:]


def _near(t: CaseView, _tid: str, _c: Call, args: list[object]) -> bool:
    a, b, d = t.pose(args[0]), t.pose(args[1]), float(args[2])
    return a is not None and b is not None and a.distance_to(b.x, b.y) < d


def _far(t: CaseView, _tid: str, _c: Call, args: list[object]) -> bool:
    a, b, d = t.pose(args[0]), t.pose(args[1]), float(args[2])
    return a is not None and b is not None and a.distance_to(b.x, b.y) >= d


def _visible(t: CaseView, _tid: str, _c: Call, args: list[object]) -> bool:
    return t.pose(args[0]) is not None


def _at(t: CaseView, _tid: str, _c: Call, args: list[object]) -> bool:
    pose = t.pose(args[0])
    (x, y), rest = _point(args[1:])
    return pose is not None and pose.distance_to(x, y) <= float(rest[0])


def _blocked(t: CaseView, tid: str, c: Call, args: list[object]) -> bool:
    """The robot's walk cannot go on: an obstacle in its straight corridor to its goal, or it waits for a path."""
    rid = args[0]
    walk = t.ctx.walk_of(rid)
    pose = t.pose(rid)
    holds = False
    if walk is not None and pose is not None:
        if walk.failures > 0:
            holds = True
        else:
            w = t.ctx.world
            half = t.ctx.robots[rid].footprint_radius + t.ctx.config.clear_path_margin
            holds = geometry.blocking_obstacle((pose.x, pose.y), walk.goal, w.obstacles, half) is not None
    return t.held_for(tid, c, holds, float(args[1]) if len(args) > 1 else 0.0)


def _link_up(t: CaseView, _tid: str, _c: Call, args: list[object]) -> bool:
    return t.ctx.link_up(args[0])


def _after(t: CaseView, tid: str, _c: Call, args: list[object]) -> bool:
    now = t.ctx.now()
    since = max((t.marked_since.get(p, now) for p in t.plan.net.preset(tid)), default=now)
    return now - since >= float(args[0])


def _fired_n(t: CaseView, _tid: str, _c: Call, args: list[object]) -> bool:
    return t.fired_count(str(args[0])) >= int(args[1])


def _done(t: CaseView, tid: str, _c: Call, _args: list[object]) -> bool:
    runs = t.inputs(tid)
    return bool(runs) and all(r.state is RunState.DONE for r in runs)


def _failed(t: CaseView, tid: str, _c: Call, _args: list[object]) -> bool:
    return any(r.state is RunState.FAILED for r in t.inputs(tid))


def _safe(t: CaseView, _tid: str, _c: Call, args: list[object]) -> bool:
    return t.ctx.safety_reason(args[0]) is None


def _held(t: CaseView, _tid: str, _c: Call, args: list[object]) -> bool:
    return t.ctx.holder(args[0]) is not None


def _walker_says(attr: str) -> GuardFunction:
    def guard(t: CaseView, _tid: str, _c: Call, args: list[object]) -> bool:
        w = t.walkers.get(args[0])
        if w is None:
            return False
        v = getattr(w, attr)
        return bool(v() if callable(v) else v)
    guard.__doc__ = f"The robot's walker in this case: {attr}."
    return guard


def _pushes_left(t: CaseView, _tid: str, _c: Call, _args: list[object]) -> bool:
    return t.survey is not None and t.survey.pushes_left


def _event(name: str) -> GuardFunction:
    def guard(t: CaseView, _tid: str, _c: Call, _args: list[object]) -> bool:
        return bool(getattr(t.ctx.events, name))
    guard.__doc__ = f'The system event {name} is pending.'
    return guard


GUARD_FUNCTIONS: dict[str, GuardFunction] = {
    'near': _near, 'far': _far, 'visible': _visible, 'at': _at, 'blocked': _blocked, 'link_up': _link_up,
    'after': _after, 'fired': _fired_n, 'done': _done, 'failed': _failed,
    'safe': _safe, 'held': _held, 'arrived': _walker_says('arrived'), 'may_retry': _walker_says('may_retry'),
    'replan_due': _walker_says('replan_due'), 'pushes_left': _pushes_left,
    **{name: _event(name) for name in ('frame', 'plan_requested', 'plan_answered', 'motion', 'stopping')},
}

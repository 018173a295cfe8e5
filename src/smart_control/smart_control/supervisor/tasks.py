"""The tasks: handler tables binding each task net's transition names to guards and actions.

Each task class binds every transition name of its net (``bindings()``): a
guard says when an enabled transition may fire, an action runs when it has
fired, an outcome says how the case ends when the transition reaches the
sink. The full binding table (net, transition, guard, action) is in
docs/supervisor.md; a net edited in WoPeD loads again as long as its
transition names stay within the table of its task.
"""

from __future__ import annotations

from collections.abc import Callable
import math
from typing import TYPE_CHECKING

from smart_common.reasons import Reason

from . import geometry
from .cases import Binding, Case
from .model import FINAL_STATES, CaseState, PlanResult, Pose, Primitive, TaskStateData, World
from .walking import Decision, Verdict, apply_step, decide

if TYPE_CHECKING:
    from .core import Supervisor


class Task:
    """Base of the tasks: one case, the robots it drives."""

    NET = ''
    KIND = 'task'

    def __init__(self, sup: Supervisor, task_id: str, robot_ids: list[int], parent: Task | None = None) -> None:
        self.sup = sup
        self.task_id = task_id
        self.robot_ids = list(robot_ids)
        self.parent = parent
        self.children: list[Task] = []
        self.case = self._make_case(task_id, robot_ids)
        self.case.on_end(self._ended)

    def _make_case(self, task_id: str, robot_ids: list[int]) -> Case:
        return Case(task_id, self.sup.nets[self.NET], robot_ids, self.bindings(), self.sup.publish_task,
                    self.sup.now)

    # Handler names every task net of this kind must limit itself to.
    @classmethod
    def handler_names(cls) -> set[str]:
        return set(cls._binding_names())

    @classmethod
    def _binding_names(cls) -> tuple[str, ...]:
        return ()

    def bindings(self) -> dict[str, Binding]:
        raise NotImplementedError

    @property
    def final(self) -> bool:
        return self.case.final

    def cancel(self, reason: str, code: Reason = Reason.CANCELLED) -> None:
        """Cancel this case and its running children (``code``: CANCELLED, or PREEMPTED by a newer request)."""
        for child in self.children:
            child.cancel(reason, code)
        self.case.cancel(reason, code)

    def _ended(self, case: Case) -> None:
        for child in self.children:
            if not child.final:
                child.cancel(f'parent {self.task_id} ended')
        self.sup.task_ended(self)

    def step(self) -> int:
        return self.case.step()


# ====================================================================== goto
class GotoTask(Task):
    """Plan and walk a robot to a goal, re-deciding after every step on a fresh pose."""

    NET = 'goto'
    KIND = 'goto'

    def __init__(
        self,
        sup: Supervisor,
        task_id: str,
        robot_id: int,
        goal: tuple[float, float],
        *,
        initial_plan: PlanResult | None = None,
        straight: bool = False,
        reverse: bool = False,
        check_blocked: bool = True,
        parent: Task | None = None,
        purpose: str = '',
    ) -> None:
        self.robot_id = robot_id
        self.goal = goal
        self.spec = sup.robots[robot_id]
        self.straight = straight
        self.reverse = reverse
        self.check_blocked = check_blocked and not straight
        self.purpose = purpose
        self._initial_plan = initial_plan
        self._plan_result: PlanResult | None = None
        self._plan_token = 0
        self._plan_sent = -math.inf
        self._retries = 0
        self._retry_at = 0.0
        self.path: list[tuple[float, float, float]] = []
        self.index = 0
        self._hold_until = 0.0  # space-time coordination: stay at a waypoint until its planned time
        self._seq = 0
        self._sent_at = 0.0
        self._sent_steps = 0
        self._fresh_after = -math.inf  # decisions need a world captured after this (ROS time)
        self._pause_since = 0.0
        self._pause_reason = ''
        self._refused_by = ''
        self._patient_until = 0.0
        self.final_distance = math.nan
        self.decisions = 0
        super().__init__(sup, task_id, [robot_id], parent)

    @classmethod
    def _binding_names(cls) -> tuple[str, ...]:
        return ('plan', 'planned', 'no_path', 'wait', 'retry', 'arrived', 'send_move', 'step_done',
                'step_timeout', 'blocked', 'pause', 'resume', 'give_up', 'collision', 'release')

    def bindings(self) -> dict[str, Binding]:
        F = CaseState.FAILED
        return {
            'plan': Binding(action=self._plan),
            'planned': Binding(guard=lambda _t: self._plan_result is not None and self._plan_result.success,
                               action=self._take_plan),
            'no_path': Binding(guard=lambda _t: self._plan_failed() and not self._may_retry(),
                               action=self._no_path, outcome=F),
            'wait': Binding(guard=lambda _t: self._plan_failed() and self._may_retry(), action=self._wait),
            'retry': Binding(guard=lambda _t: self.sup.now() >= self._retry_at, action=lambda _t: self._request_plan()),
            'collision': Binding(guard=lambda _t: self.robot_id in self.sup.holds, action=self._held, priority=0),
            'release': Binding(guard=lambda _t: self.robot_id not in self.sup.holds, action=self._released),
            'give_up': Binding(guard=self._give_up_due, action=self._give_up, outcome=F, priority=1),
            'pause': Binding(guard=lambda _t: self.sup.safety_reason(self.robot_id) is not None,
                             action=self._pause, priority=2),
            'resume': Binding(guard=lambda _t: self.sup.safety_reason(self.robot_id) is None, action=self._resume),
            'step_timeout': Binding(guard=self._step_timed_out, action=self._step_timeout, outcome=F, priority=3),
            'step_done': Binding(guard=self._step_finished, action=self._step_done),
            'arrived': Binding(guard=lambda _t: self._decision_is(Verdict.ARRIVED), action=self._arrived,
                               priority=10),
            'blocked': Binding(guard=self._blocked, action=lambda _t: self._request_plan(), priority=11),
            'send_move': Binding(guard=self._may_move, action=self._send_move, priority=12),
        }

    # ---------------------------------------------------------------- planning
    def _plan(self, _tid: str) -> None:
        if self._initial_plan is not None:
            self._plan_result, self._initial_plan = self._initial_plan, None
            self._plan_sent = self.sup.now()
        elif self.straight:
            self._plan_result = PlanResult(True, 'straight line', ((self.goal[0], self.goal[1], 0.0),))
        else:
            self._request_plan()

    def _request_plan(self) -> None:
        self._plan_result = None
        self._plan_token += 1
        token = self._plan_token
        self._plan_sent = self.sup.now()

        def done(result: PlanResult) -> None:
            if token == self._plan_token and not self.final:
                self._plan_result = result

        self.sup.request_plan(self.robot_id, self.goal, done)

    def _may_retry(self) -> bool:
        # After a collision stop the other robot's old plan may still be reserved: be patient for a while.
        return self._retries < self.sup.config.plan_retries or self.sup.now() < self._patient_until

    def _plan_failed(self) -> bool:
        return self._plan_result is not None and not self._plan_result.success

    def _take_plan(self, _tid: str) -> None:
        result = self._plan_result
        self._plan_result = None
        self._retries = 0
        self.path = list(result.waypoints) or [(self.goal[0], self.goal[1], 0.0)]
        self.index = 0
        self._hold_until = 0.0
        self.sup.publish_path(self.robot_id, [(x, y) for x, y, _ in self.path])
        if self.case.state == CaseState.RUNNING and self.case.message:
            self.case.set_state(CaseState.RUNNING, '')

    def _no_path(self, _tid: str) -> None:
        self.case.fail(f'no path: {self._plan_result.message}' if self._plan_result else 'no path', Reason.NO_PATH)

    def _wait(self, _tid: str) -> None:
        self._retries += 1
        self._retry_at = self.sup.now() + self.sup.config.retry_delay
        self.case.set_state(CaseState.RUNNING, f'waiting to replan ({self._plan_result.message})')

    # ---------------------------------------------------------------- walking
    def _fresh_world(self) -> World | None:
        w = self.sup.world
        if w is None or w.stamp <= self._fresh_after or self.sup.safety_reason(self.robot_id) is not None:
            return None
        return w

    def _decision(self) -> Decision | None:
        """The walker's decision on the newest fresh pose (None without one, or while holding at a waypoint)."""
        w = self._fresh_world()
        if w is None or not self.path:
            return None
        now = self.sup.now()
        if now < self._hold_until:
            return None
        pose = w.robots[self.robot_id].pose
        params = self.sup.config.walk_params()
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
                leave = t_next - math.hypot(nx - tx, ny - ty) / self.sup.config.plan_speed
                if leave > now + 0.5:
                    self._hold_until = leave
                    self.case.set_state(CaseState.RUNNING, f'waiting at a waypoint for {leave - now:.1f} s (planner)')
                    return None

    def _decision_is(self, verdict: Verdict) -> bool:
        d = self._decision()
        return d is not None and d.verdict is verdict

    def _pose(self) -> Pose | None:
        w = self.sup.world
        return None if w is None else w.robots[self.robot_id].pose

    def _step_guard(self, d: Decision) -> str:
        """Why the step of decision ``d`` must not be taken ('' = it may): it would bring another robot too close."""
        if d.primitive not in (Primitive.FORWARD, Primitive.BACKWARD):
            return ''
        w = self.sup.world
        pose = w.robots[self.robot_id].pose
        nxt = apply_step(pose, d.primitive, self.spec.gait, d.steps)
        for rid, other in w.robots.items():
            if rid == self.robot_id or rid not in self.sup.robots or not other.visible:
                continue
            # A robot that is playing a step may come one step closer meanwhile.
            drv = self.sup.driver(rid)
            moving = drv is not None and not drv.final and getattr(drv, 'moving', False)
            allowance = self.sup.robots[rid].gait.step_length if moving else 0.0
            limit = self.sup.config.safety_distance + allowance
            d_now = pose.distance_to(other.pose.x, other.pose.y)
            d_next = nxt.distance_to(other.pose.x, other.pose.y)
            if d_next < limit and d_next < d_now:
                return f'robot {rid} in the way'
        return ''

    def _may_move(self, _tid: str) -> bool:
        d = self._decision()
        if d is None or d.verdict is not Verdict.MOVE:
            return False
        why = self._step_guard(d)
        if why:
            if why != self._refused_by:
                self._refused_by = why
                self.case.set_state(CaseState.RUNNING, f'waiting: {why}')
            return False
        return True

    def _blocked(self, _tid: str) -> bool:
        if self.straight or self.sup.now() - self._plan_sent < self.sup.config.replan_interval:
            return False
        d = self._decision()
        if d is None or d.verdict is not Verdict.MOVE:
            return False
        if self._step_guard(d):
            return True
        return self.check_blocked and self._path_blocked()

    def _path_blocked(self) -> bool:
        w = self.sup.world
        pose = w.robots[self.robot_id].pose
        pts = [(pose.x, pose.y)]
        left = self.sup.config.blocked_lookahead
        for x, y, _t in self.path[self.index:]:
            px, py = pts[-1]
            seg = math.hypot(x - px, y - py)
            if seg >= left:
                f = left / seg if seg > 0 else 0.0
                pts.append((px + (x - px) * f, py + (y - py) * f))
                break
            pts.append((x, y))
            left -= seg
        return geometry.polyline_blocked(pts, w.obstacles, self.sup.config.blocked_clearance)

    def _send_move(self, _tid: str) -> None:
        d = self._decision()
        w = self.sup.world
        self._refused_by = ''
        self.decisions += 1
        self._seq = self.sup.send_motion(self, self.robot_id, d.primitive, d.steps, w)
        self._sent_at = self.sup.now()
        self._sent_steps = d.steps
        if self.case.message and self.case.state == CaseState.RUNNING:
            self.case.set_state(CaseState.RUNNING, '')

    def _step_finished(self, _tid: str) -> bool:
        # Our sequence played out, or a later command (e.g. a STOP) superseded it.
        link = self.sup.links.get(self.robot_id)
        return link is not None and link.connected and link.sequence >= self._seq and not link.busy

    def _step_done(self, _tid: str) -> None:
        link = self.sup.links[self.robot_id]
        self._fresh_after = max(link.stamp, self._sent_at)
        self._seq = 0

    def _step_timed_out(self, _tid: str) -> bool:
        limit = self.spec.cycle_time * max(1, self._sent_steps) + self.sup.config.step_timeout
        return self.sup.now() - self._sent_at > limit

    def _step_timeout(self, _tid: str) -> None:
        self.sup.stop_robot(self.robot_id)
        self.case.fail(f'the bridge did not report step {self._seq} done within '
                       f'{self.sup.now() - self._sent_at:.1f} s')

    def _arrived(self, _tid: str) -> None:
        d = self._decision()
        self.final_distance = d.distance if d is not None else math.nan
        self.case.note(f'arrived {self.final_distance * 100:.1f} cm from the goal')

    # ---------------------------------------------------------------- safety
    def _pause(self, _tid: str) -> None:
        reason = self.sup.safety_reason(self.robot_id) or 'unsafe'
        self.sup.stop_robot(self.robot_id)
        self._seq = 0
        self._pause_since = self.sup.now()
        self._pause_reason = reason
        self.case.set_state(CaseState.PAUSED, reason)

    def step(self) -> int:
        # While paused, the reason shown (and the code a give-up reports) follows what holds now: a pause
        # that began as 'world stale' during a link drop says 'link down' once the world is fresh again.
        if self.case.marking.get('paused') and self._pause_reason:
            reason = self.sup.safety_reason(self.robot_id)
            if reason is not None and reason != self._pause_reason:
                self._pause_reason = reason
                self.case.set_state(CaseState.PAUSED, reason)
        return super().step()

    def _resume(self, _tid: str) -> None:
        self._fresh_after = self.sup.now()
        self.case.set_state(CaseState.RUNNING, '')

    def _give_up_due(self, _tid: str) -> bool:
        return self.sup.now() - self._pause_since > self.sup.config.pause_timeout

    def _give_up(self, _tid: str) -> None:
        code = {'link down': Reason.LINK_DOWN, 'world stale': Reason.WORLD_STALE}.get(self._pause_reason,
                                                                                     Reason.NOT_VISIBLE)
        self.case.fail(f'{self._pause_reason} for more than {self.sup.config.pause_timeout:.0f} s', code)

    def _held(self, _tid: str) -> None:
        self.sup.stop_robot(self.robot_id)
        self._seq = 0
        hold = self.sup.holds.get(self.robot_id)
        self.case.set_state(CaseState.PAUSED, f'held by collision case {hold.task_id if hold else "?"}')

    def _released(self, _tid: str) -> None:
        self._fresh_after = self.sup.now()
        self._patient_until = self.sup.now() + self.sup.config.pause_timeout
        self.case.set_state(CaseState.RUNNING, 'replanning after a collision stop')
        self._request_plan()

    def _ended(self, case: Case) -> None:
        if self._seq:
            self.sup.stop_robot(self.robot_id)
        self.sup.publish_path(self.robot_id, [])
        super()._ended(case)

    @property
    def moving(self) -> bool:
        return bool(self._seq)

    @property
    def is_held(self) -> bool:
        """The case sits in its ``held`` place (it has stopped for a collision case)."""
        return any(self.case.marking.get(p, 0) for p in ('held',))

    def heading_towards(self, x: float, y: float) -> bool:
        """Whether the robot's way to its current waypoint has a component towards (x, y)."""
        pose = self._pose()
        if pose is None or not self.path or self.final:
            return False
        tx, ty, _t = self.path[min(self.index, len(self.path) - 1)]
        return (tx - pose.x) * (x - pose.x) + (ty - pose.y) * (y - pose.y) > 0.0


# ================================================================= free ride
class FreeRideTask(Task):
    """One basic move played ``steps`` times, by hand (open loop)."""

    NET = 'free_ride'
    KIND = 'free_ride'

    def __init__(self, sup: Supervisor, task_id: str, robot_id: int, primitive: Primitive, steps: int) -> None:
        self.robot_id = robot_id
        self.primitive = primitive
        self.steps = steps
        self._seq = 0
        self._sent_at = 0.0
        super().__init__(sup, task_id, [robot_id])

    @classmethod
    def _binding_names(cls) -> tuple[str, ...]:
        return ('send_move', 'done', 'link_lost', 'step_timeout')

    def bindings(self) -> dict[str, Binding]:
        F = CaseState.FAILED
        return {
            'send_move': Binding(action=self._send),
            'link_lost': Binding(guard=self._link_lost, action=lambda _t: self.case.fail('link down', Reason.LINK_DOWN),
                                 outcome=F, priority=0),
            'step_timeout': Binding(guard=self._timed_out, action=self._timeout, outcome=F, priority=1),
            'done': Binding(guard=self._done, action=self._finish),
        }

    def _send(self, _tid: str) -> None:
        self._seq = self.sup.send_motion(self, self.robot_id, self.primitive, self.steps, None)
        self._sent_at = self.sup.now()

    def _link_lost(self, _tid: str) -> bool:
        link = self.sup.links.get(self.robot_id)
        return link is None or not link.connected

    def _done(self, _tid: str) -> bool:
        link = self.sup.links.get(self.robot_id)
        return link is not None and link.sequence == self._seq and not link.busy

    def _finish(self, _tid: str) -> None:
        link = self.sup.links[self.robot_id]
        self._seq = 0
        self.case.note(f'{self.primitive.name} x{self.steps}: {link.steps_done} of {link.steps_total} steps played')

    def _timed_out(self, _tid: str) -> bool:
        spec = self.sup.robots[self.robot_id]
        return self.sup.now() - self._sent_at > spec.cycle_time * self.steps + self.sup.config.step_timeout

    def _timeout(self, _tid: str) -> None:
        self.sup.stop_robot(self.robot_id)
        self._seq = 0
        self.case.fail('the bridge did not report the move done in time')

    def _ended(self, case: Case) -> None:
        if self._seq:
            self.sup.stop_robot(self.robot_id)
        super()._ended(case)

    @property
    def moving(self) -> bool:
        return bool(self._seq)


# ================================================================= collision
class CollisionTask(Task):
    """Two robots too close: both stop; the higher-priority one replans and goes, the lower one waits."""

    NET = 'collision'
    KIND = 'collision'

    def __init__(self, sup: Supervisor, task_id: str, high: int, low: int) -> None:
        self.high, self.low = high, low
        self._hold_planned = False
        super().__init__(sup, task_id, [high, low])

    @classmethod
    def _binding_names(cls) -> tuple[str, ...]:
        return ('stop', 'replan', 'wait', 'clear')

    def bindings(self) -> dict[str, Binding]:
        return {
            'stop': Binding(action=self._stop),
            'replan': Binding(guard=lambda _t: self._stopped(self.high) and self._hold_planned,
                              action=lambda _t: self.sup.unhold(self.high, self)),
            'wait': Binding(),
            'clear': Binding(guard=self._clear, action=self._release_low),
        }

    def _stop(self, _tid: str) -> None:
        for rid in (self.high, self.low):
            self.sup.hold(rid, self)
            self.sup.stop_robot(rid)
        # The waiting robot's plan is no longer what it does: plan it "stay where you are", so that the
        # planner's reservations (space-time coordination) see it standing when the other one replans.
        w = self.sup.world
        low = w.robots.get(self.low) if w is not None else None
        if low is None or not low.visible:
            self._hold_planned = True
        else:
            self.sup.request_plan(self.low, (low.pose.x, low.pose.y), self._hold_plan_done)

    def _hold_plan_done(self, _result: PlanResult) -> None:
        self._hold_planned = True
        self.case.message = f'robots {self.high} and {self.low} closer than {self.sup.config.collision_distance:.2f} m'

    def _stopped(self, robot_id: int) -> bool:
        """The robot's walking case took the hold (or nothing walks it)."""
        drv = self.sup.driver(robot_id)
        return not isinstance(drv, GotoTask) or drv.final or drv.is_held or not drv.moving

    def _clear(self, _tid: str) -> bool:
        driver = self.sup.driver(self.high)
        if driver is None or driver.final:
            return True
        w = self.sup.world
        if w is None:
            return False
        a, b = w.robots[self.high], w.robots[self.low]
        return a.pose.distance_to(b.pose.x, b.pose.y) >= self.sup.config.release_distance

    def _release_low(self, _tid: str) -> None:
        self.sup.unhold(self.low, self)
        self.case.message = f'robot {self.high} went first, robot {self.low} waited'

    def _ended(self, case: Case) -> None:
        self.sup.unhold(self.high, self)
        self.sup.unhold(self.low, self)
        super()._ended(case)


# ================================================================ clear path
class ClearPathTask(Task):
    """The paper's Example 2: helper B pushes the obstacle out of A's corridor, backs off; A replans and goes."""

    NET = 'clear_path'
    KIND = 'clear_path'

    def __init__(self, sup: Supervisor, task_id: str, robot_a: int, robot_b: int, goal: tuple[float, float]) -> None:
        self.a, self.b = robot_a, robot_b
        self.goal = goal
        self.plan: geometry.ClearPathPlan | None = None
        self.obstacle = None
        self.leg = 0  # index of the push being prepared / played
        self._walk: GotoTask | None = None
        self._chain: list[tuple[tuple[float, float], dict]] = []  # walks still to start in this place
        super().__init__(sup, task_id, [robot_a, robot_b])

    @classmethod
    def _binding_names(cls) -> tuple[str, ...]:
        return ('survey', 'corridor_free', 'helper_go', 'helper_ready', 'helper_failed', 'push', 'pushed',
                'push_failed', 'reposition', 'back_off', 'backed_off', 'plan', 'arrived', 'failed')

    def bindings(self) -> dict[str, Binding]:
        F = CaseState.FAILED
        more = lambda _t: self.plan is not None and self.leg + 1 < len(self.plan.legs)  # noqa: E731
        return {
            'survey': Binding(guard=self._can_survey, action=self._survey),
            'corridor_free': Binding(guard=lambda _t: self.plan is None),  # no obstacle, or no way to push it
            'helper_go': Binding(guard=lambda _t: self.plan is not None, action=self._helper_go),
            'helper_ready': Binding(guard=lambda _t: self._walks_done(CaseState.DONE)),
            'helper_failed': Binding(guard=self._walk_failed, outcome=F,
                                     action=self._failed('helper could not reach the obstacle')),
            'push': Binding(action=self._push),
            'pushed': Binding(guard=lambda _t: self._walks_done(CaseState.DONE)),
            'push_failed': Binding(guard=self._walk_failed, action=self._failed('push failed'), outcome=F),
            'reposition': Binding(guard=more, action=self._reposition, priority=10),
            'back_off': Binding(guard=lambda _t: not more(_t), action=self._back_off, priority=11),
            'backed_off': Binding(guard=lambda _t: self._walks_done(None)),
            'plan': Binding(action=self._a_go),
            'arrived': Binding(guard=lambda _t: self._walks_done(CaseState.DONE), action=self._arrived),
            'failed': Binding(guard=self._walk_failed, action=self._failed(f'robot {self.a} did not reach its goal'),
                              outcome=F),
        }

    def _can_survey(self, _tid: str) -> bool:
        w = self.sup.world
        return w is not None and self.sup.safety_reason(self.a) is None and self.sup.safety_reason(self.b) is None

    def _survey(self, _tid: str) -> None:
        w = self.sup.world
        pa = w.robots[self.a].pose
        ra = self.sup.robots[self.a].footprint_radius
        rb = self.sup.robots[self.b].footprint_radius
        cfg = self.sup.config
        self.obstacle = geometry.blocking_obstacle((pa.x, pa.y), self.goal, w.obstacles, ra + cfg.clear_path_margin)
        if self.obstacle is None:
            self.plan = None
            self.case.message = f"robot {self.a}'s corridor is free"
            return
        ob = self.obstacle
        self.plan = geometry.plan_clear_path(
            (pa.x, pa.y), self.goal, ob, w.obstacles, ra, rb, (w.arena_length, w.arena_width),
            margin=cfg.clear_path_margin, clearance=cfg.clear_path_clearance, back_off=cfg.back_off_distance,
        )
        p = self.plan
        if p is None:
            self.case.message = (f'obstacle {ob.id} at ({ob.x:.2f}, {ob.y:.2f}) blocks robot {self.a} but cannot be '
                                 f'pushed out of its corridor; robot {self.a} tries its own way')
            return
        legs = '; '.join(f'{leg.distance:.2f} m towards ({leg.push_dir[0]:.2f}, {leg.push_dir[1]:.2f})'
                         for leg in p.legs)
        self.case.message = (f'obstacle {ob.id} at ({ob.x:.2f}, {ob.y:.2f}) blocks robot {self.a}: robot {self.b} '
                             f'pushes it {p.mode}: {legs}, to ({p.final.x:.2f}, {p.final.y:.2f})')

    # A place may need several walks in a row (e.g. back a little, then plan round): run them as a chain.
    def _start_walks(self, walks: list[tuple[int, tuple[float, float], dict]]) -> None:
        self._chain = list(walks)
        self._next_walk()

    def _next_walk(self) -> None:
        rid, goal, kw = self._chain.pop(0)
        self._walk = self.sup.start_child(self, rid, goal, **kw)

    def _walks_done(self, state: CaseState | None) -> bool:
        """The current chain of walks ended (DONE, or in any way when ``state`` is None)."""
        w = self._walk
        if w is None or not w.final:
            return False
        if self._chain and (w.case.state == CaseState.DONE or state is None):
            self._next_walk()
            return False
        return state is None or w.case.state == state

    def _walk_failed(self, _tid: str) -> bool:
        return self._walk is not None and self._walk.case.state in (CaseState.FAILED, CaseState.CANCELLED)

    def _failed(self, what: str) -> Callable[[str], None]:
        def act(_tid: str) -> None:
            walk = self._walk
            self.case.fail(f'{what}: {walk.case.message if walk else ""}',
                           walk.case.reason if walk is not None and walk.case.reason else Reason.TASK_FAILED)
        return act

    def _helper_go(self, _tid: str) -> None:
        self.leg = 0
        self._start_walks([(self.b, self.plan.legs[0].staging, {'purpose': 'to the far side of the obstacle'})])

    def _push(self, _tid: str) -> None:
        leg = self.plan.legs[self.leg]
        self._start_walks([(self.b, leg.push_end, {'purpose': f'push {self.leg + 1}', 'straight': True})])

    def _back_point(self, d: float) -> tuple[float, float]:
        w = self.sup.world
        pb = w.robots[self.b].pose if w is not None else None
        leg = self.plan.legs[self.leg]
        start = (pb.x, pb.y) if pb is not None else leg.push_end
        return (start[0] - leg.push_dir[0] * d, start[1] - leg.push_dir[1] * d)

    def _reposition(self, _tid: str) -> None:
        back = self._back_point(self.sup.config.back_off_distance)
        self.leg += 1
        self._start_walks([
            (self.b, back, {'purpose': 'step back from the obstacle', 'straight': True, 'reverse': True}),
            (self.b, self.plan.legs[self.leg].staging, {'purpose': 'round the obstacle to its side'}),
        ])

    def _back_off(self, _tid: str) -> None:
        self._start_walks([(self.b, self._back_point(self.plan.back_off),
                            {'purpose': "back off out of the corridor", 'straight': True, 'reverse': True})])

    def _a_go(self, _tid: str) -> None:
        self._start_walks([(self.a, self.goal, {'purpose': 'to the goal'})])

    def _arrived(self, _tid: str) -> None:
        self.case.note(f'robot {self.a} at its goal ({self._walk.case.message})')


# ============================================================ example 1 system
class SystemTask(Task):
    """The paper's Example 1 net as the live system model (one case for the node's lifetime).

    Live bindings: a new WorldState frame fires T2 (camera took an image, P1)
    then T1 (image to processing, P3) and T3 (processed: scene to the kernel,
    P4; camera waits again, P2) and T4 (kernel decides, P6). A plan request
    fires T5 (P7: planning), its answer T6 (P9) and T7 (back to P6). A motion
    command published fires T8 (P8: order executing); ``order_sent`` and
    ``no_order`` hand the kernel back to P5 (ready for the next image).
    Events the marking cannot take (e.g. a frame while a plan is pending)
    are counted as skipped, like the paper's camera that takes no picture
    while processing.
    """

    NET = 'example1'
    KIND = 'system'

    def __init__(self, sup: Supervisor, task_id: str) -> None:
        self.frames = 0
        self.plans_requested = 0
        self.plans_answered = 0
        self.motions = 0
        self.skipped_frames = 0
        self.stopping = False
        self._last_pub = -math.inf
        super().__init__(sup, task_id, [])

    def _make_case(self, task_id: str, robot_ids: list[int]) -> Case:
        return Case(task_id, self.sup.nets[self.NET], robot_ids, self.bindings(), self._throttled_publish,
                    self.sup.now)

    @classmethod
    def _binding_names(cls) -> tuple[str, ...]:
        return ('start', 'T1', 'T2', 'T3', 'T4', 'T5', 'T6', 'T7', 'T8', 'no_order', 'order_sent', 'shutdown')

    def bindings(self) -> dict[str, Binding]:
        def take(attr: str) -> Callable[[str], bool]:
            return lambda _t: getattr(self, attr) > 0

        def dec(attr: str) -> Callable[[str], None]:
            def act(_t: str) -> None:
                setattr(self, attr, getattr(self, attr) - 1)
            return act

        return {
            'start': Binding(),
            'T2': Binding(guard=take('frames'), action=dec('frames'), priority=60),
            'T1': Binding(),
            'T3': Binding(),
            'T4': Binding(),
            'T5': Binding(guard=take('plans_requested'), action=dec('plans_requested'), priority=10),
            'T6': Binding(guard=take('plans_answered'), action=dec('plans_answered')),
            'T7': Binding(),
            'T8': Binding(guard=take('motions'), action=lambda _t: setattr(self, 'motions', 0), priority=20),
            'order_sent': Binding(),
            'no_order': Binding(guard=lambda _t: self.motions == 0 and self.plans_requested == 0, priority=90),
            'shutdown': Binding(guard=lambda _t: self.stopping, priority=0),
        }

    def frame(self) -> None:
        if self.frames:
            self.skipped_frames += 1
        self.frames = 1

    def _throttled_publish(self, state: TaskStateData) -> None:
        """The system case publishes at most every ``system_publish_period`` (and always its end)."""
        now = self.sup.now()
        if state.state in FINAL_STATES or now - self._last_pub >= self.sup.config.system_publish_period:
            self._last_pub = now
            self.case.message = f'frames skipped {self.skipped_frames}; plans pending {self.plans_requested}'
            state.message = self.case.message
            self.sup.publish_task(state)


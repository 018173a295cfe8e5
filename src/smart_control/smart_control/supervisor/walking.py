"""Closed-loop walking: from the robot's seen pose and the next waypoint to one basic move.

The camera closes the loop, as in the paper's control block: the walker looks
at the newest pose, compares it with the next waypoint of the path and decides
one of TURN_LEFT, TURN_RIGHT or FORWARD (BACKWARD when walking in reverse) for
``steps`` gait cycles (1 by default). After the step has been played it
decides again, but only on a pose captured after the step ended.

Rules, with ``s`` the step length and ``a`` the turn angle per step of the
robot's gait:

- the final waypoint is reached when the distance is at most
  ``arrival_tolerance`` (3 cm by default) and one more step (after turning
  to face it) would not get closer (by ``improve_margin``, 2 mm), or when,
  facing it, no forward step
  can bring the robot closer (distance about s/2 or less: a walking robot
  cannot do part of a step, so choose the tolerance >= s/2); intermediate
  waypoints are passed within ``waypoint_tolerance`` (default
  max(arrival tolerance, s));
- the heading tolerance is ``a/2`` plus a small slack, so a turn step cannot
  overshoot into the opposite error; beyond it the robot turns towards the
  waypoint (shorter way round), within it walks;
- a step of length s at heading error e brings the robot closer only when
  s < 2 d cos e; when it would not, the waypoint counts as reached.
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
import math

from .exceptions import ConfigurationError
from .model import Pose, Primitive, wrap_angle


@dataclass(frozen=True)
class GaitParams:
    """What one gait cycle does: ``step_length`` (m) forward, ``turn_angle`` (rad) per turn step."""

    step_length: float
    turn_angle: float

    def __post_init__(self) -> None:
        if not (self.step_length > 0.0 and math.isfinite(self.step_length)):
            raise ConfigurationError(f'gait step_length: must be a positive length, got {self.step_length!r}')
        if not (0.0 < self.turn_angle < math.pi):
            raise ConfigurationError(f'gait turn_angle: must be in (0, pi) rad, got {self.turn_angle!r}')


@dataclass(frozen=True)
class WalkParams:
    """Tolerances of the walking controller."""

    arrival_tolerance: float = 0.03
    waypoint_tolerance: float = 0.0  # 0 = max(arrival_tolerance, step_length)
    heading_slack: float = 0.02  # rad added to turn_angle / 2
    steps: int = 1  # gait cycles per decision
    max_forward_steps: int = 1  # >1 lets a well-aligned robot far from the waypoint take several steps
    improve_margin: float = 0.002  # within tolerance, one more step is taken if it gets this much closer

    def __post_init__(self) -> None:
        if not self.arrival_tolerance > 0.0:
            raise ConfigurationError(f'arrival_tolerance: must be > 0, got {self.arrival_tolerance!r}')
        if self.steps < 1 or self.max_forward_steps < 1:
            raise ConfigurationError('steps and max_forward_steps: must be >= 1')


class Verdict(enum.Enum):
    """What the walker concluded about the current waypoint."""

    MOVE = 'move'  # a primitive to play
    PASSED = 'passed'  # intermediate waypoint reached: go on with the next one
    ARRIVED = 'arrived'  # final waypoint reached


@dataclass(frozen=True)
class Decision:
    """One walking decision; ``primitive``/``steps`` are meaningful for MOVE only."""

    verdict: Verdict
    primitive: Primitive = Primitive.STOP
    steps: int = 0
    distance: float = 0.0
    heading_error: float = 0.0


def heading_tolerance(gait: GaitParams, params: WalkParams) -> float:
    """The largest heading error at which the walker walks instead of turning."""
    return gait.turn_angle / 2.0 + params.heading_slack


def decide(
    pose: Pose,
    target: tuple[float, float],
    gait: GaitParams,
    params: WalkParams,
    *,
    final: bool = True,
    reverse: bool = False,
) -> Decision:
    """Decide the next basic move of a robot at ``pose`` walking to ``target``.

    ``final`` says whether ``target`` is the path's last waypoint; ``reverse``
    makes the robot walk backwards (BACKWARD instead of FORWARD, the heading
    compared with the robot's tail direction).
    """
    tx, ty = target
    d = pose.distance_to(tx, ty)
    s = gait.step_length
    tol = params.arrival_tolerance if final else (params.waypoint_tolerance or max(params.arrival_tolerance, s))
    facing = pose.theta + (math.pi if reverse else 0.0)
    err = wrap_angle(math.atan2(ty - pose.y, tx - pose.x) - facing) if d > 1e-9 else 0.0
    htol = heading_tolerance(gait, params)
    if d <= tol:
        # Within tolerance: would one more (aimed) step still get closer? Then face the goal and take it.
        if final and d - abs(d - s) > params.improve_margin:
            if abs(err) > htol:
                turn = Primitive.TURN_LEFT if err > 0.0 else Primitive.TURN_RIGHT
                return Decision(Verdict.MOVE, turn, 1, d, err)
            after = math.sqrt(max(0.0, d * d + s * s - 2.0 * d * s * math.cos(err)))
            if after < d - params.improve_margin:
                return Decision(Verdict.MOVE, Primitive.BACKWARD if reverse else Primitive.FORWARD, 1, d, err)
        return Decision(Verdict.ARRIVED if final else Verdict.PASSED, distance=d, heading_error=err)
    if abs(err) > htol:
        turn = Primitive.TURN_LEFT if err > 0.0 else Primitive.TURN_RIGHT
        return Decision(Verdict.MOVE, turn, params.steps, d, err)
    # A forward step brings the robot closer iff |p + s u - t| < d  <=>  s < 2 d cos(err).
    if s >= 2.0 * d * math.cos(err):
        # Facing the waypoint within the heading tolerance, a whole step would overshoot by more
        # than it gains, and a turn step cannot face it better: as close as whole steps get.
        return Decision(Verdict.ARRIVED if final else Verdict.PASSED, distance=d, heading_error=err)
    steps = params.steps
    if params.max_forward_steps > 1:
        steps = max(1, min(params.max_forward_steps, int((d - tol) // s)))
    return Decision(Verdict.MOVE, Primitive.BACKWARD if reverse else Primitive.FORWARD, steps, d, err)


def apply_step(pose: Pose, primitive: Primitive, gait: GaitParams, steps: int = 1) -> Pose:
    """Ideal kinematic model of ``steps`` gait cycles (for tests, predictions and the step guard)."""
    x, y, th = pose.x, pose.y, pose.theta
    for _ in range(steps):
        if primitive is Primitive.FORWARD:
            x, y = x + gait.step_length * math.cos(th), y + gait.step_length * math.sin(th)
        elif primitive is Primitive.BACKWARD:
            x, y = x - gait.step_length * math.cos(th), y - gait.step_length * math.sin(th)
        elif primitive is Primitive.TURN_LEFT:
            th = wrap_angle(th + gait.turn_angle)
        elif primitive is Primitive.TURN_RIGHT:
            th = wrap_angle(th - gait.turn_angle)
    return Pose(x, y, th)

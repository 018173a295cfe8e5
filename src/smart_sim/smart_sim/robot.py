"""A simulated walking robot: serial bytes -> servo targets -> feet -> body motion.

Per robot, every world step of ``dt`` seconds:

1. **Serial line.** Bytes received from the TCP endpoint wait in a FIFO; the
   controller takes at most ``baud / 10 * dt`` of them per step (8N1 framing),
   so a client that writes faster than the line just queues, as with a real
   Bluetooth adapter. The robot's strict decoder (``smart_common.protocols``)
   turns them into servo commands; malformed input is counted in
   ``decode_errors`` (the real controller flashes its red LED).
2. **Servos.** Each position command sets a channel's target pulse (clamped
   to the channel's mechanical limits ``min_us..max_us``). A servo is a
   proportional position loop: it closes the gap to its target with time
   constant ``time_constant`` (first order), never faster than
   ``servo_speed`` us/s (Pololu mode's set-speed command, if sent, lowers that
   for its servo: ``speed * 50`` us/s, 0 = full speed). Because every joint of
   a leg converges at the same rate, a foot travels close to the straight
   line between keyframes, as on the real robot.
3. **Feet.** Pulses -> joint values (the robot's calibration, clamped to the
   joint limits) -> feet in the body frame: the leg kinematics' closed form
   (``Leg.fk_closed`` + ``Leg.to_body``) evaluated for all legs at once
   (tested equal to ``Leg.fk_body``).
   A servo's horn may sit off its neutral (``servo_errors_us``, set from degrees
   through :data:`SERVO_US_PER_DEG`): the horn then stands where the pulse plus
   the error would put a perfect servo, so an untrimmed robot walks in a curve.
4. **Body.** The stance feet are the lowest ones (within ``stance_tolerance``
   of the lowest foot, kept from the previous step when they stay on the
   ground). A robot with neutral errors has uneven legs: the rule is then applied
   to heights corrected by each foot's own floor (:mod:`smart_sim.stance`).
   They do not slide on the floor, so the body moves by the rigid 2-D motion
   that maps their new body-frame positions onto the old ones (least squares,
   Kabsch in 2-D; one stance foot: translation only). No servo motion -> no
   body motion.

The world then resolves contacts (:mod:`smart_sim.physics`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
import itertools
import math
import threading

import numpy as np

from smart_common import gait
from smart_common.calibration import Calibration
from smart_common.kinematics import Leg
from smart_common.protocols import make_decoder

from .camera import RobotLook
from .exceptions import RobotModelError
from .stance import FootFloors

DEFAULT_SERVO_SPEED = 6000.0  # us/s: about 0.11 s per 60 degrees at 636.6 us/rad
POLOLU_SPEED_UNIT = 50.0  # us/s per unit of Pololu mode's set-speed command (our model)
STANCE_TOLERANCE = 0.0005  # m (Mini SSC's 8 us steps move a foot ~0.4 mm in z)
SERVO_TIME_CONSTANT = 0.02  # s, the servo's position loop (first order)
SNAP_US = 0.25  # a servo this close to its target is there
#: Pulse per degree of a hobby servo's horn (2000 us for 180 degrees; the kinds' 636.62 us/rad): a neutral
#: error of d degrees is a horn that stands where a perfect servo would at pulse + d * SERVO_US_PER_DEG.
SERVO_US_PER_DEG = 636.6198 * math.pi / 180.0
MAX_SERVO_ERROR = 30.0  # deg: a larger neutral error is a horn on the wrong spline, not a neutral error


def draw_servo_errors(channels: list[int], max_deg: float, seed: int, robot_id: int) -> dict[int, float]:
    """A neutral error per channel, uniform in +-``max_deg``; the same for the same seed and robot id."""
    rng = np.random.default_rng([seed & 0xFFFFFFFF, 0x5E4, robot_id])
    return {c: float(v) for c, v in zip(channels, rng.uniform(-max_deg, max_deg, len(channels)), strict=True)}


@dataclass(frozen=True)
class LegModel:
    """One leg: its kinematics and the servo channels of hip, knee and ext."""

    leg: Leg
    channels: tuple[int, int, int]


@dataclass(frozen=True)
class RobotModel:
    """What the simulator needs of a robot description."""

    kind: str
    body_radius: float
    footprint_radius: float
    marker_size: float
    marker_height: float
    legs: tuple[LegModel, ...]
    calibration: Calibration
    stand_joints: tuple[tuple[float, float, float], ...]  # per leg, the pose the robot starts in

    @property
    def channels(self) -> list[int]:
        """Every servo channel the legs use, in leg order (hip, knee, ext)."""
        return [c for lm in self.legs for c in lm.channels]

    def look(self, marker_id: int) -> RobotLook:
        """The camera's view of this robot."""
        mounts = tuple(tuple(float(v) for v in lm.leg.mount) for lm in self.legs)
        return RobotLook(marker_id, self.kind, self.body_radius, self.marker_size, self.marker_height, mounts)


def _fit_motion(new: np.ndarray, old: np.ndarray) -> tuple[float, float, float]:
    """Rigid 2-D (tx, ty, phi) with R(phi) @ new + t ~= old, least squares (Kabsch in 2-D)."""
    pn, po = new.tolist(), old.tolist()  # a handful of points: plain floats beat numpy here
    n = len(pn)
    if n == 1:
        return po[0][0] - pn[0][0], po[0][1] - pn[0][1], 0.0
    cnx = sum(p[0] for p in pn) / n
    cny = sum(p[1] for p in pn) / n
    cox = sum(p[0] for p in po) / n
    coy = sum(p[1] for p in po) / n
    sxx = sxy = 0.0
    for (ax, ay), (bx, by) in zip(pn, po, strict=True):
        ax, ay, bx, by = ax - cnx, ay - cny, bx - cox, by - coy
        sxx += ax * bx + ay * by
        sxy += ax * by - ay * bx
    phi = math.atan2(sxy, sxx)
    c, s = math.cos(phi), math.sin(phi)
    return cox - (c * cnx - s * cny), coy - (s * cnx + c * cny), phi


def stance_mask(feet: np.ndarray, tol: float = STANCE_TOLERANCE) -> np.ndarray:
    """Which feet carry the robot (n x 3 body-frame feet -> bool mask): the lowest ones, within ``tol``.

    The body is taken level (no tilt). A foot that has just lifted is still
    counted while it is less than ``tol`` above the others; with the shipped
    gaits that costs ~1-5 % of the stride (see docs/sim.md).
    """
    z = feet[:, 2]
    return z <= z.min() + tol


def feet_of(k: dict[str, np.ndarray], pulses: np.ndarray) -> np.ndarray:
    """Feet (n x 3, body frame) of channel ``pulses``, with the arrays of ``_kinematics_arrays``
    (stacked for a batch): calibration (the horns' neutral, errors included), limits, then
    each leg's closed-form FK."""
    q = np.clip(k['zero'] + (pulses - k['neutral']) / k['gain'], k['qlo'], k['qhi']).reshape(-1, 3)
    q1, q2, q3 = q[:, 0], q[:, 1], q[:, 2]
    length = k['l3'] + q3
    y = -k['l1'] + length * np.sin(q2)  # Leg.fk_closed: (-y sin q1, y cos q1, z) in the leg frame
    z = -k['l2'] - length * np.cos(q2)
    lx, ly = -y * np.sin(q1), y * np.cos(q1)
    feet = np.empty((len(q1), 3))
    feet[:, 0] = k['mount'][:, 0] + k['cm'] * lx - k['sm'] * ly  # Leg.to_body: mount + Rz(yaw + pi/2) p
    feet[:, 1] = k['mount'][:, 1] + k['sm'] * lx + k['cm'] * ly
    feet[:, 2] = k['mount'][:, 2] + z
    return feet


class SimRobot:
    """The simulated state of one robot (see the module docstring)."""

    def __init__(
        self,
        robot_id: int,
        model: RobotModel,
        *,
        marker_id: int,
        protocol: str,
        baud: int,
        serial_url: str = '',
        servo_speed: float = DEFAULT_SERVO_SPEED,
        stance_tolerance: float = STANCE_TOLERANCE,
        time_constant: float = SERVO_TIME_CONSTANT,
    ) -> None:
        if baud <= 0:
            raise RobotModelError(f'robot {robot_id}: baud must be > 0, not {baud}')
        self.id = robot_id
        self.model = model
        self.marker_id = marker_id
        self.protocol = protocol
        self.baud = baud
        self.serial_url = serial_url
        self.servo_speed = float(servo_speed)
        self.stance_tolerance = stance_tolerance
        self.time_constant = time_constant
        self._gain_dt = -1.0
        self._gain_value = 1.0
        self.look = model.look(marker_id)
        self.x = self.y = self.theta = 0.0
        self.link_open = False  # set by the endpoint: listening
        self.connected = False  # set by the endpoint: a client is connected
        self._channels = model.channels
        self._index = {c: i for i, c in enumerate(self._channels)}
        cal = model.calibration
        self._lo = np.array([cal.channel(c).min_us for c in self._channels])
        self._hi = np.array([cal.channel(c).max_us for c in self._channels])
        self._kin = self._kinematics_arrays()
        self.servo_errors_us = np.zeros(len(self._channels))
        self._floors: FootFloors | None = None  # uneven legs: each foot's own floor (smart_sim.stance)
        self._rx_lock = threading.Lock()
        self._rx = bytearray()
        self._rx_start = 0  # bytes before this index are taken
        self._bound = False
        self.reset_servos()

    # ----------------------------------------------------------- state
    def reset_servos(self) -> None:
        """Servos back to the stand pose, queued bytes dropped, decoder and counters fresh."""
        pulses = []
        for lm, q in zip(self.model.legs, self.model.stand_joints, strict=True):
            for c, qi in zip(lm.channels, q, strict=True):
                pulses.append(self.model.calibration.channel(c).joint_to_pulse(qi))
        pulses = np.clip(np.array(pulses, dtype=float), self._lo, self._hi)
        if self._bound:  # views into a RobotBatch's arrays: write in place
            self.pulses[:] = pulses
            self.targets[:] = pulses
            self.speeds[:] = self.servo_speed
        else:
            self.pulses = pulses
            self.targets = pulses.copy()
            self.speeds = np.full(len(pulses), self.servo_speed)
        self._budget = 0.0
        with self._rx_lock:
            self._rx.clear()
            self._rx_start = 0
            self.bytes_received = 0
        self.bytes_processed = 0
        self.commands = 0
        self.decoder = make_decoder(self.protocol)
        self.feet = self._feet()
        self._stance = self._stance_mask(self.feet)
        self.moving = False

    @property
    def decode_errors(self) -> int:
        """Malformed commands seen since the last reset."""
        return self.decoder.errors

    def receive(self, data: bytes) -> None:
        """Bytes arrived from the endpoint (any thread)."""
        with self._rx_lock:
            self._rx += data
            self.bytes_received += len(data)

    @property
    def queued(self) -> int:
        """Bytes received but not yet taken by the simulated controller."""
        with self._rx_lock:
            return len(self._rx) - self._rx_start

    @property
    def busy(self) -> bool:
        """True while bytes wait or a servo still moves (the world cannot idle)."""
        return self.moving or self.queued > 0

    # ------------------------------------------------------------ step
    def _feet(self) -> np.ndarray:
        """Feet (n x 3, body frame) of the current pulses: calibration, limits, then the leg's closed-form FK."""
        return feet_of(self._kin, self.pulses)

    def set_servo_errors(self, errors_deg: Mapping[int, float]) -> None:
        """Set the neutral error (degrees of the horn) of the channels named; the legs move at once."""
        errors = self.servo_errors_us.copy()
        for channel, deg in errors_deg.items():
            i = self._index.get(channel)
            if i is None:
                raise RobotModelError(f'robot {self.id} has no servo channel {channel}; '
                                      f'its channels: {self._channels}')
            if not math.isfinite(deg) or abs(deg) > MAX_SERVO_ERROR:
                raise RobotModelError(f'robot {self.id} channel {channel}: a neutral error must be within '
                                      f'+-{MAX_SERVO_ERROR:g} degrees, not {deg}')
            errors[i] = deg * SERVO_US_PER_DEG
        self.servo_errors_us[:] = errors
        self._kin['neutral'][:] = self._kin['commanded'] - errors
        self.feet = self._feet()
        self._stance = self._stance_mask(self.feet)

    @property
    def servo_errors_deg(self) -> dict[int, float]:
        """The neutral error of every channel, degrees of the horn."""
        return {c: float(e / SERVO_US_PER_DEG) for c, e in zip(self._channels, self.servo_errors_us, strict=True)}

    def joints(self) -> dict[int, dict]:
        """Per channel: its joint's name, the pulse the servo is at and the true joint value it gives (rad or m)."""
        k = self._kin
        q = np.clip(k['zero'] + (self.pulses - k['neutral']) / k['gain'], k['qlo'], k['qhi'])
        cal = self.model.calibration
        return {c: {'joint': cal.channel(c).joint, 'pulse_us': float(p), 'value': float(v)}
                for c, p, v in zip(self._channels, self.pulses, q, strict=True)}

    def _kinematics_arrays(self) -> dict[str, np.ndarray]:
        cal = self.model.calibration
        chans = [cal.channel(c) for c in self._channels]
        legs = [lm.leg for lm in self.model.legs]
        return {
            'zero': np.array([c.zero for c in chans]),
            'neutral': np.array([c.neutral_us for c in chans]),  # the horns': calibration - neutral errors
            'commanded': np.array([c.neutral_us for c in chans]),  # the calibration's
            'gain': np.array([c.direction * c.scale for c in chans]),
            'qlo': np.array([lim[0] for leg in legs for lim in leg.limits]),
            'qhi': np.array([lim[1] for leg in legs for lim in leg.limits]),
            'l1': np.array([leg.l1 for leg in legs]),
            'l2': np.array([leg.l2 for leg in legs]),
            'l3': np.array([leg.l3 for leg in legs]),
            'mount': np.array([leg.mount for leg in legs], dtype=float),
            'cm': np.array([math.cos(leg.yaw + math.pi / 2) for leg in legs]),
            'sm': np.array([math.sin(leg.yaw + math.pi / 2) for leg in legs]),
        }

    def _stance_mask(self, feet: np.ndarray, old_feet: np.ndarray | None = None, dt: float = 0.0) -> np.ndarray:
        """The feet down: the level rule, on the heights above each foot's own floor for uneven legs.

        Uneven legs: a servo with a neutral error (:class:`~smart_sim.stance.FootFloors`).
        Without ``old_feet`` (a reset, errors just set) the robot is at rest: every foot down.
        """
        if not self.servo_errors_us.any():
            return stance_mask(feet, self.stance_tolerance)
        if old_feet is None:
            self._floors = None
            return np.ones(len(feet), bool)
        if self._floors is None:
            self._floors = FootFloors(old_feet[:, 2], dt)
        h = self._floors.heights(feet[:, 2])
        return h <= h.min() + self.stance_tolerance

    def _take_bytes(self, dt: float) -> bytes:
        with self._rx_lock:
            if len(self._rx) <= self._rx_start:
                self._budget = 0.0
                return b''
            self._budget += self.baud / 10.0 * dt
            start = self._rx_start
            n = min(int(self._budget), len(self._rx) - start)
            self._budget -= n
            data = bytes(self._rx[start:start + n])
            start += n
            if start == len(self._rx):
                self._rx.clear()
                start = 0
            elif start > 65536:  # compact now and then, not every step (a long queue is costly to shift)
                del self._rx[:start]
                start = 0
            self._rx_start = start
        return data

    def _apply(self, data: bytes) -> None:
        self.bytes_processed += len(data)
        for cmd in self.decoder.feed(data):
            i = self._index.get(cmd.channel)
            if i is None:
                continue  # a channel this robot does not use: the controller drives nothing there
            self.commands += 1
            if cmd.command == 'set_speed':
                self.speeds[i] = self.servo_speed if cmd.value == 0 else min(self.servo_speed,
                                                                            cmd.value * POLOLU_SPEED_UNIT)
            elif cmd.pulse_us is not None and cmd.command != 'set_neutral':
                self.targets[i] = min(max(cmd.pulse_us, self._lo[i]), self._hi[i])

    def _gain(self, dt: float) -> float:
        if dt != self._gain_dt:
            self._gain_dt = dt
            self._gain_value = 1.0 - math.exp(-dt / self.time_constant)
        return self._gain_value

    def step(self, dt: float) -> tuple[float, float, float] | None:
        """Advance servos by ``dt``; return the body's motion (dx, dy, dtheta) in the arena, or ``None``."""
        data = self._take_bytes(dt)
        if data:
            self._apply(data)
        diff = self.targets - self.pulses
        if not np.any(diff):
            self.moving = False
            return None
        lim = self.speeds * dt
        move = np.clip(diff * self._gain(dt), -lim, lim)
        done = np.abs(diff) <= SNAP_US
        move[done] = diff[done]
        self.pulses += move
        self.moving = True
        old_feet, old_stance = self.feet, self._stance
        self.feet = self._feet()
        self._stance = self._stance_mask(self.feet, old_feet, dt)
        both = old_stance & self._stance
        use = both if both.any() else self._stance
        tx, ty, phi = _fit_motion(self.feet[use, :2], old_feet[use, :2])
        if tx == 0.0 and ty == 0.0 and phi == 0.0:
            return None
        c, s = math.cos(self.theta), math.sin(self.theta)
        return c * tx - s * ty, s * tx + c * ty, phi

    def bind(self, pulses: np.ndarray, targets: np.ndarray, speeds: np.ndarray) -> None:
        """Keep the servo state in these views (a :class:`RobotBatch`'s arrays) from now on."""
        pulses[:], targets[:], speeds[:] = self.pulses, self.targets, self.speeds
        self.pulses, self.targets, self.speeds = pulses, targets, speeds
        self._bound = True

    def stance_count(self) -> int:
        """Number of feet on the ground now."""
        return int(self._stance.sum())


class RobotBatch:
    """Servos, feet and body motion of many robots in one set of array operations: the world's step.

    The same arithmetic as :meth:`SimRobot.step` on each robot (a test checks that they agree),
    over every robot's channels and legs at once: per robot, the fixed cost of a dozen numpy
    calls on 9-12 element arrays dominated (40 walking robots: ~22 % of a core at 100 steps/s).
    The robots' servo arrays become views of the batch's (:meth:`SimRobot.bind`); call
    :meth:`sync` after resetting robots' servos from outside.
    """

    def __init__(self, robots: list[SimRobot]) -> None:
        self.robots = list(robots)
        n_ch = [len(r.pulses) for r in self.robots]
        starts = np.cumsum([0, *n_ch])
        self._pulses = np.zeros(starts[-1])
        self._targets = np.zeros(starts[-1])
        self._speeds = np.zeros(starts[-1])
        for r, a, b in zip(self.robots, starts[:-1], starts[1:], strict=True):
            r.bind(self._pulses[a:b], self._targets[a:b], self._speeds[a:b])
        self._ch_start = starts[:-1]
        n_legs = [n // 3 for n in n_ch]
        leg_starts = np.cumsum([0, *n_legs])
        self._leg_start = leg_starts[:-1]
        self._leg_slices = [slice(a, b) for a, b in itertools.pairwise(leg_starts)]
        self._robot_of_leg = np.repeat(np.arange(len(self.robots)), n_legs)
        kins = [r._kin for r in self.robots]
        self._kin = {k: np.concatenate([kin[k] for kin in kins]) for k in kins[0]} if kins else {}
        self._tc = np.repeat([r.time_constant for r in self.robots], n_ch)
        self._tol = np.repeat([r.stance_tolerance for r in self.robots], n_legs)
        self._gain_dt = -1.0
        self._gain = np.ones(starts[-1])
        # some servo has a neutral error: uneven legs (SimRobot._stance_mask)
        self._errors = any(r.servo_errors_us.any() for r in self.robots)
        self.sync()

    def refresh(self) -> None:
        """Take the robots' kinematics arrays again (a servo's neutral error changed), then :meth:`sync`."""
        kins = [r._kin for r in self.robots]
        if kins:
            self._kin = {k: np.concatenate([kin[k] for kin in kins]) for k in kins[0]}
        self._errors = any(r.servo_errors_us.any() for r in self.robots)
        self.sync()

    def sync(self) -> None:
        """Take the robots' feet and stance as they are now (after a reset)."""
        if self.robots:
            self._feet = np.concatenate([r.feet for r in self.robots])
            self._stance = np.concatenate([r._stance for r in self.robots])

    def _all_feet(self) -> np.ndarray:
        return feet_of(self._kin, self._pulses)

    def step(self, dt: float) -> list[tuple[float, float, float] | None]:
        """Advance every robot's servos by ``dt``; per robot its body motion (dx, dy, dtheta) or ``None``."""
        robots = self.robots
        for r in robots:
            data = r._take_bytes(dt)
            if data:
                r._apply(data)
        if not robots:
            return []
        diff = self._targets - self._pulses
        moving = np.logical_or.reduceat(diff != 0.0, self._ch_start)
        out: list[tuple[float, float, float] | None] = [None] * len(robots)
        if not moving.any():
            for r in robots:
                r.moving = False
            return out
        if dt != self._gain_dt:
            self._gain_dt = dt
            self._gain = 1.0 - np.exp(-dt / self._tc)
        lim = self._speeds * dt
        move = np.clip(diff * self._gain, -lim, lim)
        done = np.abs(diff) <= SNAP_US
        move[done] = diff[done]
        self._pulses += move  # a still robot's channels: diff 0, move 0
        old_feet, old_stance = self._feet, self._stance
        feet = self._all_feet()
        z = feet[:, 2]
        stance = z <= np.minimum.reduceat(z, self._leg_start)[self._robot_of_leg] + self._tol
        if self._errors:  # uneven legs: their own rule, robot by robot (SimRobot._stance_mask)
            for i in np.flatnonzero(moving).tolist():
                r, sl = robots[i], self._leg_slices[i]
                if r.servo_errors_us.any():
                    stance[sl] = r._stance_mask(feet[sl], old_feet[sl], dt)
        still_legs = ~moving[self._robot_of_leg]
        feet[still_legs] = old_feet[still_legs]  # a still robot keeps its feet and stance exactly
        stance[still_legs] = old_stance[still_legs]
        both = old_stance & stance
        any_both = np.logical_or.reduceat(both, self._leg_start)[self._robot_of_leg]
        w = np.where(any_both, both, stance).astype(float)
        n = np.add.reduceat(w, self._leg_start)
        n = np.maximum(n, 1.0)  # a still robot's value is not used
        rol = self._robot_of_leg
        nx, ny, ox, oy = feet[:, 0], feet[:, 1], old_feet[:, 0], old_feet[:, 1]
        cnx, cny = np.add.reduceat(w * nx, self._leg_start) / n, np.add.reduceat(w * ny, self._leg_start) / n
        cox, coy = np.add.reduceat(w * ox, self._leg_start) / n, np.add.reduceat(w * oy, self._leg_start) / n
        ax, ay, bx, by = nx - cnx[rol], ny - cny[rol], ox - cox[rol], oy - coy[rol]
        sxx = np.add.reduceat(w * (ax * bx + ay * by), self._leg_start)
        sxy = np.add.reduceat(w * (ax * by - ay * bx), self._leg_start)
        phi = np.arctan2(sxy, sxx)
        c, s = np.cos(phi), np.sin(phi)
        tx = cox - (c * cnx - s * cny)
        ty = coy - (s * cnx + c * cny)
        self._feet, self._stance = feet, stance
        for i in np.flatnonzero(moving).tolist():
            r = robots[i]
            sl = self._leg_slices[i]
            r.moving = True
            r.feet, r._stance = feet[sl], stance[sl]
            ti, tj, p = float(tx[i]), float(ty[i]), float(phi[i])
            if ti == 0.0 and tj == 0.0 and p == 0.0:
                continue
            ct, st = math.cos(r.theta), math.sin(r.theta)
            out[i] = (ct * ti - st * tj, st * ti + ct * tj, p)
        for i in np.flatnonzero(~moving).tolist():
            robots[i].moving = False
        return out


def model_from_description(desc) -> RobotModel:
    """A :class:`RobotModel` from a ``smart_common.robot_config.RobotDescription``."""
    try:
        legs = tuple(
            LegModel(leg.kinematics, (int(leg.channels['hip']), int(leg.channels['knee']), int(leg.channels['ext'])))
            for leg in desc.legs
        )
        stand = tuple(tuple(float(v) for v in q) for q in gait.stand_joints(desc))
    except Exception as err:
        kind = getattr(desc, 'kind', '?')
        raise RobotModelError(f'robot kind {kind}: cannot build the simulated robot: {err}') from err
    return RobotModel(desc.kind, desc.body_radius, desc.footprint_radius, desc.marker_size, desc.marker_height,
                      legs, desc.calibration, stand)

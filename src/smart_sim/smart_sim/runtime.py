"""The running simulator: world clock thread, serial endpoints, camera frames, HTTP API.

:class:`Simulator` is what the ``arena`` executable runs, and what tests can
run in-process::

    sim = Simulator(SimConfig(scenario='example1', robots_file='config/robots.yaml'))
    sim.start()
    sim.http_port, sim.serial_url(1), sim.state()
    sim.stop()

Clock modes:

- real time (default): simulated time = ``time_scale`` x wall time; steps of
  ``dt`` are run when due; when nothing moves (no bytes, no servo motion)
  time just advances. If the machine cannot keep up, the clock slips instead
  of queueing steps.
- ``fast``: the world steps as fast as it can while there is work (bytes
  queued on a simulated serial line, a servo moving) and waits otherwise;
  simulated time then advances only with the bytes (at the line rate,
  ``baud / 10`` bytes per simulated second). For tests that stream poses at
  full line rate, as the bridge does.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import threading
import time
from typing import Any

from smart_common.arena import load_arena
from smart_common.exceptions import ConfigError
from smart_common.paths import config_file
from smart_common.robot_config import load_robots

from .camera import CameraOptions, Renderer, SceneView
from .camera_faults import MAX_DELAY, CameraFaults
from .endpoints import Endpoints
from .exceptions import RequestError, ScenarioError, SimError
from .frames import Frame
from .http_api import make_server
from .rig import CameraRig
from .robot import DEFAULT_SERVO_SPEED, MAX_SERVO_ERROR, SimRobot, draw_servo_errors, model_from_description
from .scenario import Scenario, load_scenario
from .world import DEFAULT_DT, World

MAX_FAULT_SECONDS = 3600.0  # s: the longest fault a request may ask for
IDLE_WAIT = 1.0  # s: an idle world's thread looks again at least this often (work wakes it at once)


@dataclass
class SimConfig:
    """Everything the simulator is started with (the ``arena`` command line)."""

    scenario: str = 'empty'
    robots_file: str | None = None  # None: config/robots.yaml (smart_common.paths.config_file)
    arena_file: str | None = None  # None: config/arena.yaml (smart_common.paths.config_file)
    http_host: str = '127.0.0.1'
    http_port: int = 8090
    serial_host: str | None = None  # None: each robot's endpoint listens on its serial_url's host
    time_scale: float = 1.0
    fast: bool = False
    seed: int = 0
    dt: float = DEFAULT_DT
    servo_speed: float = DEFAULT_SERVO_SPEED
    camera: CameraOptions = field(default_factory=CameraOptions)
    #: rig.CAMERA_GROUPS whose ``camera`` values win over the scenario's camera section (the command line's)
    camera_given: frozenset[str] = frozenset()
    servo_errors: float = 0.0  # deg: each servo's neutral error drawn in +- this (robots the scenario leaves out)


class Simulator:
    """World + clock + endpoints + camera + HTTP; see the module docstring."""

    def __init__(self, config: SimConfig) -> None:
        if not config.time_scale > 0:
            raise SimError(f'time scale must be > 0, not {config.time_scale}')
        self.config = config
        try:
            self.arena = load_arena(config.arena_file or config_file('arena.yaml'))
            robots_cfg = load_robots(config.robots_file or config_file('robots.yaml'))
        except ConfigError as err:
            raise SimError(str(err)) from err
        robots = []
        models: dict[str, Any] = {}
        for rc in robots_cfg.robots:
            key = (rc.kind, id(rc.description))
            model = models.get(key) or model_from_description(rc.description)
            models[key] = model
            robots.append(SimRobot(rc.id, model, marker_id=rc.marker_id, protocol=rc.protocol, baud=rc.baud,
                                   serial_url=rc.serial_url, servo_speed=config.servo_speed))
        if not 0.0 <= config.servo_errors <= MAX_SERVO_ERROR:
            raise SimError(f'servo errors must be within 0..{MAX_SERVO_ERROR:g} degrees, not {config.servo_errors}')
        self.scenario = load_scenario(config.scenario, self.arena)
        self.world = World(self.arena, robots, self.scenario, config.dt)
        self._apply_servo_errors(self.scenario)
        self._work = threading.Event()
        self.endpoints = Endpoints(robots, on_data=self._work.set, bind_host=config.serial_host)
        self.rig = CameraRig(self.arena, config.camera, config.camera_given, self.world, self._scene, config.seed)
        self.frames = self.rig.frames
        self.camera_faults = CameraFaults(seed=config.seed)
        self._stop = threading.Event()
        self._clock0: tuple[float, float] | None = None  # (monotonic, simulated) time the real-time clock counts from
        self._thread: threading.Thread | None = None
        self._http = None
        self.started_wall = time.time()

    # ---------------------------------------------------------- lifecycle
    def start(self) -> None:
        """Bind every port and start the threads (SimError when a port is taken)."""
        self.endpoints.open()
        try:
            self._http = make_server(self, self.config.http_host, self.config.http_port)
        except OSError as err:
            self.endpoints.close()
            raise SimError(f'cannot serve HTTP on {self.config.http_host}:{self.config.http_port}: '
                           f'{err.strerror or err}') from err
        self.endpoints.start()
        self.frames.start()
        self._thread = threading.Thread(target=self._run, name='world', daemon=True)
        self._thread.start()
        threading.Thread(target=self._http.serve_forever, kwargs={'poll_interval': 0.2}, name='http',
                         daemon=True).start()

    def stop(self) -> None:
        """Stop every thread and close every socket."""
        self._stop.set()
        self._work.set()
        self.frames.stop()
        if self._http is not None:
            self._http.shutdown()
            self._http.server_close()
        self.endpoints.close()
        if self._thread is not None:
            self._thread.join(2.0)

    @property
    def http_port(self) -> int:
        return self._http.server_address[1] if self._http is not None else 0

    @property
    def renderer(self) -> Renderer:
        """The renderer drawing the frames now (replaced when the camera is bumped or a marker covered)."""
        return self.frames.renderer

    @property
    def jpeg_quality(self) -> int:
        """JPEG quality of ``/snapshot.jpg`` and the stream."""
        return self.config.camera.jpeg_quality

    @property
    def camera_url(self) -> str:
        return f'http://{self.config.http_host}:{self.http_port}/snapshot.bmp'

    def serial_url(self, robot_id: int) -> str:
        """The URL robot ``robot_id``'s endpoint listens on (real port when the YAML said 0)."""
        return self.endpoints.url(robot_id)

    # -------------------------------------------------------------- clock
    def _run(self) -> None:
        if self.config.fast:
            self._run_fast()
        else:
            self._run_real_time()

    def _run_fast(self) -> None:
        """Step as fast as possible while there is work; otherwise wait for bytes, a placement or a reset."""
        w = self.world
        while not self._stop.is_set():
            if w.needs_step:
                for _ in range(20):  # a batch, then let other threads have the GIL
                    w.step()
                    if not w.needs_step:
                        break
                time.sleep(0)
            else:
                self._work.wait(0.05)
                self._work.clear()

    def _target(self) -> float:
        """Simulated time the real-time clock says it is now."""
        wall0, sim0 = self._clock0
        return sim0 + (time.monotonic() - wall0) * self.config.time_scale

    def _run_real_time(self) -> None:
        """Steps of ``dt`` when due; while nothing moves the thread sleeps until work arrives.

        Idle, the world's time is not advanced step by step: whoever reads it
        (a frame, ``/state``) brings it up to the clock first (:meth:`_catch_up`),
        and work that arrives wakes the thread through ``_work``.
        """
        w = self.world
        scale, dt = self.config.time_scale, w.dt
        self._clock0 = (time.monotonic(), w.time)
        max_lag = max(0.25, 5 * dt)
        while not self._stop.is_set():
            target = self._target()
            steps = 0
            while w.time + dt <= target and not self._stop.is_set():
                if not w.needs_step:
                    w.idle_until(target)
                    break
                w.step()
                steps += 1
                if steps % 50 == 0:
                    time.sleep(0)
            if target - w.time > max_lag:  # cannot keep up: slip the clock instead of queueing steps
                self._clock0 = (time.monotonic(), w.time)
            if w.needs_step:
                self._stop.wait(min(max((w.time + dt - target) / scale, 0.0005), 0.05))
                continue
            self._work.clear()  # then look again: work that came in between is not lost
            if not w.needs_step and not self._stop.is_set():
                self._work.wait(IDLE_WAIT)
            w.idle_until(self._target() - dt)  # nothing moved while it slept: the next step is due now

    def _catch_up(self) -> None:
        """Bring an idle world's time up to the real-time clock before it is read (no-op in fast mode)."""
        if not self.config.fast and self._clock0 is not None and not self.world.needs_step:
            self.world.idle_until(self._target())

    def _scene(self) -> SceneView:
        """What the camera sees, at the clock's time."""
        self._catch_up()
        return self.world.scene()

    # ---------------------------------------------------------------- API
    def snapshot(self) -> Frame:
        """The frame a snapshot request gets now: the frame source's, through the camera faults."""
        return self.camera_faults.serve(self.frames.latest())

    def state(self) -> dict[str, Any]:
        """``GET /state``: the world's truth plus links and camera counters."""
        self._catch_up()
        s = self.world.state()
        for r in s['robots']:
            r.update(self.endpoints.status(r['id']))
        s['camera'] = {**self.frames.stats(), **self.camera_faults.stats(), **self.rig.truth()}
        s['time_scale'] = self.config.time_scale
        s['fast'] = self.config.fast
        return s

    def reset(self, scenario: str | None) -> None:
        """Reset to ``scenario`` (a shipped name or path; ``None`` = the current one)."""
        try:
            sc = self.scenario if scenario is None else load_scenario(scenario, self.arena)
        except ScenarioError as err:
            raise RequestError(str(err), 404 if 'unknown scenario' in str(err) else 422) from err
        self.world.reset(sc)
        try:
            self._apply_servo_errors(sc)
            self.rig.reset(sc)
        except SimError as err:
            raise RequestError(str(err), 422) from err
        finally:
            self.scenario = sc
        self._work.set()

    def place(self, body: dict[str, Any]) -> None:
        """``POST /place``: ``{"robot": id | "obstacle": id, "x", "y", "theta"?}``."""
        has_r, has_o = 'robot' in body, 'obstacle' in body
        if has_r == has_o:
            raise RequestError('give exactly one of "robot" or "obstacle"')
        key = 'robot' if has_r else 'obstacle'
        oid = body[key]
        if isinstance(oid, bool) or not isinstance(oid, int):
            raise RequestError(f'field {key!r} must be an integer id, not {oid!r}')
        for f in ('x', 'y'):
            if f not in body:
                raise RequestError(f'field {f!r} is missing')
        if has_r:
            self.world.place_robot(oid, body['x'], body['y'], body.get('theta'))
        else:
            self.world.place_obstacle(oid, body['x'], body['y'], body.get('theta'))
        self._work.set()

    def _apply_servo_errors(self, scenario: Scenario) -> None:
        """Every robot's neutral errors: the scenario's for the robots it gives them, else ``--servo-errors``'s draw."""
        for rid, robot in self.world.robots.items():
            start = scenario.start_of(rid)
            spec = start.servo_errors if start is not None else None
            channels = robot.model.channels
            if spec is None or isinstance(spec, float):
                errors = draw_servo_errors(channels, self.config.servo_errors if spec is None else spec,
                                           self.config.seed, rid)
            else:
                errors = {c: 0.0 for c in channels} | dict(spec)
            try:
                self.world.set_servo_errors(rid, errors)
            except RequestError as err:
                raise ScenarioError(f'{scenario.path}: robot {rid}: servo_errors_deg: {err}') from err

    def servo_errors(self, body: dict[str, Any]) -> dict[str, Any]:
        """``POST /servo_errors``: ``{"robot": id, "errors_deg": {channel: deg}}`` or ``{..., "random_deg": D}``."""
        rid = body.get('robot')
        if isinstance(rid, bool) or not isinstance(rid, int):
            raise RequestError(f'field "robot" must be an integer robot id, not {rid!r}')
        if rid not in self.world.robots:
            raise RequestError(f'unknown robot {rid}; robots: {sorted(self.world.robots)}', 404)
        if ('errors_deg' in body) == ('random_deg' in body) or set(body) - {'robot', 'errors_deg', 'random_deg'}:
            raise RequestError('give "robot" and exactly one of "errors_deg" ({channel: degrees}) or "random_deg" (D)')
        robot = self.world.robots[rid]
        if 'random_deg' in body:
            errors = draw_servo_errors(robot.model.channels, _number(body, 'random_deg', MAX_SERVO_ERROR),
                                       self.config.seed, rid)
        else:
            raw = body['errors_deg']
            if not isinstance(raw, dict):
                raise RequestError(f'field "errors_deg" must map channels to degrees, not {raw!r}')
            errors = {}
            for key, deg in raw.items():
                if not str(key).isdigit() or isinstance(deg, bool) or not isinstance(deg, (int, float)):
                    raise RequestError(f'errors_deg entry {key!r}: {deg!r} must be "channel": degrees')
                errors[int(key)] = float(deg)
        self.world.set_servo_errors(rid, errors)
        self._work.set()
        return {'ok': True, 'robot': rid, 'servo_errors_deg': {str(c): v for c, v in robot.servo_errors_deg.items()}}

    def fault_link(self, body: dict[str, Any]) -> float:
        """``POST /faults/link``: close a robot's endpoint for N s; returns N."""
        rid = body.get('robot')
        if isinstance(rid, bool) or not isinstance(rid, int):
            raise RequestError(f'field "robot" must be an integer robot id, not {rid!r}')
        if rid not in self.world.robots:
            raise RequestError(f'unknown robot {rid}; robots: {sorted(self.world.robots)}', 404)
        seconds = _number(body, 'seconds', MAX_FAULT_SECONDS)
        self.endpoints.drop(rid, seconds)
        return seconds

    def fault_camera(self, body: dict[str, Any]) -> float:
        """``POST /faults/camera``: freeze the camera for N s; returns N."""
        seconds = _number(body, 'seconds', MAX_FAULT_SECONDS)
        self.frames.freeze(seconds)
        return seconds

    def fault_frames(self, body: dict[str, Any]) -> tuple[float, float]:
        """``POST /faults/frames``: for N s skip each new frame with probability p (default 0.5); returns (N, p)."""
        seconds = _number(body, 'seconds', MAX_FAULT_SECONDS)
        probability = _number(body, 'probability', 1.0, default=0.5)
        self.camera_faults.drop(seconds, probability)
        return seconds, probability

    def fault_latency(self, body: dict[str, Any]) -> tuple[float, float]:
        """``POST /faults/latency``: for N s serve frames D ms late (``"ms": D``); returns (N, D)."""
        seconds = _number(body, 'seconds', MAX_FAULT_SECONDS)
        ms = _number(body, 'ms', MAX_DELAY * 1000.0, what='the added latency in milliseconds')
        self.camera_faults.delay(seconds, ms / 1000.0)
        return seconds, ms


def _number(body: dict[str, Any], name: str, high: float, default: float | None = None, what: str = '') -> float:
    """Field ``name`` of a request body: a number in (0, ``high``]; ``default`` when left out (None: required).

    The one check of the fault requests' fields: the fault classes take the values as given.
    """
    if name not in body:
        if default is None:
            raise RequestError(f'field "{name}"' + (f' ({what})' if what else '') + ' is missing')
        return default
    value = body[name]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value <= high:
        raise RequestError(f'field "{name}" must be a number in (0, {high:g}], not {value!r}')
    return float(value)

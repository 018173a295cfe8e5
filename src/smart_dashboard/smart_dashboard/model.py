"""What the page shows, as plain data, and the thread-safe store that keeps it.

The ROS side converts messages into the frozen types below and calls the
``update_*`` methods of :class:`DashboardState` from its executor thread; the
server reads :meth:`DashboardState.snapshot` from its asyncio thread. Every
update bumps a revision and calls the change listener, so the server pushes
only when something changed. Times are ``time.monotonic()`` seconds unless a
name says otherwise.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
import math
import threading
import time

from smart_common.arena import DEFAULT_LENGTH, DEFAULT_WIDTH
from smart_common.enums import primitive_name, state_name

#: diagnostic_msgs/DiagnosticStatus levels.
DIAG_LEVELS = {0: 'OK', 1: 'WARN', 2: 'ERROR', 3: 'STALE'}
#: Supervisor services the dashboard calls, by command name.
SERVICE_NAMES = ('move_to', 'stop', 'free_ride', 'run_task')


@dataclass(frozen=True)
class RobotInfo:
    """A robot of the robots YAML."""

    id: int
    kind: str = ''
    marker_id: int = 0
    footprint_radius: float = 0.1


@dataclass(frozen=True)
class RobotPose:
    """One robot as the vision node sees it."""

    id: int
    x: float
    y: float
    theta: float
    visible: bool
    kind: str = ''
    last_seen: float = 0.0  # ROS time (s) of the last frame it was seen in; 0 = never


@dataclass(frozen=True)
class ObstacleView:
    """One obstacle blob of the world state."""

    id: int
    x: float
    y: float
    theta: float
    size_x: float
    size_y: float
    outline: tuple[tuple[float, float], ...] = ()


@dataclass(frozen=True)
class WorldView:
    """One /smart/world message."""

    stamp: float
    robots: tuple[RobotPose, ...]
    obstacles: tuple[ObstacleView, ...] = ()
    stale: bool = False
    frame_number: int = 0
    arena_length: float = 0.0
    arena_width: float = 0.0


@dataclass(frozen=True)
class LinkView:
    """One /smart/robot_<id>/link message (smart_msgs/RobotLink)."""

    robot_id: int
    connected: bool
    busy: bool = False
    primitive: int = 0
    steps_done: int = 0
    steps_total: int = 0
    sequence: int = 0
    queue_depth: int = 0
    bytes_sent: int = 0
    reconnects: int = 0
    refused: int = 0
    last_error: str = ''


@dataclass(frozen=True)
class TaskView:
    """One /smart/tasks message (smart_msgs/TaskState)."""

    task_id: str
    net: str
    robot_ids: tuple[int, ...]
    marking: tuple[tuple[str, int], ...]
    last_transition: str = ''
    state: int = 0
    message: str = ''

    @property
    def state_name(self) -> str:
        return state_name(self.state)

    @property
    def active(self) -> bool:
        return self.state in (0, 1)


@dataclass(frozen=True)
class DiagView:
    """One diagnostic_msgs/DiagnosticStatus."""

    name: str
    level: int
    message: str = ''
    hardware_id: str = ''


@dataclass(frozen=True)
class CostmapView:
    """A nav_msgs/OccupancyGrid in the arena frame (row-major, row 0 at origin_y)."""

    width: int
    height: int
    resolution: float
    origin_x: float
    origin_y: float
    data: bytes  # int8 values as bytes: -1 unknown, 0 free .. 100 lethal


@dataclass
class StateConfig:
    """Thresholds for the status the page shows."""

    camera_stale_after: float = 2.0  # s without a camera frame → "camera stale"
    world_stale_after: float = 2.0  # s without /smart/world → "world stale"
    task_keep: float = 30.0  # s a finished task stays listed
    max_finished_tasks: int = 20


def _num(v: float, digits: int = 4) -> float | None:
    """A float for JSON: rounded, and None instead of NaN/inf (JSON.parse rejects them)."""
    f = float(v)
    if not math.isfinite(f):
        return None
    return round(f, digits)


@dataclass
class _Timed:
    value: object
    received: float


@dataclass
class _CameraStatus:
    enabled: bool = False
    last_frame: float | None = None
    frames: int = 0
    width: int = 0
    height: int = 0
    source: str = ''
    recent: list[float] = field(default_factory=list)


class DashboardState:
    """The latest of everything the page shows; safe to update from any thread."""

    def __init__(
        self,
        robots: Iterable[RobotInfo],
        arena_length: float = DEFAULT_LENGTH,
        arena_width: float = DEFAULT_WIDTH,
        config: StateConfig | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.config = config or StateConfig()
        self._clock = clock
        self._lock = threading.Lock()
        self._robots = {r.id: r for r in sorted(robots, key=lambda r: r.id)}
        self.arena_length = arena_length
        self.arena_width = arena_width
        self._world: _Timed | None = None
        self._links: dict[int, _Timed] = {}
        self._paths: dict[int, tuple[tuple[float, float], ...]] = {}
        self._tasks: dict[str, _Timed] = {}
        self._diags: dict[str, _Timed] = {}
        self._costmap: CostmapView | None = None
        self._camera = _CameraStatus()
        self._services: dict[str, bool] = dict.fromkeys(SERVICE_NAMES, False)
        self.revision = 0
        self.costmap_revision = 0
        self._listeners: list[Callable[[], None]] = []

    # ------------------------------------------------------------ listeners
    def add_listener(self, listener: Callable[[], None]) -> None:
        """Call ``listener()`` (from the updating thread, outside the lock) after each change."""
        self._listeners.append(listener)

    def _changed(self) -> None:
        for listener in list(self._listeners):
            listener()

    # ------------------------------------------------------------ updates
    @property
    def robot_ids(self) -> list[int]:
        with self._lock:
            self._world_locked()  # a robot first seen in the world counts
            return list(self._robots)

    def robot_infos(self) -> list[RobotInfo]:
        with self._lock:
            self._world_locked()
            return list(self._robots.values())

    def update_world(self, world: WorldView | Callable[[], WorldView]) -> None:
        """A new world, or a function that makes it (called only when the world is read).

        The node passes a function of the still-serialised message: 30 worlds a second, of
        which only those a page gets (at most ``update_rate`` a second, none with no page)
        are ever built.
        """
        with self._lock:
            self._world = _Timed(world, self._clock())
            if not callable(world):
                self._apply_world_locked(world)
            self.revision += 1
        self._changed()

    def _world_locked(self) -> WorldView | None:
        """The newest world (built now if it came as a function); call with the lock held."""
        if self._world is None:
            return None
        world = self._world.value
        if callable(world):
            world = world()
            self._world = _Timed(world, self._world.received)
            self._apply_world_locked(world)
        return world

    def _apply_world_locked(self, world: WorldView) -> None:
        for r in world.robots:
            if r.id not in self._robots:
                self._robots[r.id] = RobotInfo(r.id, r.kind)
        self._robots = dict(sorted(self._robots.items()))
        if world.arena_length > 0 and world.arena_width > 0:
            self.arena_length, self.arena_width = world.arena_length, world.arena_width

    def update_link(self, link: LinkView) -> None:
        with self._lock:
            self._links[link.robot_id] = _Timed(link, self._clock())
            self.revision += 1
        self._changed()

    def update_path(self, robot_id: int, points: Sequence[tuple[float, float]]) -> None:
        with self._lock:
            self._paths[robot_id] = tuple((float(x), float(y)) for x, y in points)
            self.revision += 1
        self._changed()

    def update_task(self, task: TaskView) -> None:
        with self._lock:
            self._tasks[task.task_id] = _Timed(task, self._clock())
            self._prune_tasks(self._clock())
            self.revision += 1
        self._changed()

    def update_diagnostics(self, statuses: Iterable[DiagView]) -> None:
        with self._lock:
            now = self._clock()
            for s in statuses:
                self._diags[s.name] = _Timed(s, now)
            self.revision += 1
        self._changed()

    def update_costmap(self, costmap: CostmapView) -> None:
        with self._lock:
            self._costmap = costmap
            self.costmap_revision += 1
            self.revision += 1
        self._changed()

    def costmap(self) -> tuple[int, CostmapView | None]:
        with self._lock:
            return self.costmap_revision, self._costmap

    def set_camera_enabled(self, enabled: bool, source: str = '') -> None:
        with self._lock:
            if enabled == self._camera.enabled and source == self._camera.source:
                return
            self._camera.enabled = enabled
            self._camera.source = source
            if not enabled:
                self._camera.last_frame = None
                self._camera.recent.clear()
            self.revision += 1
        self._changed()

    def note_camera_frame(self, width: int | None = None, height: int | None = None) -> None:
        """A new camera frame arrived (counts towards "live" and the frame rate); size if known."""
        with self._lock:
            now = self._clock()
            cam = self._camera
            cam.last_frame = now
            cam.frames += 1
            if width is not None and height is not None:
                cam.width, cam.height = width, height
            cam.recent.append(now)
            cutoff = now - 2.0
            while cam.recent and cam.recent[0] < cutoff:
                cam.recent.pop(0)
            self.revision += 1
        self._changed()

    def set_camera_size(self, width: int, height: int) -> None:
        with self._lock:
            self._camera.width, self._camera.height = width, height

    def set_services(self, available: dict[str, bool]) -> None:
        with self._lock:
            if all(self._services.get(k) == v for k, v in available.items()):
                return
            self._services.update(available)
            self.revision += 1
        self._changed()

    def _prune_tasks(self, now: float) -> None:
        finished = [(t.received, k) for k, t in self._tasks.items() if not t.value.active]
        finished.sort()
        excess = len(finished) - self.config.max_finished_tasks
        for i, (received, key) in enumerate(finished):
            if i < excess or now - received > self.config.task_keep:
                del self._tasks[key]

    # ------------------------------------------------------------ reading
    def _camera_json(self, now: float) -> dict:
        cam = self._camera
        if not cam.enabled:
            status, age = 'off', None
        elif cam.last_frame is None:
            status, age = 'waiting', None
        else:
            age = now - cam.last_frame
            status = 'stale' if age > self.config.camera_stale_after else 'live'
        fps = 0.0
        if len(cam.recent) >= 2 and cam.last_frame is not None and now - cam.last_frame < 2.0:
            span = cam.recent[-1] - cam.recent[0]
            fps = (len(cam.recent) - 1) / span if span > 0 else 0.0
        return {
            'status': status,
            'age': None if age is None else _num(age, 2),
            'fps': _num(fps, 1),
            'frames': cam.frames,
            'width': cam.width,
            'height': cam.height,
            'source': cam.source,
        }

    def snapshot(self, now: float | None = None) -> dict:
        """Everything the page shows, JSON-ready (numbers rounded, no NaN)."""
        now = self._clock() if now is None else now
        with self._lock:
            self._prune_tasks(now)
            world = self._world_locked()
            world_age = now - self._world.received if self._world else None
            poses = {r.id: r for r in world.robots} if world else {}
            tasks = sorted(
                (t.value for t in self._tasks.values()),
                key=lambda t: (not t.active, t.task_id),
            )
            robots = []
            for rid, info in self._robots.items():
                pose = poses.get(rid)
                link = self._links.get(rid)
                current = self._current_task(rid, tasks)
                robots.append(
                    {
                        'id': rid,
                        'kind': info.kind or (pose.kind if pose else ''),
                        'footprint': _num(info.footprint_radius),
                        'known': pose is not None,
                        'x': _num(pose.x) if pose else None,
                        'y': _num(pose.y) if pose else None,
                        'theta': _num(pose.theta) if pose else None,
                        'visible': bool(pose.visible) if pose else False,
                        'link': self._link_json(link.value, now - link.received) if link else None,
                        'diagnostic': self._robot_diag(rid),
                        'task': self._task_json(current, now) if current else None,
                        'path': [[_num(x), _num(y)] for x, y in self._paths.get(rid, ())],
                    }
                )
            snap = {
                'type': 'state',
                'revision': self.revision,
                'arena': {'length': _num(self.arena_length), 'width': _num(self.arena_width)},
                'world': {
                    'received': world is not None,
                    'age': None if world_age is None else _num(world_age, 2),
                    'stale': bool(world.stale) if world else False,
                    'frame_number': world.frame_number if world else 0,
                    'stamp': _num(world.stamp, 3) if world else None,
                },
                'camera': self._camera_json(now),
                'robots': robots,
                'obstacles': [
                    {
                        'id': o.id,
                        'x': _num(o.x),
                        'y': _num(o.y),
                        'theta': _num(o.theta),
                        'size_x': _num(o.size_x),
                        'size_y': _num(o.size_y),
                        'outline': [[_num(px), _num(py)] for px, py in o.outline],
                    }
                    for o in (world.obstacles if world else ())
                ],
                'tasks': [self._task_json(t, now) for t in tasks],
                'diagnostics': [
                    {
                        'name': d.value.name,
                        'level': DIAG_LEVELS.get(d.value.level, str(d.value.level)),
                        'message': d.value.message,
                        'hardware_id': d.value.hardware_id,
                        'age': _num(now - d.received, 1),
                    }
                    for d in sorted(self._diags.values(), key=lambda d: d.value.name)
                ],
                'services': dict(self._services),
                'costmap_revision': self.costmap_revision,
            }
            snap['alerts'] = self._alerts(snap, world_age)
            return snap

    @staticmethod
    def _current_task(rid: int, tasks: list[TaskView]) -> TaskView | None:
        """The robot's active task: the one it is the first robot of, else any it takes part in."""
        active = [t for t in tasks if t.active and rid in t.robot_ids]
        for t in active:
            if t.robot_ids and t.robot_ids[0] == rid:
                return t
        return active[0] if active else None

    @staticmethod
    def _link_json(link: LinkView, age: float) -> dict:
        return {
            'connected': link.connected,
            'busy': link.busy,
            'primitive': primitive_name(link.primitive),
            'steps_done': link.steps_done,
            'steps_total': link.steps_total,
            'sequence': link.sequence,
            'queue_depth': link.queue_depth,
            'bytes_sent': link.bytes_sent,
            'reconnects': link.reconnects,
            'refused': link.refused,
            'last_error': link.last_error,
            'age': _num(age, 1),
        }

    def _robot_diag(self, rid: int) -> dict | None:
        """The /diagnostics status that names this robot's link, if any."""
        tags = (f'robot_{rid}', f'robot {rid}', f'robot{rid}')
        for d in self._diags.values():
            text = f'{d.value.name} {d.value.hardware_id}'.lower()
            if any(_word_in(text, tag) for tag in tags):
                return {'name': d.value.name, 'level': DIAG_LEVELS.get(d.value.level, str(d.value.level)),
                        'message': d.value.message}
        return None

    @staticmethod
    def _task_json(task: TaskView, now: float) -> dict:
        return {
            'task_id': task.task_id,
            'net': task.net,
            'robot_ids': list(task.robot_ids),
            'marking': {p: n for p, n in task.marking if n > 0},
            'last_transition': task.last_transition,
            'state': task.state_name,
            'active': task.active,
            'message': task.message,
        }

    def _alerts(self, snap: dict, world_age: float | None) -> list[str]:
        alerts = []
        cam = snap['camera']
        if cam['status'] == 'stale':
            alerts.append(f'camera stale ({cam["age"]:.1f} s without a frame)')
        elif cam['status'] == 'waiting':
            alerts.append('camera: no image yet')
        world = snap['world']
        if not world['received']:
            alerts.append('no world state from vision yet')
        elif world['stale']:
            alerts.append('world stale (vision gets no camera frames)')
        elif world_age is not None and world_age > self.config.world_stale_after:
            alerts.append(f'world stale ({world_age:.1f} s without /smart/world)')
        for r in snap['robots']:
            link_down = r['link'] is not None and not r['link']['connected']
            diag_down = r['link'] is None and r['diagnostic'] and r['diagnostic']['level'] in ('ERROR', 'STALE')
            if link_down or diag_down:
                alerts.append(f'robot {r["id"]} link down')
            if world['received'] and r['known'] and not r['visible']:
                alerts.append(f'robot {r["id"]} not visible')
        if not snap['services'].get('move_to'):
            alerts.append('supervisor not available')
        return alerts


def _word_in(text: str, tag: str) -> bool:
    """True when ``tag`` occurs in ``text`` not followed by another digit (robot_1 ≠ robot_12)."""
    start = 0
    while True:
        i = text.find(tag, start)
        if i < 0:
            return False
        end = i + len(tag)
        if end >= len(text) or not text[end].isdigit():
            return True
        start = i + 1

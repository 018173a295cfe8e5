"""The latest of everything the page shows, thread-safe: :class:`DashboardState`.

The ROS side calls the ``update_*`` methods from its executor thread; the
server reads :meth:`DashboardState.snapshot` from its asyncio thread. Every
update bumps a revision and calls the change listeners (outside the lock),
which wake the server's broadcaster; the broadcaster pushes a snapshot only
when :func:`change_key` of it differs from the last one pushed, and wakes by
itself only at :meth:`DashboardState.next_deadline` (a world timing out, a
finished task leaving the page). Times are ``time.monotonic()`` seconds.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
import json
import threading
import time

from smart_common.arena import DEFAULT_LENGTH, DEFAULT_WIDTH
from smart_common.enums import primitive_name
from smart_common.records import LinkState, Obstacle

from .model import SERVICE_NAMES, CostmapView, DiagView, RobotInfo, StateConfig, TaskView, WorldView, json_number
from .state_parts import CameraStatus, DiagnosticList, TaskList, Timed, WorldFeed, alerts

#: Fields of a snapshot that change with time or with every message but not what the page means:
#: a snapshot that differs from the last one pushed only in these is not pushed.
_VOLATILE = {'world': ('age', 'stamp', 'frame_number'), 'camera': ('age', 'fps', 'frames')}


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
        self._world = WorldFeed(robots, arena_length, arena_width)
        self._camera = CameraStatus()
        self._tasks = TaskList(self.config)
        self._diags = DiagnosticList()
        self._links: dict[int, Timed] = {}
        self._paths: dict[int, tuple[tuple[float, float], ...]] = {}
        self._costmap: CostmapView | None = None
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

    # ------------------------------------------------------------ the robots and the arena
    @property
    def robot_ids(self) -> list[int]:
        return [r.id for r in self.robot_infos()]

    def robot_infos(self) -> list[RobotInfo]:
        """The robots of the robots YAML and those first seen in the world."""
        with self._lock:
            self._world.world()
            return list(self._world.robots.values())

    @property
    def arena_length(self) -> float:
        return self._world.arena_length

    @property
    def arena_width(self) -> float:
        return self._world.arena_width

    # ------------------------------------------------------------ updates (any thread)
    def update_world(self, world: WorldView | Callable[[], WorldView]) -> None:
        """A new world, or a function that makes it (called only when the world is read).

        The node passes a function of the still-serialised message: of the 30 worlds a second only
        those the broadcaster reads (at most ``update_rate`` a second, none with no page) are built.
        """
        with self._lock:
            self._world.update(world, self._clock())
            self.revision += 1
        self._changed()

    def set_world_followed(self, followed: bool) -> None:
        """The node subscribed to the world (a page is open) or dropped it (an unfollowed world is forgotten)."""
        with self._lock:
            if followed == self._world.followed:
                return
            self._world.follow(followed, self._clock())
            self.revision += 1
        self._changed()

    def update_link(self, link: LinkState) -> None:
        with self._lock:
            self._links[link.robot_id] = Timed(link, self._clock())
            self.revision += 1
        self._changed()

    def update_path(self, robot_id: int, points: Sequence[tuple[float, float]]) -> None:
        with self._lock:
            self._paths[robot_id] = tuple((float(x), float(y)) for x, y in points)
            self.revision += 1
        self._changed()

    def update_task(self, task: TaskView) -> None:
        with self._lock:
            self._tasks.update(task, self._clock())
            self.revision += 1
        self._changed()

    def update_diagnostics(self, statuses: Iterable[DiagView]) -> None:
        with self._lock:
            self._diags.update(statuses, self._clock())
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
            if not self._camera.enable(enabled, source):
                return
            self.revision += 1
        self._changed()

    def note_camera_frame(self, width: int | None = None, height: int | None = None) -> None:
        """A new camera frame arrived (its size if known); a change only when the page's status changes."""
        with self._lock:
            if not self._camera.frame(self._clock(), width, height):
                return  # one more frame, as expected: nothing the page shows differently
            self.revision += 1
        self._changed()

    def set_camera_size(self, width: int, height: int) -> None:
        with self._lock:
            self._camera.size(width, height)

    def set_services(self, available: dict[str, bool]) -> None:
        with self._lock:
            if all(self._services.get(k) == v for k, v in available.items()):
                return
            self._services.update(available)
            self.revision += 1
        self._changed()

    # ------------------------------------------------------------ reading
    def now(self) -> float:
        """The state's clock (``time.monotonic`` unless a test gives another)."""
        return self._clock()

    def has_world(self) -> bool:
        """True when a world arrived since the world has been followed."""
        with self._lock:
            return self._world.received is not None

    def first_world_wait(self, window: float) -> float:
        """Seconds a reader should wait for the world: ``window`` when it is not followed yet, the rest of it
        after the subscription started, 0 once a world came."""
        with self._lock:
            return self._world.first_world_wait(self._clock(), window)

    def next_deadline(self, now: float | None = None) -> float | None:
        """The clock time at which the snapshot changes by itself with nothing arriving, or None (never)."""
        now = self._clock() if now is None else now
        with self._lock:
            times = [self._world.deadline(now, self.config.world_timeout), self._tasks.deadline()]
        times = [t for t in times if t is not None]
        return min(times) if times else None

    def snapshot(self, now: float | None = None) -> dict:
        """Everything the page shows, JSON-ready (numbers rounded, no NaN)."""
        now = self._clock() if now is None else now
        timeout = self.config.world_timeout
        with self._lock:
            self._tasks.prune(now)
            world_json = self._world.to_json(now, timeout)
            world = self._world.world()
            tasks = self._tasks.ordered()
            snap = {
                'type': 'state',
                'revision': self.revision,
                'arena': {'length': json_number(self.arena_length), 'width': json_number(self.arena_width)},
                'world': world_json,
                'camera': self._camera.to_json(now, world_json['stale']),
                'robots': self._robots_json(now, world, tasks),
                'obstacles': [_obstacle_json(o) for o in (world.obstacles if world else ())],
                'tasks': [TaskList.task_json(t) for t in tasks],
                'diagnostics': self._diags.to_json(now),
                'services': dict(self._services),
                'costmap_revision': self.costmap_revision,
            }
        snap['alerts'] = alerts(snap, timeout)
        return snap

    def _robots_json(self, now: float, world: WorldView | None, tasks: list[TaskView]) -> list[dict]:
        poses = {r.id: r for r in world.robots} if world else {}
        out = []
        for rid, info in self._world.robots.items():
            pose = poses.get(rid)
            link = self._links.get(rid)
            current = TaskList.current(rid, tasks)
            out.append({
                'id': rid,
                'kind': info.kind or (pose.kind if pose else ''),
                'footprint': json_number(info.footprint_radius),
                'known': pose is not None,
                'x': json_number(pose.x) if pose else None,
                'y': json_number(pose.y) if pose else None,
                'theta': json_number(pose.theta) if pose else None,
                'visible': bool(pose.visible) if pose else False,
                'link': _link_json(link.value, now - link.received) if link else None,  # type: ignore[arg-type]
                'diagnostic': self._diags.for_robot(rid),
                'task': TaskList.task_json(current) if current else None,
                'path': [[json_number(x), json_number(y)] for x, y in self._paths.get(rid, ())],
            })
        return out


def _link_json(link: LinkState, age: float) -> dict:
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
        'age': json_number(age, 1),
    }


def _obstacle_json(o: Obstacle) -> dict:
    return {
        'id': o.id,
        'x': json_number(o.x),
        'y': json_number(o.y),
        'theta': json_number(o.theta),
        'size_x': json_number(o.size_x),
        'size_y': json_number(o.size_y),
        'outline': [[json_number(px), json_number(py)] for px, py in o.outline],
    }


def change_key(snap: dict) -> str:
    """The snapshot without its volatile fields (ages, counters, the world's stamp and frame number):
    two snapshots with the same key show the page the same thing, so the second is not pushed."""
    steady = {k: v for k, v in snap.items() if k not in ('revision', 'server_time')}
    for part, fields in _VOLATILE.items():
        steady[part] = {k: v for k, v in snap[part].items() if k not in fields}
    steady['robots'] = [{**r, 'link': None if r['link'] is None else {**r['link'], 'age': None}}
                        for r in snap['robots']]
    steady['diagnostics'] = [{**d, 'age': None} for d in snap['diagnostics']]
    return json.dumps(steady, separators=(',', ':'))

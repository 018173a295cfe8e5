"""The parts of :class:`~smart_dashboard.state.DashboardState`, each with its JSON and its deadlines.

None of them locks: the state holds its lock around every call. Each part
answers three questions for its piece of the page: what it shows now
(``to_json``), and when, with nothing arriving, what it shows changes by
itself (``deadline``: the server wakes then, not before; ``None`` = never).

- :class:`WorldFeed`: the newest ``/smart/world`` (built only when read), the
  robots first seen in it, and the one staleness the dashboard decides itself:
  no world at all for ``world_timeout`` (vision cannot say that it is not
  running). Whether the world is stale otherwise is vision's verdict, shown as is.
- :class:`CameraStatus`: the frames the page gets (off, waiting, live; stale
  when the world says so: vision decides whether the camera delivers).
- :class:`TaskList`: running and recently finished tasks, pruned after ``task_keep``.
- :class:`DiagnosticList`: every ``/diagnostics`` status, and the one that names a robot.
- :func:`alerts`: the status bar's lines, from a snapshot.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

from smart_common import topics

from .model import DiagView, RobotInfo, StateConfig, TaskView, WorldView, json_number

#: s of frames the camera's rate is counted over.
FPS_WINDOW = 2.0


@dataclass
class Timed:
    """A value and when it arrived (monotonic s)."""

    value: object
    received: float


class WorldFeed:
    """The newest world, as given or as a function that builds it (called when it is first read)."""

    def __init__(self, robots: Iterable[RobotInfo], arena_length: float, arena_width: float) -> None:
        self.robots: dict[int, RobotInfo] = {r.id: r for r in sorted(robots, key=lambda r: r.id)}
        self.arena_length, self.arena_width = arena_length, arena_width
        self.followed = True  # the node subscribes to the world (it does only while someone looks)
        self.followed_since = 0.0
        self._latest: Timed | None = None

    @property
    def received(self) -> float | None:
        """When the newest world arrived, or None (none since it has been followed)."""
        return None if self._latest is None else self._latest.received

    def update(self, world: WorldView | Callable[[], WorldView], now: float) -> None:
        self._latest = Timed(world, now)
        if not callable(world):
            self._apply(world)

    def follow(self, followed: bool, now: float) -> None:
        """The node (un)subscribed: an unfollowed world is forgotten (it would only grow old)."""
        self.followed = followed
        self.followed_since = now
        if not followed:
            self._latest = None

    def first_world_wait(self, now: float, window: float) -> float:
        """Seconds the first world of a subscription may still take: ``window`` when not followed yet,
        what is left of it after the subscription started, 0 once a world came or the window passed."""
        if self._latest is not None:
            return 0.0
        if not self.followed:
            return window
        return max(0.0, self.followed_since + window - now)

    def world(self) -> WorldView | None:
        """The newest world (built now if it came as a function)."""
        if self._latest is None:
            return None
        world = self._latest.value
        if callable(world):
            world = world()
            self._latest = Timed(world, self._latest.received)
            self._apply(world)
        return world  # type: ignore[return-value]

    def _apply(self, world: WorldView) -> None:
        added = [r for r in world.robots if r.id not in self.robots]
        for r in added:
            self.robots[r.id] = RobotInfo(r.id, r.kind)
        if added:
            self.robots = dict(sorted(self.robots.items()))
        if world.arena_length > 0 and world.arena_width > 0:
            self.arena_length, self.arena_width = world.arena_length, world.arena_width

    def timed_out(self, now: float, timeout: float) -> bool:
        """True when a world came once but none for ``timeout`` s (vision stopped)."""
        return self._latest is not None and now - self._latest.received > timeout

    def deadline(self, now: float, timeout: float) -> float | None:
        """When the world times out with nothing arriving (None: it has already, or never came)."""
        if self._latest is None or self.timed_out(now, timeout):
            return None
        return self._latest.received + timeout

    def to_json(self, now: float, timeout: float) -> dict:
        world = self.world()
        received = self.received
        return {
            'followed': self.followed,
            'received': world is not None,
            'age': None if received is None else json_number(now - received, 2),
            'stale': bool(world.stale) if world else False,  # vision's verdict
            'timed_out': self.timed_out(now, timeout),  # ours: no world at all for world_timeout
            'frame_number': world.frame_number if world else 0,
            'stamp': json_number(world.stamp, 3) if world else None,
        }


class CameraStatus:
    """The camera frames the pages get: off (no page), waiting, live, or stale (the world's verdict)."""

    def __init__(self) -> None:
        self.enabled = False
        self.source = ''
        self.last_frame: float | None = None
        self.frames = 0
        self.width = self.height = 0
        self.fps = 0.0
        self._recent: list[float] = []

    def enable(self, enabled: bool, source: str) -> bool:
        """True when that changed anything."""
        if enabled == self.enabled and source == self.source:
            return False
        self.enabled, self.source = enabled, source
        if not enabled:
            self.last_frame = None
            self._recent.clear()
            self.fps = 0.0
        return True

    def frame(self, now: float, width: int | None, height: int | None) -> bool:
        """A new frame; True when the status the page shows changed (the first frame, a new size)."""
        first = self.last_frame is None
        self.last_frame = now
        self.frames += 1
        self._recent.append(now)
        while self._recent and self._recent[0] < now - FPS_WINDOW:
            self._recent.pop(0)
        span = self._recent[-1] - self._recent[0]
        self.fps = (len(self._recent) - 1) / span if span > 0 else 0.0
        return self.size(width, height) or first

    def size(self, width: int | None, height: int | None) -> bool:
        if width is None or height is None or (width, height) == (self.width, self.height):
            return False
        self.width, self.height = width, height
        return True

    def to_json(self, now: float, world_stale: bool) -> dict:
        if not self.enabled:
            status = 'off'
        elif self.last_frame is None:
            status = 'waiting'
        else:
            status = 'stale' if world_stale else 'live'
        return {
            'status': status,
            'age': None if self.last_frame is None else json_number(now - self.last_frame, 2),
            'fps': json_number(self.fps, 1),  # as of the newest frame
            'frames': self.frames,
            'width': self.width,
            'height': self.height,
            'source': self.source,
        }


class TaskList:
    """Every running task, and the finished ones for ``task_keep`` s (at most ``max_finished_tasks``)."""

    def __init__(self, config: StateConfig) -> None:
        self.config = config
        self._tasks: dict[str, Timed] = {}

    def update(self, task: TaskView, now: float) -> None:
        self._tasks[task.task_id] = Timed(task, now)
        self.prune(now)

    def prune(self, now: float) -> bool:
        """Drop the finished tasks past their time or over the count; True when one went."""
        finished = sorted((t.received, k) for k, t in self._tasks.items() if not t.value.active)
        excess = len(finished) - self.config.max_finished_tasks
        gone = [key for i, (received, key) in enumerate(finished)
                if i < excess or now - received > self.config.task_keep]
        for key in gone:
            del self._tasks[key]
        return bool(gone)

    def deadline(self) -> float | None:
        """When the oldest finished task leaves the page."""
        done = [t.received for t in self._tasks.values() if not t.value.active]
        return min(done) + self.config.task_keep if done else None

    def ordered(self) -> list[TaskView]:
        """Active ones first, then by id."""
        return sorted((t.value for t in self._tasks.values()), key=lambda t: (not t.active, t.task_id))

    @staticmethod
    def current(rid: int, tasks: list[TaskView]) -> TaskView | None:
        """The robot's active task: the one it is the first robot of, else any it takes part in."""
        active = [t for t in tasks if t.active and rid in t.robot_ids]
        for t in active:
            if t.robot_ids and t.robot_ids[0] == rid:
                return t
        return active[0] if active else None

    @staticmethod
    def task_json(task: TaskView) -> dict:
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


class DiagnosticList:
    """The newest ``/diagnostics`` status of each name."""

    def __init__(self) -> None:
        self._statuses: dict[str, Timed] = {}

    def update(self, statuses: Iterable[DiagView], now: float) -> None:
        for s in statuses:
            self._statuses[s.name] = Timed(s, now)

    def for_robot(self, rid: int) -> dict | None:
        """The status that names this robot's link (``robot_1``, ``robot 1``, ``robot1``; not ``robot_12``)."""
        tags = (f'robot_{rid}', f'robot {rid}', f'robot{rid}')
        for timed in self._statuses.values():
            d: DiagView = timed.value  # type: ignore[assignment]
            text = f'{d.name} {d.hardware_id}'.lower()
            if any(_word_in(text, tag) for tag in tags):
                return {'name': d.name, 'level': d.level_name, 'message': d.message}
        return None

    def to_json(self, now: float) -> list[dict]:
        out = []
        for timed in sorted(self._statuses.values(), key=lambda t: t.value.name):
            d: DiagView = timed.value  # type: ignore[assignment]
            out.append({'name': d.name, 'level': d.level_name, 'message': d.message, 'hardware_id': d.hardware_id,
                        'age': json_number(now - timed.received, 1)})
        return out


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


def alerts(snap: dict, world_timeout: float) -> list[str]:
    """The status bar's lines for a snapshot. No live ages in them: a line changes only when its cause does."""
    out = []
    world = snap['world']
    if snap['camera']['status'] == 'waiting':
        out.append('camera: no image yet')
    if not world['followed']:
        out.append('world not followed (no page is open)')
    elif world['timed_out']:
        out.append(f'no {topics.WORLD} for over {world_timeout:g} s (is vision running?)')
    elif not world['received']:
        out.append('no world state from vision yet')
    elif world['stale']:
        out.append('world stale (vision gets no camera frames)')
    for r in snap['robots']:
        link_down = r['link'] is not None and not r['link']['connected']
        diag_down = r['link'] is None and r['diagnostic'] and r['diagnostic']['level'] in ('ERROR', 'STALE')
        if link_down or diag_down:
            out.append(f'robot {r["id"]} link down')
        if world['received'] and r['known'] and not r['visible']:
            out.append(f'robot {r["id"]} not visible')
    if not snap['services'].get('move_to'):
        out.append('supervisor not available')
    return out

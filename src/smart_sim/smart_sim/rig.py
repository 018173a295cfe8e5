"""The camera as the lab has it: its true lens and pose, bumps, covered corner markers, the board held under it.

What the product is told (the arena file's ``camera.position``) and what is
true differ on purpose: the true camera is the options' (or the scenario's)
lens, tilt and offset, and at run time a bump (``POST /camera``) may move it
again, a sheet of paper may cover a corner marker (``POST /cover``), a person
may hold the ChArUco board under it (``POST /board``). :class:`CameraRig`
keeps all of it, builds the renderer the frame source draws with, and answers
``GET /state``'s camera truth. The request fields are checked here, once.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
import math
import threading
from typing import Any

from smart_common.arena import ArenaConfig

from .board import MIN_DEPTH, BoardView, board_request, board_spec_of, chessboard_corners, paper_corners
from .camera import MAX_TILT, CameraModel, CameraOptions, Renderer, SceneView
from .exceptions import RequestError, SimError
from .frames import FrameSource
from .scenario import Scenario
from .world import World

MAX_BUMP = 1.0  # m: the largest camera displacement a request may ask for, per axis
MIN_CAMERA_HEIGHT = 0.2  # m: a bumped camera stays at least this high above the floor
BUMP_FIELDS = ('dx', 'dy', 'dz', 'pitch', 'roll', 'yaw')
#: The groups of camera fields a scenario's ``camera`` section sets, and the CameraOptions fields of each.
CAMERA_GROUPS = {'distortion': ('distortion',), 'tilt': ('tilt_x', 'tilt_y', 'tilt_z'), 'offset': ('offset',),
                 'focal': ('focal',)}


def camera_options(base: CameraOptions, scenario: Scenario, given: frozenset[str],
                   arena: ArenaConfig) -> CameraOptions:
    """``base`` with the scenario's camera section applied, except the groups ``given`` (the command line's).

    Refuses (SimError) a true camera below :data:`MIN_CAMERA_HEIGHT` (an offset that puts it into the floor).
    """
    fields = {k: v for k, v in scenario.camera.items()
              if not any(k in CAMERA_GROUPS.get(g, ()) for g in given)}
    options = replace(base, **fields) if fields else base
    z = arena.camera_position[2] + options.offset[2]
    if z < MIN_CAMERA_HEIGHT:
        raise SimError(f'camera offset {list(options.offset)} puts the camera {z:.3f} m above the floor '
                       f'(at least {MIN_CAMERA_HEIGHT:g} m)')
    return options


def _signed(body: dict[str, Any], name: str, limit: float, unit: str) -> float:
    value = body.get(name, 0.0)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or abs(value) > limit:
        raise RequestError(f'field "{name}" must be a number of {unit} within +-{limit:g}, not {value!r}')
    return float(value)


class CameraRig:
    """The simulated camera's true state and the renderer of it; see the module docstring."""

    def __init__(self, arena: ArenaConfig, base: CameraOptions, given: frozenset[str], world: World,
                 scene: Callable[[], SceneView], seed: int = 0) -> None:
        self.arena = arena
        self.world = world
        self.board_spec = board_spec_of(arena)
        self._base, self._given, self._seed = base, frozenset(given), seed
        self._lock = threading.Lock()
        self.options = camera_options(base, world.scenario, self._given, arena)
        renderer = Renderer(arena, self.options, seed=seed)
        self._start = renderer.model  # where the camera is before any bump
        self.bump: dict[str, float] = dict.fromkeys(BUMP_FIELDS, 0.0)
        self.frames = FrameSource(renderer, scene, self.options, seed=seed)

    @property
    def model(self) -> CameraModel:
        """The true camera now."""
        return self.frames.renderer.model

    @property
    def covered(self) -> frozenset[int]:
        return self.frames.renderer.covered

    # ------------------------------------------------------------ requests
    def reset(self, scenario: Scenario) -> None:
        """The camera of ``scenario`` (lens, tilt, offset unless the command line gave them), unbumped, uncovered.

        A new lens builds a new renderer (its lens map); the same lens only redraws the background.
        """
        options = camera_options(self._base, scenario, self._given, self.arena)
        with self._lock:
            if options == self.options:
                renderer = self.frames.renderer.moved(self._start, frozenset())
            else:
                renderer = Renderer(self.arena, options, seed=self._seed)
            self.options, self._start = options, renderer.model
            self.bump = dict.fromkeys(BUMP_FIELDS, 0.0)
            self.frames.set_renderer(renderer)

    def bump_camera(self, body: dict[str, Any]) -> dict[str, Any]:
        """``POST /camera``: the camera displaced and turned from where it started (not from the last bump)."""
        for key in body:
            if key not in BUMP_FIELDS:
                raise RequestError(f'unknown field {key!r}; a camera bump has {", ".join(BUMP_FIELDS)}')
        bump = {k: _signed(body, k, MAX_BUMP, 'metres') for k in BUMP_FIELDS[:3]}
        bump.update({k: _signed(body, k, MAX_TILT, 'degrees') for k in BUMP_FIELDS[3:]})
        with self._lock:
            model = self._start.bumped((bump['dx'], bump['dy'], bump['dz']), bump['pitch'], bump['roll'],
                                       bump['yaw'])
            if model.centre[2] < MIN_CAMERA_HEIGHT:
                raise RequestError(f'the bumped camera would be {model.centre[2]:.3f} m above the floor '
                                   f'(at least {MIN_CAMERA_HEIGHT:g} m)', 422)
            self.frames.set_renderer(self.frames.renderer.moved(model))
            self.bump = bump
        return self.truth()

    def cover(self, body: dict[str, Any]) -> dict[str, Any]:
        """``POST /cover``: ``{"marker_id": id, "covered": bool}``: a corner marker under a floor-coloured sheet."""
        marker = body.get('marker_id')
        if isinstance(marker, bool) or not isinstance(marker, int):
            raise RequestError(f'field "marker_id" must be a corner marker id, not {marker!r}')
        if marker not in self.arena.corner_positions:
            raise RequestError(f'{marker} is not a corner marker; corner markers: '
                               f'{sorted(self.arena.corner_positions)}', 404)
        covered = body.get('covered', True)
        if not isinstance(covered, bool):
            raise RequestError(f'field "covered" must be true or false, not {covered!r}')
        with self._lock:
            now = self.covered | {marker} if covered else self.covered - {marker}
            if now != self.covered:
                self.frames.set_renderer(self.frames.renderer.moved(self.model, now))
        return {'ok': True, 'covered': sorted(now)}

    def place_board(self, body: dict[str, Any]) -> dict[str, Any]:
        """``POST /board``: show the ChArUco board at a pose, or put it away (``{"visible": false}``).

        A board that would reach below the floor or behind (or within 5 cm of) the
        camera is refused (422). The answer says how many of its ChArUco corners
        fall inside the image (the recorded one, through the lens).
        """
        pose = board_request(body)
        if pose is None:
            self.world.set_board(None)
            return {'ok': True, 'visible': False}
        paper = paper_corners(self.board_spec, pose)
        if float(paper[:, 2].min()) < 0.0:
            raise RequestError(f'the board would reach {-paper[:, 2].min():.3f} m into the floor', 422)
        model = self.model
        if float(model.depth(paper).min()) < MIN_DEPTH:
            raise RequestError(f'the board must be in front of the camera (at least {MIN_DEPTH:g} m)', 422)
        self.world.set_board(BoardView(self.board_spec, pose))
        uv = model.image_points(chessboard_corners(self.board_spec, pose))
        inside = (uv[:, 0] >= 0) & (uv[:, 0] <= model.width - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= model.height - 1)
        return {'ok': True, 'visible': True, 'corners': len(uv), 'corners_in_view': int(inside.sum())}

    # --------------------------------------------------------------- truth
    def truth(self) -> dict[str, Any]:
        """The camera's truth for ``GET /state``: pose, lens, what the product is told, bump, covers."""
        model = self.model
        return {**model.truth(), 'configured_position': list(self.arena.camera_position),
                'offset': list(self.options.offset), 'bump': dict(self.bump), 'covered': sorted(self.covered),
                'lens_outside_px': self.frames.renderer.lens.outside}

"""Which feet carry a robot whose legs are uneven (servo neutral errors): each foot against its own floor.

A robot without neutral errors keeps the simple rule of :func:`smart_sim.robot.stance_mask`
(the body level; the stance feet are the lowest ones within a tolerance): its gait puts the
stance feet at one height. A knee or ext servo whose horn sits a few degrees off moves its
foot up or down by millimetres (6 degrees of an ext servo: 6.7 mm), and a real robot then
rests with its body tilted by a degree or two. The level rule would instead keep such a
robot on its single lowest foot for good, or lose a foot that sits 2 mm high.

:class:`FootFloors` keeps, for each foot, the lowest height it had in the body frame over
the last :data:`MEMORY` seconds of motion (longer than any swing, so it is the height the
foot stands at), and the level rule is applied to the feet's heights less each floor's
offset from the others' (their median): a foot the gait lifts rises above its own floor,
a foot that stands lower or higher than the others because of its servo is down at its
own height. Offsets under :data:`SNAP` are none: the sub-millimetre differences of a
gait's stance heights (and of a trim's rounding to the protocol's steps) are the level
rule's as for a robot without errors, so a trimmed robot walks as an untouched one. The body stays level for the
camera and the 2-D motion (a tilt of a degree or two is neglected), and a four-legged
robot is taken to stand on all its feet (a wobbly table's rocking is neglected too). When
the unevenness changes (a trim applied, an error set) a foot standing higher than before
counts as lifted until the memory has forgotten the old floor (at most :data:`MEMORY` s);
one standing lower is down at once.
"""

from __future__ import annotations

import math

import numpy as np

MEMORY = 1.0  # s of motion a foot's floor is remembered (a swing lasts 0.45-0.5 s)
SNAP = 0.001  # m: a foot's floor closer than this to the others' is at their height


class FootFloors:
    """Each foot's lowest body-frame height over the last :data:`MEMORY` s of motion."""

    def __init__(self, z: np.ndarray, dt: float) -> None:
        self._rows = np.repeat(np.asarray(z, dtype=float)[None, :], max(1, math.ceil(MEMORY / dt)), axis=0)
        self._next = 0

    def heights(self, z: np.ndarray) -> np.ndarray:
        """Remember the feet's heights ``z`` of this step; return them less each floor's offset (module docstring)."""
        self._rows[self._next] = z
        self._next = (self._next + 1) % len(self._rows)
        floors = self._rows.min(axis=0)
        ranked = np.sort(floors)  # the median, without np.median's overhead on three or four numbers
        offset = floors - 0.5 * (ranked[(len(ranked) - 1) // 2] + ranked[len(ranked) // 2])
        return z - np.where(np.abs(offset) < SNAP, 0.0, offset)

"""The box obstacles of the simulated arena as one plain record (no behaviour, no ROS).

A box of the arena is an obstacle as vision reports it
(:class:`smart_common.records.Obstacle`: centre, heading, sides), and two
things the camera cannot see from above and the world needs: its ``height``
(the camera draws it as a prism) and whether it is ``movable`` (a robot can
push it). So :class:`SimObstacle` is that record with these two fields: the
scenario file's boxes, the camera's snapshot of each box and the ``/state``
entries are the one record; the contact solver moves a mutable copy of it
(:class:`smart_sim.physics.Box`) and hands the pose back.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from smart_common.records import Obstacle


@dataclass(frozen=True)
class SimObstacle(Obstacle):
    """A box obstacle: :class:`Obstacle`'s rectangle (``area`` and ``outline`` not given) plus height and mobility."""

    height: float = field(default=0.06, kw_only=True)  # m
    movable: bool = field(default=True, kw_only=True)  # a robot pushes it; a fixed box never moves

    def state(self) -> dict[str, Any]:
        """The ``GET /state`` entry of this box."""
        return {'id': self.id, 'x': self.x, 'y': self.y, 'theta': self.theta, 'size_x': self.size_x,
                'size_y': self.size_y, 'height': self.height, 'movable': self.movable}

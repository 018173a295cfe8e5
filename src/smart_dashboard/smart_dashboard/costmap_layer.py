"""The costmap overlay: the planner's inflated grid drawn into the view as a transparent PNG, once per change."""

from __future__ import annotations

import asyncio
import base64
from collections.abc import Callable
import json
import logging

from .exceptions import ImageError
from .geometry import View
from .model import CostmapView
from .render import costmap_png


class CostmapLayer:
    """The ``costmap`` message for the current costmap revision and view, re-rendered only when either changes.

    ``source()`` gives ``(revision, costmap or None)`` (:meth:`DashboardState.costmap`). Rendering runs in
    the loop's default executor (OpenCV releases the GIL).
    """

    def __init__(self, source: Callable[[], tuple[int, CostmapView | None]], scale: float = 0.5,
                 logger: logging.Logger | None = None) -> None:
        self._source = source
        self.scale = scale
        self.log = logger or logging.getLogger(__name__)
        self._drawn: tuple[int, View] | None = None  # (revision, view) drawn last
        self._text: str | None = None
        self.renders = 0

    async def message(self, view: View) -> str | None:
        """The ``costmap`` message for ``view`` (None until the first revision is known)."""
        rev, costmap = self._source()
        if self._drawn is not None and self._drawn[0] == rev and self._drawn[1] is view:
            return self._text
        png = None
        if costmap is not None:
            loop = asyncio.get_running_loop()
            try:
                png = await loop.run_in_executor(
                    None, costmap_png, costmap, view.homography, view.width, view.height, self.scale)
            except ImageError as err:
                self.log.warning('cannot draw the costmap: %s', err)
            self.renders += 1
        self._drawn = (rev, view)
        self._text = json.dumps({
            'type': 'costmap',
            'revision': rev,
            'png': base64.b64encode(png).decode('ascii') if png else None,
        })
        return self._text

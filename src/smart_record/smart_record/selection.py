"""Which topics the recorder and the Foxglove server take, and where the next recording goes (no ROS)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
import re

from smart_common import topics

#: Everything under /smart and /diagnostics ...
DEFAULT_INCLUDE = rf'^{topics.NAMESPACE}/.*|^{re.escape(topics.DIAGNOSTICS)}$'
#: ... but vision's debug image and the recorder's own interfaces.
DEFAULT_EXCLUDE = (rf'^{re.escape(topics.VISION_DEBUG_IMAGE)}$'
                   rf'|^{re.escape(topics.RECORDER_STATUS.rsplit("/", 1)[0])}/')


def regex_reason(text: str) -> str | None:
    """Why ``text`` is not a regular expression (a parameter check), or None."""
    try:
        re.compile(text)
    except re.error as err:
        return f'is not a regular expression: {err}'
    return None


@dataclass(frozen=True)
class TopicFilter:
    """A topic is taken when ``include`` matches it (``re.search``) and ``exclude`` (if not empty) does not."""

    include: str = DEFAULT_INCLUDE
    exclude: str = DEFAULT_EXCLUDE
    _include: re.Pattern[str] = field(init=False, repr=False, compare=False)
    _exclude: re.Pattern[str] | None = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:  # compiled once (re.error on a bad pattern)
        object.__setattr__(self, '_include', re.compile(self.include))
        object.__setattr__(self, '_exclude', re.compile(self.exclude) if self.exclude else None)

    def __call__(self, topic: str) -> bool:
        return bool(self._include.search(topic)) and not (self._exclude and self._exclude.search(topic))


def next_free(path: Path) -> Path:
    """``path``, or ``path-2``, ``path-3``, … for the next recording of one run."""
    if not path.exists():
        return path
    n = 2
    while path.with_name(f'{path.name}-{n}').exists():
        n += 1
    return path.with_name(f'{path.name}-{n}')

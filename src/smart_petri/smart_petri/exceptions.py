"""Exceptions of the Petri-net engine.

Every error the engine raises for bad input derives from :class:`PetriError`,
so a caller can catch that one class.
"""

from __future__ import annotations


class PetriError(Exception):
    """Base class of every error raised by :mod:`smart_petri`."""


class NetError(PetriError, ValueError):
    """The net is not well formed (unknown node, duplicate id, bad weight, ...)."""


class NotEnabledError(PetriError):
    """A transition was fired in a marking where it is not enabled."""

    def __init__(self, transition: str, missing: dict[str, tuple[int, int]]) -> None:
        self.transition = transition
        #: place id -> (tokens needed, tokens present)
        self.missing = dict(missing)
        detail = ', '.join(f'{p} needs {need} has {have}' for p, (need, have) in self.missing.items())
        super().__init__(f'transition {transition!r} is not enabled: {detail}')


class PnmlError(PetriError, ValueError):
    """A PNML document was refused; nothing of it was loaded.

    Attributes:
        element: the offending element as ``<tag id='...'>`` (empty if the
            document itself is unreadable).
        line: 1-based line of the element in the source text (0 if unknown).
        reason: why it was refused.
        source: file name, or ``'<text>'`` for a string.
    """

    def __init__(self, reason: str, element: str = '', line: int = 0, source: str = '<text>') -> None:
        self.reason = reason
        self.element = element
        self.line = line
        self.source = source
        where = source
        if line:
            where += f':{line}'
        if element:
            where += f': {element}'
        super().__init__(f'{where}: {reason}')


class GraphvizMissingError(PetriError):
    """Graphviz ``dot`` is needed to render SVG/PNG but is not on PATH."""

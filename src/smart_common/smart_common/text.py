"""Values as refusals show them: short, whatever was sent.

A refusal quotes the value it refuses ("goal outside the arena: (1e+308, 0.500)"),
so a user sees what arrived. Sent on purpose or by a bug, that value can be
``1e308`` (309 digits in fixed notation), a 10^400 integer from a YAML or JSON
document, or a megabyte of text; :func:`shown` keeps each to a line.
"""

from __future__ import annotations

import math
from typing import Any

#: Below this magnitude numbers keep their usual notation (fixed ``decimals``, or every digit of an int).
_PLAIN_BELOW = 1e6
#: Text and other values longer than this are cut, with the full length said.
_MAX_TEXT = 60


def shown(value: Any, decimals: int | None = None) -> str:
    """``value`` in a refusal: numbers compact (``{:.6g}`` from 10^6 up, ``nan``, ``inf``), others ``repr``, cut.

    ``decimals``: fixed decimals for a float of ordinary size (``shown(0.5, 3) == '0.500'``), as the
    message would have printed it; by default a float is printed as Python's ``repr``.
    """
    if isinstance(value, bool):
        return repr(value)
    if isinstance(value, int):
        if abs(value) < _PLAIN_BELOW:
            return str(value)
        try:
            return f'{float(value):.6g}'
        except OverflowError:  # beyond a float (and maybe beyond int-to-str's digit limit)
            sign = '-' if value < 0 else ''
            return f'{sign}~1e+{int(abs(value).bit_length() * math.log10(2))}'
    if isinstance(value, float):
        if not math.isfinite(value) or abs(value) >= _PLAIN_BELOW:
            return f'{value:.6g}'
        return f'{value:.{decimals}f}' if decimals is not None else repr(value)
    try:
        text = repr(value)
    except ValueError:  # a list holding an int beyond int-to-str's digit limit
        return f'a {type(value).__name__} too long to show'
    if len(text) > _MAX_TEXT:
        return f'{text[:_MAX_TEXT - 12]}... ({len(text)} characters)'
    return text

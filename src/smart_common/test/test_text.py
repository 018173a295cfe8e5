"""smart_common.text.shown: the values refusals quote stay one short line."""

from __future__ import annotations

import math

import pytest

from smart_common.text import shown


@pytest.mark.parametrize(('value', 'decimals', 'text'), [
    (0.5, 3, '0.500'),
    (-0.5, None, '-0.5'),
    (1e308, 3, '1e+308'),
    (-1e308, None, '-1e+308'),
    (math.nan, 3, 'nan'),
    (-math.inf, None, '-inf'),
    (45, None, '45'),
    (10 ** 308, None, '1e+308'),
    (-(10 ** 400), None, '-~1e+400'),
    (10 ** 5000, None, '~1e+5000'),
    (True, None, 'True'),
    ('one', None, "'one'"),
], ids=lambda v: type(v).__name__)
def test_numbers_and_values_are_shown_compactly(value, decimals, text):
    assert shown(value, decimals) == text


def test_long_text_and_unprintable_lists_are_cut():
    long = shown('x' * 100_000)
    assert long.startswith("'xxx") and long.endswith('(100002 characters)') and len(long) < 80
    assert shown([10 ** 5000]) == 'a list too long to show'

"""YAML files as SMART's loaders read them: a key given twice refused, unknown keys named (no ROS).

The one YAML reader of the robots, arena, scenario, lab and parameters files::

    doc = load_strict(text)           # yaml.safe_load, but DuplicateKeyError for a key given twice
    doc = read_yaml(path)             # a file; ConfigError(file, field, reason): unreadable, not YAML, a duplicate
    yaml_reason(err)                  # a yaml.YAMLError in one line: "... (line 3, column 1)"
    unknown_field(key, known)         # "unknown field; expected one of a, b; did you mean b?"
    check_fields(file, m, known, '')  # ConfigError(file, 'where.key', unknown_field(...)) for a key not in known
    finite_number(value)              # an int or float a float holds finitely (not a bool, NaN, inf, 10^400)

PyYAML keeps the last of two equal keys, and a misspelt key (``lenght: 3``)
would leave its field at the default; both are refused here, naming the
file, the key and its line (or the keys that are known).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
import difflib
import math
import os
from pathlib import Path
from typing import Any

import yaml

from smart_common.exceptions import ConfigError, DuplicateKeyError

__all__ = ['check_fields', 'finite_number', 'load_strict', 'read_yaml', 'unknown_field', 'yaml_reason']

_MERGE_TAG = 'tag:yaml.org,2002:merge'


class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that refuses a mapping key given twice."""


def _unique_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    seen: dict[Any, int] = {}
    for key_node, _value in node.value:
        if key_node.tag == _MERGE_TAG:  # `<<: *base`: keys given explicitly override merged ones on purpose
            continue
        key = loader.construct_object(key_node, deep=deep)
        try:
            first = seen.get(key)
        except TypeError:  # an unhashable key: construct_mapping refuses it with its own message
            continue
        line = key_node.start_mark.line + 1
        if first is not None:
            raise DuplicateKeyError(key, line, first)
        seen[key] = line
    return loader.construct_mapping(node, deep=deep)


def _bounded_int(loader: _UniqueKeyLoader, node: yaml.ScalarNode) -> int:
    try:
        return loader.construct_yaml_int(node)
    except ValueError as err:  # beyond int-to-str's 4300 digits: a ValueError no caller of a YAML loader expects
        raise yaml.constructor.ConstructorError(
            None, None, f'an integer of {len(node.value)} characters is too long to read', node.start_mark) from err


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _unique_mapping)
_UniqueKeyLoader.add_constructor('tag:yaml.org,2002:int', _bounded_int)


def load_strict(text: str) -> Any:
    """``yaml.safe_load`` that refuses a key given twice (:class:`DuplicateKeyError` naming key and lines).

    Other YAML problems raise ``yaml.YAMLError`` (:func:`yaml_reason` says it in one line), also an
    integer too long for Python to read (``safe_load`` raises a bare ValueError there).
    """
    return yaml.load(text, Loader=_UniqueKeyLoader)  # a SafeLoader subclass: no arbitrary objects


def yaml_reason(err: yaml.YAMLError) -> str:
    """A YAML error in one line: the problem and where (``... (line 3, column 1)``)."""
    mark = getattr(err, 'problem_mark', None)
    problem = getattr(err, 'problem', None) or str(err).splitlines()[0]
    where = f' (line {mark.line + 1}, column {mark.column + 1})' if mark is not None else ''
    return f'{problem}{where}'


def read_yaml(path: str | os.PathLike) -> Any:
    """The parsed YAML of ``path``; ConfigError(file, field, reason) when it cannot be read or parsed.

    ``field`` is ``-`` for an unreadable file or bad YAML, and the key for a key given twice.
    """
    file = str(path)
    try:
        text = Path(path).read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(file, '-', f'cannot read: {getattr(err, "strerror", None) or err}') from err
    try:
        return load_strict(text)
    except DuplicateKeyError as err:
        raise ConfigError(file, str(err.key), f'duplicate key (line {err.line}; first on line {err.first_line}); '
                          'YAML would keep the last') from err
    except yaml.YAMLError as err:
        raise ConfigError(file, '-', f'not valid YAML: {yaml_reason(err)}') from err


def unknown_field(key: Any, known: Iterable[str]) -> str:
    """The reason refusing ``key``: the known fields, and the nearest of them when it looks like a typo."""
    known = list(known)
    close = difflib.get_close_matches(str(key), known, 1) if isinstance(key, str) else []
    hint = f'; did you mean {close[0]}?' if close else ''
    return f'unknown field; expected one of {", ".join(known)}{hint}'


def check_fields(file: str, mapping: Mapping, known: Iterable[str], where: str = '') -> None:
    """ConfigError(file, ``where.key``, reason) for the first key of ``mapping`` that is not in ``known``."""
    known = tuple(known)
    for key in mapping:
        if key not in known:
            field = f'{where}.{key}' if where and where != '-' else str(key)
            raise ConfigError(file, field, unknown_field(key, known))


def finite_number(value: Any) -> bool:
    """True for an int or float that is finite as a float: not a bool, NaN, ±inf or an integer beyond 1.8e308.

    (``math.isfinite`` raises OverflowError on a YAML integer of 309 digits or more.)
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False

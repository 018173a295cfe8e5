"""Parameter metadata on config dataclasses, without ROS: declared once, checked, rendered.

A node's parameters are the fields of a config dataclass; each field's
metadata (set with :func:`param`) holds its description, unit, range or
choices and whether it may change at run time. Everything else is derived
from it: the ROS descriptors (:mod:`smart_ros.params`), the value checks, the
docs table (:func:`render_table`, :func:`with_docs_table`) and the commented
parameters file (:func:`render_yaml`). This module never imports rclpy, so a
pure core can annotate its own config dataclass with it. Which nodes have which
config classes, docs page and parameters file is not known here (a lower
package must not name the upper ones): ``scripts/params_docs.py`` has that
list and checks or writes the files.

Example::

    @dataclass
    class CameraConfig:
        rate: float = param(30.0, 'frames per second', unit='1/s', range=(0.0, None), min_exclusive=True,
                            read_only=False)
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import MISSING, dataclass, field, fields, is_dataclass
import functools
import math
import re
import textwrap
import types
import typing
from typing import Any

META_KEY = 'smart_param'

#: Kinds of parameter values, as field annotations map to them.
SCALARS = {bool: 'bool', int: 'int', float: 'float', str: 'str'}
KIND_NAMES = {'bool': 'bool', 'int': 'int', 'float': 'float', 'str': 'string',
              'bool[]': 'bool array', 'int[]': 'int array', 'float[]': 'float array', 'str[]': 'string array'}


@dataclass(frozen=True)
class ParamMeta:
    """What :func:`param` records on a field."""

    description: str
    range: tuple[float | None, float | None] | None = None
    min_exclusive: bool = False
    choices: tuple[Any, ...] | None = None
    read_only: bool = True
    unit: str = ''
    check: Callable[[Any], str | None] | None = None
    example: str = ''


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: its name, value kind, default and metadata."""

    name: str
    kind: str  # 'bool', 'int', 'float', 'str' or one of them + '[]'
    container: type | None  # tuple or list for arrays, else None
    length: int | None  # fixed length of an array (tuple[int, int, int]), else None
    default: Any
    meta: ParamMeta

    @property
    def unset(self) -> bool:
        """An empty-array default: ROS cannot infer a type from it, so the parameter is declared unset."""
        return self.container is not None and len(self.default) == 0

    @property
    def description(self) -> str:
        return self.meta.description

    @property
    def read_only(self) -> bool:
        return self.meta.read_only


def param(default: Any, description: str, *, range: tuple[float | None, float | None] | None = None,
          min_exclusive: bool = False, choices: Iterable[Any] | None = None, read_only: bool = True,
          unit: str = '', check: Callable[[Any], str | None] | None = None, example: str = '') -> Any:
    """A dataclass field that is a ROS parameter.

    ``range``: inclusive (low, high), either end None for open; ``min_exclusive``
    makes the low end exclusive (``range=(0.0, None), min_exclusive=True`` = "> 0").
    ``choices``: the allowed values. ``read_only`` (default True): read once at
    start; False = may be set at run time. ``unit``: e.g. ``'s'``, ``'m'``.
    ``check``: ``value -> reason | None`` for what a range cannot say (the reason
    follows the parameter's name: ``'needs 8 numbers, got 2'``). ``example``: a
    value shown, commented out, in the parameters file for a parameter that is
    unset by default. Arrays (tuple or list annotations) take a tuple default.
    """
    if description.strip() != description or not description:
        raise ValueError(f'parameter description {description!r}: must be non-empty, without outer spaces')
    if range is not None and len(range) != 2:
        raise ValueError(f'range {range!r}: needs (low, high)')
    meta = ParamMeta(description, range, min_exclusive, tuple(choices) if choices is not None else None,
                     read_only, unit, check, example)
    if isinstance(default, list | tuple):
        return field(default_factory=lambda: type(default)(default), metadata={META_KEY: meta}) \
            if isinstance(default, list) else field(default=tuple(default), metadata={META_KEY: meta})
    return field(default=default, metadata={META_KEY: meta})


def _kind_of(name: str, hint: Any) -> tuple[str, type | None, int | None]:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if hint in SCALARS:
        return SCALARS[hint], None, None
    if origin in (tuple, list) and args:
        if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
            item, length = args[0], None
        elif origin is tuple:
            if len(set(args)) != 1:
                raise TypeError(f'parameter {name}: tuple items must all have one type, not {hint}')
            item, length = args[0], len(args)
        else:
            item, length = args[0], None
        if item in SCALARS:
            return SCALARS[item] + '[]', origin, length
    if origin in (typing.Union, types.UnionType):
        raise TypeError(f'parameter {name}: optional/union types are not ROS parameters ({hint})')
    raise TypeError(f'parameter {name}: type {hint} is not bool, int, float, str or a tuple/list of one of them')


@functools.cache
def specs(cls: type) -> tuple[ParamSpec, ...]:
    """The parameters of config dataclass ``cls``, in field order; TypeError for a field without :func:`param`."""
    if not is_dataclass(cls):
        raise TypeError(f'{cls!r} is not a dataclass')
    hints = typing.get_type_hints(cls)
    out = []
    for f in fields(cls):
        meta = f.metadata.get(META_KEY)
        if meta is None:
            raise TypeError(f'{cls.__name__}.{f.name}: not declared with smart_ros.param_spec.param()')
        kind, container, length = _kind_of(f.name, hints[f.name])
        default = f.default if f.default is not MISSING else f.default_factory()  # type: ignore[misc]
        spec = ParamSpec(f.name, kind, container, length, default, meta)
        reason = check_value(spec, default)
        if reason is not None:
            raise TypeError(f'{cls.__name__}.{f.name}: its default is refused: {reason}')
        out.append(spec)
    return tuple(out)


def _num(v: float) -> str:
    return repr(v) if isinstance(v, float) else str(v)


def _short(v: float) -> str:
    return f'{v:g}' if isinstance(v, float) else str(v)


def _type_reason(spec: ParamSpec, value: Any) -> str | None:
    """Why ``value`` is not of the spec's kind, or None."""
    scalar = spec.kind.removesuffix('[]')

    def ok(v: Any) -> bool:
        if scalar == 'bool':
            return isinstance(v, bool)
        if scalar == 'int':
            return isinstance(v, int) and not isinstance(v, bool)
        if scalar == 'float':  # an integer is a number too (`rate: 30` in a YAML file)
            return isinstance(v, int | float) and not isinstance(v, bool)
        return isinstance(v, str)

    one, many = {'bool': ('true or false', 'booleans'), 'int': ('an integer', 'integers'),
                 'float': ('a number', 'numbers'), 'str': ('a string', 'strings')}[scalar]
    if spec.container is None:
        if not ok(value):
            return f'must be {one}, not {value!r}'
        items = [value]
    else:
        if not isinstance(value, list | tuple) or not all(ok(v) for v in value):
            return f'must be a list of {many}, not {value!r}'
        if spec.length is not None and len(value) != spec.length:
            return f'needs {spec.length} items, got {len(value)} ({list(value)!r})'
        items = list(value)
    if scalar == 'float' and not all(math.isfinite(v) for v in items):
        return f'must be finite, not {value!r}'
    return None


def _range_reason(spec: ParamSpec, value: float) -> str | None:
    lo, hi = spec.meta.range  # type: ignore[misc]
    low_ok = lo is None or (value > lo if spec.meta.min_exclusive else value >= lo)
    high_ok = hi is None or value <= hi
    if low_ok and high_ok:
        return None
    if lo is not None and hi is not None:
        if spec.meta.min_exclusive:
            return f'must be > {_num(lo)} and <= {_num(hi)}, not {_num(value)}'
        return f'must be {_num(lo)}-{_num(hi)}, not {_num(value)}'
    if lo is not None:
        if spec.meta.min_exclusive:
            return f'must be positive, not {_num(value)}' if lo == 0 else \
                f'must be more than {_num(lo)}, not {_num(value)}'
        return f'must be {_num(lo)} or more, not {_num(value)}'
    return f'must be {_num(hi)} or less, not {_num(value)}'  # type: ignore[arg-type]


def check_value(spec: ParamSpec, value: Any) -> str | None:
    """Why ``value`` is refused for ``spec`` (the reason starts with the parameter's name), or None."""
    if value is None and spec.unset:
        return None
    reason = _type_reason(spec, value)
    items = list(value) if spec.container is not None else [value]
    if reason is None and spec.meta.range is not None:
        for v in items:
            reason = _range_reason(spec, v)
            if reason is not None:
                break
    if reason is None and spec.meta.choices is not None:
        bad = [v for v in items if v not in spec.meta.choices]
        if bad:
            reason = f'must be one of {", ".join(map(repr, spec.meta.choices))}, not {bad[0]!r}'
    if reason is None and spec.meta.check is not None:
        reason = spec.meta.check(value)
    return None if reason is None else f'{spec.name} {reason}'


def convert(spec: ParamSpec, value: Any) -> Any:
    """A checked ROS value as the config field holds it (float for an integer, tuple for an array)."""
    if value is None and spec.unset:
        return spec.default
    if spec.container is not None:
        if spec.kind == 'float[]':
            return spec.container(float(v) for v in value)
        return spec.container(value)
    return float(value) if spec.kind == 'float' else value


def validate(config: Any) -> list[str]:
    """The reasons every field of a config dataclass instance is refused (empty when all are fine)."""
    out = []
    for s in specs(type(config)):
        reason = check_value(s, getattr(config, s.name))
        if reason is not None:
            out.append(reason)
    return out


# ---------------------------------------------------------------- docs and parameters files

def constraint_text(spec: ParamSpec) -> str:
    """The range or choices in words, e.g. ``> 0``, ``0–65535``, ``dark, hsv``."""
    parts = []
    if spec.meta.range is not None:
        lo, hi = spec.meta.range
        if lo is not None and hi is not None:
            parts.append(f'({_short(lo)}, {_short(hi)}]' if spec.meta.min_exclusive else f'{_short(lo)}–{_short(hi)}')
        elif lo is not None:
            parts.append(f'> {_short(lo)}' if spec.meta.min_exclusive else f'≥ {_short(lo)}')
        elif hi is not None:
            parts.append(f'≤ {_short(hi)}')
    if spec.meta.choices is not None:
        parts.append(', '.join(str(c) for c in spec.meta.choices))
    if spec.length is not None:
        parts.append(f'{spec.length} items')
    return '; '.join(parts)


def yaml_value(value: Any) -> str:
    """``value`` in the YAML flow style the parameters files use."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        plain = (value and value.strip() == value and value[0] not in '-?:,[]{}#&*!|>\'"%@`'
                 and ': ' not in value and ' #' not in value and not value.endswith(':')
                 and value.lower() not in ('true', 'false', 'yes', 'no', 'on', 'off', 'null', '~'))
        if plain:
            try:
                float(value)
            except ValueError:
                return value
        return "'" + value.replace("'", "''") + "'"
    if isinstance(value, list | tuple):
        return '[' + ', '.join(yaml_value(v) for v in value) + ']'
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _cell(text: str) -> str:
    return text.replace('|', '\\|').replace('\n', ' ')


def render_table(*classes: type) -> str:
    """The markdown parameter table of one node (its config dataclasses in order)."""
    lines = ['| parameter | type | default | unit | allowed | set at run time | meaning |',
             '|---|---|---|---|---|---|---|']
    for cls in classes:
        for s in specs(cls):
            default = 'unset' if s.unset else f'`{yaml_value(s.default)}`'
            lines.append(f'| `{s.name}` | {KIND_NAMES[s.kind]} | {_cell(default)} | {s.meta.unit} | '
                         f'{_cell(constraint_text(s))} | {"no" if s.read_only else "yes"} | '
                         f'{_cell(s.description)} |')
    return '\n'.join(lines) + '\n'


def _comment(spec: ParamSpec) -> str:
    extra = [x for x in (spec.meta.unit, constraint_text(spec)) if x]
    if not spec.read_only:
        extra.append('run time')
    return spec.description + (f' [{"; ".join(extra)}]' if extra else '')


#: The command that writes the docs tables and the parameters files (the generated files name it).
WRITE_DOCS_COMMAND = 'python scripts/params_docs.py --write-docs'


def with_docs_table(text: str, node: str, table: str) -> str:
    """``text`` (a docs page) with ``table`` between its ``<!-- params:NODE -->`` and ``<!-- /params -->``."""
    pattern = re.compile(rf'(<!-- params:{re.escape(node)} -->\n)(.*?)(<!-- /params -->)', re.DOTALL)
    if pattern.search(text) is None:
        raise ValueError(f'no <!-- params:{node} --> ... <!-- /params --> markers')
    return pattern.sub(lambda m: m.group(1) + table + m.group(3), text, count=1)


def render_yaml(node: str, classes: Iterable[type], values: Mapping[str, Any], header: str) -> str:
    """The parameters file of ``node``: every parameter with its description as a comment.

    ``values`` are the file's own values (a missing one is written with the default);
    an unset parameter without a value is written commented out, with its example.
    """
    lines = [f'# {line}'.rstrip() for line in header.splitlines()]
    lines += [f'# Comments generated from the config dataclasses: {WRITE_DOCS_COMMAND}',
              f'{node}:', '  ros__parameters:']
    for cls in classes:
        for s in specs(cls):
            lines += textwrap.wrap(_comment(s), 110, initial_indent='    # ', subsequent_indent='    # ',
                                   break_on_hyphens=False, break_long_words=False)
            if s.name in values:
                lines.append(f'    {s.name}: {yaml_value(values[s.name])}')
            elif s.unset:
                lines.append(f'    # {s.name}: {s.meta.example or "[]"}')
            else:
                lines.append(f'    {s.name}: {yaml_value(s.default)}')
    return '\n'.join(lines) + '\n'


def check_file_values(node: str, classes: Iterable[type], doc: Any) -> list[str]:
    """What is wrong with a loaded parameters file (``{node: {ros__parameters: {...}}}``): unknown,
    missing or refused keys. Unset-by-default parameters may be left out."""
    try:
        values = doc[node]['ros__parameters']
    except (KeyError, TypeError):
        return [f'no {node}: ros__parameters: section']
    all_specs = [s for cls in classes for s in specs(cls)]
    known = {s.name: s for s in all_specs}
    problems = [f'unknown parameter {k}' for k in values if k not in known]
    for s in all_specs:
        if s.name not in values:
            if not s.unset:
                problems.append(f'{s.name} missing')
            continue
        reason = check_value(s, values[s.name])
        if reason is not None:
            problems.append(reason)
    return problems

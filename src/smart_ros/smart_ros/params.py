"""ROS parameters declared from a config dataclass: the one way the SMART nodes take parameters.

Each field of the dataclass (annotated with :func:`param`) becomes a parameter
with a ``ParameterDescriptor`` (description, type, range, read-only). Values
come from parameters files and ``-p`` overrides, are checked once at start
(a bad one raises :class:`ParameterError` naming node, parameter, value and
reason; each node's ``main`` logs it and exits), and later changes go through
one ``add_on_set_parameters_callback`` that refuses read-only or bad values
with the reason and applies the accepted ones to the config.

A value given for a parameter the node never declared (a typo in a parameters
file or a ``-p``) is refused by :func:`refuse_unknown_parameters`, which
:func:`smart_ros.node_main.run_node` calls once the node is made (so a node
with two config classes, declared one after the other, is checked against both).

The docs tables and the commented parameters files are generated from the
dataclasses by ``scripts/params_docs.py`` (``--check`` lists drift).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
import difflib
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from smart_ros.param_spec import (
    KIND_NAMES,
    ParamSpec,
    check_value,
    constraint_text,
    convert,
    param,
    render_table,
    render_yaml,
    specs,
    validate,
)

__all__ = ['ParameterError', 'declare_config', 'descriptor_of', 'param', 'refuse_unknown_parameters',
           'render_table', 'render_yaml', 'specs', 'validate']

_ARRAY_TYPES = {'bool[]': Parameter.Type.BOOL_ARRAY, 'int[]': Parameter.Type.INTEGER_ARRAY,
                'float[]': Parameter.Type.DOUBLE_ARRAY, 'str[]': Parameter.Type.STRING_ARRAY}
_TYPES = {'bool': Parameter.Type.BOOL, 'int': Parameter.Type.INTEGER, 'float': Parameter.Type.DOUBLE,
          'str': Parameter.Type.STRING, **_ARRAY_TYPES}

#: ``on_change(new_config, changed_names) -> reason | None``: None accepts, a reason refuses.
OnChange = Callable[[Any, frozenset[str]], str | None]


class ParameterError(InvalidParameterValueException):
    """A parameter value refused at start: names the node, the parameter, the value and the reason."""

    UNKNOWN = object()  # the value rclpy refused before we saw it (its reason quotes it)

    def __init__(self, node: str, name: str, value: Any, reason: str) -> None:
        shown = '' if value is self.UNKNOWN else f' = {value!r}'
        Exception.__init__(self, f'node {node}: parameter {name}{shown} refused: {reason}')
        self.node, self.name, self.value, self.reason = node, name, value, reason


def descriptor_of(spec: ParamSpec) -> ParameterDescriptor:
    """The ROS descriptor of one parameter.

    Float parameters are dynamically typed so ``rate: 30`` (an integer) is accepted as 30.0; their
    type is checked by the set callback instead.
    """
    d = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
    constraints = [x for x in (spec.meta.unit and f'unit: {spec.meta.unit}', constraint_text(spec)) if x]
    d.additional_constraints = '; '.join(constraints)
    if spec.kind == 'float':
        d.dynamic_typing = True
    else:
        d.type = _TYPES[spec.kind].value
    # A closed range goes into the descriptor (rclpy refuses outside it); an open one (``> 0``) is
    # only in additional_constraints and checked by the set callback, which says it in words.
    closed = spec.meta.range is not None and None not in spec.meta.range
    if closed and spec.kind == 'int':
        lo, hi = spec.meta.range  # type: ignore[misc]
        d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=0)]
    elif closed and spec.kind == 'float':
        lo, hi = spec.meta.range  # type: ignore[misc]
        d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    return d


def _declare_one(node: Node, spec: ParamSpec) -> Any:
    """Declare ``spec`` on ``node``, check its value (override or default); the value as the config holds it."""
    name = node.get_name()
    if spec.unset:  # no type to infer from []: declared typed, read-only from the start, and unset
        try:
            value = node.declare_parameter(spec.name, _ARRAY_TYPES[spec.kind], descriptor_of(spec)).value
        except (InvalidParameterValueException, InvalidParameterTypeException) as err:
            raise ParameterError(name, spec.name, ParameterError.UNKNOWN,
                                 f'{spec.name} must be a {KIND_NAMES[spec.kind]} ({err})') from err
    else:
        default = list(spec.default) if spec.container is not None else spec.default
        # Declared loosely first, so a bad value is refused below with our reason rather than rclpy's,
        # then given its real descriptor (type, range, read-only).
        value = node.declare_parameter(spec.name, default, ParameterDescriptor(
            description=spec.description, dynamic_typing=True)).value
    reason = check_value(spec, value)
    if reason is not None:
        raise ParameterError(name, spec.name, value, reason)
    if not spec.unset:
        node.set_descriptor(spec.name, descriptor_of(spec))
    return convert(spec, value)


def refuse_unknown_parameters(node: Node) -> None:
    """Refuse a value (parameters file or ``-p``) for a name the node never declared: a typo.

    Call once every parameter is declared (``run_node`` does, after making the node). ROS's own
    ``qos_overrides.*`` pass (declared only where a publisher allows them).
    """
    overrides = getattr(node, '_parameter_overrides', {}) or {}
    unknown = sorted(k for k in overrides if not node.has_parameter(k) and not k.startswith('qos_overrides.'))
    if unknown:
        known = [name for name in node.get_parameters_by_prefix('') if not name.startswith('qos_overrides.')]
        close = {k: difflib.get_close_matches(k, known, 1) for k in unknown}
        hint = '; '.join(f'{k}: did you mean {m[0]}?' for k, m in close.items() if m)
        raise ParameterError(node.get_name(), unknown[0], ParameterError.UNKNOWN,
                             f'unknown parameter(s) {", ".join(unknown)} (from a parameters file or -p)'
                             + (f'; {hint}' if hint else ''))


def declare_config(node: Node, cls: type, on_change: OnChange | None = None) -> Any:
    """Declare every field of config dataclass ``cls`` as a parameter of ``node``; the config instance.

    Values are checked (type, range, choices, the field's own check) and the instance is built
    (so its ``__post_init__`` may refuse combinations; its exception propagates). A set callback
    then refuses read-only or bad values with the reason; an accepted change builds the new config
    with ``dataclasses.replace`` (its refusal is the reason), asks ``on_change(new, names)``
    (a returned reason refuses), then assigns the fields on the returned instance, or, for a frozen
    dataclass, keeps the new instance for the next change (``on_change`` must store it).
    """
    all_specs = specs(cls)
    frozen = cls.__dataclass_params__.frozen  # type: ignore[attr-defined]
    dynamic = [s.name for s in all_specs if not s.read_only]
    if frozen and dynamic and on_change is None:
        raise TypeError(f'{cls.__name__} is frozen: its run-time parameters {dynamic} need an on_change hook')
    by_name = {s.name: s for s in all_specs}
    config = cls(**{s.name: _declare_one(node, s) for s in all_specs})
    state = {'config': config}

    def callback(params: list[Parameter]) -> SetParametersResult:
        mine = [p for p in params if p.name in by_name]
        if not mine:
            return SetParametersResult(successful=True)
        changes = {}
        for p in mine:
            spec = by_name[p.name]
            if spec.read_only:  # rclpy refuses these first (descriptor); kept for descriptors set elsewhere
                return SetParametersResult(successful=False, reason=f'{p.name} is read-only: read once at start')
            reason = check_value(spec, p.value)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
            changes[p.name] = convert(spec, p.value)
        current = state['config']
        try:
            new = replace(current, **changes)
        except Exception as err:  # the dataclass's own validation: its message is the reason
            return SetParametersResult(successful=False, reason=str(err))
        if on_change is not None:
            reason = on_change(new, frozenset(changes))
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        if frozen:
            state['config'] = new
        else:
            for key, value in changes.items():
                setattr(current, key, value)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(callback)
    return config

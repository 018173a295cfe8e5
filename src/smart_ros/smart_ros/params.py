"""ROS parameters declared from a config dataclass: the one way the SMART nodes take parameters.

Each field of the dataclass (annotated with :func:`param`) becomes a parameter
with a ``ParameterDescriptor`` (description, type, range, read-only). Values
come from parameters files and ``-p`` overrides, are checked once at start
(a bad one raises :class:`ParameterError` naming node, parameter, value and
reason; each node's ``main`` logs it and exits), and later changes go through
one ``add_on_set_parameters_callback`` that refuses read-only or bad values
with the reason and applies the accepted ones to the config.

``python -m smart_ros.params --check`` compares the docs tables and the
commented parameters files in ``config/`` with the dataclasses;
``--write-docs`` rewrites them.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass, is_dataclass, replace
import difflib
import importlib
from pathlib import Path
import re
import sys
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from smart_ros.param_spec import (
    KIND_NAMES,
    ParamSpec,
    check_file_values,
    check_value,
    constraint_text,
    convert,
    param,
    render_table,
    render_yaml,
    specs,
    validate,
)

__all__ = ['NODES', 'NodeParams', 'ParameterError', 'declare_config', 'descriptor_of', 'param', 'render_table',
           'render_yaml', 'specs', 'validate']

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


_ROS_PARAMETERS = frozenset({'use_sim_time', 'start_type_description_service'})


def _refuse_unknown_overrides(node: Node, cls: type) -> None:
    """A value from a parameters file or ``-p`` for a name no config of this node has (a typo): refused.

    Only for the nodes of :data:`NODES` (their full list of config classes is known), once the
    last of their classes is declared.
    """
    name = node.get_name()
    entry = next((e for e in NODES if e.node == name), None)
    if entry is None:
        return
    classes = entry.config_classes()
    if cls is not classes[-1]:
        return
    known = {s.name for c in classes for s in specs(c)}
    overrides = getattr(node, '_parameter_overrides', {}) or {}
    unknown = sorted(k for k in overrides
                     if k not in known and k not in _ROS_PARAMETERS and not k.startswith('qos_overrides.'))
    if unknown:
        close = {k: difflib.get_close_matches(k, known, 1) for k in unknown}
        hint = '; '.join(f'{k}: did you mean {m[0]}?' for k, m in close.items() if m)
        raise ParameterError(name, unknown[0], ParameterError.UNKNOWN,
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
    _refuse_unknown_overrides(node, cls)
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


# ---------------------------------------------------------------- docs and parameters files

@dataclass(frozen=True)
class NodeParams:
    """Where one node's parameters are declared and documented."""

    node: str
    classes: tuple[str, ...]  # 'module:Class', in declaration order
    doc: str  # docs page with the <!-- params:NODE --> table
    yaml: str  # the shipped parameters file
    header: str  # first comment lines of the parameters file

    def config_classes(self) -> tuple[type, ...]:
        out = []
        for ref in self.classes:
            module, name = ref.split(':')
            cls = getattr(importlib.import_module(module), name)
            if not is_dataclass(cls):
                raise TypeError(f'{ref} is not a dataclass')
            out.append(cls)
        return tuple(out)


NODES: tuple[NodeParams, ...] = (
    NodeParams('camera', ('smart_camera.camera_node:CameraConfig',), 'docs/vision.md', 'config/camera.yaml',
               'Default parameters of the camera node (smart_camera); see docs/vision.md.'),
    NodeParams('vision', ('smart_vision.vision_node:VisionNodeConfig',), 'docs/vision.md', 'config/vision.yaml',
               'Default parameters of the vision node (smart_vision); see docs/vision.md.'),
    NodeParams('planner', ('smart_planner.planner_node:PlannerNodeConfig',), 'docs/planner.md',
               'config/planner.yaml', 'Parameters of the planner node (smart_planner); see docs/planner.md.'),
    NodeParams('supervisor', ('smart_control.supervisor_node:SupervisorNodeConfig',
                              'smart_control.supervisor.config:SupervisorConfig'), 'docs/supervisor.md',
               'config/supervisor.yaml', 'Parameters of the supervisor node (smart_control); see docs/supervisor.md.'),
    NodeParams('bt_bridge', ('smart_bt_bridge.bridge_node:BridgeConfig',), 'docs/bt_bridge.md',
               'config/bt_bridge.yaml', 'Parameters of the bt_bridge node (smart_bt_bridge); see docs/bt_bridge.md.'),
    NodeParams('gateway', ('smart_gateway.gateway_node:GatewayConfig',), 'docs/gateway.md', 'config/gateway.yaml',
               'Default parameters of the legacy TCP gateway (smart_gateway `gateway`); see docs/gateway.md.'),
    NodeParams('dashboard', ('smart_dashboard.dashboard_node:DashboardConfig',), 'docs/dashboard.md',
               'config/dashboard.yaml',
               "Parameters of the dashboard node (the operator's web page); see docs/dashboard.md."),
)


def _marker_re(node: str) -> re.Pattern[str]:
    return re.compile(rf'(<!-- params:{re.escape(node)} -->\n)(.*?)(<!-- /params -->)', re.DOTALL)


def docs_table(text: str, node: str) -> str | None:
    """The table between ``<!-- params:NODE -->`` and ``<!-- /params -->`` of a docs page, or None."""
    m = _marker_re(node).search(text)
    return None if m is None else m.group(2)


def _with_table(text: str, node: str, table: str) -> str:
    pattern = _marker_re(node)
    if pattern.search(text) is None:
        raise ValueError(f'no <!-- params:{node} --> ... <!-- /params --> markers')
    return pattern.sub(lambda m: m.group(1) + table + m.group(3), text, count=1)


def file_values(root: Path, entry: NodeParams) -> dict[str, Any]:
    """The values of ``entry``'s shipped parameters file."""
    import yaml

    loaded = yaml.safe_load((root / entry.yaml).read_text()) or {}
    return (loaded.get(entry.node) or {}).get('ros__parameters') or {}


def expected_texts(root: Path) -> dict[Path, str]:
    """Every docs page and parameters file of :data:`NODES` as it should read (the files' values kept)."""
    texts: dict[Path, str] = {}
    for entry in NODES:
        classes = entry.config_classes()
        doc = root / entry.doc
        texts[doc] = _with_table(texts.get(doc) or doc.read_text(), entry.node, render_table(*classes))
        texts[root / entry.yaml] = render_yaml(entry.node, classes, file_values(root, entry), entry.header)
    return texts


def _find_root() -> Path:
    for root in [Path.cwd(), *Path(__file__).resolve().parents]:
        if (root / 'config').is_dir() and (root / 'src').is_dir() and (root / 'docs').is_dir():
            return root
    raise SystemExit('smart_ros.params: no repository (config/, src/, docs/) here or above; pass --root')


def main(argv: list[str] | None = None) -> int:
    """``--check``: exit 1 naming every drifted file; ``--write-docs``: rewrite them."""
    ap = argparse.ArgumentParser(prog='python -m smart_ros.params', description=__doc__.split('\n\n')[0])
    mode = ap.add_mutually_exclusive_group(required=True)
    mode.add_argument('--check', action='store_true', help='report docs tables and parameters files that drifted')
    mode.add_argument('--write-docs', action='store_true', help='rewrite the docs tables and parameters files')
    ap.add_argument('--root', type=Path, help='repository root (default: found from here)')
    args = ap.parse_args(argv)
    root = args.root or _find_root()
    import yaml

    expected = expected_texts(root)
    problems = []
    for entry in NODES:
        doc = yaml.safe_load((root / entry.yaml).read_text())
        problems += [f'{entry.yaml}: {p}' for p in check_file_values(entry.node, entry.config_classes(), doc)]
    drifted = [p for p, text in expected.items() if p.read_text() != text]
    if args.write_docs:
        for p in drifted:
            p.write_text(expected[p])
            sys.stdout.write(f'wrote {p.relative_to(root)}\n')
    else:
        problems += [f'{p.relative_to(root)}: differs from the config dataclasses' for p in drifted]
    for line in problems:
        sys.stdout.write(line + '\n')
    return 1 if problems else 0


if __name__ == '__main__':
    raise SystemExit(main())

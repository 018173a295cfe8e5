#!/usr/bin/env python3
"""The nodes' parameters docs: which node has which config classes, docs table and parameters file.

The descriptions live only in the nodes' config dataclasses (``smart_ros.param_spec.param``);
the docs tables (between ``<!-- params:NODE -->`` and ``<!-- /params -->``) and the commented
parameters files in ``config/`` are generated from them:

    python scripts/params_docs.py --check        # exit 1 and name every file that drifted
    python scripts/params_docs.py --write-docs   # rewrite them (the files' own values are kept)

The list of nodes (:data:`NODES`) lives here, above every package, because it names them all:
``smart_ros`` (which every node uses) must not know the packages that use it.
``test/test_params_drift.py`` runs the same check in the suite. The config classes are imported
from the source tree (``src/<package>``), not from an installed copy that may be older.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, is_dataclass
import importlib
from pathlib import Path
import sys
from typing import Any

ROOT = Path(__file__).resolve().parent.parent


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
    NodeParams('recorder', ('smart_record.recorder_node:RecorderNodeConfig',), 'docs/recording.md',
               'config/recorder.yaml', 'Parameters of the recorder node (smart_record); see docs/recording.md.'),
    NodeParams('replay', ('smart_record.replay_node:ReplayConfig',), 'docs/recording.md', 'config/replay.yaml',
               'Parameters of the replay node (smart_record); see docs/recording.md.'),
    NodeParams('foxglove', ('smart_record.foxglove_node:FoxgloveConfig',), 'docs/recording.md',
               'config/foxglove.yaml',
               'Parameters of the Foxglove live-view node (smart_record); see docs/recording.md.'),
)


def use_source_tree(root: Path = ROOT) -> None:
    """Put every ``src/<package>`` first on ``sys.path``: the dataclasses as they are in this checkout."""
    for pkg in sorted((root / 'src').iterdir(), reverse=True):
        if (pkg / 'setup.py').is_file() and str(pkg) not in sys.path:
            sys.path.insert(0, str(pkg))


def file_values(root: Path, entry: NodeParams) -> dict[str, Any]:
    """The values of ``entry``'s shipped parameters file."""
    import yaml

    path = root / entry.yaml
    if not path.is_file():  # a node's first file: --write-docs writes it with the defaults
        return {}
    loaded = yaml.safe_load(path.read_text()) or {}
    return (loaded.get(entry.node) or {}).get('ros__parameters') or {}


def expected_texts(root: Path) -> dict[Path, str]:
    """Every docs page and parameters file of :data:`NODES` as it should read (the files' values kept)."""
    from smart_ros.param_spec import render_table, render_yaml, with_docs_table

    texts: dict[Path, str] = {}
    for entry in NODES:
        classes = entry.config_classes()
        doc = root / entry.doc
        texts[doc] = with_docs_table(texts.get(doc) or doc.read_text(), entry.node, render_table(*classes))
        texts[root / entry.yaml] = render_yaml(entry.node, classes, file_values(root, entry), entry.header)
    return texts


def problems(root: Path) -> list[str]:
    """The shipped parameters files' unknown, missing or refused values."""
    import yaml

    from smart_ros.param_spec import check_file_values

    out = []
    for entry in NODES:
        path = root / entry.yaml
        if not path.is_file():
            out.append(f'{entry.yaml}: missing (--write-docs writes it)')
            continue
        doc = yaml.safe_load(path.read_text())
        out += [f'{entry.yaml}: {p}' for p in check_file_values(entry.node, entry.config_classes(), doc)]
    return out


def main(argv: list[str] | None = None) -> int:
    """``--check``: exit 1 naming every drifted file; ``--write-docs``: rewrite them."""
    ap = argparse.ArgumentParser(prog='scripts/params_docs.py', description=__doc__.split('\n\n')[0])
    mode = ap.add_mutually_exclusive_group(required=True)
    mode.add_argument('--check', action='store_true', help='report docs tables and parameters files that drifted')
    mode.add_argument('--write-docs', action='store_true', help='rewrite the docs tables and parameters files')
    ap.add_argument('--root', type=Path, default=ROOT, help='repository root (default: this checkout)')
    args = ap.parse_args(argv)
    use_source_tree()
    expected = expected_texts(args.root)
    drifted = [p for p, text in expected.items() if not p.is_file() or p.read_text() != text]
    if args.write_docs:
        for p in drifted:
            p.write_text(expected[p])
            sys.stdout.write(f'wrote {p.relative_to(args.root)}\n')
    found = problems(args.root)
    if not args.write_docs:
        found += [f'{p.relative_to(args.root)}: differs from the config dataclasses' for p in drifted]
    for line in found:
        sys.stdout.write(line + '\n')
    return 1 if found else 0


if __name__ == '__main__':
    raise SystemExit(main())

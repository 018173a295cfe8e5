"""A node's ``--ros-args --params-file FILE``, checked before rcl reads it: one clear line, not a traceback.

rcl parses the parameters files inside ``rclpy.init``; a file cut short ends the
node there with an ``RCLError`` traceback whose text points into rcl's sources,
and a key given twice is taken silently (the last wins). :func:`init` reads each
file first (``smart_common.yamlfile.load_strict``: PyYAML, refusing duplicate
keys), and turns what rcl still refuses into the same kind of line: ``node
planner: cannot start: parameters file bad.yaml: not valid YAML: ... (line 3,
column 1)``, exit code 2.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
import re
import sys

import yaml

from smart_common.exceptions import DuplicateKeyError
from smart_common.yamlfile import load_strict, yaml_reason
from smart_ros.exceptions import ParamsFileError

__all__ = ['check_params_file', 'init', 'params_files']

#: The exit code of a node that cannot start because of its configuration (as the nodes' ``main``).
EXIT_CONFIG = 2


def params_files(argv: Sequence[str]) -> list[str]:
    """The files named by ``--params-file`` in ``argv`` (inside ``--ros-args``, as rcl reads them)."""
    files, inside = [], False
    for i, arg in enumerate(argv):
        if arg == '--ros-args':
            inside = True
        elif arg == '--':
            inside = False
        elif inside and arg == '--params-file' and i + 1 < len(argv):
            files.append(argv[i + 1])
    return files


def check_params_file(path: str) -> None:
    """Raise :class:`ParamsFileError` naming ``path`` and the reason when rcl could not use the file well."""
    try:
        text = Path(path).read_text()
    except (OSError, UnicodeDecodeError) as err:
        raise ParamsFileError(f'parameters file {path}: cannot read: {getattr(err, "strerror", None) or err}') from err
    try:
        doc = load_strict(text)
    except DuplicateKeyError as err:
        raise ParamsFileError(f'parameters file {path}: {err}') from err
    except yaml.YAMLError as err:
        raise ParamsFileError(f'parameters file {path}: not valid YAML: {yaml_reason(err)}') from err
    if not isinstance(doc, dict) or not all(isinstance(v, dict) for v in doc.values()):
        raise ParamsFileError(f'parameters file {path}: expected "NODE_NAME: ros__parameters: NAME: VALUE" '
                              f'mappings, got {type(doc).__name__ if not isinstance(doc, dict) else "a non-mapping"}')


def _rcl_reason(err: Exception) -> str:
    """rcl's refusal without its source locations (``, at /project/src/parse.c:782``)."""
    text = re.sub(r',? at /\S+:\d+', '', str(err))
    return text.removeprefix('failed to initialize rcl: ')


def init(args: list[str] | None, node: str, **init_options) -> None:
    """``rclpy.init(args=args, **init_options)`` for a node's ``main``; a bad parameters file ends the process
    (exit 2) in one line.

    The line goes to the node's logger as FATAL, as the nodes' other start-up refusals.
    ``init_options`` go to ``rclpy.init`` (e.g. ``signal_handler_options``).
    """
    import rclpy

    argv = sys.argv if args is None else args
    try:
        for path in params_files(argv):
            check_params_file(path)
    except ParamsFileError as err:
        _fatal(node, str(err))
    try:
        rclpy.init(args=args, **init_options)
    except RuntimeError as err:  # rclpy's RCLError: what rcl refused that PyYAML took
        if 'params file' not in str(err):
            raise
        _fatal(node, _rcl_reason(err))


def _fatal(node: str, reason: str) -> None:
    import rclpy.logging

    rclpy.logging.get_logger(node).fatal(f'cannot start: {reason}')
    raise SystemExit(EXIT_CONFIG)

"""The ``smart record | replay | report`` verbs (hooked into the ``smart`` command by smart_control).

::

    smart record DIR [--images none|jpeg|raw] [--image-rate HZ] [--topics REGEX]   until Ctrl-C
    smart record --reindex DIR        make a recording whole after a crash (as ros2 bag reindex)
    smart replay DIR [--rate R] [--start S] [--topics T ...]
    smart report DIR [--out FOLDER]   PNGs, JSON and text summary beside the recording

``record`` and ``replay`` run the ``recorder`` and ``replay`` nodes in the
foreground (the same executables ``scripts/run.sh --record/--replay``
starts); ``report`` needs no ROS at all.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
import json
import os
from pathlib import Path
import shutil

from smart_common import topics
from smart_record.exceptions import RecordError

COMMANDS = ('record', 'replay', 'report')
EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2


def add_parsers(sub) -> None:
    """Add the three verbs to the ``smart`` command's subparsers."""
    p = sub.add_parser('record', help='record the graph into a rosbag2 folder (MCAP) until Ctrl-C')
    p.add_argument('dir', help='the recording folder to create (must not exist)')
    p.add_argument('--images', choices=('none', 'jpeg', 'raw'), default='jpeg',
                   help='camera images: none, JPEG CompressedImage (default), or raw Image (2.7 MB each)')
    p.add_argument('--image-rate', type=float, default=0.0, metavar='HZ', help='images per second (0 = all)')
    p.add_argument('--jpeg-quality', type=int, default=90)
    p.add_argument('--topics', default=None, metavar='REGEX', help='topics to record (default /smart/* and '
                                                                   '/diagnostics)')
    p.add_argument('--reindex', action='store_true', help='make the crashed recording DIR readable again')

    p = sub.add_parser('replay', help='publish a recording again with its timing')
    p.add_argument('dir', help='the recording folder')
    p.add_argument('--rate', type=float, default=1.0, help='speed (default 1 = as recorded)')
    p.add_argument('--start', type=float, default=0.0, metavar='S', help='start S seconds into the recording')
    p.add_argument('--topics', nargs='+', default=None, help='topics to publish (default all); '
                   f'{topics.IMAGE} replays a JPEG recording as images')

    p = sub.add_parser('report', help="write a recording's trajectory plot, distance plot and summary")
    p.add_argument('dir', help='the recording folder')
    p.add_argument('--out', default=None, help='folder for the report files (default: beside the recording)')
    p.add_argument('--json', action='store_true', help='print the JSON summary instead of the text')


def _exec(argv: list[str]) -> int:
    exe = shutil.which(argv[0])
    if exe is None:
        raise RecordError(f'{argv[0]} is not on PATH: run scripts/setup.sh and source scripts/env.sh')
    os.execv(exe, [exe, *argv[1:]])
    return EXIT_FAILED  # not reached


def run(args: argparse.Namespace, out: Callable[[str], None], exec_: Callable[[list[str]], int] = _exec) -> int:
    """Carry out one verb; ``exec_`` replaces this process with a node (a test passes its own)."""
    from smart_record import bag
    from smart_record.report import summary_text, write_report

    try:
        if args.command == 'record':
            if args.reindex:
                counts = bag.reindex(args.dir)
                out(f'{args.dir}: {sum(counts.values())} messages on {len(counts)} topics, complete')
                return EXIT_OK
            argv = ['recorder', '--ros-args', '-p', f'output:={Path(args.dir).resolve()}',
                    '-p', f'images:={args.images}', '-p', f'image_rate:={args.image_rate}',
                    '-p', f'jpeg_quality:={args.jpeg_quality}', '-p', 'exit_on_error:=true']
            if args.topics:
                argv += ['-p', f'include:={args.topics}']
            if Path(args.dir).exists():
                raise RecordError(f'{args.dir} exists already: a recording is never overwritten')
            return exec_(argv)
        if args.command == 'replay':
            bag.topic_table(args.dir)  # a clear error here rather than in the node
            argv = ['replay', '--ros-args', '-p', f'bag:={Path(args.dir).resolve()}', '-p', f'rate:={args.rate}',
                    '-p', f'start:={args.start}']
            if args.topics:
                argv += ['-p', f'topics:=[{",".join(args.topics)}]']
            return exec_(argv)
        if args.command == 'report':
            files = write_report(args.dir, args.out)
            summary = json.loads(files['json'].read_text())
            out(json.dumps(summary, indent=2) if args.json else summary_text(summary).rstrip())
            for kind, path in files.items():
                out(f'{kind:>8}: {path}')
            return EXIT_OK
    except RecordError as err:
        out(f'smart {args.command}: {err}')
        return EXIT_FAILED
    raise ValueError(f'unknown command {args.command}')

"""``smart-petri``: check, draw and simulate P/T nets stored as PNML.

Commands::

    smart-petri check NET.pnml [--json] [--time-limit S] [--explore] [--max-states N]
    smart-petri draw NET.pnml -o net.svg [--marking p=1,q=2]
    smart-petri simulate NET.pnml --steps N [--seed S] [--json]

Exit status: 0 when the check passes (a sound WF-net, or a bounded and live
net that is not a WF-net; for draw/simulate: done), 1 when the file is read
fine but the net fails a property or it is not decided within the time
limit (or a picture cannot be made because Graphviz is missing), 2 on bad input (unreadable or refused PNML, bad
arguments).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import json
import random
import sys
from typing import TYPE_CHECKING, TextIO

from .dot import render
from .exceptions import GraphvizMissingError, PetriError, PnmlError
from .helper import StructureHelper
from .limits import DEFAULT_MAX_STATES, DEFAULT_TIME_LIMIT
from .net import Marking, PetriNet
from .pnml import load_pnml
from .workflow import check_workflow

if TYPE_CHECKING:
    from .analysis import NetReport

#: Default time limit of ``check --explore`` (seconds): the whole state space of 10^6 markings takes a few.
EXPLORE_TIME_LIMIT = 120.0

EXIT_OK = 0
EXIT_FAILS = 1
EXIT_BAD_INPUT = 2


def _yes(value: bool | None) -> str:
    return 'unknown' if value is None else ('yes' if value else 'no')


def format_report(report: NetReport, source: str) -> str:
    """The text form of ``smart-petri check``."""
    net = report.net
    s = report.structure
    lines = [f'net: {net.name + " (" + net.id + ")" if net.name else net.id}  [{source}]',
             f'places: {len(net.places)}', f'transitions: {len(net.transitions)}', f'arcs: {len(net.arcs)}']
    if s.is_wf_net:
        lines.append(f'is_wf_net: yes (source {net.label(s.source)}, sink {net.label(s.sink)})')
        sr = report.soundness
        how = f', {sr.decided_by}, {sr.elapsed:.2f} s' if sr.decided else ''
        lines.append(f'sound: {_yes(report.sound) if sr.decided else "not decided"}{how}')
        lines.append(f'  option_to_complete: {_yes(sr.option_to_complete)}, proper_completion: '
                     f'{_yes(sr.proper_completion)}, no_dead_transitions: {_yes(sr.no_dead_transitions)}')
    else:
        lines.append('is_wf_net: no')
        lines.extend(f'  {problem}' for problem in s.problems)
        lines.append('sound: no (not a WF-net)')
    lines.append(f'analysed_from: {report.analysed_from}')
    if report.bounded:
        lines.append(f'bounded: yes (bound {report.bound})')
    elif report.bounded is False:
        lines.append(f'bounded: no (unbounded places: {", ".join(net.label(p) for p in report.unbounded_places)})')
    else:
        lines.append('bounded: unknown')
    lines.append(f'safe: {_yes(report.safe)}')
    lines.append(f'live: {_yes(report.live)} (liveness of {report.liveness_of})')
    if report.reachable_markings is not None:
        lines.append(f'reachable_markings: {report.reachable_markings}')
    else:
        cap = f', state cap of {report.max_states} reached' if report.cap_reached else ''
        lines.append(f'reachable_markings: unknown ({report.explored_markings} explored{cap})')
    if s.is_wf_net:
        lines.extend(f'certificate: {c.proves}: {c.argument}' for c in report.soundness.certificates)
    if report.deadlocks:
        lines.append(f'deadlocks: {len(report.deadlocks)}' + ('' if report.deadlocks_complete else ' found so far'))
        for w in report.deadlocks:
            seq = ', '.join(w.sequence) if w.sequence else '(initial marking)'
            lines.append(f'  {w.marking} after {seq}')
    else:
        lines.append('deadlocks: none' + ('' if report.deadlocks_complete else ' found (exploration incomplete)'))
    if report.dead_transitions is None:
        lines.append('dead_transitions: unknown')
    else:
        dead = ', '.join(net.label(t) for t in report.dead_transitions)
        lines.append(f'dead_transitions: {dead or "none"}')
    if report.counterexample:
        lines.append('counterexample:')
        lines.extend(f'  {line}' for line in report.counterexample.splitlines())
    lines.extend(f'note: {note}' for note in report.notes)
    undecided = s.is_wf_net and report.sound is None
    lines.append(f'result: {"PASS" if report.ok else "FAIL (not decided)" if undecided else "FAIL"}')
    return '\n'.join(lines)


def _parse_marking(text: str, net: PetriNet) -> Marking:
    tokens: dict[str, int] = {}
    for item in filter(None, (part.strip() for part in text.split(','))):
        place, _, count = item.partition('=')
        place = place.strip()
        if place not in net.places:
            raise PetriError(f'--marking: {place!r} is not a place of the net')
        try:
            tokens[place] = int(count) if count else 1
        except ValueError:
            raise PetriError(f'--marking: {item!r}: token count must be an integer') from None
    return Marking(tokens)


def _start_marking(net: PetriNet) -> Marking:
    m = net.initial_marking()
    if not m:
        structure = check_workflow(net)
        if structure.source:
            return structure.initial_marking()
    return m


def cmd_check(args: argparse.Namespace, out: TextIO) -> int:
    """``check``: analyse and print; exit 0 when the net passes.

    With ``--fork-structure`` the structure helper (:mod:`.helper`) is forked
    before numpy is even imported here, so scipy's import runs beside this
    process' start-up (measured in docs/petri.md: it pays on an idle machine
    only, so it is not the default).
    """
    helper = StructureHelper.start() if args.fork_structure and not args.explore else None
    try:
        from .analysis import analyze
        net = load_pnml(args.net)
        limit = args.time_limit if args.time_limit is not None else (
            EXPLORE_TIME_LIMIT if args.explore else DEFAULT_TIME_LIMIT)
        report = analyze(net, max_states=args.max_states, time_limit=limit or None, explore=args.explore,
                         helper=helper)
    finally:
        if helper is not None:
            helper.close()
    if args.json:
        doc = report.to_dict()
        doc['file'] = args.net
        out.write(json.dumps(doc, indent=2, ensure_ascii=False, default=str) + '\n')
    else:
        out.write(format_report(report, args.net) + '\n')
    return EXIT_OK if report.ok else EXIT_FAILS


def cmd_draw(args: argparse.Namespace, out: TextIO) -> int:
    """``draw``: write DOT/SVG/PNG/PDF with the (initial or given) marking."""
    net = load_pnml(args.net)
    marking = _parse_marking(args.marking, net) if args.marking is not None else _start_marking(net)
    path = render(net, args.output, marking, fmt=args.format)
    out.write(f'wrote {path}\n')
    return EXIT_OK


def cmd_simulate(args: argparse.Namespace, out: TextIO) -> int:
    """``simulate``: fire random enabled transitions, printing each firing and marking."""
    net = load_pnml(args.net)
    rng = random.Random(args.seed)
    m = _parse_marking(args.marking, net) if args.marking is not None else _start_marking(net)
    records: list[dict[str, object]] = [{'step': 0, 'fired': None, 'marking': dict(m)}]
    if not args.json:
        out.write(f'0: {m}\n')
    steps = 0
    while steps < args.steps:
        enabled = net.enabled_transitions(m)
        if not enabled:
            break
        t = rng.choice(enabled)
        m = net.fire(m, t)
        steps += 1
        records.append({'step': steps, 'fired': t, 'marking': dict(m)})
        if not args.json:
            out.write(f'{steps}: fire {net.label(t)} -> {m}\n')
    dead = not net.enabled_transitions(m)
    if args.json:
        out.write(json.dumps({'steps': records, 'dead': dead, 'final': dict(m)}, ensure_ascii=False) + '\n')
    elif dead:
        out.write(f'dead marking {m} after {steps} step(s): no transition is enabled\n')
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for tests and docs)."""
    parser = argparse.ArgumentParser(prog='smart-petri', description='Check, draw and simulate PNML P/T nets.')
    sub = parser.add_subparsers(dest='command', required=True)
    check = sub.add_parser('check', help='structure, soundness, boundedness, safeness, liveness, deadlocks')
    check.add_argument('net', help='PNML file')
    check.add_argument('--json', action='store_true', help='print one JSON document')
    check.add_argument('--max-states', type=int, default=DEFAULT_MAX_STATES,
                       help=f'state cap of the reachability graph (default {DEFAULT_MAX_STATES})')
    check.add_argument('--time-limit', type=float, default=None, metavar='S',
                       help=f'seconds before an undecided verdict (default {DEFAULT_TIME_LIMIT:g}, with --explore '
                            f'{EXPLORE_TIME_LIMIT:g}; 0 = no limit but the state cap)')
    check.add_argument('--explore', action='store_true',
                       help='explore the whole state space (bound, every deadlock, reachable markings)')
    check.add_argument('--fork-structure', action='store_true',
                       help='compute the structural check in a forked helper process that imports scipy while '
                            'this one starts (faster on an idle machine, slower on a busy one)')
    check.set_defaults(func=cmd_check)
    draw = sub.add_parser('draw', help='picture with the marking (DOT; SVG/PNG/PDF need Graphviz dot)')
    draw.add_argument('net', help='PNML file')
    draw.add_argument('-o', '--output', required=True, help='output file: .dot, .gv, .svg, .png or .pdf')
    draw.add_argument('--format', choices=['dot', 'gv', 'svg', 'png', 'pdf'], help='override the suffix')
    draw.add_argument('--marking', help='marking to draw, e.g. "p1=1,p2=2" (default: the initial one)')
    draw.set_defaults(func=cmd_draw)
    sim = sub.add_parser('simulate', help='fire random enabled transitions')
    sim.add_argument('net', help='PNML file')
    sim.add_argument('--steps', type=int, required=True, help='number of firings (stops early at a dead marking)')
    sim.add_argument('--seed', type=int, default=None, help='random seed (default: not reproducible)')
    sim.add_argument('--marking', help='start marking, e.g. "p1=1" (default: the initial one, or [i])')
    sim.add_argument('--json', action='store_true', help='print one JSON document')
    sim.set_defaults(func=cmd_simulate)
    return parser


def main(argv: Sequence[str] | None = None, out: TextIO | None = None, err: TextIO | None = None) -> int:
    """Entry point; returns the exit status (also when called from tests)."""
    out = out or sys.stdout
    err = err or sys.stderr
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0) and EXIT_BAD_INPUT
    if getattr(args, 'max_states', 1) < 1 or getattr(args, 'steps', 0) < 0 or (getattr(args, 'time_limit', 0)
                                                                                or 0) < 0:
        err.write('smart-petri: --max-states must be >= 1, --steps and --time-limit >= 0\n')
        return EXIT_BAD_INPUT
    try:
        return args.func(args, out)
    except PnmlError as exc:
        err.write(f'smart-petri: refused: {exc}\n')
        return EXIT_BAD_INPUT
    except GraphvizMissingError as exc:
        err.write(f'smart-petri: {exc}\n')
        return EXIT_FAILS
    except PetriError as exc:
        err.write(f'smart-petri: {exc}\n')
        return EXIT_BAD_INPUT
    except OSError as exc:
        err.write(f'smart-petri: {exc}\n')
        return EXIT_BAD_INPUT


if __name__ == '__main__':
    sys.exit(main())

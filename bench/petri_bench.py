"""Benchmark: WF-net soundness, smart_petri against PM4Py's check (Woflan), on the same PNML files.

The nets are sound WF-nets made of parallel branches of sequences
(``parallel_sequences(branches, 9)``: 10**branches + 2 reachable markings),
about 10^3, 10^4 and 10^5 states, plus one unsound net of 10^4 states. Each
file is written once; both tools read it and check it in this run. Our check
is run ``--repeat`` times (median and p95 printed); PM4Py once per net, in a
child process with a time limit (``--pm4py-timeout``), because Woflan takes
very long on big state spaces; once it times out, bigger nets are reported as
timed out without running it again.

    python bench/petri_bench.py [--sizes 3 4 5] [--repeat 5] [--pm4py-timeout 600] [--no-install]

It first installs bench/requirements-petri.txt into the running interpreter's
environment (pip), unless ``--no-install``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'src' / 'smart_petri'))

from smart_petri import Marking, check_soundness, load_pnml, save_pnml  # noqa: E402
from smart_petri.examples import parallel_sequences  # noqa: E402

PM4PY_CHILD = r'''
import contextlib, io, json, sys, time
with contextlib.redirect_stdout(io.StringIO()):
    import pm4py
    t0 = time.perf_counter()
    net, im, fm = pm4py.read_pnml(sys.argv[1])
    t1 = time.perf_counter()
    sound, _diag = pm4py.check_soundness(net, im, fm)
    t2 = time.perf_counter()
print(json.dumps({"sound": bool(sound), "load": t1 - t0, "check": t2 - t1, "version": pm4py.__version__}))
'''


def install() -> None:
    req = ROOT / 'bench' / 'requirements-petri.txt'
    subprocess.run([sys.executable, '-m', 'pip', 'install', '-q', '-r', str(req)], check=True)


def ours(path: Path, repeat: int) -> tuple[bool, int, list[float], list[float]]:
    loads, checks = [], []
    sound, states = False, 0
    for _ in range(repeat):
        t0 = time.perf_counter()
        net = load_pnml(path)
        t1 = time.perf_counter()
        result = check_soundness(net)
        t2 = time.perf_counter()
        loads.append(t1 - t0)
        checks.append(t2 - t1)
        sound, states = result.sound, result.reachable_markings
    return sound, states, loads, checks


def pm4py_run(path: Path, timeout: float) -> dict[str, object]:
    try:
        done = subprocess.run([sys.executable, '-c', PM4PY_CHILD, str(path)], capture_output=True, text=True,
                              timeout=timeout, check=False)
    except subprocess.TimeoutExpired:
        return {'timeout': timeout}
    if done.returncode != 0:
        return {'error': done.stderr.strip().splitlines()[-1] if done.stderr.strip() else f'exit {done.returncode}'}
    return json.loads(done.stdout.strip().splitlines()[-1])


def p95(values: list[float]) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(0.95 * (len(ordered) - 1)))]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--sizes', type=int, nargs='+', default=[3, 4, 5], help='parallel branches (10**n states)')
    parser.add_argument('--repeat', type=int, default=5, help='runs of our check per net')
    parser.add_argument('--pm4py-timeout', type=float, default=600.0,
                        help='seconds for one PM4Py check; bigger nets than one that timed out are not run')
    parser.add_argument('--no-install', action='store_true', help='do not pip install the peers first')
    parser.add_argument('--no-unsound', action='store_true', help='skip the unsound 10^4 net')
    args = parser.parse_args()
    if not args.no_install:
        install()
    cases = []
    with tempfile.TemporaryDirectory() as tmp:
        for branches in args.sizes:
            net = parallel_sequences(branches, 9)
            net.final_markings = [Marking(o=1)]  # PM4Py reads the final marking from the file
            cases.append((f'parallel {branches}x9 (sound)', net))
        if not args.no_unsound:
            bad = parallel_sequences(4, 9, 'parallel_4x9_unsound')
            bad.add_place('stuck')
            bad.add_transition('detour', 'detour')  # branch 0 may give up and end the case alone
            bad.add_transition('give_up', 'give up')
            bad.add_arc('b0_p5', 'detour')
            bad.add_arc('detour', 'stuck')
            bad.add_arc('stuck', 'give_up')
            bad.add_arc('give_up', 'o')
            bad.final_markings = [Marking(o=1)]
            cases.append(('parallel 4x9 + detour (unsound)', bad))
        print(f'{"net":34} {"states":>8} {"ours median s":>14} {"ours p95 s":>11} {"PM4Py s":>9} '
              f'{"ratio":>8}  verdicts (ours/PM4Py)', flush=True)
        timed_out_at: int | None = None
        for label, net in cases:
            path = Path(tmp) / f'{net.id}.pnml'
            save_pnml(net, path)
            sound, states, loads, checks = ours(path, args.repeat)
            total = [a + b for a, b in zip(loads, checks, strict=True)]
            if timed_out_at is not None and states > timed_out_at:
                # a smaller net already took longer than the limit: PM4Py would only time out again
                peer: dict[str, object] = {'timeout': args.pm4py_timeout}
            else:
                peer = pm4py_run(path, args.pm4py_timeout)
                if 'timeout' in peer:
                    timed_out_at = states if timed_out_at is None else min(timed_out_at, states)
            med = statistics.median(total)
            if 'check' in peer:
                peer_s = float(peer['load']) + float(peer['check'])
                peer_txt, ratio_txt = f'{peer_s:9.2f}', f'{peer_s / med:7.1f}x'
                verdict = f'{sound}/{peer["sound"]}'
            elif 'timeout' in peer:
                peer_txt, ratio_txt = f'>{args.pm4py_timeout:7.0f}', f'>{args.pm4py_timeout / med:6.0f}x'
                verdict = f'{sound}/timeout'
            else:
                peer_txt, ratio_txt, verdict = '    error', '      -', f'{sound}/error: {peer["error"]}'
            print(f'{label:34} {states:8d} {med:14.3f} {p95(total):11.3f} {peer_txt} {ratio_txt}  {verdict}',
                  flush=True)
    print('times include reading the PNML file; ratio = PM4Py seconds / our median seconds (same run); '
          '">" = PM4Py hit the time limit (not run again on bigger nets), so the ratio is a lower bound')
    return 0


if __name__ == '__main__':
    sys.exit(main())

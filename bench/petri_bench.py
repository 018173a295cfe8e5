"""Benchmark: WF-net soundness, smart_petri against PM4Py's check (Woflan), on the same PNML files.

Nets (all from ``smart_petri.examples``, written once as PNML; both tools read the same file):

- sound: ``parallel_sequences(b, 9)``, 10**b + 2 reachable markings (``--sizes``, default 2..6);
- unsound, bounded: ``parallel_with_detour(4)`` (improper completion, then a deadlock);
- unbounded (so unsound): ``pumped_parallel`` pumps interleaved with 3-6 concurrent branches,
  a weighted pump and a pump behind an XOR.

Ours: ``check_soundness`` in this process, ``--repeat`` times (median and p95, reading the file
included). Then the largest sound net once more as ``/usr/bin/time -v smart-petri check FILE``
(wall time and maximum RSS of the whole command). PM4Py (``pm4py.check_soundness``): once per
net in a child process with a time limit (``--pm4py-timeout``); once it times out on a sound net,
bigger sound nets are reported as timed out without running it. Without PM4Py (not installed
and ``--install`` not given, or the install failed) its column says so and the rest runs.

A machine reference is printed first: a fixed pure-Python loop, load average and CPU count, so
numbers from different runs and machines can be compared.

    python bench/petri_bench.py [--sizes 2 3 4 5 6] [--repeat 5] [--pm4py-timeout 200] [--install]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
from pathlib import Path
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / 'src' / 'smart_petri'
sys.path.insert(0, str(PKG))

from smart_petri import Marking, check_soundness, load_pnml, save_pnml  # noqa: E402
from smart_petri.examples import parallel_sequences, parallel_with_detour, pumped_parallel  # noqa: E402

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


def machine_reference() -> str:
    """A fixed pure-Python loop (10^7 additions), the load average and the CPU count."""
    t0 = time.perf_counter()
    acc = 0
    for i in range(10_000_000):
        acc += i
    loop = time.perf_counter() - t0
    load = ', '.join(f'{x:.1f}' for x in os.getloadavg())
    return f'machine: pure-Python loop of 10^7 additions {loop:.2f} s; load average {load}; {os.cpu_count()} CPUs'


def pm4py_available(install: bool) -> str | None:
    """None if PM4Py can be used, else why not."""
    if install:
        req = ROOT / 'bench' / 'requirements-petri.txt'
        done = subprocess.run([sys.executable, '-m', 'pip', 'install', '-q', '-r', str(req)], check=False,
                              capture_output=True, text=True)
        if done.returncode != 0:
            return f'pip install -r {req.name} failed'
    if importlib.util.find_spec('pm4py') is None:
        return 'PM4Py is not installed (pip install -r bench/requirements-petri.txt, or --install)'
    return None


def ours(path: Path, repeat: int) -> tuple[bool, int, list[float], str]:
    totals = []
    sound, states, why = False, 0, ''
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = check_soundness(load_pnml(path))
        totals.append(time.perf_counter() - t0)
        sound, states = result.sound, result.reachable_markings
        why = ','.join(sorted({v.property for v in result.violations}))
    return sound, states, totals, why


def timed_cli(path: Path) -> dict[str, float] | None:
    """Wall time and max RSS of ``/usr/bin/time -v smart-petri check FILE`` (this tree's source)."""
    time_bin = shutil.which('time') if not Path('/usr/bin/time').exists() else '/usr/bin/time'
    if time_bin is None:
        return None
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(PKG), os.environ.get('PYTHONPATH', '')]))
    done = subprocess.run([time_bin, '-v', sys.executable, '-m', 'smart_petri.cli', 'check', str(path)],
                          capture_output=True, text=True, env=env, check=False)
    wall = re.search(r'Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): (?:(\d+):)?(\d+):([\d.]+)', done.stderr)
    rss = re.search(r'Maximum resident set size \(kbytes\): (\d+)', done.stderr)
    user = re.search(r'User time \(seconds\): ([\d.]+)', done.stderr)
    system = re.search(r'System time \(seconds\): ([\d.]+)', done.stderr)
    if not wall or not rss:
        return None
    seconds = int(wall.group(1) or 0) * 3600 + int(wall.group(2)) * 60 + float(wall.group(3))
    return {'wall': seconds, 'rss_mb': int(rss.group(1)) / 1024, 'user': float(user.group(1)) if user else 0.0,
            'sys': float(system.group(1)) if system else 0.0,
            'exit': done.returncode, 'pass': 'result: PASS' in done.stdout}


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


def cases(sizes: list[int]) -> list[tuple[str, str, object]]:
    """(label, kind, net) for every benchmark net; kind is 'sound', 'unsound' or 'unbounded'."""
    out = [(f'parallel {b}x9', 'sound', parallel_sequences(b, 9)) for b in sizes]
    out.append(('parallel 4x9 + detour', 'unsound', parallel_with_detour(4)))
    pumps = [
        ('pump, 3 branches, loop 4', dict(branches=3, length=9, pump_at=5, loop=4)),
        ('pump, 4 branches, loop 6', dict(branches=4, length=9, pump_at=3, loop=6)),
        ('pump w=2, 5 branches', dict(branches=5, length=6, pump_at=2, loop=5, weight=2)),
        ('pump, 6 branches, loop 8', dict(branches=6, length=9, pump_at=4, loop=8)),
        ('pump w=3 behind XOR, 6 br.', dict(branches=6, length=9, pump_at=9, loop=3, weight=3, xor=True)),
    ]
    out.extend((label, 'unbounded', pumped_parallel(**shape)) for label, shape in pumps)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--sizes', type=int, nargs='+', default=[2, 3, 4, 5, 6],
                        help='parallel branches of the sound nets (10**n states)')
    parser.add_argument('--repeat', type=int, default=5, help='runs of our check per net')
    parser.add_argument('--pm4py-timeout', type=float, default=200.0,
                        help='seconds for one PM4Py check; bigger sound nets than one that timed out are not run')
    parser.add_argument('--install', action='store_true', help='pip install bench/requirements-petri.txt first')
    args = parser.parse_args()
    print(machine_reference(), flush=True)
    no_peer = pm4py_available(args.install)
    if no_peer:
        print(f'PM4Py skipped: {no_peer}', flush=True)
    print(f'{"net":30} {"kind":9} {"states":>8} {"ours med s":>10} {"p95 s":>7} {"PM4Py s":>9} {"ratio":>9}'
          f'  verdict ours / PM4Py', flush=True)
    largest_done: tuple[str, float] | None = None
    biggest_sound: Path | None = None
    with tempfile.TemporaryDirectory() as tmp:
        timed_out_at: int | None = None
        for label, kind, net in cases(args.sizes):
            net.final_markings = [Marking(o=1)]  # PM4Py reads the final marking from the file
            path = Path(tmp) / f'{net.id}.pnml'
            save_pnml(net, path)
            sound, states, totals, why = ours(path, args.repeat)
            if kind == 'sound':
                biggest_sound = path
            med = statistics.median(totals)
            if no_peer:
                peer: dict[str, object] = {'skipped': True}
            elif kind == 'sound' and timed_out_at is not None and states > timed_out_at:
                peer = {'timeout': args.pm4py_timeout}  # a smaller net already took longer than the limit
            else:
                peer = pm4py_run(path, args.pm4py_timeout)
                if 'timeout' in peer and kind == 'sound':
                    timed_out_at = states if timed_out_at is None else min(timed_out_at, states)
            if 'check' in peer:
                peer_s = float(peer['load']) + float(peer['check'])
                peer_txt, ratio_txt = f'{peer_s:9.2f}', f'{peer_s / med:8.1f}x'
                peer_verdict = 'sound' if peer['sound'] else 'unsound'
                if kind == 'sound':
                    largest_done = (label, peer_s)  # sizes ascend: the last one is the largest
            elif 'timeout' in peer:
                peer_txt, ratio_txt = f'>{peer["timeout"]:8.0f}', f'>{float(peer["timeout"]) / med:7.0f}x'
                peer_verdict = '— (time limit)'
            elif 'skipped' in peer:
                peer_txt, ratio_txt, peer_verdict = f'{"—":>9}', f'{"—":>9}', '— (no PM4Py)'
            else:
                peer_txt, ratio_txt, peer_verdict = f'{"error":>9}', f'{"—":>9}', f'— ({peer["error"]})'
            ours_verdict = 'sound' if sound else f'unsound ({why})'
            print(f'{label:30} {kind:9} {states:8d} {med:10.3f} {p95(totals):7.3f} {peer_txt} {ratio_txt}  '
                  f'{ours_verdict} / {peer_verdict}', flush=True)
        if biggest_sound is not None:
            run = timed_cli(biggest_sound)
            if run is None:
                print('/usr/bin/time -v smart-petri check: /usr/bin/time not available')
            else:
                print(f'/usr/bin/time -v smart-petri check {biggest_sound.name}: wall {run["wall"]:.2f} s, '
                      f'CPU {run["user"]:.2f} s user + {run["sys"]:.2f} s sys, max RSS {run["rss_mb"]:.0f} MB, '
                      f'exit {run["exit"]}, '
                      f'{"PASS" if run["pass"] else "FAIL"}')
    print(machine_reference().replace('machine:', 'machine at the end:'))
    if largest_done is not None:
        print(f'PM4Py: largest sound net it finished in the limit: {largest_done[0]} in {largest_done[1]:.2f} s')
    print('times include reading the PNML file; ratio = PM4Py seconds / our median seconds (same run); '
          '">" = PM4Py hit the time limit (not run again on bigger sound nets), so the ratio is a lower bound')
    return 0


if __name__ == '__main__':
    sys.exit(main())

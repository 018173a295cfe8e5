"""Benchmark: WF-net soundness, smart_petri's portfolio beside PM4Py's Woflan, on the same PNML files.

Sets (``smart_petri.generator.random_wf_net``, written once as PNML; both tools read the same file):
block-structured WF-nets of 40-200 transitions (``--sizes``), each sound or with one mutation
(AND closed by XOR, XOR closed by AND, extra input/output arc, extra transition, raised weight,
invisible synchronisation, removed arc), ``--seeds`` seeds each from ``--seed`` on. The exact
search (``check_soundness(explore=True)``: the whole breadth-first state space, ``--exact-states``
markings, ``--exact-time`` seconds) classes each net as sound, unsound (bounded), unbounded, or
"exact: not finished".

Per net: our verdict and time in this process (``check_soundness``, reading the file included;
median of ``--repeat``), the whole command ``smart-petri check FILE`` as a new process (process
start included: what a user waits for), the exact verdict and time, PM4Py's
``pm4py.check_soundness`` (Woflan) in a child process with ``--pm4py-timeout``; agreement of each
with the exact verdict where it finished. Then the issue's examples (the 63-transition AND split
closed by an XOR join, ``parallel_sequences(16, 9)`` with ~10^16 markings, two unsound variants of
it) as commands, and ``smart-petri check --explore`` on the 10^6-marking ``parallel_sequences(6, 9)``
under ``/usr/bin/time -v`` (wall, max RSS; targets 10 s and 400 MB).

A same-run reference (``bench/reference.py``: a fixed pure-Python loop), the load average and the
CPU count are printed at the start and at the end. PM4Py is a peer, not a product dependency:
``--install`` installs ``bench/requirements-petri.txt`` into the venv, pinned against the
product's own versions (numpy, scipy stay as requirements.txt has them).

    python bench/petri_bench.py [--sizes 40 80 120 160 200] [--seeds 1] [--seed 100] [--repeat 3]
                                [--pm4py-timeout 30] [--install] [--quick]
"""

from __future__ import annotations

import argparse
from collections import Counter
import importlib.util
import json
import os
from pathlib import Path
import re
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / 'src' / 'smart_petri'
sys.path.insert(0, str(PKG))
sys.path.insert(0, str(ROOT / 'bench'))

from reference import reference_loop  # noqa: E402 - bench/ is on sys.path when run as a script

from smart_petri import Marking, check_soundness, load_pnml, save_pnml  # noqa: E402
from smart_petri.examples import parallel_sequences, parallel_with_detour, pumped_parallel  # noqa: E402
from smart_petri.generator import MUTATIONS, random_wf_net  # noqa: E402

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


def machine(label: str) -> str:
    load = ', '.join(f'{x:.1f}' for x in os.getloadavg())
    return (f'{label}: reference loop (2e6 additions, bench/reference.py) {reference_loop():.3f} s; load average '
            f'{load}; {os.cpu_count()} CPUs')


def pm4py_available(install: bool) -> str | None:
    """None if PM4Py can be used, else why not. ``install``: pip install it, pinned against the product."""
    if install:
        pins = [line for line in (ROOT / 'requirements.txt').read_text().split('# @nonros', 1)[-1].splitlines()
                if re.match(r'^[A-Za-z0-9_.-]+==', line)]
        with tempfile.NamedTemporaryFile('w', suffix='.txt', delete=False) as f:
            f.write('\n'.join(pins) + '\n')
        req = ROOT / 'bench' / 'requirements-petri.txt'
        done = subprocess.run([sys.executable, '-m', 'pip', 'install', '-q', '-r', str(req), '-c', f.name],
                              check=False, capture_output=True, text=True)
        os.unlink(f.name)
        if done.returncode != 0:
            return f'pip install -r {req.name} failed: {done.stderr.strip()[-200:]}'
    if importlib.util.find_spec('pm4py') is None:
        return 'PM4Py is not installed (pip install -r bench/requirements-petri.txt, or --install)'
    return None


def verdict_text(sound: bool | None, bounded: bool | None = None) -> str:
    if sound is None:
        return 'not decided'
    if sound:
        return 'sound'
    return 'unbounded' if bounded is False else 'unsound'


def ours(path: Path, repeat: int) -> tuple[object, list[float]]:
    totals, result = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = check_soundness(load_pnml(path))
        totals.append(time.perf_counter() - t0)
    return result, totals


def cli(path: Path, *args: str) -> tuple[float, dict]:
    """Wall seconds of ``smart-petri check FILE --json`` as a new process, and its document."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(PKG), os.environ.get('PYTHONPATH', '')]))
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, '-m', 'smart_petri.cli', 'check', str(path), '--json', *args],
                          capture_output=True, text=True, env=env, check=False)
    wall = time.perf_counter() - t0
    try:
        doc = json.loads(done.stdout)
    except json.JSONDecodeError:
        doc = {'sound': None, 'error': done.stderr.strip()[-200:]}
    return wall, doc


def timed_explore(path: Path) -> dict[str, float] | None:
    """Wall, CPU and max RSS of ``/usr/bin/time -v smart-petri check FILE --explore``."""
    if not Path('/usr/bin/time').exists():
        return None
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(PKG), os.environ.get('PYTHONPATH', '')]))
    done = subprocess.run(['/usr/bin/time', '-v', sys.executable, '-m', 'smart_petri.cli', 'check', str(path),
                           '--explore'], capture_output=True, text=True, env=env, check=False)
    wall = re.search(r'Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): (?:(\d+):)?(\d+):([\d.]+)', done.stderr)
    rss = re.search(r'Maximum resident set size \(kbytes\): (\d+)', done.stderr)
    user = re.search(r'User time \(seconds\): ([\d.]+)', done.stderr)
    if not wall or not rss:
        return None
    seconds = int(wall.group(1) or 0) * 3600 + int(wall.group(2)) * 60 + float(wall.group(3))
    return {'wall': seconds, 'rss_mb': int(rss.group(1)) / 1024, 'user': float(user.group(1)) if user else 0.0,
            'pass': 'result: PASS' in done.stdout}


def pm4py_run(path: Path, timeout: float) -> dict[str, object]:
    try:
        done = subprocess.run([sys.executable, '-c', PM4PY_CHILD, str(path)], capture_output=True, text=True,
                              timeout=timeout, check=False)
    except subprocess.TimeoutExpired:
        return {'timeout': timeout}
    if done.returncode != 0:
        return {'error': done.stderr.strip().splitlines()[-1] if done.stderr.strip() else f'exit {done.returncode}'}
    return json.loads(done.stdout.strip().splitlines()[-1])


def generated(sizes: list[int], seeds: int, first: int) -> list[tuple[str, object]]:
    out = []
    for size in sizes:
        for seed in range(first, first + seeds):
            for mutation in (None, *MUTATIONS):
                out.append((f'{size}/{seed}/{mutation or "sound"}', random_wf_net(seed, size, mutation)))
    return out


def _peer(path: Path, no_peer: str | None, timeout: float) -> tuple[str, str, bool | None]:
    if no_peer:
        return '—', 'no PM4Py', None
    peer = pm4py_run(path, timeout)
    if 'check' in peer:
        s = float(peer['load']) + float(peer['check'])
        return f'{s:.2f}', 'sound' if peer['sound'] else 'unsound', bool(peer['sound'])
    if 'timeout' in peer:
        return f'>{timeout:g}', 'time limit', None
    return 'error', str(peer['error'])[:40], None


def bench_generated(args: argparse.Namespace, no_peer: str | None, tmp: Path) -> None:
    print(f'{"net (size/seed/mutation)":34} {"T":>4} {"exact":>11} {"ex s":>6} {"ours":>11} {"by":>26} '
          f'{"med s":>6} {"cli s":>6} {"PM4Py s":>8} {"PM4Py":>10}  agree', flush=True)
    stats: Counter = Counter()
    walls: list[float] = []
    for label, net in generated(args.sizes, args.seeds, args.seed):
        net.final_markings = [Marking(o=1)]  # PM4Py reads the final marking from the file
        path = tmp / f'{net.id}.pnml'
        save_pnml(net, path)
        t0 = time.perf_counter()
        exact = check_soundness(net, explore=True, max_states=args.exact_states, time_limit=args.exact_time)
        ex_s = time.perf_counter() - t0
        result, totals = ours(path, args.repeat)
        wall, doc = cli(path)
        walls.append(wall)
        peer_s, peer_txt, peer_sound = _peer(path, no_peer, args.pm4py_timeout)
        kind = verdict_text(exact.sound, exact.bounded) if exact.decided else 'not finished'
        agree = '—' if not exact.decided else ('yes' if result.sound == exact.sound else 'NO')
        peer_agree = '—' if not exact.decided or peer_sound is None else ('yes' if peer_sound == exact.sound else 'NO')
        stats[f'class {kind}'] += 1
        stats[f'ours agrees {agree}'] += 1
        stats[f'PM4Py agrees {peer_agree}'] += 1
        stats['ours decided' if result.decided else 'ours NOT decided'] += 1
        stats['cli sound field matches' if doc.get('sound') == result.sound else 'cli sound field differs'] += 1
        stats[f'PM4Py {peer_txt}'] += 1
        print(f'{label:34} {len(net.transitions):4d} {kind:>11} {ex_s:6.2f} '
              f'{verdict_text(result.sound, result.bounded):>11} {result.decided_by or "—":>26} '
              f'{statistics.median(totals):6.3f} {wall:6.2f} {peer_s:>8} {peer_txt:>10}  {agree}/{peer_agree}',
              flush=True)
    walls.sort()
    print(f'generated nets: {len(walls)}; smart-petri check (new process each): median '
          f'{statistics.median(walls):.2f} s, max {walls[-1]:.2f} s, over 1 s: {sum(w > 1.0 for w in walls)}')
    print('counts: ' + '; '.join(f'{k}: {v}' for k, v in sorted(stats.items())))


def issue_examples(tmp: Path, repeat: int) -> None:
    nets = [('AND split closed by XOR join, 63 transitions',
             random_wf_net(6, 60, 'and_closed_by_xor', blocks=('seq', 'xor', 'and', 'loop'))),
            ('parallel_sequences(16, 9), ~10^16 markings', parallel_sequences(16, 9)),
            ('parallel_with_detour(16)', parallel_with_detour(16)),
            ('pumped_parallel(16, 9, loop=3)', pumped_parallel(16, 9, loop=3))]
    print(f'{"issue example":46} {"verdict":>10} {"by":>26} {"cli median s":>12} {"runs":>5}  evidence')
    for label, net in nets:
        path = tmp / f'{net.id}.pnml'
        save_pnml(net, path)
        runs = [cli(path) for _ in range(repeat)]
        doc = runs[-1][1]
        evidence = (', '.join(c['proves'] for c in doc.get('certificates', [])) if doc.get('sound') else
                    ', '.join(v['property'] for v in doc.get('violations', [])))
        print(f'{label:46} {verdict_text(doc.get("sound"), doc.get("bounded")):>10} {doc.get("decided_by") or "—":>26} '
              f'{statistics.median(w for w, _ in runs):12.2f} {repeat:5d}  {evidence}', flush=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--sizes', type=int, nargs='+', default=[40, 80, 120, 160, 200],
                        help='transitions of the generated nets')
    parser.add_argument('--seeds', type=int, default=1, help='seeds per size and mutation')
    parser.add_argument('--seed', type=int, default=100, help='first seed (the test suite uses 0..2)')
    parser.add_argument('--repeat', type=int, default=3, help='in-process runs of our check per net')
    parser.add_argument('--exact-states', type=int, default=300_000, help='state cap of the exact search')
    parser.add_argument('--exact-time', type=float, default=20.0, help='time limit of the exact search (s)')
    parser.add_argument('--pm4py-timeout', type=float, default=30.0, help='seconds for one PM4Py check')
    parser.add_argument('--install', action='store_true', help='pip install bench/requirements-petri.txt first')
    parser.add_argument('--quick', action='store_true', help='sizes 40 and 200 only, no --explore run')
    args = parser.parse_args()
    if args.quick:
        args.sizes = [40, 200]
    print(machine('machine'), flush=True)
    no_peer = pm4py_available(args.install)
    if no_peer:
        print(f'PM4Py skipped: {no_peer}', flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        bench_generated(args, no_peer, Path(tmp))
        issue_examples(Path(tmp), 3)
        if not args.quick:
            path = Path(tmp) / 'parallel_6x9.pnml'
            save_pnml(parallel_sequences(6, 9), path)
            run = timed_explore(path)
            if run is None:
                print('smart-petri check --explore: /usr/bin/time not available')
            else:
                print(f'/usr/bin/time -v smart-petri check parallel_6x9.pnml --explore (10^6 + 2 markings): wall '
                      f'{run["wall"]:.2f} s, CPU {run["user"]:.2f} s user, max RSS {run["rss_mb"]:.0f} MB, '
                      f'{"PASS" if run["pass"] else "FAIL"} (targets: 10 s, 400 MB)')
    print(machine('machine at the end'))
    print('exact = the whole breadth-first state space (check_soundness(explore=True)); "cli s" = smart-petri '
          'check as a new process, start included; agree = ours/PM4Py against the exact verdict where it finished')
    return 0


if __name__ == '__main__':
    sys.exit(main())

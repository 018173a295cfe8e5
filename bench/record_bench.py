#!/usr/bin/env python3
"""Record a whole example2 run (``scripts/run.sh --record``) and print what the recording holds.

    source scripts/env.sh && python bench/record_bench.py [--seconds 60] [--images jpeg|raw] [--out DIR]

Starts ``scripts/run.sh --scenario example2 --record DIR`` on free ports and a
private ``ROS_DOMAIN_ID``, starts the paper's Example 2 (``smart task
clear_path 2 1 --goal 1.7 0.75``: robot 1 pushes the box out of the gap, robot
2 walks through), stops the graph with Ctrl-C after ``--seconds``, and prints:
the recorder's own summary line (written, dropped), the messages per topic,
the camera images recorded against the camera's ``published`` counter (its
``/diagnostics``, recorded in the same file) over the same span, and the
report (``smart report``). The recording and its report stay in ``--out``.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import random
import re
import shutil
import signal
import subprocess
import sys
import time

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / 'test'))
sys.path.insert(0, str(ROOT / 'src' / 'smart_record'))

from reference import reference_loop  # noqa: E402 - bench/ is on sys.path when run as a script
from smart_harness import free_port, write_robots  # noqa: E402
from smart_record.report import summary_text, write_report  # noqa: E402

from smart_common import topics  # noqa: E402
from smart_record import bag  # noqa: E402


def camera_published(store, path: Path) -> list[tuple[int, int]]:
    """(log time, the camera's published counter) of every camera status in the recording's /diagnostics."""
    out = []
    for m in bag.iter_messages(path, topics=[topics.DIAGNOSTICS]):
        for status in store.deserialize_cdr(m.data, m.msgtype).status:
            values = {kv.key: kv.value for kv in status.values}
            if 'published' in values and 'camera' in status.name:
                out.append((m.log_time_ns, int(values['published'])))
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--seconds', type=float, default=60.0)
    p.add_argument('--images', choices=('jpeg', 'raw', 'none'), default='jpeg')
    p.add_argument('--out', default=None, help='folder for the recording (default artifacts/bench/record-IMAGES)')
    args = p.parse_args()
    out = Path(args.out or ROOT / 'artifacts' / 'bench' / f'record-{args.images}').resolve()
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    recording = out / 'example2'
    env = dict(os.environ, ROS_DOMAIN_ID=os.environ.get('SMART_BENCH_DOMAIN_ID', str(random.randint(100, 200))),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    robots = write_robots(out / 'robots.yaml')
    argv = [str(ROOT / 'scripts' / 'run.sh'), '--scenario', 'example2', '--robots', str(robots),
            '--arena-port', str(free_port()), '--gateway-port', str(free_port()), '--dashboard-port',
            str(free_port()), '--log-dir', str(out / 'logs'), '--record', str(recording), '--record-images',
            args.images]
    print(f'load average at start: {os.getloadavg()}', flush=True)
    print(f'reference: pure-Python loop of 2e6 additions {reference_loop():.3f} s', flush=True)
    run = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                           start_new_session=True)
    try:
        deadline = time.monotonic() + 180
        for line in run.stdout:
            if 'SMART is up' in line:
                break
            if time.monotonic() > deadline or run.poll() is not None:
                raise SystemExit(f'the graph did not come up: {line}')
        t0 = time.monotonic()
        while time.monotonic() - t0 < 60:
            res = subprocess.run(['smart', '--timeout', '10', 'task', 'clear_path', '2', '1', '--goal', '1.7', '0.75'],
                                 capture_output=True, text=True, env=env, timeout=60)
            print(res.stdout.strip(), flush=True)
            if res.stdout.startswith('accepted'):
                break
            time.sleep(1.0)
        time.sleep(max(0.0, args.seconds - (time.monotonic() - t0)))  # the run's length (a benchmark, no test)
    finally:
        os.killpg(run.pid, signal.SIGINT)
        run.wait(60)
    print(f'load average at end: {os.getloadavg()}')
    log = (out / 'logs' / 'recorder.log').read_text()
    said = re.findall(r'recorder: (\w+: .*)', log)
    print(f'recorder said: {said[-1] if said else "(nothing: see " + str(out / "logs") + ")"}')
    table = bag.topic_table(recording)
    for name, info in sorted(table.items()):
        if info.count:
            print(f'  {name:<40} {info.count:>6}')
    store = bag.smart_typestore()
    published = camera_published(store, recording)
    if len(published) >= 2 and args.images != 'none':
        (t_a, n_a), (t_b, n_b) = published[0], published[-1]
        topic = topics.IMAGE_COMPRESSED if args.images == 'jpeg' else topics.IMAGE
        got = sum(1 for m in bag.iter_messages(recording, topics=[topic]) if t_a < m.log_time_ns <= t_b)
        span = (t_b - t_a) * 1e-9
        print(f'camera published {n_b - n_a} images in {span:.1f} s ({(n_b - n_a) / span:.1f}/s); '
              f'recorded {got} of them ({args.images})')
    files = write_report(recording)
    print(summary_text(json.loads(files['json'].read_text())), end='')
    for kind, path in files.items():
        print(f'{kind:>8}: {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

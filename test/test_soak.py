"""The soak (bench/soak.py) as a test: the nine-robot graph under random tasks and faults for a few minutes.

Marked ``soak`` (and ``graph``): ``scripts/test.sh`` deselects it unless ``-m`` is given
(``scripts/test.sh -m soak -n 1`` runs it; ``.ci/run`` does after the other tests). Its length
comes from ``SMART_SOAK_MINUTES`` (default 3); ``SMART_SOAK_SEED`` picks the seed (default 1).
The report (JSON) and the graph's logs stay in ``artifacts/soak/``.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parent.parent


def soak_minutes() -> float:
    text = os.environ.get('SMART_SOAK_MINUTES', '3')
    try:
        minutes = float(text)
    except ValueError:
        raise pytest.UsageError(f'SMART_SOAK_MINUTES must be a number of minutes, got {text!r}') from None
    if not (math.isfinite(minutes) and minutes > 0):
        raise pytest.UsageError(f'SMART_SOAK_MINUTES must be > 0, got {text!r}')
    return minutes


MINUTES = soak_minutes()


@pytest.mark.soak
@pytest.mark.graph
@pytest.mark.timeout(int(MINUTES * 60 + 900))  # start-up (up to 5 min on a loaded machine), the run, the stop
def test_soak_passes_every_check():
    out = ROOT / 'artifacts' / 'soak'
    out.mkdir(parents=True, exist_ok=True)
    report_file = out / 'report.json'
    report_file.unlink(missing_ok=True)
    env = {**os.environ, 'SMART_SOAK_DOMAIN_ID': os.environ['ROS_DOMAIN_ID']}
    seed = os.environ.get('SMART_SOAK_SEED', '1')
    proc = subprocess.run([sys.executable, str(ROOT / 'bench' / 'soak.py'), '--minutes', str(MINUTES), '--seed', seed,
                           '--report', str(report_file), '--logs', str(out / 'logs')],
                          env=env, capture_output=True, text=True, timeout=MINUTES * 60 + 840)
    tail = proc.stdout[-6000:] + proc.stderr[-3000:]
    assert report_file.exists(), f'bench/soak.py wrote no report (exit code {proc.returncode}):\n{tail}'
    report = json.loads(report_file.read_text())
    failed = [name for name, ok in report['checks'].items() if not ok]
    assert not failed and report['passed'], f'soak checks failed: {failed}\n{tail}'
    assert proc.returncode == 0, f'bench/soak.py exited with {proc.returncode}:\n{tail}'
    assert sum(report['tasks_ended_by_client_kind'].values()) > 0 and sum(report['faults'].values()) > 0

"""``scripts/run.sh --hardware LAB.yaml`` with bad lab files (docs/reliability.md, bad-input table).

Each is refused before anything starts: exit 2, one line naming the file, the
key and the reason, no "starting ..." and no log folder. The cases run
``scripts/smart_run.py`` (what run.sh execs after its set-up) in this
environment; the last goes through run.sh itself.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path
import signal
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parent.parent
ROBOTS = ROOT / 'config' / 'robots_lab.yaml'
GOOD = f'camera:\n  source: http://ipcam.local/snapshot.bmp\nrobots_file: {ROBOTS}\n'


def refuse(argv: list[str], tmp_path: Path) -> str:
    """Run ``argv`` with a fresh log folder; assert it refused at once; its one line of output.

    In its own session, so a file that is wrongly accepted (the graph starts) is stopped, whole,
    when the deadline passes.
    """
    logs = tmp_path / 'logs'
    proc = subprocess.Popen([*argv, '--log-dir', str(logs)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=30)
        raise AssertionError(f'not refused: the graph started\n{out}\n{err}') from None
    assert proc.returncode == 2, (proc.returncode, out, err)
    assert 'starting' not in out and not logs.exists(), out  # nothing started
    assert 'Traceback' not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('run.sh: '), err
    return lines[0]


def robots_with_a_duplicate(tmp_path: Path) -> Path:
    """The lab robots file with its first robot given again (same id)."""
    text = ROBOTS.read_text()
    first = next(line for line in text.splitlines() if line.lstrip().startswith('- '))
    dup = tmp_path / 'robots_dup.yaml'
    dup.write_text(text.rstrip('\n') + '\n' + first + '\n')
    return dup


@pytest.mark.parametrize(('name', 'text', 'said'), [
    ('truncated in a string', 'camera:\n  source: "http://ipcam.local/snap', 'not valid YAML: found unexpected end'),
    ('truncated in a key', GOOD[:13], 'key "camera": expected a mapping with "source" (camera URL or device), '
                                      "got 'sou'"),
    ('truncated in a list', 'camera:\n  source: [http://x\n', "not valid YAML: expected ',' or ']'"),
    ('empty', '', 'expected a mapping with keys camera, robots_file, got NoneType'),
    ('a list', '- camera\n', 'got list'),
    ('camera a string', 'camera: http://x/snap.bmp\n', 'key "camera": expected a mapping with "source"'),
    ('no camera', f'robots_file: {ROBOTS}\n', 'key "camera": expected a mapping'),
    ('source a list', 'camera: {source: [1, 2]}\n', 'key "camera.source": expected a camera URL, device or folder, '
                                                   'got [1, 2]'),
    ('source empty', 'camera: {source: ""}\n', 'key "camera.source"'),
    ('source true', 'camera: {source: true}\n', 'key "camera.source": expected a camera URL, device or folder, '
                                               'got True'),
    ('robots_file a number', 'camera: {source: "0"}\nrobots_file: 1.0e+308\n', 'key "robots_file": expected a path '
                                                                            '(relative to the lab file), got 1e+308'),
    ('unknown key', GOOD + 'camra: {source: x}\n', 'key "camra": unknown key; expected one of camera, robots_file'),
    ('unknown camera key', 'camera: {source: x, url: y}\n', 'key "camera.url": unknown key; expected source'),
    ('duplicate key', GOOD + 'camera: {source: "0"}\n', "duplicate key 'camera' (line 4; first on line 1)"),
    ('missing robots file', 'camera: {source: x}\nrobots_file: nowhere.yaml\n', 'nowhere.yaml: -: cannot read'),
    ('binary', '\x00\x01\x02', 'not valid YAML'),
])
def test_a_bad_lab_file_is_refused_in_one_line_before_anything_starts(tmp_path, name, text, said):
    lab = tmp_path / 'lab.yaml'
    lab.write_text(text)
    line = refuse([sys.executable, str(ROOT / 'scripts' / 'smart_run.py'), '--hardware', str(lab)], tmp_path)
    names_file = f'hardware file {lab}' in line or 'robots file' in line
    assert names_file and said in line, (name, line)
    assert len(line) < 250, (name, line)


def test_duplicate_robot_ids_in_the_lab_robots_file_are_refused(tmp_path):
    lab = tmp_path / 'lab.yaml'
    lab.write_text(f'camera: {{source: "0"}}\nrobots_file: {robots_with_a_duplicate(tmp_path)}\n')
    line = refuse([sys.executable, str(ROOT / 'scripts' / 'smart_run.py'), '--hardware', str(lab)], tmp_path)
    assert 'robots file ' in line and 'robots_dup.yaml: robots[' in line and 'duplicate robot id' in line, line


def test_a_missing_lab_file_is_named(tmp_path):
    line = refuse([sys.executable, str(ROOT / 'scripts' / 'smart_run.py'), '--hardware', str(tmp_path / 'no.yaml')],
                  tmp_path)
    assert line == f'run.sh: hardware file {tmp_path / "no.yaml"}: cannot read: No such file or directory', line


def test_run_sh_itself_refuses_a_truncated_lab_file(tmp_path):
    lab = tmp_path / 'lab.yaml'
    lab.write_text('camera:\n  source: "http://ipcam.local/snap')  # cut inside a quoted string
    line = refuse([str(ROOT / 'scripts' / 'run.sh'), '--hardware', str(lab)], tmp_path)
    assert line.startswith(f'run.sh: hardware file {lab}: not valid YAML: found unexpected end of stream'), line


def test_the_shipped_lab_file_passes_the_check():
    spec = importlib.util.spec_from_file_location('smart_run_lab', ROOT / 'scripts' / 'smart_run.py')
    module = importlib.util.module_from_spec(spec)
    sys.modules['smart_run_lab'] = module
    spec.loader.exec_module(module)
    lab = module.load_lab(str(ROOT / 'config' / 'my_lab.yaml'))
    assert lab == {'camera': {'source': 'http://ipcam.local/snapshot.bmp'}, 'robots_file': str(ROBOTS)}

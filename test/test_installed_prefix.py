"""The built install/ works on its own: copied out of the checkout, it finds its config and starts a node.

The copy lives in a temporary folder outside the checkout, and the processes
get a clean environment (no SMART_ROOT, cwd = the copy, only the copy and the
venv on the paths), so config files can only come from
``<copy>/share/smart_common/config`` and data folders from ``<copy>/share/<pkg>``.
"""

from __future__ import annotations

import os
from pathlib import Path
import queue
import shutil
import signal
import subprocess
import sys
import threading
import time

import pytest

REPO = Path(__file__).resolve().parents[1]
INSTALL = REPO / 'install'
PY = f'python{sys.version_info.major}.{sys.version_info.minor}'

pytestmark = pytest.mark.skipif(not (INSTALL / 'lib' / PY / 'site-packages' / 'smart_common').is_dir(),
                                reason='install/ is not built (run scripts/setup.sh)')

PROBE = """
from smart_common.paths import config_file, data_dir, repo_root
print('root', repo_root())
print('robots', config_file('robots.yaml'))
print('arena', config_file('arena.yaml'))
for pkg, folder in (('smart_common', 'kinds'), ('smart_common', 'moves'), ('smart_control', 'nets'),
                    ('smart_sim', 'scenarios')):
    print(pkg, folder, data_dir(pkg, folder))
"""


@pytest.fixture(scope='module')
def prefix(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp('prefix')
    assert REPO not in tmp.resolve().parents, 'the copy must lie outside the checkout'
    dest = tmp / 'install'
    shutil.copytree(INSTALL, dest, symlinks=True)
    return dest


def clean_env(prefix: Path) -> dict[str, str]:
    """What scripts/env.sh exports, with the copy in place of install/ and no SMART_ROOT."""
    venv = Path(sys.prefix)
    env = {
        'HOME': os.environ.get('HOME', str(prefix)),
        'PATH': os.pathsep.join([str(venv / 'bin'), '/usr/bin', '/bin']),
        'VIRTUAL_ENV': str(venv),
        'PYTHONPATH': str(prefix / 'lib' / PY / 'site-packages'),
        'AMENT_PREFIX_PATH': os.pathsep.join([str(prefix), str(venv)]),
        'LD_LIBRARY_PATH': str(prefix / 'lib'),
        'PYTHONUNBUFFERED': '1',
        'RMW_IMPLEMENTATION': os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp'),
        'FASTRTPS_DEFAULT_PROFILES_FILE': str(prefix / 'share' / 'smart_common' / 'config' / 'fastdds.xml'),
    }
    for name in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE'):  # the test session's private domain
        if name in os.environ:
            env[name] = os.environ[name]
    return env


def test_config_and_data_come_from_the_copied_share(prefix):
    out = subprocess.run([sys.executable, '-c', PROBE], cwd=prefix.parent, env=clean_env(prefix),
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    found = dict(line.rsplit(' ', 1) for line in out.stdout.splitlines())
    share = prefix / 'share'
    assert found['root'] == 'None'
    assert Path(found['robots']) == share / 'smart_common' / 'config' / 'robots.yaml'
    assert Path(found['arena']) == share / 'smart_common' / 'config' / 'arena.yaml'
    assert Path(found['smart_common kinds']) == share / 'smart_common' / 'kinds'
    assert Path(found['smart_common moves']) == share / 'smart_common' / 'moves'
    assert Path(found['smart_control nets']) == share / 'smart_control' / 'nets'
    assert Path(found['smart_sim scenarios']) == share / 'smart_sim' / 'scenarios'


def test_without_ament_prefix_path_the_share_folder_is_found_above_site_packages(prefix):
    env = clean_env(prefix)
    del env['AMENT_PREFIX_PATH']
    code = 'from smart_common.paths import config_file, data_dir\n' \
           'print(config_file("arena.yaml")); print(data_dir("smart_control", "nets"))'
    out = subprocess.run([sys.executable, '-c', code], cwd=prefix.parent, env=env, capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    assert [Path(p) for p in out.stdout.split()] == [prefix / 'share' / 'smart_common' / 'config' / 'arena.yaml',
                                                    prefix / 'share' / 'smart_control' / 'nets']


def test_a_missing_config_names_the_share_folder(prefix):
    code = 'from smart_common.paths import config_file\nconfig_file("nothing.yaml")'
    out = subprocess.run([sys.executable, '-c', code], cwd=prefix.parent, env=clean_env(prefix),
                         capture_output=True, text=True, timeout=60)
    assert out.returncode != 0
    assert f'nothing.yaml: config: not found; looked in {prefix / "share" / "smart_common" / "config"}' in out.stderr


@pytest.mark.graph
def test_the_planner_starts_from_the_copied_prefix(prefix):
    lines: queue.Queue[str] = queue.Queue()
    proc = subprocess.Popen([sys.executable, str(prefix / 'lib' / 'smart_planner' / 'planner')],
                            cwd=prefix.parent, env=clean_env(prefix), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    reader = threading.Thread(target=lambda: [lines.put(line) for line in proc.stdout], daemon=True)
    reader.start()
    seen: list[str] = []
    ready = None
    deadline = time.monotonic() + 60.0
    try:
        while ready is None and time.monotonic() < deadline and proc.poll() is None:
            try:
                line = lines.get(timeout=0.5)
            except queue.Empty:
                continue
            seen.append(line)
            if 'planner ready' in line:
                ready = line
        assert ready is not None, 'no "planner ready" line within 60 s:\n' + ''.join(seen)
        assert str(prefix / 'share' / 'smart_common' / 'config' / 'robots.yaml') in ready
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)
    assert proc.returncode in (0, -signal.SIGINT), ''.join(seen)

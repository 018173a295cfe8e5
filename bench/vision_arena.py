"""Helpers of the vision benches: run the simulated arena, fetch frames and ground truth (bench only)."""

from __future__ import annotations

from collections.abc import Iterator
import contextlib
import json
import math
import os
from pathlib import Path
import re
import shutil
import signal
import socket
import subprocess
import time
import urllib.request

import cv2
import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / 'src' / 'smart_sim' / 'scenarios'


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def robots_file_with_free_ports(source: Path, dest: Path) -> Path:
    """A copy of a robots YAML whose serial endpoints use free local ports."""
    data = yaml.safe_load(source.read_text())
    for r in data['robots']:
        r['serial_url'] = f'socket://127.0.0.1:{_free_port()}'
    dest.write_text(yaml.safe_dump(data))
    return dest


class Arena:
    """A running ``arena`` process and its HTTP API."""

    def __init__(self, base: str, proc: subprocess.Popen) -> None:
        self.base = base
        self.proc = proc

    def get(self, path: str) -> bytes:
        with urllib.request.urlopen(self.base + path, timeout=5) as resp:
            return resp.read()

    def post(self, path: str, body: dict) -> tuple[int, dict]:
        req = urllib.request.Request(self.base + path, json.dumps(body).encode(), {'Content-Type': 'application/json'})
        try:
            with urllib.request.urlopen(req, timeout=5) as resp:
                return resp.status, json.loads(resp.read())
        except urllib.error.HTTPError as err:
            return err.code, {}

    def state(self) -> dict:
        return json.loads(self.get('/state'))

    def show_board(self, pose: dict | None) -> dict:
        """``POST /board``: the ChArUco board at ``pose`` (x, y, z m; roll, pitch, yaw deg), ``None`` hides it."""
        status, answer = self.post('/board', {'visible': False} if pose is None else pose)
        if status != 200:
            raise RuntimeError(f'POST /board {pose}: HTTP {status}')
        return answer

    def camera_truth(self) -> dict:
        """The true camera in OpenCV's terms: ``K``, ``dist``, ``rvec``, ``tvec`` (arena -> camera), ``position``."""
        cam = self.state()['camera']
        to_cam = np.array(cam['rotation']).T  # the state gives camera -> arena
        rvec, _ = cv2.Rodrigues(to_cam)
        return {'K': np.array(cam['K']), 'dist': np.array(cam['dist']), 'rvec': rvec.ravel(),
                'tvec': -to_cam @ np.array(cam['position']), 'position': np.array(cam['position']),
                'rotation': np.array(cam['rotation'])}

    def frame(self, after: float | None = None, timeout: float = 5.0) -> np.ndarray:
        """A snapshot; with ``after`` (UNIX s), the first one captured after that time."""
        deadline = time.monotonic() + timeout
        while True:
            with urllib.request.urlopen(self.base + '/snapshot.bmp', timeout=5) as resp:
                data = resp.read()
                captured = float(resp.headers.get('X-Capture-Wall-Time') or 0.0)
            if after is None or captured > after or time.monotonic() > deadline:
                return cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
            time.sleep(0.01)


@contextlib.contextmanager
def run_arena(scenario: str, robots: Path, options: list[str] = ()) -> Iterator[Arena]:
    """Start ``arena`` on a free HTTP port; stop it (SIGINT) afterwards."""
    exe = shutil.which('arena')
    if exe is None:
        raise SystemExit('arena is not on PATH: source scripts/env.sh (after scripts/setup.sh)')
    proc = subprocess.Popen([exe, '--scenario', scenario, '--robots', str(robots), '--http-port', '0', *options],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    base = None
    deadline = time.monotonic() + 30
    lines = []
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        m = re.search(r'camera: (http://\S+)/snapshot', line)
        if m:
            base = m.group(1)
        if 'arena ready' in line:
            break
    if base is None:
        proc.kill()
        raise RuntimeError('arena did not start:\n' + ''.join(lines))
    try:
        yield Arena(base, proc)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)


def board_poses(n: int, seed: int = 0, length: float = 2.0, width: float = 1.5) -> list[dict]:
    """``n`` ChArUco board poses for a lens calibration from simulated views (bench only).

    As a person holds a board under an overhead camera: the centre anywhere over the
    arena (its corners, where the lens bends most, included) at 0.4-1.2 m, tilted
    towards the camera by up to 40 degrees in roll and pitch, turned any way. The poses
    cycle through a 3 x 3 grid of the arena so the views spread over the whole image.
    """
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        gx, gy = k % 3, (k // 3) % 3
        out.append({'x': float((gx + rng.uniform(0.1, 0.9)) * length / 3),
                    'y': float((gy + rng.uniform(0.1, 0.9)) * width / 3),
                    'z': float(rng.uniform(0.4, 1.2)), 'roll': float(rng.uniform(-40, 40)),
                    'pitch': float(rng.uniform(-40, 40)), 'yaw': float(rng.uniform(-180, 180))})
    return out


def obstacle_truth(state: dict, rows: int, cols: int, cell: float) -> np.ndarray:
    """uint8 grid (rows along y) of the true obstacle footprints (cell centres inside a box)."""
    gx, gy = np.meshgrid((np.arange(cols) + 0.5) * cell, (np.arange(rows) + 0.5) * cell)
    truth = np.zeros((rows, cols), np.uint8)
    for ob in state['obstacles']:
        c, s = math.cos(ob['theta']), math.sin(ob['theta'])
        dx, dy = gx - ob['x'], gy - ob['y']
        lx, ly = c * dx + s * dy, -s * dx + c * dy
        truth |= ((np.abs(lx) <= ob['size_x'] / 2) & (np.abs(ly) <= ob['size_y'] / 2)).astype(np.uint8)
    return truth


@contextlib.contextmanager
def arena_with_free_ports(scenario: str, robots_src: Path, robots_dest: Path,
                          options: list[str] = ()) -> Iterator[tuple[Arena, Path]]:
    """``run_arena`` with a robots file on fresh free ports; retried when a port was taken meanwhile."""
    for attempt in range(3):
        robots = robots_file_with_free_ports(robots_src, robots_dest)
        try:
            cm = run_arena(scenario, robots, options)
            arena = cm.__enter__()
        except RuntimeError:
            if attempt == 2:
                raise
            continue
        try:
            yield arena, robots
        finally:
            cm.__exit__(None, None, None)
        return

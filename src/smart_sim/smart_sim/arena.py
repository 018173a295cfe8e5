"""The ``arena`` executable: the simulated arena as a process (no ROS).

    arena --scenario example2 --robots config/robots.yaml [--http-port 8090] [--time-scale 1] ...

Prints, one per line, ``camera: http://127.0.0.1:PORT/snapshot.bmp``, then
``robot <id> serial: socket://127.0.0.1:PORT`` for every robot, then
``arena ready``. Ctrl-C (SIGINT) or SIGTERM stops it cleanly (exit code 0).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from .camera import CameraOptions
from .exceptions import SimError
from .runtime import SimConfig, Simulator


def _resolution(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split('x'))
    except ValueError:
        raise argparse.ArgumentTypeError(f'resolution must look like 1280x720, not {text!r}') from None
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise argparse.ArgumentTypeError(f'resolution {text} outside 16..8192 pixels per side')
    return w, h


def _fraction(text: str) -> float:
    v = float(text)
    if not 0.0 <= v <= 1.0:
        raise argparse.ArgumentTypeError(f'{text} is not in [0, 1]')
    return v


def _non_negative(text: str) -> float:
    v = float(text)
    if not v >= 0.0:
        raise argparse.ArgumentTypeError(f'{text} must be >= 0')
    return v


def _tilt(text: str) -> tuple[float, float]:
    parts = [float(v) for v in text.split(',')]
    if len(parts) == 1:
        parts.append(0.0)
    if len(parts) != 2:
        raise argparse.ArgumentTypeError('tilt is PITCH or PITCH,ROLL in degrees')
    return parts[0], parts[1]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='arena', description='SMART simulated arena: camera, robots, serial endpoints.')
    p.add_argument('--scenario', default='empty', help='shipped scenario name or YAML path (default: empty)')
    p.add_argument('--robots', default=None, help='robots YAML (default: config/robots.yaml of the repository)')
    p.add_argument('--arena', default=None, help='arena YAML (default: config/arena.yaml of the repository)')
    p.add_argument('--http-host', default='127.0.0.1', help='address the HTTP camera and API listen on')
    p.add_argument('--serial-host', default=None,
                   help="address every robot's serial endpoint listens on (default: the host of its serial_url)")
    p.add_argument('--http-port', type=int, default=8090, help='HTTP port, 0 = any free port (default 8090)')
    p.add_argument('--time-scale', type=float, default=1.0, help='simulated seconds per wall second (default 1)')
    p.add_argument('--fast', action='store_true',
                   help='step as fast as possible while bytes or servos move (time follows the bytes)')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--dt', type=float, default=0.01, help='physics time step, s (default 0.01)')
    p.add_argument('--servo-speed', type=float, default=6000.0, help='servo slew rate, us/s (default 6000)')
    p.add_argument('--fps', type=float, default=30.0)
    p.add_argument('--resolution', type=_resolution, default=(1280, 720), help='WxH (default 1280x720)')
    p.add_argument('--focal', type=float, default=None, help='focal length in px (default: see docs/sim.md)')
    p.add_argument('--noise', type=_non_negative, default=0.0, help='sensor noise sigma, grey levels')
    p.add_argument('--blur', type=_non_negative, default=0.0, help='Gaussian blur sigma, px')
    p.add_argument('--distortion', type=float, default=0.0, help='radial lens distortion k1 (OpenCV model)')
    p.add_argument('--lighting', type=_fraction, default=0.0, help='uneven lighting: brightness drop 0..0.9')
    p.add_argument('--drop', type=_fraction, default=0.0, help='probability of a dropped frame')
    p.add_argument('--latency', type=_non_negative, default=0.0, help='added camera latency, s')
    p.add_argument('--tilt', type=_tilt, default=(0.0, 0.0), help='camera tilt PITCH[,ROLL] in degrees')
    p.add_argument('--jpeg-quality', type=int, default=90)
    return p


def config_from_args(args: argparse.Namespace) -> SimConfig:
    """The :class:`SimConfig` of parsed command-line arguments."""
    if args.fps <= 0 or args.fps > 240:
        raise SimError(f'--fps must be in (0, 240], not {args.fps}')
    cam = CameraOptions(
        width=args.resolution[0], height=args.resolution[1], fps=args.fps, focal=args.focal,
        noise=args.noise, blur=args.blur, distortion=args.distortion, lighting=args.lighting,
        drop=args.drop, latency=args.latency, tilt_x=args.tilt[0], tilt_y=args.tilt[1],
        jpeg_quality=args.jpeg_quality,
    )
    return SimConfig(scenario=args.scenario, robots_file=args.robots, arena_file=args.arena,
                     http_host=args.http_host, http_port=args.http_port,
                     serial_host=args.serial_host, time_scale=args.time_scale,
                     fast=args.fast, seed=args.seed, dt=args.dt, servo_speed=args.servo_speed, camera=cam)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    stop = threading.Event()

    def on_signal(signum: int, frame: object) -> None:
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        sim = Simulator(config_from_args(args))
        sim.start()
    except (SimError, ValueError) as err:
        sys.stderr.write(f'arena: {err}\n')
        return 2
    try:
        out = sys.stdout
        out.write(f'camera: {sim.camera_url}\n')
        for rid in sorted(sim.world.robots):
            out.write(f'robot {rid} serial: {sim.serial_url(rid)}\n')
        out.write(f'state: http://{sim.config.http_host}:{sim.http_port}/state\n')
        out.write(f'scenario: {sim.scenario.name}\n')
        out.write('arena ready\n')
        out.flush()
        while not stop.wait(0.5):
            pass
    finally:
        sim.stop()
    return 0


if __name__ == '__main__':
    sys.exit(main())

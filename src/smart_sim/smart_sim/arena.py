"""The ``arena`` executable: the simulated arena as a process (no ROS).

    arena --scenario example2 --robots config/robots.yaml [--http-port 8090] [--time-scale 1] ...

Prints, one per line, ``camera: http://127.0.0.1:PORT/snapshot.bmp``, then
``robot <id> serial: socket://127.0.0.1:PORT`` for every robot, then
``arena ready``. Ctrl-C (SIGINT) or SIGTERM stops it cleanly (exit code 0).
"""

from __future__ import annotations

import argparse
import math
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


def _numbers(text: str, counts: tuple[int, ...], what: str) -> tuple[float, ...]:
    try:
        parts = tuple(float(v) for v in text.split(','))
    except ValueError:
        raise argparse.ArgumentTypeError(f'{what}, not {text!r}') from None
    if len(parts) not in counts or not all(math.isfinite(v) for v in parts):
        raise argparse.ArgumentTypeError(f'{what}, not {text!r}')
    return parts


def _tilt(text: str) -> tuple[float, float, float]:
    parts = _numbers(text, (1, 2, 3), 'tilt is PITCH[,ROLL[,YAW]] in degrees')
    return (*parts, 0.0, 0.0)[:3]


def _distortion(text: str) -> tuple[float, ...]:
    return _numbers(text, (1, 2, 4, 5), 'distortion is k1[,k2[,p1,p2[,k3]]] (OpenCV plumb bob)')


def _offset(text: str) -> tuple[float, ...]:
    return _numbers(text, (3,), 'camera offset is DX,DY,DZ in metres')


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
    p.add_argument('--distortion', type=_distortion, default=None,
                   help="the true lens: k1[,k2[,p1,p2[,k3]]] of OpenCV's model (default: the scenario's, or none)")
    p.add_argument('--lighting', type=_fraction, default=0.0, help='uneven lighting: brightness drop 0..0.9')
    p.add_argument('--drop', type=_fraction, default=0.0, help='probability of a dropped frame')
    p.add_argument('--latency', type=_non_negative, default=0.0, help='added camera latency, s')
    p.add_argument('--tilt', type=_tilt, default=None,
                   help="the true camera's tilt PITCH[,ROLL[,YAW]], degrees about its x, y and optical axes "
                        "(default: the scenario's, or none)")
    p.add_argument('--camera-offset', type=_offset, default=None,
                   help="the true camera's optical centre minus the arena file's camera.position, DX,DY,DZ in m "
                        "(default: the scenario's, or none)")
    p.add_argument('--servo-errors', type=_non_negative, default=0.0,
                   help="each servo's neutral error drawn uniformly in +-DEG degrees, seeded by --seed "
                        "(robots the scenario gives errors keep those; default 0)")
    p.add_argument('--jpeg-quality', type=int, default=90)
    return p


#: Options whose value is a comma-separated list of numbers that may start with a minus sign.
NUMBER_LISTS = ('--distortion', '--tilt', '--camera-offset')


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The command line parsed; ``--tilt -3,2`` is read as ``--tilt=-3,2`` (argparse alone takes it for an option)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    out: list[str] = []
    i = 0
    while i < len(argv):
        if argv[i] in NUMBER_LISTS and i + 1 < len(argv) and argv[i + 1][:1] == '-' \
                and argv[i + 1][1:2] in set('0123456789.'):
            out.append(f'{argv[i]}={argv[i + 1]}')
            i += 2
            continue
        out.append(argv[i])
        i += 1
    return build_parser().parse_args(out)


def config_from_args(args: argparse.Namespace) -> SimConfig:
    """The :class:`SimConfig` of parsed command-line arguments."""
    if args.fps <= 0 or args.fps > 240:
        raise SimError(f'--fps must be in (0, 240], not {args.fps}')
    tilt = args.tilt or (0.0, 0.0, 0.0)
    cam = CameraOptions(
        width=args.resolution[0], height=args.resolution[1], fps=args.fps, focal=args.focal,
        noise=args.noise, blur=args.blur, distortion=args.distortion or 0.0, lighting=args.lighting,
        drop=args.drop, latency=args.latency, tilt_x=tilt[0], tilt_y=tilt[1], tilt_z=tilt[2],
        offset=args.camera_offset or (0.0, 0.0, 0.0), jpeg_quality=args.jpeg_quality,
    )
    given = {name for name, value in (('distortion', args.distortion), ('tilt', args.tilt),
                                      ('offset', args.camera_offset), ('focal', args.focal)) if value is not None}
    return SimConfig(scenario=args.scenario, robots_file=args.robots, arena_file=args.arena,
                     http_host=args.http_host, http_port=args.http_port,
                     serial_host=args.serial_host, time_scale=args.time_scale,
                     fast=args.fast, seed=args.seed, dt=args.dt, servo_speed=args.servo_speed, camera=cam,
                     camera_given=frozenset(given), servo_errors=args.servo_errors)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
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

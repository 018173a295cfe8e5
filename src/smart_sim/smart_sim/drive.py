"""Drive a simulated (or real) robot by hand: basic-move files -> protocol bytes -> a serial URL.

Used by the simulator's tests and benchmarks, and handy for trying a robot
without the ROS graph::

    player = MovePlayer(robot_config, 'socket://127.0.0.1:7001')
    player.play('forward', cycles=3)           # all bytes at once: the serial line paces them
    player.play('turn_left', cycles=1, pace=1.0)   # one keyframe per duration (wall time / pace)
    player.close()

The bytes are exactly what the bridge sends: the shipped basic-move files of
the robot's kind (``smart_common.moves``), converted with the robot's
calibration and encoded with its protocol (``smart_common.protocols``).
"""

from __future__ import annotations

import socket
import time

from smart_common import protocols
from smart_common.moves import ServoPose, load_moves_for, to_servo_poses
from smart_common.robot_config import RobotConfig

from .endpoints import parse_socket_url


def move_bytes(robot: RobotConfig, primitive: str, cycles: int = 1) -> list[tuple[float, bytes]]:
    """(duration s, pose bytes) per keyframe of ``cycles`` repetitions of a basic move."""
    move = load_moves_for(robot.kind, names=(primitive,))[primitive]
    poses: list[ServoPose] = to_servo_poses(move, robot)
    frames = [(p.duration, protocols.encode_pose(robot.protocol, p.values)) for p in poses]
    return frames * cycles


class MovePlayer:
    """A TCP connection to one robot's serial endpoint that plays basic moves."""

    def __init__(self, robot: RobotConfig, url: str | None = None, timeout: float = 5.0) -> None:
        self.robot = robot
        host, port = parse_socket_url(url or robot.serial_url)
        self.sock = socket.create_connection((host, port), timeout=timeout)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.sent = 0

    def send(self, data: bytes) -> None:
        """Raw bytes (e.g. garbage for decoder tests)."""
        self.sock.sendall(data)
        self.sent += len(data)

    def play(self, primitive: str, cycles: int = 1, pace: float | None = None) -> int:
        """Send ``cycles`` of a basic move; return the bytes sent.

        ``pace=None`` sends everything at once (the simulated line rate then
        sets the timing); ``pace=s`` sleeps each keyframe's duration / s.
        """
        total = 0
        frames = move_bytes(self.robot, primitive, cycles)
        if pace is None:
            data = b''.join(b for _, b in frames)
            self.send(data)
            return len(data)
        next_t = time.monotonic()
        for duration, data in frames:
            self.send(data)
            total += len(data)
            next_t += duration / pace
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        return total

    def close(self) -> None:
        self.sock.close()

    def __enter__(self) -> MovePlayer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

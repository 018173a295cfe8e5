"""``smart-legacy``: send one legacy frame to a gateway and print the decoded replies.

    smart-legacy 127.0.0.1:5555 1 1 120 80     # MOVE_TO robot 1 to cell (120, 80)
    smart-legacy 127.0.0.1:5555 7 1            # WHERE is robot 1
    smart-legacy 127.0.0.1:5555 1 1 120 80 --wait-done 60

Command and robot are one ASCII digit each; X and Y are 0-255 (default 0).
The reply is printed as one line; with ``--wait-done`` a MOVE_TO also waits
for its ``D``/``F`` notification. Exit status: 0 when the reply's status is 0
(or for WHERE), 1 for any other status or a failed MOVE_TO, 2 for usage or
connection errors.
"""

from __future__ import annotations

import argparse
import socket
import sys
import time

from .codec import FRAME_LEN, Reply, decode_reply, encode_request
from .exceptions import LegacyUsageError


def parse_address(text: str) -> tuple[str, int]:
    """``HOST:PORT`` → (host, port); raises LegacyUsageError."""
    host, sep, port = text.rpartition(':')
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise LegacyUsageError(f'address must be HOST:PORT, e.g. 127.0.0.1:5555, not {text!r}')
    return host.strip('[]'), int(port)


def _digit(text: str, what: str) -> int:
    if len(text) != 1 or not text.isdigit():
        raise LegacyUsageError(f'{what} must be one digit 0-9, not {text!r}')
    return int(text)


def _byte(text: str, what: str) -> int:
    try:
        value = int(text, 0)
    except ValueError:
        value = -1
    if not 0 <= value <= 255:
        raise LegacyUsageError(f'{what} must be 0-255, not {text!r}')
    return value


class LegacyClient:
    """A blocking client: :meth:`send` frames, :meth:`read_reply` seven bytes at a time."""

    def __init__(self, host: str, port: int, timeout: float = 5.0) -> None:
        self.sock = socket.create_connection((host, port), timeout=timeout)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._buf = b''

    def send(self, data: bytes) -> None:
        self.sock.sendall(data)

    def read_reply(self, timeout: float | None = None) -> Reply | None:
        """The next reply, or None when the gateway closed the connection."""
        if timeout is not None:
            self.sock.settimeout(timeout)
        while len(self._buf) < FRAME_LEN:
            chunk = self.sock.recv(4096)
            if not chunk:
                return None
            self._buf += chunk
        raw, self._buf = self._buf[:FRAME_LEN], self._buf[FRAME_LEN:]
        return decode_reply(raw)

    def close(self) -> None:
        self.sock.close()


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``smart-legacy``."""
    try:
        from rclpy.utilities import remove_ros_args

        args_in = remove_ros_args(sys.argv if argv is None else ['smart-legacy', *argv])[1:]
    except ImportError:
        args_in = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser(prog='smart-legacy', description=__doc__.split('\n\n')[0])
    parser.add_argument('address', help='gateway HOST:PORT, e.g. 127.0.0.1:5555')
    parser.add_argument('command', help='command id, one digit (1 MOVE_TO, 2 STOP, 3-6 free ride, 7 WHERE)')
    parser.add_argument('robot', help='robot id, one digit (0 = all, for STOP)')
    parser.add_argument('x', nargs='?', default='0', help='X byte 0-255: cell x, or steps (default 0)')
    parser.add_argument('y', nargs='?', default='0', help='Y byte 0-255: cell y (default 0)')
    parser.add_argument('--timeout', type=float, default=10.0, help='seconds to wait for the reply (default 10)')
    parser.add_argument('--wait-done', type=float, default=0.0, metavar='S',
                        help='after an accepted MOVE_TO, wait up to S seconds for its D/F notification')
    args = parser.parse_args(args_in)
    try:
        host, port = parse_address(args.address)
        frame = encode_request(_digit(args.command, 'command'), _digit(args.robot, 'robot'),
                               _byte(args.x, 'X'), _byte(args.y, 'Y'))
    except LegacyUsageError as err:
        parser.error(str(err))
    try:
        client = LegacyClient(host, port, timeout=args.timeout)
    except OSError as err:
        sys.stderr.write(f'smart-legacy: cannot connect to {host}:{port}: {err}\n')
        return 2
    try:
        client.send(frame)
        reply = client.read_reply(args.timeout)
        if reply is None:
            sys.stderr.write('smart-legacy: the gateway closed the connection without a reply\n')
            return 2
        print(reply.describe())
        if reply.kind == 'where':
            return 0
        if reply.kind != 'status' or reply.status != 0:
            return 1
        if args.wait_done > 0 and reply.command == 1:
            deadline = time.monotonic() + args.wait_done
            while (left := deadline - time.monotonic()) > 0:
                note = client.read_reply(left)
                if note is None:
                    break
                print(note.describe())
                if note.kind in ('done', 'failed'):
                    return 0 if note.kind == 'done' else 1
            sys.stderr.write('smart-legacy: no done/failed notification in time\n')
            return 1
        return 0
    except TimeoutError:
        sys.stderr.write(f'smart-legacy: no reply within {args.timeout} s\n')
        return 2
    except OSError as err:
        sys.stderr.write(f'smart-legacy: {err}\n')
        return 2
    finally:
        client.close()


if __name__ == '__main__':
    sys.exit(main())

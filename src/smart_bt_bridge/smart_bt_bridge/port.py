"""Port I/O and byte pacing of one serial link (no ROS, no threads).

:class:`PacedPort` opens the port (``serial.serial_for_url`` by default), reads
the input and writes whole servo commands no faster than the line carries
them: ``baud / 10`` bytes/s (8N1). It models the bytes still in transit
(``line_free`` = when the line will have carried everything written) and never
has more than ``max_in_flight_bytes`` in flight; a command is never cut.

:meth:`PacedPort.send` writes a keyframe's commands in as few writes as the
limit allows: every run of whole commands that fits in flight goes out in one
write; when the next command does not fit, it waits until the line has room
for the run of commands that reaches half the limit (or for the rest of the
commands, if less), so the line still has about half the limit to carry while
the writer wakes up. A command larger than the limit waits for an empty line
and goes alone. Before each write it
calls ``between()`` (the link raises :class:`~smart_bt_bridge.player.Preempted`
there), so a newer command cuts in after at most the bytes already in flight.

Time and waiting are injected (``clock``, ``sleep``), so a fake clock drives
the pacing exactly in tests; the link passes a wait that a new command or
``close`` ends early.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import contextlib
from typing import Any

import serial


class LinkDown(Exception):
    """The port failed (or the link is closing); the writer reconnects."""


def _nothing() -> None:
    return None


class PacedPort:
    """One robot's port: open/close, read, and paced writes (see the module docstring)."""

    def __init__(
        self,
        url: str,
        baud: int,
        *,
        max_in_flight_bytes: int,
        write_timeout: float,
        clock: Callable[[], float],
        sleep: Callable[[float], None],
        opener: Callable[..., Any] = serial.serial_for_url,
    ) -> None:
        self.url = url
        self.baud = baud
        self.rate = baud / 10.0  # bytes per second on an 8N1 line
        self.max_in_flight_bytes = max_in_flight_bytes
        self.write_timeout = write_timeout
        self._clock = clock
        self._sleep = sleep
        self._opener = opener
        self._port: Any = None
        self._line_free = 0.0
        self.bytes_written = 0
        self.writes = 0
        self.write_log: Callable[[float, bytes], None] | None = None  # hook for benchmarks: (time, bytes) per write

    @property
    def is_open(self) -> bool:
        return self._port is not None

    def open(self) -> None:
        """Open the port (exceptions of the opener propagate: the caller retries later)."""
        self._port = self._opener(self.url, baudrate=self.baud, timeout=0, write_timeout=self.write_timeout)
        self._line_free = self._clock()

    def close(self) -> None:
        port, self._port = self._port, None
        if port is not None:
            with contextlib.suppress(Exception):  # closing a broken port may fail in many ways
                port.close()

    def in_flight(self) -> float:
        """Bytes written but not yet carried by the line (model)."""
        return max(0.0, self._line_free - self._clock()) * self.rate

    def read(self) -> bytes:
        """Whatever the controller sent; :class:`LinkDown` on a closed port or a read error (EOF of a socket)."""
        if self._port is None:
            raise LinkDown('port closed')
        try:
            return self._port.read(4096) or b''
        except (serial.SerialException, OSError) as err:
            raise LinkDown(str(err)) from err

    def write(self, data: bytes) -> None:
        """Write one atomic command once the line has room for it; :class:`LinkDown` if the write fails."""
        self.send((data,))

    def send(self, commands: Sequence[bytes], between: Callable[[], None] = _nothing) -> None:
        """Write ``commands`` in order, paced, in runs of whole commands (see the module docstring).

        ``between()`` is called before each write; what it raises propagates with
        the rest of the commands unsent. :class:`LinkDown` if a write fails.
        """
        limit = self.max_in_flight_bytes
        i, n = 0, len(commands)
        while i < n:
            between()
            in_flight = self.in_flight()
            room = limit - in_flight + 1e-6  # 1e-6 byte of slack: rounding must not leave a wait too short
            run, size = 0, 0
            while i + run < n and size + len(commands[i + run]) <= room:
                size += len(commands[i + run])
                run += 1
            if run == 0 and in_flight <= 1e-6:  # larger than the limit: alone, on an empty line
                run, size = 1, len(commands[i])
            if run == 0:
                self._sleep(self._wait_for(commands, i, in_flight))
                continue
            self._write(commands[i] if run == 1 else b''.join(commands[i:i + run]), size)
            i += run

    def _wait_for(self, commands: Sequence[bytes], i: int, in_flight: float) -> float:
        """Seconds until the line has room for the next batch: the run of whole commands from ``i`` that
        reaches half the limit (or the rest, if less), never more than the limit, at least one command."""
        limit = self.max_in_flight_bytes
        wanted = len(commands[i])
        if wanted > limit:  # a command larger than the limit waits for an empty line
            return in_flight / self.rate
        for cmd in commands[i + 1:]:
            if wanted >= limit / 2 or wanted + len(cmd) > limit:
                break
            wanted += len(cmd)
        return (in_flight + wanted - limit) / self.rate

    def _write(self, data: bytes, n: int) -> None:
        if self._port is None:
            raise LinkDown('port closed')
        try:
            self._port.write(data)
        except (serial.SerialException, OSError) as err:
            raise LinkDown(str(err)) from err
        now = self._clock()
        if self.write_log is not None:
            self.write_log(now, data)
        self._line_free = max(self._line_free, now) + n / self.rate
        self.bytes_written += n
        self.writes += 1

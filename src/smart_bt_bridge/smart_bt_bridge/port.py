"""Port I/O and byte pacing of one serial link (no ROS, no threads).

:class:`PacedPort` opens the port (``serial.serial_for_url`` by default), reads
the input and writes atomic servo commands no faster than the line carries
them: ``baud / 10`` bytes/s (8N1). It models the bytes still in transit
(``line_free`` = when the line will have carried everything written) and never
has more than ``max_in_flight_bytes`` in flight: a command waits until it fits
(a command larger than the limit waits for an empty line); a command is never
cut. Time and waiting are injected (``clock``, ``sleep``), so a fake clock
drives the pacing exactly in tests; the link passes a wait that ``close``
interrupts.
"""

from __future__ import annotations

from collections.abc import Callable
import contextlib
from typing import Any

import serial


class LinkDown(Exception):
    """The port failed (or the link is closing); the writer reconnects."""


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
        if self._port is None:
            raise LinkDown('port closed')
        n = len(data)
        limit = self.max_in_flight_bytes
        while True:
            in_flight = self.in_flight()
            # 1e-6 byte of slack: rounding must not leave a wait too short to move a clock
            if in_flight <= 1e-6 or in_flight + n <= limit + 1e-6:
                break
            self._sleep((in_flight + n - limit) / self.rate if n <= limit else in_flight / self.rate)
        try:
            self._port.write(data)
        except (serial.SerialException, OSError) as err:
            raise LinkDown(str(err)) from err
        now = self._clock()
        if self.write_log is not None:
            self.write_log(now, data)
        self._line_free = max(self._line_free, now) + n / self.rate
        self.bytes_written += n

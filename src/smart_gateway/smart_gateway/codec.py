"""Framing of the legacy 7-byte protocol: a chunking-proof decoder and the reply encoder.

A frame is exactly seven bytes ``C R , X , Y %``: command id and robot id are
ASCII digits, X and Y one raw unsigned byte each (so X or Y may themselves be
``,`` or ``%``). Frames are cut by length and then validated; the decoder
never looks for a terminator to find the end of a frame.

Rules where DESIGN.md is silent (see docs/gateway.md):

- *Structure* means byte 3 and byte 5 are ``,`` and byte 7 is ``%``. The
  decoder checks the structure as soon as the bytes arrive, so garbage is
  reported without waiting for a full seven bytes.
- A chunk with a structure violation starts a *garbage run*: bytes are
  skipped up to and including the next ``%`` (a stray ``%`` at the position
  the decoder is looking at is skipped alone), then framing restarts at the
  byte after it. If framing fails again there, the run continues. One
  :class:`FramingError` is reported per run; a run ends at the next frame.
- A *frame-shaped* chunk (structure correct) whose command or robot byte is
  not an ASCII digit is consumed whole as one malformed frame and always
  reported (the client believed it sent a frame; status 9 answers it). Taking
  all seven bytes keeps a raw ``%`` in its X or Y from being mistaken for a
  terminator.
- Memory per connection is bounded: at most six bytes of a partial frame are
  kept; skipped bytes are dropped at once.
"""

from __future__ import annotations

from dataclasses import dataclass

FRAME_LEN = 7
COMMA = 0x2C
PERCENT = 0x25
ZERO = 0x30
NINE = 0x39

#: The reply to a garbage run or a malformed frame: ``0 0 , 9 , 0 %``.
MALFORMED_REPLY = b'00,9,0%'

#: X and Y of a WHERE reply when the robot is unknown or not seen.
NOT_SEEN = 255


@dataclass(frozen=True, slots=True)
class Frame:
    """One well-formed request frame; ``command`` and ``robot`` are the digit values 0-9."""

    command: int
    robot: int
    x: int
    y: int

    def to_bytes(self) -> bytes:
        """The seven bytes on the wire."""
        return encode_request(self.command, self.robot, self.x, self.y)


@dataclass(frozen=True, slots=True)
class FramingError:
    """Bytes that do not form a frame; answered with :data:`MALFORMED_REPLY`.

    ``frame_shaped`` is true for a seven-byte chunk with correct ``,`` ``,``
    ``%`` positions but a command or robot byte that is not a digit.
    """

    reason: str
    frame_shaped: bool = False


Event = Frame | FramingError


def _is_digit(b: int) -> bool:
    return ZERO <= b <= NINE


class FrameDecoder:
    """Per-connection decoder: :meth:`feed` any chunk of bytes, get the frames and errors it completes.

    Never raises on any input. Feeding a stream in any chunking yields the
    same events as feeding it in one piece.
    """

    __slots__ = ('_buf', '_run_open', '_skipping')

    def __init__(self) -> None:
        self._buf = bytearray()
        self._skipping = False  # inside a garbage run, dropping bytes up to the next '%'
        self._run_open = False  # a garbage run has been reported and no frame has ended it yet

    @property
    def buffered(self) -> int:
        """Bytes of a partial frame held back (always fewer than seven)."""
        return len(self._buf)

    @property
    def in_frame(self) -> bool:
        """True when bytes of an unfinished frame (or of a garbage run) have been received."""
        return bool(self._buf) or self._skipping

    def feed(self, data: bytes | bytearray | memoryview) -> list[Event]:
        """Take the next bytes of the stream; return the events they complete, in stream order."""
        buf = self._buf
        buf += data
        n = len(buf)
        i = 0
        out: list[Event] = []
        while i < n:
            if self._skipping:
                j = buf.find(b'%', i)
                if j < 0:
                    i = n
                    break
                i = j + 1
                self._skipping = False
                continue
            avail = n - i
            reason = self._structure_error(buf, i, avail)
            if reason is not None:
                if not self._run_open:
                    out.append(FramingError(reason))
                    self._run_open = True
                self._skipping = True  # from byte i itself: a stray '%' there is skipped alone
                continue
            if avail < FRAME_LEN:
                break
            c = buf[i]
            r = buf[i + 1]
            if _is_digit(c) and _is_digit(r):
                out.append(Frame(c - ZERO, r - ZERO, buf[i + 3], buf[i + 5]))
            else:
                out.append(FramingError('command or robot id is not an ASCII digit', frame_shaped=True))
            self._run_open = False
            i += FRAME_LEN
        del buf[:i]
        return out

    @staticmethod
    def _structure_error(buf: bytearray, i: int, avail: int) -> str | None:
        if avail > 2 and buf[i + 2] != COMMA:
            return "byte 3 is not ','"
        if avail > 4 and buf[i + 4] != COMMA:
            return "byte 5 is not ','"
        if avail > 6 and buf[i + 6] != PERCENT:
            return "byte 7 is not '%'"
        return None


def _digit(value: int, what: str) -> int:
    if not 0 <= value <= 9:
        raise ValueError(f'{what} must be one digit 0-9, not {value}')
    return ZERO + value


def _byte(value: int, what: str) -> int:
    if not 0 <= value <= 255:
        raise ValueError(f'{what} must be a byte 0-255, not {value}')
    return value


def encode_request(command: int, robot: int, x: int = 0, y: int = 0) -> bytes:
    """A request frame ``C R , X , Y %`` (command and robot as digit values, X and Y raw bytes)."""
    return bytes(
        (_digit(command, 'command id'), _digit(robot, 'robot id'), COMMA, _byte(x, 'X'), COMMA, _byte(y, 'Y'), PERCENT)
    )


def encode_reply(command: int, robot: int, status: int) -> bytes:
    """A status reply ``C R , S , 0 %``; S is the status as an ASCII digit, V the ASCII digit ``0``."""
    return bytes((_digit(command, 'command id'), _digit(robot, 'robot id'), COMMA, _digit(status, 'status'), COMMA,
                  ZERO, PERCENT))


def encode_where(robot: int, x: int, y: int) -> bytes:
    """A WHERE reply ``7 R , X , Y %`` with the robot's cell as raw bytes (255, 255 = not seen)."""
    return bytes((ZERO + 7, _digit(robot, 'robot id'), COMMA, _byte(x, 'X'), COMMA, _byte(y, 'Y'), PERCENT))


def encode_notification(robot: int, reached: bool) -> bytes:
    """The end of a MOVE_TO: ``1 R , D , 0 %`` when reached, ``1 R , F , 0 %`` when failed or preempted."""
    return bytes((ZERO + 1, _digit(robot, 'robot id'), COMMA, ord('D') if reached else ord('F'), COMMA, ZERO,
                  PERCENT))


@dataclass(frozen=True, slots=True)
class Reply:
    """A reply frame as a client reads it.

    ``kind`` is ``'where'`` (``x``, ``y`` hold the cell), ``'done'`` or
    ``'failed'`` (a MOVE_TO notification), ``'status'`` (``status`` holds the
    digit) or ``'invalid'`` (not a reply this gateway sends).
    """

    command: int
    robot: int
    kind: str
    status: int = 0
    x: int = 0
    y: int = 0
    raw: bytes = b''

    def describe(self) -> str:
        """One human-readable line, e.g. ``7 1 , 120 , 80 %  WHERE robot 1 at cell (120, 80)``."""
        raw = self.raw
        if self.kind == 'invalid':
            return f'{raw!r}  not a reply frame'
        head = f'{chr(raw[0])} {chr(raw[1])} , '
        if self.kind == 'where':
            seen = 'not seen' if (self.x, self.y) == (NOT_SEEN, NOT_SEEN) else f'at cell ({self.x}, {self.y})'
            return f'{head}{self.x} , {self.y} %  WHERE robot {self.robot} {seen}'
        if self.kind in ('done', 'failed'):
            what = 'reached its goal' if self.kind == 'done' else 'failed or was preempted'
            return f'{head}{chr(raw[3])} , 0 %  MOVE_TO of robot {self.robot} {what}'
        return f'{head}{self.status} , {chr(raw[5])} %  status {self.status} ({STATUS_NAMES.get(self.status, "?")})'


STATUS_NAMES = {
    0: 'accepted',
    1: 'unknown command',
    2: 'unknown robot',
    3: 'parameter out of range',
    4: 'no path',
    5: 'robot or link unavailable',
    8: 'rate limited',
    9: 'malformed',
}


def decode_reply(raw: bytes) -> Reply:
    """Interpret seven bytes sent by the gateway (never raises)."""
    if (len(raw) != FRAME_LEN or raw[2] != COMMA or raw[4] != COMMA or raw[6] != PERCENT
            or not _is_digit(raw[0]) or not _is_digit(raw[1])):
        return Reply(-1, -1, 'invalid', raw=bytes(raw))
    command, robot = raw[0] - ZERO, raw[1] - ZERO
    if command == 7:
        return Reply(command, robot, 'where', x=raw[3], y=raw[5], raw=bytes(raw))
    if command == 1 and raw[3] in (ord('D'), ord('F')):
        return Reply(command, robot, 'done' if raw[3] == ord('D') else 'failed', raw=bytes(raw))
    if _is_digit(raw[3]):
        return Reply(command, robot, 'status', status=raw[3] - ZERO, raw=bytes(raw))
    return Reply(command, robot, 'invalid', raw=bytes(raw))

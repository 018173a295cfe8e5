"""Servo-controller wire protocols (no ROS): encoders and strict streaming decoders.

Three protocols, named as in the robots YAML ``protocol`` field:

``mini_ssc`` — Pololu Micro Serial Servo Controller in Mini SSC II mode.
    A command is 3 bytes ``FF servo pos``; pos 0..254 (255 is never a position).
    On the wire, servo numbers 0..7 drive servos 0..7 with the 90 degree range
    and 8..15 the same servos with the 180 degree range; a second controller
    (servo-number offset jumper) answers to 16..31 the same way, and so on.
    We always use the 180 degree range: channel ``c`` is wire number
    ``16 * (c // 8) + 8 + c % 8`` (channel 0 -> 8, channel 8 -> 24).
    Our pulse model: 180 degree range: ``pulse_us = 1500 + (pos - 127) * 2000 / 254``
    (500..2500 us); 90 degree range: ``1500 + (pos - 127) * 1000 / 254``.

``pololu`` — the same controller in Pololu mode: ``80 01 cmd servo data...``
    (0x80 start, device id 0x01), every byte after the start byte < 0x80.
    cmd 0 set parameters (1 data byte: bit 6 on, bit 5 direction, bits 0-4
    range), 1 set speed (1 byte, 0-127), 2 set position 7-bit (1 byte, 0-127),
    3 set position 8-bit (2 bytes: high bit, low 7 bits; 0-255), 4 set
    position absolute (2 bytes: value >> 7, value & 0x7F; 500-5500 in 0.5 us),
    5 set neutral (same data as 4). Example: servo 0 to 3000 (1500 us) is
    ``80 01 04 00 17 38``. Servo numbers 0..127 (8 per controller). The
    encoder uses command 4 for positions. Decoded 7-/8-bit positions are
    turned into pulses with the controller's default range 15 and neutral
    1500 us: 8-bit ``1500 + (pos - 127.5) * 15 * 0.5``, 7-bit
    ``1500 + (pos - 63.5) * 15`` (our model, documented in docs/robot_model.md).

``maestro`` — Pololu Maestro compact protocol: set target ``84 ch low high``
    with the target in quarter microseconds (``low = t & 0x7F``,
    ``high = (t >> 7) & 0x7F``; 1500 us = 6000 = ``84 00 70 2E``), and set
    multiple targets ``9F count first_ch (low high) * count``; channels 0..23.
    (The Pololu protocol form ``AA dev cmd&0x7F ...`` is not used.)

Encoders: :func:`encode_target` (one channel), :func:`encode_pose` (all
channels of a pose; Maestro uses 9F runs of consecutive channels).
:func:`pulse_to_value` / :func:`value_to_pulse` convert between microseconds
and the protocol's position unit; :func:`bytes_per_pose` counts bytes.

Decoders (for the simulator and tests): ``decoder = make_decoder(protocol)``;
``decoder.feed(data: bytes) -> list[ServoCommand]`` accepts any split of the
stream, returns complete commands, and counts malformed input in
``decoder.errors`` (bytes skipped to resynchronise on the next start byte,
out-of-range values, unknown commands or device ids); ``decoder.last_error``
says why. A :class:`ServoCommand` carries the *channel* (controller servo index
as the encoder's ``channel``; for Mini SSC the wire number is mapped back),
the raw value in protocol units, and ``pulse_us`` when it sets a position.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from smart_common.exceptions import ProtocolError

PROTOCOLS = ('mini_ssc', 'pololu', 'maestro')

# Position ranges in protocol units.
MINI_SSC_MAX = 254
POLOLU_ABS_MIN, POLOLU_ABS_MAX = 500, 5500
MAESTRO_MAX_TARGET = 0x3FFF
MAESTRO_CHANNELS = 24
POLOLU_DEVICE_ID = 0x01
POLOLU_MAX_SERVO = 127
MINI_SSC_MAX_CHANNEL = 8 * 16 - 1  # wire numbers stay below 255

_POLOLU_DATA_LEN = {0: 1, 1: 1, 2: 1, 3: 2, 4: 2, 5: 2}
POLOLU_COMMANDS = {0: 'set_parameters', 1: 'set_speed', 2: 'set_position_7bit', 3: 'set_position_8bit',
                   4: 'set_position_absolute', 5: 'set_neutral'}


@dataclass(frozen=True)
class ServoCommand:
    """One decoded command.

    ``command``: ``'set_position'`` (Mini SSC), a :data:`POLOLU_COMMANDS` name,
    or ``'set_target'`` (Maestro, also for each channel of a 9F).
    ``channel``: servo channel; ``value``: raw value in protocol units;
    ``pulse_us``: the commanded pulse width for position commands, else None.
    ``wire_servo``: the servo number as sent (differs from channel for Mini SSC).
    """

    protocol: str
    command: str
    channel: int
    value: int
    pulse_us: float | None
    wire_servo: int


def _check_protocol(protocol: str) -> None:
    if protocol not in PROTOCOLS:
        raise ProtocolError(f'unknown protocol {protocol!r}; expected one of {PROTOCOLS}')


# ------------------------------------------------------------------ units
def mini_ssc_wire_servo(channel: int, wide: bool = True) -> int:
    """Mini SSC II servo number for ``channel`` (180 degree range when ``wide``)."""
    if not 0 <= channel <= MINI_SSC_MAX_CHANNEL:
        raise ProtocolError(f'Mini SSC channel {channel} outside 0..{MINI_SSC_MAX_CHANNEL}')
    return 16 * (channel // 8) + (8 if wide else 0) + channel % 8


def mini_ssc_channel(wire_servo: int) -> tuple[int, bool]:
    """(channel, wide range) for a Mini SSC II wire servo number."""
    return 8 * (wire_servo // 16) + wire_servo % 8, bool(wire_servo & 8)


def pulse_to_value(protocol: str, pulse_us: float) -> int:
    """Nearest position value in ``protocol`` units for a pulse width (no clamping; see :func:`value_range`)."""
    _check_protocol(protocol)
    if protocol == 'mini_ssc':
        return round(127 + (pulse_us - 1500.0) * 254.0 / 2000.0)
    if protocol == 'pololu':
        return round(pulse_us * 2.0)
    return round(pulse_us * 4.0)


def value_to_pulse(protocol: str, value: int) -> float:
    """Pulse width (us) of a position value in ``protocol`` units."""
    _check_protocol(protocol)
    if protocol == 'mini_ssc':
        return 1500.0 + (value - 127) * 2000.0 / 254.0
    if protocol == 'pololu':
        return value / 2.0
    return value / 4.0


def value_range(protocol: str) -> tuple[int, int]:
    """Valid position values of ``protocol`` (inclusive)."""
    _check_protocol(protocol)
    if protocol == 'mini_ssc':
        return 0, MINI_SSC_MAX
    if protocol == 'pololu':
        return POLOLU_ABS_MIN, POLOLU_ABS_MAX
    return 0, MAESTRO_MAX_TARGET


def pulse_range(protocol: str) -> tuple[float, float]:
    """Pulse widths (us) the protocol can express."""
    lo, hi = value_range(protocol)
    return value_to_pulse(protocol, lo), value_to_pulse(protocol, hi)


# --------------------------------------------------------------- encoders
def _check_value(protocol: str, value: int) -> int:
    lo, hi = value_range(protocol)
    if not isinstance(value, int) or isinstance(value, bool):
        raise ProtocolError(f'{protocol}: position value must be an int, got {value!r}')
    if not lo <= value <= hi:
        raise ProtocolError(f'{protocol}: position value {value} outside {lo}..{hi}')
    return value


def encode_mini_ssc(channel: int, pos: int, wide: bool = True) -> bytes:
    """``FF servo pos`` for ``channel`` (wire number from :func:`mini_ssc_wire_servo`)."""
    return bytes([0xFF, mini_ssc_wire_servo(channel, wide), _check_value('mini_ssc', pos)])


def encode_pololu(command: int, servo: int, *data: int) -> bytes:
    """A Pololu-mode packet ``80 01 command servo data...`` (data bytes must already be 7-bit)."""
    if command not in _POLOLU_DATA_LEN:
        raise ProtocolError(f'Pololu mode: unknown command {command}; expected 0..5')
    if len(data) != _POLOLU_DATA_LEN[command]:
        raise ProtocolError(f'Pololu mode: command {command} takes {_POLOLU_DATA_LEN[command]} data bytes, '
                            f'got {len(data)}')
    if not 0 <= servo <= POLOLU_MAX_SERVO:
        raise ProtocolError(f'Pololu mode: servo {servo} outside 0..{POLOLU_MAX_SERVO}')
    for d in data:
        if not 0 <= d < 0x80:
            raise ProtocolError(f'Pololu mode: data byte {d:#x} is not below 0x80')
    return bytes([0x80, POLOLU_DEVICE_ID, command, servo, *data])


def encode_pololu_absolute(servo: int, value: int) -> bytes:
    """Pololu mode command 4: servo to absolute position 500..5500 (0.5 us units)."""
    v = _check_value('pololu', value)
    return encode_pololu(4, servo, v >> 7, v & 0x7F)


def encode_maestro_target(channel: int, target: int) -> bytes:
    """Maestro compact set target ``84 ch low high`` (target in 0.25 us)."""
    if not 0 <= channel < MAESTRO_CHANNELS:
        raise ProtocolError(f'Maestro: channel {channel} outside 0..{MAESTRO_CHANNELS - 1}')
    t = _check_value('maestro', target)
    return bytes([0x84, channel, t & 0x7F, (t >> 7) & 0x7F])


def encode_maestro_multi(first_channel: int, targets: Iterable[int]) -> bytes:
    """Maestro compact set multiple targets ``9F count first (low high)*count``."""
    ts = [_check_value('maestro', t) for t in targets]
    if not ts:
        raise ProtocolError('Maestro: set multiple targets needs at least one target')
    if not first_channel >= 0 or first_channel + len(ts) > MAESTRO_CHANNELS:
        raise ProtocolError(f'Maestro: channels {first_channel}..{first_channel + len(ts) - 1} '
                            f'outside 0..{MAESTRO_CHANNELS - 1}')
    out = bytearray([0x9F, len(ts), first_channel])
    for t in ts:
        out += bytes([t & 0x7F, (t >> 7) & 0x7F])
    return bytes(out)


def encode_target(protocol: str, channel: int, value: int) -> bytes:
    """One position command for ``channel`` with ``value`` in protocol units."""
    _check_protocol(protocol)
    if protocol == 'mini_ssc':
        return encode_mini_ssc(channel, value)
    if protocol == 'pololu':
        return encode_pololu_absolute(channel, value)
    return encode_maestro_target(channel, value)


def encode_pose_commands(protocol: str, values: Mapping[int, int]) -> list[bytes]:
    """A pose as a list of atomic commands (each must reach the wire whole), channels ascending.

    Mini SSC and Pololu mode: one command per channel. Maestro: one 9F per run of
    consecutive channels (a single ``84`` for a run of one).
    """
    _check_protocol(protocol)
    chans = sorted(values)
    if protocol != 'maestro':
        return [encode_target(protocol, c, int(values[c])) for c in chans]
    out: list[bytes] = []
    run: list[int] = []
    for c in chans:
        if run and c != run[-1] + 1:
            out.append(_maestro_run(run, values))
            run = []
        run.append(c)
    if run:
        out.append(_maestro_run(run, values))
    return out


def _maestro_run(run: list[int], values: Mapping[int, int]) -> bytes:
    if len(run) == 1:
        return encode_maestro_target(run[0], int(values[run[0]]))
    return encode_maestro_multi(run[0], [int(values[c]) for c in run])


def encode_pose(protocol: str, values: Mapping[int, int]) -> bytes:
    """All commands of a pose concatenated (see :func:`encode_pose_commands`)."""
    return b''.join(encode_pose_commands(protocol, values))


def bytes_per_pose(protocol: str, channels: Iterable[int]) -> int:
    """Bytes one pose of ``channels`` takes on the wire."""
    chans = list(channels)
    return len(encode_pose(protocol, {c: value_range(protocol)[0] for c in chans}))


# --------------------------------------------------------------- decoders
class _Decoder:
    """Common part of the streaming decoders: a byte buffer, an error counter."""

    protocol = ''

    def __init__(self) -> None:
        self._buf = bytearray()
        self.errors = 0
        self.last_error = ''
        self.commands = 0

    def _error(self, reason: str) -> None:
        self.errors += 1
        self.last_error = reason

    def feed(self, data: bytes) -> list[ServoCommand]:
        """Add bytes from the stream; return the commands completed by them."""
        self._buf += data
        out: list[ServoCommand] = []
        while self._buf:
            n = self._step(out)
            if n == 0:
                break
        self.commands += len(out)
        return out

    @property
    def pending(self) -> int:
        """Bytes held back waiting for the rest of a command."""
        return len(self._buf)

    def _skip_to_start(self, reason: str) -> int:
        """Drop bytes up to the next start byte (at least one); count one error."""
        i = 1
        while i < len(self._buf) and not self._is_start(self._buf[i]):
            i += 1
        self._error(reason)
        del self._buf[:i]
        return i

    def _is_start(self, b: int) -> bool:  # pragma: no cover - overridden
        raise NotImplementedError

    def _step(self, out: list[ServoCommand]) -> int:  # pragma: no cover - overridden
        raise NotImplementedError


class MiniSscDecoder(_Decoder):
    """Strict Mini SSC II decoder: ``FF servo pos``, servo != FF, pos 0..254."""

    protocol = 'mini_ssc'

    def _is_start(self, b: int) -> bool:
        return b == 0xFF

    def _step(self, out: list[ServoCommand]) -> int:
        buf = self._buf
        if buf[0] != 0xFF:
            return self._skip_to_start(f'byte {buf[0]:#04x} outside a command (expected FF)')
        if len(buf) < 2:
            return 0
        if buf[1] == 0xFF:
            return self._skip_to_start('servo number FF (a second sync byte)')
        if len(buf) < 3:
            return 0
        servo, pos = buf[1], buf[2]
        if pos == 0xFF:
            return self._skip_to_start(f'position FF for servo {servo}')
        channel, wide = mini_ssc_channel(servo)
        span = 2000.0 if wide else 1000.0
        out.append(ServoCommand('mini_ssc', 'set_position', channel, pos, 1500.0 + (pos - 127) * span / 254.0, servo))
        del buf[:3]
        return 3


class PololuDecoder(_Decoder):
    """Strict Pololu-mode decoder: ``80 01 cmd servo data...``, every byte after 80 below 0x80."""

    protocol = 'pololu'

    def _is_start(self, b: int) -> bool:
        return b == 0x80

    def _step(self, out: list[ServoCommand]) -> int:
        buf = self._buf
        if buf[0] != 0x80:
            return self._skip_to_start(f'byte {buf[0]:#04x} outside a packet (expected 80)')
        # Check every byte of this packet present so far before waiting for more.
        known = 4 + _POLOLU_DATA_LEN[buf[2]] if len(buf) > 2 and buf[2] in _POLOLU_DATA_LEN else 3
        for i in range(1, min(len(buf), known)):
            if buf[i] >= 0x80:
                return self._skip_to_start(f'byte {buf[i]:#04x} at packet offset {i} is not below 0x80')
        if len(buf) < 2:
            return 0
        if buf[1] != POLOLU_DEVICE_ID:
            return self._skip_to_start(f'device id {buf[1]:#04x} (expected 01)')
        if len(buf) < 3:
            return 0
        cmd = buf[2]
        if cmd not in _POLOLU_DATA_LEN:
            return self._skip_to_start(f'unknown Pololu-mode command {cmd}')
        n = 4 + _POLOLU_DATA_LEN[cmd]
        if len(buf) < n:
            return 0
        servo = buf[3]
        data = bytes(buf[4:n])
        del buf[:n]
        if cmd in (4, 5):
            value = (data[0] << 7) | data[1]
            if not POLOLU_ABS_MIN <= value <= POLOLU_ABS_MAX:
                self._error(f'absolute position {value} outside {POLOLU_ABS_MIN}..{POLOLU_ABS_MAX} (servo {servo})')
                return n
            pulse = value / 2.0 if cmd == 4 else None
        elif cmd == 3:
            if data[0] > 1:
                self._error(f'8-bit position high byte {data[0]} (must be 0 or 1, servo {servo})')
                return n
            value = (data[0] << 7) | data[1]
            pulse = 1500.0 + (value - 127.5) * 15 * 0.5
        elif cmd == 2:
            value = data[0]
            pulse = 1500.0 + (value - 63.5) * 15
        else:
            value = data[0]
            pulse = None
        out.append(ServoCommand('pololu', POLOLU_COMMANDS[cmd], servo, value, pulse, servo))
        return n


class MaestroDecoder(_Decoder):
    """Strict Maestro compact decoder: ``84 ch low high`` and ``9F count first (low high)*``."""

    protocol = 'maestro'

    def _is_start(self, b: int) -> bool:
        return b >= 0x80

    def _step(self, out: list[ServoCommand]) -> int:
        buf = self._buf
        cmd = buf[0]
        if cmd not in (0x84, 0x9F):
            if cmd >= 0x80:
                self._error(f'unsupported Maestro command {cmd:#04x}')
                del buf[:1]
                return 1
            return self._skip_to_start(f'byte {cmd:#04x} outside a command')
        for i in range(1, len(buf)):
            if buf[i] >= 0x80:
                # A new command byte inside this one: the command was cut short.
                if (cmd == 0x84 and i < 4) or (cmd == 0x9F and (i < 3 or i < 3 + 2 * buf[1])):
                    return self._skip_to_start(f'command {cmd:#04x} cut short by byte {buf[i]:#04x}')
                break
        if cmd == 0x84:
            if len(buf) < 4:
                return 0
            ch, t = buf[1], buf[2] | (buf[3] << 7)
            del buf[:4]
            if ch >= MAESTRO_CHANNELS:
                self._error(f'channel {ch} outside 0..{MAESTRO_CHANNELS - 1}')
                return 4
            out.append(ServoCommand('maestro', 'set_target', ch, t, t / 4.0, ch))
            return 4
        if len(buf) < 3:
            return 0
        count, first = buf[1], buf[2]
        n = 3 + 2 * count
        if len(buf) < n:
            return 0
        if count == 0 or first + count > MAESTRO_CHANNELS:
            del buf[:n]
            self._error(f'set multiple targets: {count} channels from {first} outside 0..{MAESTRO_CHANNELS - 1}')
            return n
        for k in range(count):
            t = buf[3 + 2 * k] | (buf[4 + 2 * k] << 7)
            out.append(ServoCommand('maestro', 'set_target', first + k, t, t / 4.0, first + k))
        del buf[:n]
        return n


def make_decoder(protocol: str) -> MiniSscDecoder | PololuDecoder | MaestroDecoder:
    """A fresh streaming decoder for ``protocol``."""
    _check_protocol(protocol)
    return {'mini_ssc': MiniSscDecoder, 'pololu': PololuDecoder, 'maestro': MaestroDecoder}[protocol]()

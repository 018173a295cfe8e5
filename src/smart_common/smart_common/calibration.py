"""Joint value <-> servo value, per channel (no ROS).

A channel's calibration maps the joint value q (rad for hip/knee, m for ext)
to a pulse width, then the protocol maps the pulse to its position unit
(:mod:`smart_common.protocols`)::

    pulse_us = neutral_us + direction * scale * (q - zero)

``scale`` is us per rad (revolute) or us per m (ext), ``direction`` +1 or -1
(a mirrored servo), ``zero`` the joint value at ``neutral_us``. The channel's
``min_us``/``max_us`` are the servo's mechanical limits. A target outside them
(or outside what the protocol can express) is **clamped** and reported, never
sent raw: :meth:`Calibration.joint_to_servo` returns a :class:`ServoTarget`
with ``clamped=True`` and the calibration counts it in ``clamp_count``.

The inverse, :meth:`Calibration.servo_to_joint`, is what the simulator uses to
turn decoded servo values back into joint values.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from smart_common import protocols
from smart_common.exceptions import CalibrationError


@dataclass(frozen=True)
class ChannelCalibration:
    """Calibration of one servo channel (see the module docstring for the formula)."""

    channel: int
    joint: str  # '<leg name>.<hip|knee|ext>'
    neutral_us: float = 1500.0
    scale: float = 636.62
    direction: int = 1
    zero: float = 0.0
    min_us: float = 800.0
    max_us: float = 2200.0

    def __post_init__(self) -> None:
        if self.direction not in (1, -1):
            raise CalibrationError(f'channel {self.channel}: direction must be 1 or -1, got {self.direction}')
        if not self.scale > 0:
            raise CalibrationError(f'channel {self.channel}: scale must be > 0, got {self.scale}')
        if not self.min_us < self.max_us:
            raise CalibrationError(f'channel {self.channel}: min_us {self.min_us} must be below max_us {self.max_us}')

    def joint_to_pulse(self, q: float) -> float:
        """Pulse width (us) for joint value ``q``, not clamped."""
        return self.neutral_us + self.direction * self.scale * (q - self.zero)

    def pulse_to_joint(self, pulse_us: float) -> float:
        """Joint value for a pulse width."""
        return self.zero + (pulse_us - self.neutral_us) / (self.direction * self.scale)


@dataclass(frozen=True)
class ServoTarget:
    """A channel's target: ``value`` in protocol units (what goes on the wire), its pulse, clamped or not."""

    channel: int
    value: int
    pulse_us: float
    clamped: bool
    requested_us: float


@dataclass
class Calibration:
    """The calibrations of every channel of a robot, by channel number."""

    channels: Mapping[int, ChannelCalibration]
    clamp_count: int = 0
    last_clamp: str = ''

    def channel(self, channel: int) -> ChannelCalibration:
        """The calibration of ``channel``; :class:`CalibrationError` if it has none."""
        try:
            return self.channels[channel]
        except KeyError:
            raise CalibrationError(f'channel {channel} has no calibration') from None

    def joint_to_servo(self, channel: int, q: float, protocol: str) -> ServoTarget:
        """Servo value (protocol units) for joint value ``q`` on ``channel``, clamped to the limits."""
        cal = self.channel(channel)
        want = cal.joint_to_pulse(q)
        plo, phi = protocols.pulse_range(protocol)
        lo, hi = max(cal.min_us, plo), min(cal.max_us, phi)
        pulse = min(max(want, lo), hi)
        value = protocols.pulse_to_value(protocol, pulse)
        vlo, vhi = protocols.value_range(protocol)
        # Rounding must not step outside the clamped pulse range either.
        while value > vlo and protocols.value_to_pulse(protocol, value) < lo - 1e-9:
            value += 1
        while value < vhi and protocols.value_to_pulse(protocol, value) > hi + 1e-9:
            value -= 1
        value = min(max(value, vlo), vhi)
        clamped = pulse != want
        if clamped:
            self.clamp_count += 1
            self.last_clamp = (f'channel {channel} ({cal.joint}): {q:.4f} needs {want:.1f} us, '
                               f'clamped to {pulse:.1f} us')
        return ServoTarget(channel, value, protocols.value_to_pulse(protocol, value), clamped, want)

    def servo_to_joint(self, channel: int, value: int, protocol: str) -> float:
        """Joint value of servo ``value`` (protocol units) on ``channel``."""
        return self.channel(channel).pulse_to_joint(protocols.value_to_pulse(protocol, value))

    def pulse_to_joint(self, channel: int, pulse_us: float) -> float:
        """Joint value of a pulse width on ``channel`` (decoders give pulses)."""
        return self.channel(channel).pulse_to_joint(pulse_us)

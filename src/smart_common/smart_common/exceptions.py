"""Exceptions of smart_common (the robot model and the shared files).

Every error this package raises on bad input derives from :class:`ModelError`,
so a caller can catch the whole family; the subclasses say which part failed.
"""

from __future__ import annotations

from smart_common.text import shown


class ModelError(Exception):
    """Base class of every error raised by smart_common."""


class ConfigError(ModelError):
    """A robots YAML or robot description is malformed.

    The message names the file, the field (a dotted path such as
    ``robots[1].baud``) and the reason.
    """

    def __init__(self, file: str, field: str, reason: str) -> None:
        self.file = str(file)
        self.field = field
        self.reason = reason
        super().__init__(f'{self.file}: {field}: {reason}')


class DuplicateKeyError(ModelError):
    """A YAML mapping gives a key twice (PyYAML, and rcl, would keep the last value without a word).

    The message names the key and both lines: ``duplicate key 'baud' (line 4; first on line 3)``.
    """

    def __init__(self, key: object, line: int, first_line: int) -> None:
        self.key = key
        self.line = line
        self.first_line = first_line
        super().__init__(f'duplicate key {shown(key)} (line {line}; first on line {first_line})')


class KinematicsError(ModelError):
    """A foot point cannot be reached: outside the workspace or beyond a joint limit."""


class BlindGapError(KinematicsError):
    """The foot point lies in the blind gap around the hip's vertical axis.

    There the hip angle (and hence the knee configuration) is not determined by
    the foot point; see :func:`smart_common.kinematics.Leg.ik`.
    """


class ProtocolError(ModelError):
    """A servo command cannot be encoded (bad servo number, value out of the protocol's range)."""


class CalibrationError(ModelError):
    """A joint or channel has no calibration, or a calibration is inconsistent."""


class HomographyError(ModelError):
    """A homography that cannot be used: not finite, singular, or fitted from degenerate points."""


class GaitError(ModelError):
    """A gait cannot be generated: a keyframe is not reachable within the joint limits."""


class MoveFileError(ModelError):
    """A basic-move file is malformed; the message names file, line and reason."""

    def __init__(self, file: str, line: int, reason: str) -> None:
        self.file = str(file)
        self.line = line
        self.reason = reason
        super().__init__(f'{self.file}:{line}: {reason}')

"""The servo keyframes each robot of a robots file plays (no ROS): move files → calibration → protocol units.

One path from the basic-move files to what a link sends, for every robot:
the kind's move files (``smart_common.moves``, read once per kind) → joint
values (the kind's calibration) → the robot's own calibration (its overrides
in the robots file) → its protocol's position units, clamped to the channel's
limits and counted (``to_servo_poses``). The link then encodes each pose as
wire commands (:func:`smart_bt_bridge.player.encode_frames`). A per-robot
adjustment of the servo values (trims) belongs in this path, between the
calibration and the poses.
"""

from __future__ import annotations

from dataclasses import dataclass

from smart_common.moves import BasicMove, ServoPose, load_moves_for, to_servo_poses
from smart_common.robot_config import RobotConfig, RobotDescription, RobotsConfig, load_description


@dataclass(frozen=True)
class RobotKeyframes:
    """One robot's basic moves as servo poses in its protocol's units, and what had to be clamped."""

    poses: dict[str, list[ServoPose]]
    clamped: int  # servo targets of the moves outside the channels' limits (sent clamped)
    last_clamp: str  # the last of them in words ('' = none)


def robot_keyframes(robot: RobotConfig, moves: dict[str, BasicMove], kind_desc: RobotDescription) -> RobotKeyframes:
    """``robot``'s poses of ``moves`` (its kind's basic moves; ``kind_desc`` its kind's shipped description)."""
    poses = {name: to_servo_poses(move, robot, kind_desc) for name, move in moves.items()}
    clamped = sum(len(p.clamped) for ps in poses.values() for p in ps)
    return RobotKeyframes(poses, clamped, robot.description.calibration.last_clamp if clamped else '')


def load_keyframes(robots: RobotsConfig, moves_dir: str | None = None) -> dict[int, RobotKeyframes]:
    """Every robot's keyframes by robot id; the move files are read once per kind (MoveFileError, ConfigError)."""
    by_kind: dict[str, tuple[dict[str, BasicMove], RobotDescription]] = {}
    out = {}
    for robot in robots.robots:
        if robot.kind not in by_kind:
            by_kind[robot.kind] = (load_moves_for(robot.kind, moves_dir), load_description(robot.kind))
        out[robot.id] = robot_keyframes(robot, *by_kind[robot.kind])
    return out

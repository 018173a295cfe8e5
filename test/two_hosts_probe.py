"""A listener on one "host" of the two-host test: prints what it sees as JSON lines, one per event.

    python test/two_hosts_probe.py ROBOT_ID [ROBOT_ID ...]

Lines: ``{"ready": true}`` once subscribed; ``{"motion": t, "robot": id,
"primitive": p, "seq": s}`` per motion command; ``{"world": t, "stale": b,
"capture": c}`` for every 10th world and every stale one (t: wall clock on
receipt, c: the world's capture stamp). Stops on SIGINT.
"""

from __future__ import annotations

import json
import sys


def main(argv: list[str]) -> int:
    import time

    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from smart_msgs.msg import MotionCommand, WorldState

    rclpy.init()
    node = rclpy.create_node('two_hosts_probe')
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    count = [0]

    def out(record: dict) -> None:
        sys.stdout.write(json.dumps(record) + '\n')
        sys.stdout.flush()

    def on_motion(m: MotionCommand) -> None:
        out({'motion': time.time(), 'robot': m.robot_id, 'primitive': int(m.primitive), 'seq': m.sequence})

    def on_world(w: WorldState) -> None:
        count[0] += 1
        if w.stale or count[0] % 10 == 0:
            out({'world': time.time(), 'stale': bool(w.stale),
                 'capture': w.header.stamp.sec + w.header.stamp.nanosec * 1e-9})

    for rid in (int(a) for a in argv):
        node.create_subscription(MotionCommand, f'/smart/robot_{rid}/motion', on_motion, reliable)
    node.create_subscription(WorldState, '/smart/world', on_world, QoSProfile(depth=10,
                             reliability=ReliabilityPolicy.RELIABLE))
    out({'ready': True})
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))

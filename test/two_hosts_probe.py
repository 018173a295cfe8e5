"""A listener on one "host" of the two-host test: prints what it sees as JSON lines, one per event.

    python test/two_hosts_probe.py ROBOT_ID [ROBOT_ID ...] [--bytes TOPIC ...]

Lines: ``{"ready": true}`` once subscribed; ``{"motion": t, "robot": id,
"primitive": p, "seq": s}`` per motion command; ``{"world": t, "stale": b,
"capture": c}`` for every 10th world and every stale one (t: wall clock on
receipt, c: the world's capture stamp). With ``--bytes``: the named topics are
also read serialized (``raw=True``) and ``{"bytes": t, "topics": {name: [messages,
bytes]}}`` is printed once a second (totals so far). Stops on SIGINT.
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

    ids, topics = (argv[:argv.index('--bytes')], argv[argv.index('--bytes') + 1:]) if '--bytes' in argv \
        else (argv, [])
    totals: dict[str, list[int]] = {}
    if topics:
        import importlib

        from rclpy.qos import qos_profile_sensor_data

        best_effort = QoSProfile(depth=1, reliability=qos_profile_sensor_data.reliability)
        wanted = set(topics)
        types: dict[str, str] = {}
        deadline = time.monotonic() + 20
        while wanted - set(types) and time.monotonic() < deadline:  # the types, from discovery
            rclpy.spin_once(node, timeout_sec=0.2)
            types = {n: ts[0] for n, ts in node.get_topic_names_and_types() if n in wanted and ts}
        for name, type_name in types.items():
            totals[name] = [0, 0]
            qos = best_effort if 'image' in name else QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)

            def count_bytes(data: bytes, name: str = name) -> None:
                totals[name][0] += 1
                totals[name][1] += len(data)

            package, _, message = type_name.partition('/msg/')  # 'smart_msgs/msg/WorldState'
            msg_type = getattr(importlib.import_module(f'{package}.msg'), message)
            node.create_subscription(msg_type, name, count_bytes, qos, raw=True)
        node.create_timer(1.0, lambda: out({'bytes': time.time(), 'topics': totals}))
    for rid in (int(a) for a in ids):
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

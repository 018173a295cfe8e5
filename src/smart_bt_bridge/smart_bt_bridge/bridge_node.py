"""The ``bt_bridge`` node: one node for every robot of a robots YAML, one serial link each.

The node is a thin shell around :class:`smart_bt_bridge.link.SerialLink`: it
reads the robots file and the basic-move files once, starts one link (writer
thread + bounded queue) per robot, turns ``smart_msgs/MotionCommand`` into
:class:`~smart_bt_bridge.link.Motion` and link states into
``smart_msgs/RobotLink`` and ``/diagnostics``. Link threads hand their states
over through a queue and a guard condition, so every publish happens on the
executor thread. A fault in one link never touches the others.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
import queue
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from smart_bt_bridge.keyframes import load_keyframes
from smart_bt_bridge.link import LinkOptions, Motion, SerialLink
from smart_common import topics
from smart_common.exceptions import ConfigError, ModelError
from smart_common.paths import config_file
from smart_common.records import LinkState
from smart_common.robot_config import RobotsConfig, load_robots
from smart_msgs.msg import MotionCommand, RobotLink
from smart_ros.node_main import run_node
from smart_ros.param_spec import param
from smart_ros.params import ParameterError, declare_config
from smart_ros.records import fill_link_msg

LINK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
MOTION_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


@dataclass(frozen=True)
class BridgeConfig:
    """The node's parameters, all read once at start (docs/bt_bridge.md)."""

    robots_file: str = param('', 'robots YAML; empty = config/robots.yaml of the repository')
    moves_dir: str = param('', 'folder with <kind>/<move>.txt basic moves; empty = share/smart_common/moves, then '
                               'the source tree')
    watchdog_timeout: float = param(4.0, "time a walking robot may overrun its command's expected end before it "
                                         'is stopped; 0 = off', unit='s', range=(0.0, None))
    max_silence: float = param(3.0, 'time without any motion command or keep-alive (same sequence) after which a '
                                    'walking robot is stopped; never within its first gait cycle; 0 = off',
                               unit='s', range=(0.0, None))
    reconnect_backoff_min: float = param(0.5, 'first wait before reopening a failed port', unit='s',
                                         range=(0.0, None), min_exclusive=True)
    reconnect_backoff_max: float = param(2.0, 'longest wait between reopen attempts (the wait doubles); at least '
                                              'reconnect_backoff_min', unit='s', range=(0.0, None),
                                         min_exclusive=True)
    max_in_flight_bytes: int = param(32, 'bytes written but not yet carried by the line, at most (9600 baud: '
                                         '33 ms)', unit='B', range=(1, None))
    queue_size: int = param(4, 'motion commands waiting per robot, at most (the newest wins)', range=(1, None))
    at_guard_time: float = param(0.1, 'time between the AT-script lines sent on connect', unit='s',
                                 range=(0.0, None))
    poll_interval: float = param(0.1, 'time between reads of the port (notices a closed socket)', unit='s',
                                 range=(0.0, 1.0), min_exclusive=True)
    diagnostics_period: float = param(1.0, 'time between /diagnostics messages', unit='s', range=(0.0, None),
                                      min_exclusive=True)

    def __post_init__(self) -> None:
        if self.reconnect_backoff_min > self.reconnect_backoff_max:
            raise ConfigError('parameters', 'reconnect_backoff_min',
                              'need reconnect_backoff_min <= reconnect_backoff_max')

    def link_options(self) -> LinkOptions:
        return LinkOptions(
            max_in_flight_bytes=self.max_in_flight_bytes,
            reconnect_min=self.reconnect_backoff_min,
            reconnect_max=self.reconnect_backoff_max,
            watchdog_timeout=self.watchdog_timeout,
            max_silence=self.max_silence,
            at_guard=self.at_guard_time,
            poll_interval=self.poll_interval,
            queue_size=self.queue_size,
        )


class BridgeNode(Node):
    """bt_bridge: plays basic moves on every robot's serial link.

    Parameters (the fields of :class:`BridgeConfig`, read-only, see docs/bt_bridge.md): robots_file, moves_dir,
    watchdog_timeout, max_silence, reconnect_backoff_min, reconnect_backoff_max,
    max_in_flight_bytes, queue_size, at_guard_time, poll_interval, diagnostics_period.

    Subscribes ``/smart/robot_<id>/motion`` (smart_msgs/MotionCommand, reliable, depth 10).
    Publishes ``/smart/robot_<id>/link`` (smart_msgs/RobotLink, reliable, transient local,
    depth 1) on every change, and ``/diagnostics`` (one status per link) every
    ``diagnostics_period``. Raises ConfigError/MoveFileError at construction on a bad
    robots file or move file, ParameterError on a bad parameter value.
    """

    def __init__(self, **kwargs) -> None:
        super().__init__('bt_bridge', **kwargs)
        self.config: BridgeConfig = declare_config(self, BridgeConfig)
        robots_file = self.config.robots_file or str(config_file('robots.yaml'))
        self.robots: RobotsConfig = load_robots(robots_file)
        self._states: queue.SimpleQueue[LinkState] = queue.SimpleQueue()
        self._wake = self.create_guard_condition(self._states_callback)
        self._link_pubs = {}
        self.links: dict[int, SerialLink] = {}
        keyframes = load_keyframes(self.robots, self.config.moves_dir or None)
        for robot in self.robots.robots:
            frames = keyframes[robot.id]
            if frames.clamped:
                self.get_logger().warning(f'robot {robot.id}: {frames.clamped} servo targets of its moves clamped '
                                          f'({frames.last_clamp})')
            self.links[robot.id] = SerialLink(
                robot.id, robot.serial_url, robot.baud, robot.protocol, frames.poses,
                at_script=robot.at_script, options=self.config.link_options(),
                on_change=self._link_changed, log=self._link_log)
            # No QoS-event handlers on the 2 x 9 per-robot topics: each would be two more waitables
            # the executor rebuilds its wait set with on every wake-up (see supervisor_node.py).
            self._link_pubs[robot.id] = self.create_publisher(
                RobotLink, topics.robot_topic(robot.id, topics.LINK), LINK_QOS,
                event_callbacks=PublisherEventCallbacks(use_default_callbacks=False))
            self.create_subscription(MotionCommand, topics.robot_topic(robot.id, topics.MOTION),
                                     lambda msg, rid=robot.id: self.motion_callback(rid, msg), MOTION_QOS,
                                     event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
        self._diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
        self.create_timer(self.config.diagnostics_period, self.diagnostics_callback)
        for rid, link in self.links.items():
            self._publish_link(link.state())
            link.start()
            self.get_logger().info(f'robot {rid}: {link.protocol} on {link.url} at {link.baud} baud')

    # --------------------------------------------------------- callbacks
    def motion_callback(self, robot_id: int, msg: MotionCommand) -> None:
        """A MotionCommand for ``robot_id``: hand it to the robot's link (refused while the link is down)."""
        if msg.robot_id != robot_id:
            self.get_logger().warning(f'{topics.robot_topic(robot_id, topics.MOTION)}: command for robot '
                                      f'{msg.robot_id} ignored', throttle_duration_sec=5.0)
            return
        link = self.links[robot_id]
        ok, reason = link.submit(Motion(int(msg.primitive), int(msg.steps), int(msg.sequence), time.monotonic()))
        if ok and reason:  # a keep-alive: refreshes the silence watchdog, the move plays on
            self.get_logger().debug(f'robot {robot_id}: motion {msg.sequence}: {reason}')
        elif not ok:
            self.get_logger().warning(f'robot {robot_id}: motion {msg.sequence} refused: {reason}',
                                      throttle_duration_sec=1.0)

    def _link_changed(self, state: LinkState) -> None:
        """Called from a link thread: hand the state to the executor."""
        self._states.put(state)
        # A link thread still finishing while the node is destroyed must not raise.
        with contextlib.suppress(Exception):
            self._wake.trigger()

    def _link_log(self, level: str, text: str) -> None:
        # rclpy caches the severity per call site: one call site per level.
        if level == 'warn':
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)

    def _states_callback(self) -> None:
        latest: dict[int, LinkState] = {}
        while True:
            try:
                s = self._states.get_nowait()
            except queue.Empty:
                break
            prev = latest.get(s.robot_id)
            # Keep every step boundary and busy edge; collapse pure counter updates.
            if prev is not None and (prev.steps_done != s.steps_done or prev.busy != s.busy
                                     or prev.connected != s.connected or prev.sequence != s.sequence):
                self._publish_link(prev)
            latest[s.robot_id] = s
        for s in latest.values():
            self._publish_link(s)

    def _publish_link(self, s: LinkState) -> None:
        msg = fill_link_msg(RobotLink(), s)
        msg.header.stamp = self.get_clock().now().to_msg()
        self._link_pubs[s.robot_id].publish(msg)

    def diagnostics_callback(self) -> None:
        """One DiagnosticStatus per link."""
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        for rid, link in self.links.items():
            s = link.state()
            st = DiagnosticStatus()
            st.name = f'bt_bridge: robot {rid} link'
            st.hardware_id = link.url
            if not s.connected:
                st.level, st.message = DiagnosticStatus.ERROR, f'disconnected: {s.last_error or "not open yet"}'
            elif s.clamped or s.watchdog_stops:
                st.level, st.message = DiagnosticStatus.WARN, 'connected (clamped targets or watchdog stops)'
            else:
                st.level, st.message = DiagnosticStatus.OK, 'walking' if s.busy else 'connected'
            values = {
                'connected': s.connected, 'bytes_sent': s.bytes_sent, 'bytes_received': s.bytes_received,
                'queue_depth': s.queue_depth, 'reconnects': s.reconnects, 'refused': s.refused,
                'last_error': s.last_error, 'busy': s.busy, 'sequence': s.sequence, 'steps_done': s.steps_done,
                'steps_total': s.steps_total, 'preempted': s.preempted, 'superseded': s.superseded,
                'watchdog_stops': s.watchdog_stops, 'keepalives': s.keepalives, 'clamped_targets': s.clamped,
                'protocol': link.protocol,
                'baud': link.baud,
            }
            st.values = [KeyValue(key=k, value=str(v).lower() if isinstance(v, bool) else str(v))
                         for k, v in values.items()]
            arr.status.append(st)
        self._diag_pub.publish(arr)

    def destroy_node(self) -> None:
        for link in self.links.values():
            link.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Entry point of ``bt_bridge``."""
    return run_node('bt_bridge', BridgeNode, (ModelError, ParameterError), args=args)


if __name__ == '__main__':
    sys.exit(main())

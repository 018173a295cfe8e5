"""The ``replay`` node: publishes a recording back with its original timing (a thin shell).

The timing and the JPEG → image decoding are :mod:`smart_record.replay`'s;
this node only creates one publisher per topic with the recorded QoS and
publishes the serialized bytes from a thread of its own (the executor only
answers discovery), then ends.
"""

from __future__ import annotations

from dataclasses import dataclass
import threading
import time

from rcl_interfaces.msg import ParameterDescriptor
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from smart_record import bag
from smart_record.exceptions import RecordError
from smart_record.recorder_node import message_class
from smart_record.replay import plan_topics, schedule


@dataclass(frozen=True)
class ReplayConfig:
    bag: str = ''
    rate: float = 1.0
    start: float = 0.0
    topics: tuple[str, ...] = ()
    wait_for_subscribers: float = 0.0
    exit_when_done: bool = True


def publisher_qos(info: bag.TopicInfo | None) -> QoSProfile:
    q = info.qos[0] if info and info.qos else bag.Qos()
    return QoSProfile(depth=max(1, q.depth),
                      reliability=ReliabilityPolicy.BEST_EFFORT if q.reliability == 'best_effort'
                      else ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if q.durability == 'transient_local'
                      else DurabilityPolicy.VOLATILE)


class ReplayNode(Node):
    """Publishes a recording: every topic, or ``topics``, from ``start`` s at ``rate`` × real time.

    Parameters: ``bag`` (the recording's folder), ``rate``, ``start`` (s into
    the recording), ``topics`` (string array; empty = all; naming
    ``/smart/camera/image_raw`` replays a JPEG recording's images decoded),
    ``wait_for_subscribers`` (s to wait for a subscriber of every topic first),
    ``exit_when_done`` (false: stay up after the last message, as a part of
    ``scripts/run.sh --replay``, whose parts are restarted when they end).
    """

    def __init__(self) -> None:
        super().__init__('replay')
        self.config = self._declare_parameters()
        self.table = bag.topic_table(self.config.bag)  # BagError: not a recording
        self.plan = plan_topics(self.table, list(self.config.topics) or None)
        self._pubs = {}
        for recorded, target in self.plan.items():
            info = self.table.get(recorded)
            msgtype = 'sensor_msgs/msg/Image' if target != recorded else info.msgtype
            self._pubs[target] = self.create_publisher(message_class(msgtype), target,
                                                       publisher_qos(self.table.get(target) or info))
        self.published = 0
        self.done = threading.Event()
        self.error = ''
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='replay', daemon=True)
        self.get_logger().info(f'replaying {self.config.bag}: {", ".join(sorted(self._pubs))} at '
                               f'{self.config.rate:g}x from {self.config.start:g} s')
        self._thread.start()

    def _declare_parameters(self) -> ReplayConfig:
        d = ReplayConfig()

        def declare(name: str, default, text: str):
            return self.declare_parameter(name, default, ParameterDescriptor(description=text)).value

        topics = declare('topics', [''], 'topics to replay (empty = all)')
        return ReplayConfig(bag=str(declare('bag', d.bag, "the recording's folder")),
                            rate=float(declare('rate', d.rate, 'speed, 1 = as recorded')),
                            start=float(declare('start', d.start, 's into the recording to start at')),
                            topics=tuple(t for t in topics if t),
                            wait_for_subscribers=float(declare('wait_for_subscribers', d.wait_for_subscribers,
                                                               's to wait for subscribers before the first message')),
                            exit_when_done=bool(declare('exit_when_done', d.exit_when_done,
                                                        'end the node after the last message')))

    def _run(self) -> None:
        try:
            deadline = time.monotonic() + self.config.wait_for_subscribers
            while time.monotonic() < deadline and not self._stop.is_set():
                if all(p.get_subscription_count() > 0 for p in self._pubs.values()):
                    break
                self._stop.wait(0.05)
            t0 = time.monotonic()
            for item in schedule(self.config.bag, self.plan, self.config.rate, self.config.start):
                if self._stop.wait(max(0.0, t0 + item.due - time.monotonic())):
                    return
                self._pubs[item.topic].publish(item.data)  # serialized bytes, published as they are
                self.published += 1
        except RecordError as err:
            self.error = str(err)
        finally:
            self.done.set()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5)


def main(args: list[str] | None = None) -> None:
    rclpy.init(args=args)
    try:
        node = ReplayNode()
    except RecordError as err:
        print(f'replay: {err}', flush=True)
        rclpy.try_shutdown()
        raise SystemExit(1) from err
    code = 0
    try:
        while rclpy.ok() and not node.done.is_set():
            rclpy.spin_once(node, timeout_sec=0.1)
        if node.error:
            node.get_logger().error(f'replay: {node.error}')
            code = 1
        else:
            node.get_logger().info(f'replay done: {node.published} messages')
        if not node.config.exit_when_done:
            rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.stop()
        node.destroy_node()
        rclpy.try_shutdown()
    if code:
        raise SystemExit(code)

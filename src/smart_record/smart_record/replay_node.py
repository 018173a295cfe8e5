"""The ``replay`` node: publishes a recording back with its original timing (a thin shell).

The timing and the JPEG → image decoding are :mod:`smart_record.replay`'s;
this node only creates one publisher per topic with the recorded QoS and
publishes the serialized bytes from a thread of its own (the executor only
answers discovery), then ends.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
import threading
import time

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from smart_record import bag
from smart_record.exceptions import RecordError
from smart_record.recorder_node import message_class
from smart_record.replay import schedule, topic_routes
from smart_ros.node_main import run_node
from smart_ros.param_spec import param
from smart_ros.params import ParameterError, declare_config


@dataclass(frozen=True)
class ReplayConfig:
    """The replay node's parameters, read once at start (docs/recording.md)."""

    bag: str = param('', "the recording's folder (empty or not a recording: the node does not start)")
    rate: float = param(1.0, 'speed, 1 = as recorded', range=(0.0, None), min_exclusive=True)
    start: float = param(0.0, 'time into the recording to start at', unit='s', range=(0.0, None))
    topics: tuple[str, ...] = param((), 'topics to replay (unset = all); naming the raw camera topic replays a '
                                        "JPEG recording's images decoded", example='[/smart/camera/image_raw]')
    wait_for_subscribers: float = param(0.0, 'time to wait for a subscriber of every topic before the first '
                                             'message', unit='s', range=(0.0, None))
    exit_when_done: bool = param(True, 'end the node after the last message (false: stay up, as a part of '
                                       'scripts/run.sh --replay)')


def publisher_qos(info: bag.TopicInfo | None) -> QoSProfile:
    q = info.qos[0] if info and info.qos else bag.Qos()
    return QoSProfile(depth=max(1, q.depth),
                      reliability=ReliabilityPolicy.BEST_EFFORT if q.reliability == 'best_effort'
                      else ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if q.durability == 'transient_local'
                      else DurabilityPolicy.VOLATILE)


class ReplayNode(Node):
    """Publishes a recording: every topic, or ``topics``, from ``start`` s at ``rate`` × real time.

    Parameters (the fields of :class:`ReplayConfig`, read-only; docs/recording.md): ``bag``,
    ``rate``, ``start``, ``topics`` (naming ``/smart/camera/image_raw`` replays a JPEG
    recording's images decoded), ``wait_for_subscribers``, ``exit_when_done`` (false:
    stay up after the last message, as a part of ``scripts/run.sh --replay``, whose
    parts are restarted when they end). Raises ParameterError on a bad value and
    BagError / RecordError when ``bag`` is not a recording or lacks a topic asked for.
    """

    def __init__(self, **kwargs) -> None:
        super().__init__('replay', **kwargs)
        self.config: ReplayConfig = declare_config(self, ReplayConfig)
        self.table = bag.topic_table(self.config.bag)  # BagError: not a recording
        self.routes = topic_routes(self.table, list(self.config.topics) or None)
        self._pubs = {}
        for recorded, target in self.routes.items():
            info = self.table.get(recorded)
            msgtype = 'sensor_msgs/msg/Image' if target != recorded else info.msgtype
            self._pubs[target] = self.create_publisher(message_class(msgtype), target,
                                                       publisher_qos(self.table.get(target) or info))
        self.published = 0
        self.done = threading.Event()
        self._finished = self.create_guard_condition(self._finished_callback)
        self.error = ''
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='replay', daemon=True)
        self.get_logger().info(f'replaying {self.config.bag}: {", ".join(sorted(self._pubs))} at '
                               f'{self.config.rate:g}x from {self.config.start:g} s')
        self._thread.start()

    def _run(self) -> None:
        try:
            deadline = time.monotonic() + self.config.wait_for_subscribers
            while time.monotonic() < deadline and not self._stop.is_set():
                if all(p.get_subscription_count() > 0 for p in self._pubs.values()):
                    break
                self._stop.wait(0.05)
            t0 = time.monotonic()
            for item in schedule(self.config.bag, self.routes, self.config.rate, self.config.start):
                if self._stop.wait(max(0.0, t0 + item.due - time.monotonic())):
                    return
                self._pubs[item.topic].publish(item.data)  # serialized bytes, published as they are
                self.published += 1
        except RecordError as err:
            self.error = str(err)
        finally:
            self.done.set()
            with contextlib.suppress(Exception):  # the node may be gone already (stop at exit)
                self._finished.trigger()

    def _finished_callback(self) -> None:
        """The last message went out (or the recording failed): say so; end unless ``exit_when_done`` is off."""
        if self.error:
            self.get_logger().error(f'replay: {self.error}')
        else:
            self.get_logger().info(f'replay done: {self.published} messages')
        if self.config.exit_when_done:
            raise SystemExit(1 if self.error else 0)

    def stop(self) -> None:
        """End the publishing thread (a replay cut short keeps what it published)."""
        self._stop.set()
        self._thread.join(5)


def _at_exit(node: ReplayNode) -> int:
    node.stop()
    return 1 if node.error else 0


def main(args: list[str] | None = None) -> int:
    """Entry point of ``replay``: exit 0 after the last message, 1 on a damaged recording, 2 on a bad parameter."""
    return run_node('replay', ReplayNode, (RecordError, ParameterError), args=args, at_exit=_at_exit)

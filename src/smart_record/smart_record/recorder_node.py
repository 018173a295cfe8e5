"""The ``recorder`` node: records the graph's topics into a rosbag2 directory (MCAP storage).

A thin shell around :class:`smart_record.recorder.Recorder`: it finds the
topics, subscribes to each with ``raw=True`` (the serialized bytes go to the
recorder's queue as they came) and reports what it wrote and dropped.
"""

from __future__ import annotations

from dataclasses import dataclass
import importlib
import json
from pathlib import Path

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from std_srvs.srv import Trigger

from smart_common import topics
from smart_record import bag
from smart_record.exceptions import RecordError
from smart_record.recorder import IMAGE_MODES, Recorder, RecorderConfig
from smart_record.selection import DEFAULT_EXCLUDE, DEFAULT_INCLUDE, TopicFilter, next_free, regex_reason
from smart_ros.node_main import run_node
from smart_ros.param_spec import param
from smart_ros.params import ParameterError, declare_config


@dataclass(frozen=True)
class RecorderNodeConfig:
    """The recorder node's parameters, read once at start (docs/recording.md)."""

    output: str = param('', "the recording's folder (must not exist; a later recording of the same run gets "
                            '-2, -3, ...); empty = none, start refuses')
    autostart: bool = param(True, 'start recording at once')
    exit_on_error: bool = param(False, 'end the node on a disk error (the smart record command)')
    include: str = param(DEFAULT_INCLUDE, 'regex of the topics to record', check=regex_reason)
    exclude: str = param(DEFAULT_EXCLUDE, 'regex of topics never recorded (empty = none)', check=regex_reason)
    discovery_period: float = param(0.5, 'time between look-ups of new topics', unit='s', range=(0.0, None),
                                    min_exclusive=True)
    images: str = param('jpeg', 'camera images: none, jpeg (CompressedImage) or raw (Image)', choices=IMAGE_MODES)
    image_rate: float = param(0.0, 'images kept per second, 0 = every frame', unit='1/s', range=(0.0, None))
    jpeg_quality: int = param(90, 'JPEG quality of recorded images', range=(1, 100))
    queue_messages: int = param(2000, 'messages (other than images) the write queue holds', range=(1, None))
    queue_mb: float = param(64.0, 'size of the write queue', unit='MB', range=(0.0, None), min_exclusive=True)
    image_queue: int = param(8, 'camera images waiting to be encoded and written', range=(1, None))

    def recorder_config(self) -> RecorderConfig:
        """The core's part of the parameters."""
        return RecorderConfig(images=self.images, image_rate=self.image_rate, jpeg_quality=self.jpeg_quality,
                              queue_messages=self.queue_messages, queue_bytes=int(self.queue_mb * 1e6),
                              image_queue=self.image_queue)


def message_class(type_name: str):
    """``pkg/msg/Name`` → the rclpy message class."""
    pkg, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


def offered_qos(infos) -> tuple[QoSProfile, list[bag.Qos]]:
    """The subscription that matches every publisher (as ``ros2 bag record`` adapts), and what they offer."""
    profiles = [i.qos_profile for i in infos]
    reliable = bool(profiles) and all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
    latched = bool(profiles) and all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
    sub = QoSProfile(depth=10,
                     reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
    offered = [bag.Qos(reliability='reliable' if p.reliability == ReliabilityPolicy.RELIABLE else 'best_effort',
                       durability='transient_local' if p.durability == DurabilityPolicy.TRANSIENT_LOCAL
                       else 'volatile', depth=max(1, p.depth)) for p in profiles[:1]]
    return sub, offered or [bag.Qos()]


class RecorderNode(Node):
    """Records ``/smart/*``, ``/diagnostics`` and the camera into a rosbag2 directory.

    Parameters (the fields of :class:`RecorderNodeConfig`, read-only; docs/recording.md):
    ``output``, ``autostart``, ``exit_on_error``, ``include``, ``exclude``,
    ``discovery_period``, ``images``, ``image_rate``, ``jpeg_quality``,
    ``queue_messages``, ``queue_mb``, ``image_queue``. A bad value stops the
    node at start (ParameterError, exit status 2).

    Publishes ``/smart/recorder/status`` (``std_msgs/String``, JSON: state,
    path, written, dropped per topic; latched). Services
    ``/smart/recorder/start`` and ``/smart/recorder/stop`` (``std_srvs/Trigger``).
    """

    def __init__(self, **kwargs) -> None:
        super().__init__('recorder', **kwargs)
        self.config: RecorderNodeConfig = declare_config(self, RecorderNodeConfig)
        self._wanted = TopicFilter(self.config.include, self.config.exclude)
        self._recorder: Recorder | None = None
        self._last_status = ''  # the JSON last published
        self._subs: dict[str, object] = {}
        self._reported_drops = 0
        self.failed = False
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._status_pub = self.create_publisher(String, topics.RECORDER_STATUS, latched)
        self.create_service(Trigger, topics.RECORDER_START, self._start_callback)
        self.create_service(Trigger, topics.RECORDER_STOP, self._stop_callback)
        self.create_timer(self.config.discovery_period, self._discover_callback)
        self.create_timer(1.0, self._status_callback)
        self._start_pending = self.config.autostart

    # ------------------------------------------------------------ recording
    def start_recording(self) -> tuple[bool, str]:
        if self._recorder is not None and self._recorder.stats().state == 'recording':
            return False, f'already recording into {self._recorder.path}'
        if not self.config.output:
            return False, 'no output folder (parameter output)'
        path = next_free(Path(self.config.output).expanduser().resolve())
        try:
            self._recorder = Recorder(path, self.config.recorder_config())
        except RecordError as err:
            self._error(f'recorder: {err}')
            return False, str(err)
        for sub in self._subs.values():
            self.destroy_subscription(sub)
        self._subs.clear()
        self._reported_drops = 0
        self.get_logger().info(f'recording into {path} (images: {self.config.images})')
        self._discover_callback()
        self._status_callback()
        return True, f'recording into {path}'

    def stop_recording(self) -> tuple[bool, str]:
        if self._recorder is None or self._recorder.stats().state != 'recording':
            return False, 'not recording'
        for sub in self._subs.values():
            self.destroy_subscription(sub)
        self._subs.clear()
        stats = self._recorder.stop()
        self.get_logger().info(f'recorder: {stats.summary()}')
        self._status_callback()
        return stats.state == 'stopped', stats.summary()

    def _error(self, text: str) -> None:
        self.get_logger().error(text)
        self.failed = True
        if self.config.exit_on_error:
            raise SystemExit(1)

    # ------------------------------------------------------------ callbacks
    def _discover_callback(self) -> None:
        if self._start_pending:
            self._start_pending = False
            self.start_recording()
            return
        rec = self._recorder
        if rec is None or rec.stats().state != 'recording':
            return
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs or len(types) != 1 or not self._wanted(topic):
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue
            sub_qos, offered = offered_qos(infos)
            if topic == topics.IMAGE:
                sub_qos.depth = 10  # a short stall of this process must not lose frames in DDS
            if rec.add_topic(topic, types[0], offered) is None:
                self._subs[topic] = None  # not recorded (images none, or a type without definition)
                continue
            try:
                cls = message_class(types[0])
            except (ImportError, AttributeError, ValueError):
                continue
            self._subs[topic] = self.create_subscription(
                cls, topic, lambda data, t=topic: rec.offer(t, data), sub_qos, raw=True)

    def _status_callback(self) -> None:
        """Publish the recorder's state (latched) when it changed; warn about drops, act on an error."""
        stats = self._recorder.stats() if self._recorder is not None else None
        status = stats.to_dict() if stats is not None else {'state': 'idle', 'path': '', 'written': 0,
                                                            'dropped': 0, 'topics': {}}
        status['images'] = self.config.images
        text = json.dumps(status)
        if text != self._last_status:  # nothing recorded since the last one: nothing to say
            self._last_status = text
            self._status_pub.publish(String(data=text))
        if stats is None:
            return
        if stats.dropped > self._reported_drops:
            self.get_logger().warning(f'recorder: {stats.dropped} messages dropped so far ({stats.summary()})',
                                      throttle_duration_sec=5.0)
            self._reported_drops = stats.dropped
        if stats.state == 'error' and not self.failed:
            self._error(f'recorder stopped: {stats.error} ({stats.summary()})')

    def _start_callback(self, request, response):
        response.success, response.message = self.start_recording()
        return response

    def _stop_callback(self, request, response):
        response.success, response.message = self.stop_recording()
        return response

    def shutdown(self) -> None:
        """Write the queue out and close the recording (at the end of the process)."""
        if self._recorder is not None and self._recorder.stats().state == 'recording':
            stats = self._recorder.stop()
            self.get_logger().info(f'recorder: {stats.summary()}')


def _at_exit(node: RecorderNode) -> int:
    node.shutdown()  # the queue written out, the bag closed
    return 1 if node.failed else 0


def main(args: list[str] | None = None) -> int:
    """Entry point of ``recorder``."""
    return run_node('recorder', RecorderNode, (ParameterError,), args=args, at_exit=_at_exit)


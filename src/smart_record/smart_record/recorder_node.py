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
import re
import sys

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from std_srvs.srv import Trigger

from smart_record import bag
from smart_record.exceptions import RecordError
from smart_record.recorder import IMAGE_TOPIC, Recorder, RecorderConfig
from smart_ros.node_main import run_node

STATUS_TOPIC = '/smart/recorder/status'
DEFAULT_INCLUDE = r'^/smart/.*|^/diagnostics$'
DEFAULT_EXCLUDE = r'^/smart/vision/debug_image$|^/smart/recorder/'


@dataclass(frozen=True)
class RecorderNodeConfig:
    output: str = ''
    autostart: bool = True
    exit_on_error: bool = False
    include: str = DEFAULT_INCLUDE
    exclude: str = DEFAULT_EXCLUDE
    discovery_period: float = 0.5
    images: str = 'jpeg'
    image_rate: float = 0.0
    jpeg_quality: int = 90
    queue_messages: int = 2000
    queue_mb: float = 64.0
    image_queue: int = 8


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


def next_free(path: Path) -> Path:
    """``path``, or ``path-2``, ``path-3``, … for the next recording of one run."""
    if not path.exists():
        return path
    n = 2
    while path.with_name(f'{path.name}-{n}').exists():
        n += 1
    return path.with_name(f'{path.name}-{n}')


class RecorderNode(Node):
    """Records ``/smart/*``, ``/diagnostics`` and the camera into a rosbag2 directory.

    Parameters: ``output`` (the recording's folder; a later recording of the
    same run gets ``-2``, ``-3``), ``autostart`` (record from the start),
    ``exit_on_error`` (the ``smart record`` command: end on a disk error),
    ``include`` / ``exclude`` (topic regexes), ``discovery_period`` (s),
    ``images`` (``none`` | ``jpeg`` | ``raw``), ``image_rate`` (images per
    second, 0 = all), ``jpeg_quality``, ``queue_messages``, ``queue_mb`` (the
    write queue of everything but images), ``image_queue`` (images waiting).

    Publishes ``/smart/recorder/status`` (``std_msgs/String``, JSON: state,
    path, written, dropped per topic; latched). Services
    ``/smart/recorder/start`` and ``/smart/recorder/stop`` (``std_srvs/Trigger``).
    """

    def __init__(self) -> None:
        super().__init__('recorder')
        self.config = self._declare_parameters()
        self._include = re.compile(self.config.include)
        self._exclude = re.compile(self.config.exclude) if self.config.exclude else None
        self._recorder: Recorder | None = None
        self._last: dict | None = None
        self._subs: dict[str, object] = {}
        self._reported_drops = 0
        self.failed = False
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._status_pub = self.create_publisher(String, STATUS_TOPIC, latched)
        self.create_service(Trigger, '/smart/recorder/start', self._start_callback)
        self.create_service(Trigger, '/smart/recorder/stop', self._stop_callback)
        self.create_timer(self.config.discovery_period, self._discover_callback)
        self.create_timer(1.0, self._status_callback)
        self._start_pending = self.config.autostart

    def _declare_parameters(self) -> RecorderNodeConfig:
        d = RecorderNodeConfig()

        def declare(name: str, default, text: str):
            return self.declare_parameter(name, default, ParameterDescriptor(description=text)).value

        return RecorderNodeConfig(
            output=str(declare('output', d.output, "the recording's folder (must not exist)")),
            autostart=bool(declare('autostart', d.autostart, 'start recording at once')),
            exit_on_error=bool(declare('exit_on_error', d.exit_on_error, 'end the node on a disk error')),
            include=str(declare('include', d.include, 'regex of the topics to record')),
            exclude=str(declare('exclude', d.exclude, 'regex of topics never recorded')),
            discovery_period=float(declare('discovery_period', d.discovery_period, 's between topic look-ups')),
            images=str(declare('images', d.images, 'camera images: none | jpeg | raw')),
            image_rate=float(declare('image_rate', d.image_rate, 'images kept per second, 0 = every frame')),
            jpeg_quality=int(declare('jpeg_quality', d.jpeg_quality, 'JPEG quality 1-100')),
            queue_messages=int(declare('queue_messages', d.queue_messages, 'messages the write queue holds')),
            queue_mb=float(declare('queue_mb', d.queue_mb, 'MB the write queue holds')),
            image_queue=int(declare('image_queue', d.image_queue, 'camera images waiting to be encoded/written')),
        )

    # ------------------------------------------------------------ recording
    def start_recording(self) -> tuple[bool, str]:
        if self._recorder is not None and self._recorder.stats().state == 'recording':
            return False, f'already recording into {self._recorder.path}'
        if not self.config.output:
            return False, 'no output folder (parameter output)'
        path = next_free(Path(self.config.output).expanduser().resolve())
        rc = RecorderConfig(images=self.config.images, image_rate=self.config.image_rate,
                            jpeg_quality=self.config.jpeg_quality, queue_messages=self.config.queue_messages,
                            queue_bytes=int(self.config.queue_mb * 1e6), image_queue=self.config.image_queue)
        try:
            self._recorder = Recorder(path, rc)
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
            if topic in self._subs or not self._include.search(topic) or (
                    self._exclude and self._exclude.search(topic)) or len(types) != 1:
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue
            sub_qos, offered = offered_qos(infos)
            if topic == IMAGE_TOPIC:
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
        rec = self._recorder
        status = rec.stats().to_dict() if rec is not None else {'state': 'idle', 'path': '', 'written': 0,
                                                                 'dropped': 0, 'topics': {}}
        status['images'] = self.config.images
        if rec is not None:
            stats = rec.stats()
            if stats.dropped > self._reported_drops:
                self.get_logger().warning(f'recorder: {stats.dropped} messages dropped so far ({stats.summary()})',
                                          throttle_duration_sec=5.0)
                self._reported_drops = stats.dropped
            if stats.state == 'error' and not self.failed:
                self._error(f'recorder stopped: {stats.error} ({stats.summary()})')
        self._status_pub.publish(String(data=json.dumps(status)))

    def _start_callback(self, request, response):
        response.success, response.message = self.start_recording()
        return response

    def _stop_callback(self, request, response):
        response.success, response.message = self.stop_recording()
        return response

    def shutdown(self) -> None:
        if self._recorder is not None and self._recorder.stats().state == 'recording':
            stats = self._recorder.stop()
            print(f'recorder: {stats.summary()}', file=sys.stderr, flush=True)


def _at_exit(node: RecorderNode) -> int:
    node.shutdown()  # the queue written out, the bag closed
    return 1 if node.failed else 0


def main(args: list[str] | None = None) -> int:
    return run_node('recorder', RecorderNode, args=args, at_exit=_at_exit)


"""The ``foxglove`` node: the live graph on a Foxglove WebSocket (foxglove-sdk), topics forwarded unchanged.

Every topic the recorder would record is offered as a channel with its
``ros2msg`` schema (the same text a recording stores) and ``cdr`` encoding;
a subscription of this node takes the serialized bytes (``raw=True``) and
logs them to the channel only while a Foxglove client subscribes to it. The
server binds to loopback by default, and each client's backlog is bounded
(``backlog`` messages; a camera image is 2.7 MB, the SDK's default of 1024
would be gigabytes): a slow client loses its oldest messages, never the graph.
"""

from __future__ import annotations

from dataclasses import dataclass
import re
import time

import foxglove
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from smart_record import bag
from smart_record.recorder import IMAGE_TOPIC
from smart_record.recorder_node import DEFAULT_EXCLUDE, DEFAULT_INCLUDE, message_class, offered_qos
from smart_ros.node_main import run_node


@dataclass(frozen=True)
class FoxgloveConfig:
    host: str = '127.0.0.1'
    port: int = 8765
    backlog: int = 16
    include: str = DEFAULT_INCLUDE
    exclude: str = DEFAULT_EXCLUDE
    images: bool = True
    discovery_period: float = 1.0


class FoxgloveNode(Node):
    """Serves ``/smart/*`` and ``/diagnostics`` to Foxglove over a WebSocket.

    Parameters: ``host`` (default 127.0.0.1: loopback only), ``port`` (8765;
    0 = any free port, printed), ``backlog`` (messages buffered per client,
    default 16), ``include`` / ``exclude`` (topic regexes), ``images``
    (forward the camera images), ``discovery_period`` (s).
    """

    def __init__(self) -> None:
        super().__init__('foxglove')
        self.config = self._declare_parameters()
        self._include = re.compile(self.config.include)
        self._exclude = re.compile(self.config.exclude) if self.config.exclude else None
        self._store = bag.smart_typestore()
        self._channels: dict[str, foxglove.Channel | None] = {}
        self.forwarded = 0
        self.server = foxglove.start_server(name='smart', host=self.config.host, port=self.config.port,
                                            message_backlog_size=self.config.backlog)
        self.get_logger().info(f'foxglove: ws://{self.config.host}:{self.server.port} (backlog '
                               f'{self.config.backlog} messages per client)')
        self.create_timer(self.config.discovery_period, self._discover_callback)

    def _declare_parameters(self) -> FoxgloveConfig:
        d = FoxgloveConfig()

        def declare(name: str, default, text: str):
            return self.declare_parameter(name, default, ParameterDescriptor(description=text)).value

        return FoxgloveConfig(
            host=str(declare('host', d.host, 'address to bind (127.0.0.1: this host only)')),
            port=int(declare('port', d.port, 'WebSocket port (0 = any free one)')),
            backlog=int(declare('backlog', d.backlog, 'messages buffered per client before the oldest drop')),
            include=str(declare('include', d.include, 'regex of the topics to serve')),
            exclude=str(declare('exclude', d.exclude, 'regex of topics never served')),
            images=bool(declare('images', d.images, 'serve the camera images (2.7 MB each)')),
            discovery_period=float(declare('discovery_period', d.discovery_period, 's between topic look-ups')),
        )

    def _discover_callback(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self._channels or not self._include.search(topic) or len(types) != 1 or (
                    self._exclude and self._exclude.search(topic)) or (topic == IMAGE_TOPIC and not self.config.images):
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos or not bag.known_type(self._store, types[0]):
                continue
            msgdef, _ = self._store.generate_msgdef(types[0], ros_version=2)
            channel = foxglove.Channel(topic, schema=foxglove.Schema(name=types[0], encoding='ros2msg',
                                                                     data=msgdef.encode()),
                                       message_encoding='cdr')
            self._channels[topic] = channel
            sub_qos, _ = offered_qos(infos)
            self.create_subscription(message_class(types[0]), topic,
                                     lambda data, c=channel: self._forward(c, data), sub_qos, raw=True)

    def _forward(self, channel: foxglove.Channel, data: bytes) -> None:
        if channel.has_sinks():
            channel.log(data, log_time=time.time_ns())
            self.forwarded += 1

    def shutdown(self) -> None:
        self.server.stop()


def main(args: list[str] | None = None) -> int:
    return run_node('foxglove', FoxgloveNode, args=args, at_exit=FoxgloveNode.shutdown)

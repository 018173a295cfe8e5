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
import time

import foxglove
from rclpy.node import Node

from smart_common import topics
from smart_record import bag
from smart_record.recorder_node import message_class, offered_qos
from smart_record.selection import DEFAULT_EXCLUDE, DEFAULT_INCLUDE, TopicFilter, regex_reason
from smart_ros.node_main import run_node
from smart_ros.param_spec import param
from smart_ros.params import ParameterError, declare_config


@dataclass(frozen=True)
class FoxgloveConfig:
    """The foxglove node's parameters, read once at start (docs/recording.md)."""

    host: str = param('127.0.0.1', 'address to bind (127.0.0.1: this host only; the server has no '
                                   'authentication)')
    port: int = param(8765, 'WebSocket port (0 = any free one, logged)', range=(0, 65535))
    backlog: int = param(16, 'messages buffered per client before its oldest are dropped', range=(1, None))
    include: str = param(DEFAULT_INCLUDE, 'regex of the topics to serve', check=regex_reason)
    exclude: str = param(DEFAULT_EXCLUDE, 'regex of topics never served (empty = none)', check=regex_reason)
    images: bool = param(True, 'serve the camera images (2.7 MB each)')
    discovery_period: float = param(1.0, 'time between look-ups of new topics', unit='s', range=(0.0, None),
                                    min_exclusive=True)


class FoxgloveNode(Node):
    """Serves ``/smart/*`` and ``/diagnostics`` to Foxglove over a WebSocket.

    Parameters (the fields of :class:`FoxgloveConfig`, read-only; docs/recording.md):
    ``host``, ``port``, ``backlog``, ``include``, ``exclude``, ``images``,
    ``discovery_period``.
    """

    def __init__(self, **kwargs) -> None:
        super().__init__('foxglove', **kwargs)
        self.config: FoxgloveConfig = declare_config(self, FoxgloveConfig)
        self._wanted = TopicFilter(self.config.include, self.config.exclude)
        self._store = bag.smart_typestore()
        self._channels: dict[str, foxglove.Channel | None] = {}
        self.forwarded = 0
        self.server = foxglove.start_server(name='smart', host=self.config.host, port=self.config.port,
                                            message_backlog_size=self.config.backlog)
        self.get_logger().info(f'foxglove: ws://{self.config.host}:{self.server.port} (backlog '
                               f'{self.config.backlog} messages per client)')
        self.create_timer(self.config.discovery_period, self._discover_callback)

    def _discover_callback(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if (topic in self._channels or len(types) != 1 or not self._wanted(topic)
                    or (topic == topics.IMAGE and not self.config.images)):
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
    """Entry point of ``foxglove``."""
    return run_node('foxglove', FoxgloveNode, (ParameterError,), args=args, at_exit=FoxgloveNode.shutdown)

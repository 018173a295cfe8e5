"""The ``foxglove`` node: a WebSocket client sees the graph's channels (cdr, ros2msg) and decodes a WorldState."""

from __future__ import annotations

import asyncio
import json
import struct

import aiohttp
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy

from smart_common import topics
from smart_msgs.msg import RobotState, WorldState
from smart_record import bag

pytestmark = pytest.mark.graph


async def first_world(url: str, publish, timeout: float = 30.0) -> tuple[dict, dict, bytes]:
    """Connect as Foxglove does, subscribe to /smart/world; return its channel, the server info and a message."""
    async with aiohttp.ClientSession() as session, session.ws_connect(
            url, protocols=('foxglove.sdk.v1', 'foxglove.websocket.v1'), timeout=aiohttp.ClientWSTimeout(10)) as ws:
        channels: dict[str, dict] = {}
        info: dict = {}
        subscribed = False
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        while loop.time() < deadline:
            publish()
            try:
                msg = await ws.receive(timeout=0.2)
            except asyncio.TimeoutError:
                continue
            if msg.type == aiohttp.WSMsgType.TEXT:
                data = json.loads(msg.data)
                if data.get('op') == 'serverInfo':
                    info = data
                elif data.get('op') == 'advertise':
                    channels.update({c['topic']: c for c in data['channels']})
                if topics.WORLD in channels and not subscribed:
                    await ws.send_json({'op': 'subscribe', 'subscriptions': [
                        {'id': 7, 'channelId': channels[topics.WORLD]['id']}]})
                    subscribed = True
            elif msg.type == aiohttp.WSMsgType.BINARY and msg.data[0] == 0x01:
                sub_id, _log_time = struct.unpack_from('<IQ', msg.data, 1)
                assert sub_id == 7
                return channels, info, bytes(msg.data[13:])
            elif msg.type in (aiohttp.WSMsgType.CLOSED, aiohttp.WSMsgType.ERROR):
                raise AssertionError(f'the server closed the connection: {msg}')
        raise AssertionError(f'no /smart/world message within {timeout} s (channels {sorted(channels)})')


def test_a_websocket_client_sees_cdr_channels_and_decodes_a_world_state(graph, ros):
    pub = ros.node.create_publisher(WorldState, topics.WORLD, QoSProfile(depth=1,
                                                                           reliability=ReliabilityPolicy.RELIABLE))
    world = WorldState(arena_length=2.0, arena_width=1.5, frame_number=42)
    world.header.frame_id = 'arena'
    world.robots = [RobotState(id=3, kind='robot3l', marker_id=3, visible=True)]
    world.robots[0].pose.x, world.robots[0].pose.y, world.robots[0].pose.theta = 1.25, 0.5, 0.75
    fox = graph.start('foxglove', ['foxglove', '--ros-args', '-p', 'port:=0', '-p', 'discovery_period:=0.2'],
                      ready_output=r'foxglove: ws://127\.0\.0\.1:\d+')
    port = int(fox.wait_for_output(r'foxglove: ws://127\.0\.0\.1:(\d+) \(backlog 16 ').group(1))

    def publish() -> None:
        pub.publish(world)
        ros.executor.spin_once(timeout_sec=0.01)

    channels, info, payload = asyncio.run(first_world(f'ws://127.0.0.1:{port}', publish))
    channel = channels[topics.WORLD]
    assert channel['encoding'] == 'cdr' and channel['schemaEncoding'] == 'ros2msg'
    assert channel['schemaName'] == 'smart_msgs/msg/WorldState'
    assert 'MSG: smart_msgs/RobotState' in channel['schema']  # the dependencies travel with the schema
    assert info.get('name') == 'smart'
    decoded = bag.smart_typestore().deserialize_cdr(payload, 'smart_msgs/msg/WorldState')
    assert decoded.frame_number == 42 and decoded.header.frame_id == 'arena'
    assert (decoded.robots[0].id, decoded.robots[0].pose.x, decoded.robots[0].pose.theta) == (3, 1.25, 0.75)

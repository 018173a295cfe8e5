"""The recorder, replay and foxglove nodes in-process: parameters through declare_config, record, replay, refuse."""

from __future__ import annotations

import json
import time

import pytest
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from record_samples import T0, world_cdr, write_recording
from smart_record.exceptions import BagError, RecordError

from smart_common import topics
from smart_record import bag

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


def params(**values) -> list[Parameter]:
    return [Parameter(k, value=v) for k, v in values.items()]


@pytest.mark.parametrize('bad', [{'images': 'gif'}, {'include': '(unclosed'}, {'jpeg_quality': 0},
                                 {'queue_mb': 0.0}, {'discovery_period': -1.0}, {'image_queue': 0}])
def test_the_recorder_refuses_a_bad_parameter_by_name(ros, bad):
    from smart_record.recorder_node import RecorderNode

    from smart_ros.params import ParameterError

    name = next(iter(bad))
    with pytest.raises(ParameterError, match=rf'node recorder: parameter {name}\b'):
        RecorderNode(context=ros.context, parameter_overrides=params(**bad))


def test_the_recorder_records_what_it_finds_stops_and_numbers_the_next_recording(ros, tmp_path):
    from smart_record.recorder_node import RecorderNode
    from std_msgs.msg import String

    from smart_msgs.msg import RobotLink, WorldState

    world_pub = ros.node.create_publisher(WorldState, topics.WORLD, RELIABLE)
    link_pub = ros.node.create_publisher(RobotLink, topics.robot_topic(1, topics.LINK), LATCHED)
    ros.node.create_publisher(String, '/not_smart/chatter', RELIABLE)  # outside include: never recorded
    status: list[dict] = []
    ros.node.create_subscription(String, topics.RECORDER_STATUS, lambda m: status.append(json.loads(m.data)), LATCHED)
    link_pub.publish(RobotLink(robot_id=1, connected=True))
    out = tmp_path / 'run'
    node = RecorderNode(context=ros.context, parameter_overrides=params(output=str(out), discovery_period=0.1,
                                                                        images='none'))
    ros.add(node)
    assert node.config.images == 'none' and node.config.queue_messages == 2000  # the rest are the defaults
    ros.spin_until(lambda: topics.WORLD in node._subs and world_pub.get_subscription_count() > 0, 10,
                   'the recorder to subscribe to the world')
    for k in range(5):
        world_pub.publish(WorldState(frame_number=k))
    ros.spin_until(lambda: status and status[-1]['written'] >= 6, 10, 'five worlds and the link written')
    assert status[-1]['state'] == 'recording' and status[-1]['path'] == str(out) and status[-1]['images'] == 'none'
    ok, summary = node.stop_recording()
    assert ok and summary.startswith('stopped: 6 messages') and summary.endswith('dropped 0')
    table = bag.topic_table(out)
    assert set(table) == {topics.WORLD, topics.robot_topic(1, topics.LINK)}
    assert table[topics.robot_topic(1, topics.LINK)].qos[0].durability == 'transient_local'  # as offered
    frames = [bag.smart_typestore().deserialize_cdr(m.data, m.msgtype).frame_number
              for m in bag.iter_messages(out, [topics.WORLD])]
    assert frames == [0, 1, 2, 3, 4]
    ros.spin_until(lambda: status[-1]['state'] == 'stopped', 5, 'the stopped state')
    assert node.stop_recording() == (False, 'not recording')
    # nothing changes: the latched status is not published again
    seen = len(status)
    until = time.monotonic() + 1.5
    ros.spin_until(lambda: time.monotonic() > until, 3, 'a quiet second and a half')
    assert len(status) == seen
    ok, said = node.start_recording()
    assert ok and said == f'recording into {tmp_path / "run-2"}'
    assert node.start_recording() == (False, f'already recording into {tmp_path / "run-2"}')
    node.shutdown()
    assert bag.is_complete(next((tmp_path / 'run-2').glob('*.mcap')))


def test_the_recorder_without_an_output_folder_says_so(ros):
    from smart_record.recorder_node import RecorderNode

    node = RecorderNode(context=ros.context, parameter_overrides=params(autostart=False))
    assert node.start_recording() == (False, 'no output folder (parameter output)')
    node.destroy_node()


@pytest.fixture
def worlds(tmp_path):
    store = bag.smart_typestore()
    path = tmp_path / 'worlds'
    write_recording(store, path, [(topics.WORLD, T0 + k * 10**8, world_cdr(store, T0 + k * 10**8, k, 0.1 * k))
                                  for k in range(8)], qos={topics.WORLD: [bag.Qos(depth=10)]})
    return path


def test_the_replay_publishes_every_message_in_order_then_stays_up(ros, worlds):
    from smart_record.replay_node import ReplayNode

    from smart_msgs.msg import WorldState

    got = []
    ros.node.create_subscription(WorldState, topics.WORLD, got.append, RELIABLE)
    node = ReplayNode(context=ros.context, parameter_overrides=params(
        bag=str(worlds), rate=4.0, wait_for_subscribers=5.0, exit_when_done=False))
    ros.add(node)
    ros.spin_until(lambda: len(got) == 8 and node.done.is_set(), 10, 'eight worlds replayed')
    assert [w.frame_number for w in got] == list(range(8))
    assert [w.robots[0].pose.x for w in got] == pytest.approx([0.1 * k for k in range(8)])
    assert got[3].header.stamp.sec == (T0 + 3 * 10**8) // 10**9  # the recorded stamps, as they were
    assert node.published == 8 and node.error == ''
    assert node.config.topics == () and node.routes == {topics.WORLD: topics.WORLD}


def test_the_replay_ends_the_process_when_done(ros, worlds):
    from smart_record.replay_node import ReplayNode

    node = ReplayNode(context=ros.context, parameter_overrides=params(bag=str(worlds), rate=20.0))
    ros.add(node)
    with pytest.raises(SystemExit) as end:
        ros.spin_until(lambda: False, 10, 'the replay to end')
    assert end.value.code == 0 and node.published == 8


def test_the_replay_refuses_a_missing_recording_topic_or_bad_rate(ros, worlds, tmp_path):
    from smart_record.replay_node import ReplayNode

    from smart_ros.params import ParameterError

    with pytest.raises(BagError, match='is not a recording'):
        ReplayNode(context=ros.context, parameter_overrides=params(bag=str(tmp_path / 'nothing')))
    with pytest.raises(RecordError, match=r'/smart/map is not in the recording'):
        ReplayNode(context=ros.context, parameter_overrides=[Parameter('bag', value=str(worlds)),
                                                             Parameter('topics', value=[topics.MAP])])
    with pytest.raises(ParameterError, match='parameter rate'):
        ReplayNode(context=ros.context, parameter_overrides=params(bag=str(worlds), rate=0.0))


def test_foxglove_binds_a_free_port_and_refuses_a_bad_one(ros):
    from smart_record.foxglove_node import FoxgloveNode

    from smart_ros.params import ParameterError

    with pytest.raises(ParameterError, match='parameter port'):
        FoxgloveNode(context=ros.context, parameter_overrides=params(port=70000))
    node = FoxgloveNode(context=ros.context, parameter_overrides=params(port=0, discovery_period=0.2))
    try:
        assert node.server.port > 0 and node.config.host == '127.0.0.1'
    finally:
        node.shutdown()
        node.destroy_node()

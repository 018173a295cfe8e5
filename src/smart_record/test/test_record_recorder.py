"""The recorder core: a queue that never blocks the callbacks, counted drops, JPEG images, disk errors."""

from __future__ import annotations

import threading

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
from record_samples import image_cdr, world_cdr
from smart_harness import wait_until
from smart_record.exceptions import DiskFullError, RecordError
from smart_record.recorder import Recorder, RecorderConfig

from smart_common import topics
from smart_common.topics import IMAGE as IMAGE_TOPIC
from smart_common.topics import IMAGE_COMPRESSED as COMPRESSED_TOPIC
from smart_record import bag


@pytest.fixture(scope='module')
def store():
    return bag.smart_typestore()


class GatedWriter(bag.BagWriter):
    """A BagWriter whose writes wait for a gate (a slow disk), or fail once ``fail`` is set."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.gate = threading.Event()
        self.fail: OSError | None = None

    def write(self, topic, log_time_ns, data) -> None:
        self.gate.wait(10)
        if self.fail is not None:
            raise DiskFullError(f'disk full while writing {self.path}: the recording ends here')
        super().write(topic, log_time_ns, data)


def make(tmp_path, store, **config) -> tuple[Recorder, list[GatedWriter]]:
    made: list[GatedWriter] = []

    def factory(path, s, **kw):
        made.append(GatedWriter(path, s, **kw))
        return made[-1]

    rec = Recorder(tmp_path / 'rec', RecorderConfig(**config), store, writer_factory=factory)
    return rec, made


def test_a_full_queue_drops_and_counts_and_never_blocks(store, tmp_path):
    rec, (writer,) = make(tmp_path, store, queue_messages=5, images='raw')
    rec.add_topic(topics.WORLD, 'smart_msgs/msg/WorldState', [bag.Qos(depth=1)])
    accepted = [rec.offer(topics.WORLD, world_cdr(store, i, i, 0.1), log_time_ns=i + 1) for i in range(20)]
    # the writer thread holds one message while its disk is stuck, the queue the next five
    assert accepted.count(True) in (5, 6)
    stats = rec.stats()
    assert stats.topics[topics.WORLD].received == 20
    assert stats.topics[topics.WORLD].dropped == 20 - accepted.count(True)
    writer.gate.set()
    final = rec.stop()
    assert final.state == 'stopped'
    assert final.topics[topics.WORLD].written == accepted.count(True)
    assert bag.topic_table(tmp_path / 'rec')[topics.WORLD].count == accepted.count(True)
    assert 'dropped 1' in final.summary()


def test_images_that_cannot_keep_up_are_dropped_without_crowding_out_small_messages(store, tmp_path):
    rec, (writer,) = make(tmp_path, store, images='raw', image_queue=4)
    rec.add_topic(IMAGE_TOPIC, 'sensor_msgs/msg/Image', [bag.SENSOR_QOS])
    rec.add_topic(topics.WORLD, 'smart_msgs/msg/WorldState', [bag.Qos(depth=1)])
    for i in range(30):  # the disk is stuck: images pile up
        rec.offer(IMAGE_TOPIC, image_cdr(store, i), log_time_ns=2 * i + 1)
        rec.offer(topics.WORLD, world_cdr(store, i, i, 0.1), log_time_ns=2 * i + 2)
    stats = rec.stats()
    assert stats.topics[topics.WORLD].dropped == 0
    # at most: one image being written, two handed to the writer, one in the image thread, four queued
    assert stats.topics[IMAGE_TOPIC].dropped >= 30 - 8
    writer.gate.set()
    final = rec.stop()
    assert final.topics[topics.WORLD].written == 30
    images = final.topics[IMAGE_TOPIC]
    assert images.written + images.dropped == images.received == 30
    assert bag.topic_table(tmp_path / 'rec')[IMAGE_TOPIC].count == images.written


def test_images_are_recorded_as_jpeg_compressed_images(store, tmp_path):
    rec, (writer,) = make(tmp_path, store, images='jpeg', jpeg_quality=95)
    writer.gate.set()
    assert rec.add_topic(IMAGE_TOPIC, 'sensor_msgs/msg/Image', [bag.SENSOR_QOS]) == COMPRESSED_TOPIC
    for i in range(5):
        assert rec.offer(IMAGE_TOPIC, image_cdr(store, 1000 + i), log_time_ns=1000 + i)
    assert rec.stop().topics[IMAGE_TOPIC].written == 5
    mcap_file = next((tmp_path / 'rec').glob('*.mcap'))
    with open(mcap_file, 'rb') as f:
        got = list(make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
    assert [c.topic for _, c, _, _ in got] == [COMPRESSED_TOPIC] * 5
    import cv2
    msg = got[2][3]
    assert msg.format == 'bgr8; jpeg compressed bgr8' and msg.header.stamp.nanosec == 1002
    pixels = cv2.imdecode(np.frombuffer(bytes(msg.data), np.uint8), cv2.IMREAD_COLOR)
    assert pixels.shape == (72, 128, 3) and abs(int(pixels.mean()) - 1002 % 251) <= 2


def test_image_rate_keeps_one_image_per_period_and_counts_the_rest_as_skipped(store, tmp_path):
    rec, (writer,) = make(tmp_path, store, images='raw', image_rate=10.0, image_queue=30)  # no queue drops here
    writer.gate.set()
    rec.add_topic(IMAGE_TOPIC, 'sensor_msgs/msg/Image', [bag.SENSOR_QOS])
    for i in range(30):  # 30 frames/s for one second
        rec.offer(IMAGE_TOPIC, image_cdr(store, i), log_time_ns=int(i * 1e9 / 30))
    stats = rec.stop().topics[IMAGE_TOPIC]
    assert stats.written == 10 and stats.skipped == 20 and stats.dropped == 0


def test_images_none_records_no_camera(store, tmp_path):
    rec, _ = make(tmp_path, store, images='none')
    assert rec.add_topic(IMAGE_TOPIC, 'sensor_msgs/msg/Image', [bag.SENSOR_QOS]) is None
    rec.stop()


def test_a_full_disk_stops_the_recording_keeps_what_was_written_and_says_why(store, tmp_path):
    rec, (writer,) = make(tmp_path, store, checkpoint_interval=0.05)
    writer.gate.set()
    rec.add_topic(topics.WORLD, 'smart_msgs/msg/WorldState', [bag.Qos(depth=1)])
    for i in range(10):
        rec.offer(topics.WORLD, world_cdr(store, i, i, 0.1), log_time_ns=i + 1)
    wait_until(lambda: rec.stats().written == 10, 5, 'the first ten messages written')

    def checkpointed() -> bool:
        topic = bag.topic_table(tmp_path / 'rec').get(topics.WORLD)
        return topic is not None and topic.count == 10

    wait_until(checkpointed, 5, 'a checkpoint of the ten')
    writer.fail = OSError(28, 'No space left on device')
    rec.offer(topics.WORLD, world_cdr(store, 11, 11, 0.1), log_time_ns=12)
    wait_until(lambda: rec.stats().state == 'error', 5, 'the recorder to stop on the full disk')
    assert not rec.offer(topics.WORLD, world_cdr(store, 12, 12, 0.1), log_time_ns=13)
    stats = rec.stop()
    assert stats.state == 'error' and 'disk full' in stats.error
    assert stats.topics[topics.WORLD].written == 10 and stats.topics[topics.WORLD].dropped == 2
    frames = [store.deserialize_cdr(m.data, m.msgtype).frame_number
              for m in bag.iter_messages(tmp_path / 'rec')]
    assert frames == list(range(10))


@pytest.mark.parametrize('bad, match', [
    ({'images': 'gif'}, 'images must be one of none|jpeg|raw'), ({'jpeg_quality': 101}, 'jpeg_quality must be 1-100'),
    ({'image_rate': -1.0}, 'image_rate must be >= 0'), ({'queue_bytes': 0}, 'must be positive'),
])
def test_a_bad_configuration_is_refused_before_anything_is_written(store, tmp_path, bad, match):
    with pytest.raises(RecordError, match=match):
        Recorder(tmp_path / 'rec', RecorderConfig(**bad), store)
    assert not (tmp_path / 'rec').exists()


def test_topics_declared_twice_unknown_types_and_undeclared_offers(store, tmp_path):
    rec, (writer,) = make(tmp_path, store)
    writer.gate.set()
    assert rec.add_topic(topics.WORLD, 'smart_msgs/msg/WorldState', [bag.Qos()]) == topics.WORLD
    assert rec.add_topic(topics.WORLD, 'smart_msgs/msg/WorldState', [bag.Qos()]) == topics.WORLD  # once
    assert rec.add_topic('/smart/odd', 'nobody_msgs/msg/Nothing', [bag.Qos()]) is None  # no definition here
    assert rec.topics == {topics.WORLD} and rec.stats().state == 'recording'
    assert not rec.offer('/smart/odd', b'\x00\x01\x00\x00') and not rec.offer('/smart/never', b'')
    assert rec.offer(topics.WORLD, world_cdr(store, 1, 1, 0.1))
    stats = rec.stop()
    assert stats.state == 'stopped' and stats.written == 1 and set(stats.topics) == {topics.WORLD}
    assert rec.stop().state == 'stopped'  # a second stop changes nothing
    assert not rec.offer(topics.WORLD, world_cdr(store, 2, 2, 0.1))  # after the stop: dropped, counted
    assert rec.stats().topics[topics.WORLD].dropped == 1


def test_an_image_that_cannot_be_encoded_is_dropped_and_said(store, tmp_path):
    rec, (writer,) = make(tmp_path, store, images='jpeg')
    writer.gate.set()
    rec.add_topic(IMAGE_TOPIC, 'sensor_msgs/msg/Image', [bag.SENSOR_QOS])
    assert rec.offer(IMAGE_TOPIC, image_cdr(store, 5, '16UC1'), log_time_ns=5)
    assert rec.offer(IMAGE_TOPIC, image_cdr(store, 6), log_time_ns=6)
    stats = rec.stop()
    assert stats.state == 'stopped' and "encoding '16UC1'" in stats.error  # the recording goes on
    assert (stats.topics[IMAGE_TOPIC].written, stats.topics[IMAGE_TOPIC].dropped) == (1, 1)


def test_a_disk_too_slow_to_finish_ends_the_recording_as_an_error(store, tmp_path):
    rec, (writer,) = make(tmp_path, store)
    rec.add_topic(topics.WORLD, 'smart_msgs/msg/WorldState', [bag.Qos(depth=1)])
    for i in range(3):
        rec.offer(topics.WORLD, world_cdr(store, i, i, 0.1), log_time_ns=i + 1)
    stats = rec.stop(timeout=0.2)  # the writer is stuck on its first message
    assert stats.state == 'error' and 'did not finish within 0.2 s' in stats.error
    assert stats.topics[topics.WORLD].dropped >= 2
    writer.gate.set()


def test_stats_as_json_and_as_a_line(store, tmp_path):
    rec, (writer,) = make(tmp_path, store, queue_messages=1)
    rec.add_topic(topics.WORLD, 'smart_msgs/msg/WorldState', [bag.Qos(depth=1)])
    for i in range(4):  # the disk is stuck: one in the writer's hands, one queued, two dropped
        rec.offer(topics.WORLD, world_cdr(store, i, i, 0.1), log_time_ns=i + 1)
    wait_until(lambda: rec.stats().queued == 1, 5, 'one message queued')
    d = rec.stats().to_dict()
    assert d['state'] == 'recording' and d['queued'] == 1 and d['path'] == str(tmp_path / 'rec')
    assert d['topics'][topics.WORLD]['received'] == 4 and d['dropped'] == d['topics'][topics.WORLD]['dropped']
    writer.gate.set()
    line = rec.stop().summary()
    assert line.startswith(f'stopped: {4 - d["dropped"]} messages (0.0 MB) in {tmp_path / "rec"}; dropped ')
    assert f'(/smart/world {d["dropped"]})' in line

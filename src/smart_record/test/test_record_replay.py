"""The replay core: which topics, when each message is due, JPEG recordings back to images; bad input."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from record_samples import T0, image_cdr, world_cdr, write_recording
from smart_record.exceptions import RecordError
from smart_record.recorder import image_to_jpeg
from smart_record.replay import jpeg_to_image, schedule, topic_routes

from smart_common import topics
from smart_common.topics import IMAGE, IMAGE_COMPRESSED, WORLD
from smart_record import bag

S = 10**9


@pytest.fixture(scope='module')
def store():
    return bag.smart_typestore()


@pytest.fixture(scope='module')
def recording(store, tmp_path_factory):
    """Two seconds: a world every 0.5 s, a JPEG image every 0.25 s (as ``--images jpeg`` records them)."""
    msgs = [(WORLD, T0 + k * S // 2, world_cdr(store, T0 + k * S // 2, k, 0.1 * k)) for k in range(5)]
    msgs += [(IMAGE_COMPRESSED, T0 + k * S // 4 + 1, image_to_jpeg(store, image_cdr(store, 1000 + k), 95))
             for k in range(9)]
    path = tmp_path_factory.mktemp('replay') / 'run'
    write_recording(store, path, sorted(msgs, key=lambda m: m[1]),
                    qos={IMAGE_COMPRESSED: [bag.SENSOR_QOS], WORLD: [bag.LATCHED_QOS]})
    return path


def test_topic_routes_selects_and_maps_the_raw_camera_onto_a_jpeg_recording(recording):
    table = bag.topic_table(recording)
    assert topic_routes(table, None) == {WORLD: WORLD, IMAGE_COMPRESSED: IMAGE_COMPRESSED}
    assert topic_routes(table, [WORLD]) == {WORLD: WORLD}
    assert topic_routes(table, [IMAGE]) == {IMAGE_COMPRESSED: IMAGE}  # decoded on the way
    with pytest.raises(RecordError, match=r'/smart/map is not in the recording \(it has: /smart/camera/'):
        topic_routes(table, [WORLD, topics.MAP])


def test_messages_are_due_at_their_log_time_over_the_rate(recording):
    worlds = list(schedule(recording, {WORLD: WORLD}))
    assert [m.due for m in worlds] == pytest.approx([0.0, 0.5, 1.0, 1.5, 2.0])
    assert [m.log_time_ns for m in worlds] == [T0 + k * S // 2 for k in range(5)]
    fast = list(schedule(recording, {WORLD: WORLD}, rate=4.0))
    assert [m.due for m in fast] == pytest.approx([0.0, 0.125, 0.25, 0.375, 0.5])
    # from 0.9 s into the recording: the first message then is due at once
    late = list(schedule(recording, {WORLD: WORLD}, start=0.9))
    assert [m.due for m in late] == pytest.approx([0.0, 0.5, 1.0]) and late[0].log_time_ns == T0 + S
    assert list(schedule(recording, {WORLD: WORLD}, start=60.0)) == []  # past the end: nothing
    both = list(schedule(recording, {WORLD: WORLD, IMAGE_COMPRESSED: IMAGE_COMPRESSED}))
    assert len(both) == 14 and [m.due for m in both] == sorted(m.due for m in both)


@pytest.mark.parametrize('rate', [0.0, -1.0])
def test_a_rate_that_is_not_positive_is_refused(recording, rate):
    with pytest.raises(RecordError, match='rate must be > 0'):
        next(schedule(recording, {WORLD: WORLD}, rate=rate))


def test_a_jpeg_recording_replays_as_bgr8_images_with_the_recorded_header(store, recording):
    images = list(schedule(recording, {IMAGE_COMPRESSED: IMAGE}, store=store))
    assert len(images) == 9 and {m.topic for m in images} == {IMAGE}
    assert {m.msgtype for m in images} == {'sensor_msgs/msg/Image'}
    img = store.deserialize_cdr(images[3].data, 'sensor_msgs/msg/Image')
    assert (img.width, img.height, img.encoding, img.step) == (128, 72, 'bgr8', 384)
    assert img.header.stamp.nanosec == 1003 and img.header.frame_id == 'camera'  # the capture stamp kept
    assert abs(int(np.asarray(img.data).mean()) - 1003 % 251) <= 2  # the pixels, through JPEG quality 95


def test_rgb8_and_mono8_images_are_encoded_and_other_encodings_refused(store):
    for encoding in ('rgb8', 'mono8'):
        jpeg = image_to_jpeg(store, image_cdr(store, 40, encoding), 90)
        msg = store.deserialize_cdr(jpeg, 'sensor_msgs/msg/CompressedImage')
        pixels = cv2.imdecode(np.frombuffer(bytes(msg.data), np.uint8), cv2.IMREAD_UNCHANGED)
        assert pixels.shape[:2] == (72, 128) and abs(int(pixels.mean()) - 40) <= 2
        assert msg.format.startswith('mono8' if encoding == 'mono8' else 'bgr8')
    with pytest.raises(RecordError, match="encoding '16UC1'"):
        image_to_jpeg(store, image_cdr(store, 40, '16UC1'), 90)


def test_a_recorded_image_that_is_not_a_jpeg_is_a_clear_error(store):
    t = store.types
    h = t['std_msgs/msg/Header'](stamp=t['builtin_interfaces/msg/Time'](sec=1, nanosec=0), frame_id='camera')
    broken = t['sensor_msgs/msg/CompressedImage'](header=h, format='bgr8; jpeg compressed bgr8',
                                                  data=np.frombuffer(b'not a jpeg at all', np.uint8))
    with pytest.raises(RecordError, match='not a JPEG OpenCV can decode'):
        jpeg_to_image(store, bytes(store.serialize_cdr(broken, 'sensor_msgs/msg/CompressedImage')))


def test_a_replay_of_a_crashed_recording_ends_with_its_last_whole_chunk(store, tmp_path):
    w = write_recording(store, tmp_path / 'crashed',
                        [(WORLD, T0 + k * S, world_cdr(store, T0 + k * S, k, 0.1)) for k in range(6)], close=False)
    w.checkpoint()
    w.write(WORLD, T0 + 9 * S, world_cdr(store, T0 + 9 * S, 9, 0.1))  # in the chunk the crash cuts off
    w.abort()
    got = list(schedule(tmp_path / 'crashed', {WORLD: WORLD}))
    assert [m.log_time_ns for m in got] == [T0 + k * S for k in range(6)]

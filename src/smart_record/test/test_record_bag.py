"""The bag I/O core: a small recording written from CDR bytes, read back by the mcap and rosbags readers."""

from __future__ import annotations

import json
import os
from pathlib import Path
import shutil

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import pytest
from record_samples import image_cdr, world_cdr
from rosbags.rosbag2 import Reader
from smart_record.exceptions import BagError

from smart_common import topics
from smart_record import bag


@pytest.fixture(scope='module')
def store():
    return bag.smart_typestore()


def write_small(store, path: Path, worlds: int = 20, images: int = 10, close: bool = True) -> bag.BagWriter:
    w = bag.BagWriter(path, store, checkpoint_interval=1e9)
    w.add_topic(topics.WORLD, 'smart_msgs/msg/WorldState', [bag.Qos(depth=1)])
    w.add_topic(topics.IMAGE, 'sensor_msgs/msg/Image', [bag.SENSOR_QOS])
    t0 = 1_700_000_000_000_000_000
    for i in range(worlds):
        w.write(topics.WORLD, t0 + i * 50_000_000, world_cdr(store, t0 + i * 50_000_000, i, 0.1 + 0.01 * i))
        if i < images:
            w.write(topics.IMAGE, t0 + i * 50_000_000 + 1, image_cdr(store, t0 + i * 50_000_000))
    if close:
        w.close()
    return w


def test_a_small_recording_opens_with_the_mcap_and_rosbags_readers(store, tmp_path):
    path = tmp_path / 'run1'
    write_small(store, path)
    files = list(path.glob('*.mcap'))
    assert len(files) == 1 and (path / 'metadata.yaml').exists()

    # mcap (python) with the ROS 2 decoder: every channel has its ros2msg schema and decodes
    with open(files[0], 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert reader.get_header().profile == 'ros2'
        schemas = {s.name: s for s in summary.schemas.values()}
        assert set(schemas) == {'smart_msgs/msg/WorldState', 'sensor_msgs/msg/Image'}
        assert all(s.encoding == 'ros2msg' for s in schemas.values())
        assert all(c.message_encoding == 'cdr' for c in summary.channels.values())
        counts = {summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}
        assert counts == {topics.WORLD: 20, topics.IMAGE: 10}
        xs = [m.robots[0].pose.x for _, _, _, m in reader.iter_decoded_messages(topics=[topics.WORLD])]
        assert xs == pytest.approx([0.1 + 0.01 * i for i in range(20)])
        assert 'rosbag2' in {m.name for m in reader.iter_metadata()}

    # rosbags: metadata.yaml v9, QoS and type hashes, deserialization
    with Reader(path) as reader:
        assert bag.read_metadata(path)['version'] == 9
        conns = {c.topic: c for c in reader.connections}
        assert conns[topics.WORLD].msgcount == 20 and conns[topics.IMAGE].msgcount == 10
        assert conns[topics.IMAGE].ext.offered_qos_profiles[0].reliability.name == 'BEST_EFFORT'
        frames = [store.deserialize_cdr(raw, c.msgtype).frame_number
                  for c, _, raw in reader.messages(connections=[conns[topics.WORLD]])]
        assert frames == list(range(20))


def test_type_hashes_are_the_ones_rosidl_generated(store):
    share = bag.msg_dirs()['smart_msgs']
    for name in ('WorldState', 'TaskState', 'MotionCommand', 'RobotLink'):
        generated = json.loads((share / f'{name}.json').read_text())['type_hashes'][0]['hash_string']
        assert store.hash_rihs01(f'smart_msgs/msg/{name}') == generated


def test_a_recording_cut_off_by_a_crash_is_read_and_reindexed(store, tmp_path):
    path = tmp_path / 'crashed'
    w = write_small(store, path, close=False)
    w.checkpoint()  # what a running recorder does every half second
    w.write(topics.WORLD, 1_800_000_000_000_000_000, world_cdr(store, 1, 99, 1.0))  # still in the open chunk
    # the process dies here: a copy of the folder as the disk has it now (no summary, no footer)
    crashed = tmp_path / 'copy'
    shutil.copytree(path, crashed)
    w.abort()
    mcap_file = next(crashed.glob('*.mcap'))
    assert not bag.is_complete(mcap_file)
    assert bag.topic_table(crashed)[topics.WORLD].count == 20  # the checkpointed metadata
    got = list(bag.iter_messages(crashed, topics=[topics.WORLD]))
    assert [store.deserialize_cdr(m.data, m.msgtype).frame_number for m in got] == list(range(20))

    counts = bag.reindex(crashed)
    assert counts == {topics.WORLD: 20, topics.IMAGE: 10}
    assert bag.is_complete(mcap_file)
    with Reader(crashed) as reader:
        assert reader.message_count == 30
    with open(mcap_file, 'rb') as f:
        assert make_reader(f).get_summary().statistics.message_count == 30


def test_an_existing_or_unwritable_path_is_refused_clearly(store, tmp_path):
    write_small(store, tmp_path / 'a', worlds=1, images=0)
    with pytest.raises(BagError, match='exists already'):
        bag.BagWriter(tmp_path / 'a', store)
    locked = tmp_path / 'locked'
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if os.access(locked, os.W_OK):  # root may write anyway: a path under a file cannot be made
            target = tmp_path / 'a' / 'metadata.yaml' / 'x'
        else:
            target = locked / 'x'
        with pytest.raises(BagError, match='cannot write'):
            bag.BagWriter(target, store)
    finally:
        locked.chmod(0o700)


def test_unknown_types_and_undeclared_topics_are_refused(store, tmp_path):
    w = bag.BagWriter(tmp_path / 'b', store)
    with pytest.raises(BagError, match='unknown'):
        w.add_topic('/x', 'nobody_msgs/msg/Nothing')
    with pytest.raises(BagError, match='not added'):
        w.write('/y', 1, b'\x00\x01\x00\x00')
    w.close()

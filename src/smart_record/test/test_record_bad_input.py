"""Recordings that are not what they claim: a foreign folder, a broken metadata.yaml, a damaged or cut file."""

from __future__ import annotations

import pytest
from record_samples import T0, world_cdr, write_recording
from smart_record.exceptions import BagError, RecordError
import yaml

from smart_common.topics import WORLD
from smart_record import bag

S = 10**9


@pytest.fixture(scope='module')
def store():
    return bag.smart_typestore()


def small(store, path, n: int = 30, **kw) -> bag.BagWriter:
    return write_recording(store, path, [(WORLD, T0 + k * S // 10, world_cdr(store, T0 + k * S // 10, k, 0.01 * k))
                                         for k in range(n)], **kw)


def test_a_folder_that_is_no_recording(tmp_path):
    (tmp_path / 'photos').mkdir()
    (tmp_path / 'photos' / 'a.jpg').write_bytes(b'\xff\xd8\xff')
    for call in (bag.read_metadata, bag.topic_table, bag.storage_files, lambda p: list(bag.iter_messages(p))):
        with pytest.raises(BagError, match=r'photos is not a recording: cannot read .*metadata\.yaml'):
            call(tmp_path / 'photos')
    assert issubclass(BagError, RecordError)


@pytest.mark.parametrize('text, match', [
    ('rosbag2_bagfile_information: [unclosed', 'is not valid YAML'),
    ('just a string', 'has no rosbag2_bagfile_information'),
    ('something_else: {version: 9}', 'has no rosbag2_bagfile_information'),
])
def test_a_broken_metadata_file_is_named(tmp_path, text, match):
    (tmp_path / 'metadata.yaml').write_text(text)
    with pytest.raises(BagError, match=match):
        bag.topic_table(tmp_path)


def test_a_sqlite3_recording_is_refused_with_its_storage_named(store, tmp_path):
    small(store, tmp_path / 'r', n=3)
    meta = yaml.safe_load((tmp_path / 'r' / 'metadata.yaml').read_text())
    meta['rosbag2_bagfile_information']['storage_identifier'] = 'sqlite3'
    (tmp_path / 'r' / 'metadata.yaml').write_text(yaml.safe_dump(meta))
    with pytest.raises(BagError, match="storage 'sqlite3' is not mcap"):
        list(bag.iter_messages(tmp_path / 'r'))
    assert bag.topic_table(tmp_path / 'r')[WORLD].count == 3  # its metadata still reads


def test_a_missing_storage_file_is_named(store, tmp_path):
    small(store, tmp_path / 'r', n=3)
    next((tmp_path / 'r').glob('*.mcap')).unlink()
    with pytest.raises(BagError, match=r'cannot read .*r_0\.mcap'):
        list(bag.iter_messages(tmp_path / 'r'))


def test_a_complete_file_damaged_inside_is_an_error_not_a_short_read(store, tmp_path):
    small(store, tmp_path / 'r', n=200)
    mcap_file = next((tmp_path / 'r').glob('*.mcap'))
    data = bytearray(mcap_file.read_bytes())
    assert bag.is_complete(mcap_file)
    data[len(data) // 3:len(data) // 3 + 64] = b'\xee' * 64  # a bad sector in a chunk; the footer is intact
    mcap_file.write_bytes(bytes(data))
    with pytest.raises(BagError, match='is damaged'):
        list(bag.iter_messages(tmp_path / 'r'))


def test_a_file_cut_mid_chunk_reads_its_whole_chunks_and_reindexes(store, tmp_path):
    w = bag.BagWriter(tmp_path / 'r', store, checkpoint_interval=1e9)
    w.add_topic(WORLD, 'smart_msgs/msg/WorldState', [bag.Qos(depth=1)])
    mcap_file = w.mcap_path
    sizes = []
    for k in range(20):
        w.write(WORLD, T0 + k, world_cdr(store, T0 + k, k, 0.1))
        if k in (9, 19):
            w.checkpoint()  # two whole chunks of ten
            sizes.append(mcap_file.stat().st_size)
    w.abort()
    with open(mcap_file, 'r+b') as f:
        f.truncate((sizes[0] + sizes[1]) // 2)  # the crash cut the second chunk in the middle
    got = [store.deserialize_cdr(m.data, m.msgtype).frame_number for m in bag.iter_messages(tmp_path / 'r')]
    assert got == list(range(10))
    assert bag.reindex(tmp_path / 'r') == {WORLD: 10}
    assert bag.is_complete(mcap_file) and bag.topic_table(tmp_path / 'r')[WORLD].count == 10
    assert not (tmp_path / 'r' / 'reindex.tmp').exists()
    assert bag.reindex(tmp_path / 'r') == {WORLD: 10}  # a complete recording is left as it is


def test_an_empty_cut_file_reads_as_nothing(store, tmp_path):
    small(store, tmp_path / 'r', n=3)
    mcap_file = next((tmp_path / 'r').glob('*.mcap'))
    mcap_file.write_bytes(bag.MCAP_MAGIC)  # the crash came right after the file was opened
    assert not bag.is_complete(mcap_file)
    assert list(bag.iter_messages(tmp_path / 'r')) == []


def test_reindex_refuses_a_recording_of_several_files(store, tmp_path):
    small(store, tmp_path / 'r', n=3, close=False).abort()
    meta = yaml.safe_load((tmp_path / 'r' / 'metadata.yaml').read_text())
    meta['rosbag2_bagfile_information']['relative_file_paths'] = ['r_0.mcap', 'r_1.mcap']
    (tmp_path / 'r' / 'metadata.yaml').write_text(yaml.safe_dump(meta))
    with pytest.raises(BagError, match='one-file recordings'):
        bag.reindex(tmp_path / 'r')


def test_qos_and_an_old_metadata_format(store, tmp_path):
    q = bag.Qos(reliability='best_effort', durability='transient_local', depth=3)
    assert bag.Qos.from_dict(q.to_dict()) == q and bag.Qos.from_dict({}) == bag.Qos()
    small(store, tmp_path / 'r', n=2)
    meta = yaml.safe_load((tmp_path / 'r' / 'metadata.yaml').read_text())
    entry = meta['rosbag2_bagfile_information']['topics_with_message_count'][0]['topic_metadata']
    entry['offered_qos_profiles'] = yaml.safe_dump([q.to_dict()])  # rosbag2 < 9 stores a YAML string
    (tmp_path / 'r' / 'metadata.yaml').write_text(yaml.safe_dump(meta))
    assert bag.topic_table(tmp_path / 'r')[WORLD].qos == [q]


def test_metadata_counts_times_and_a_closed_writer(store, tmp_path):
    w = small(store, tmp_path / 'r', n=11)
    info = bag.read_metadata(tmp_path / 'r')
    assert info['message_count'] == 11 and info['duration']['nanoseconds'] == S
    assert info['starting_time']['nanoseconds_since_epoch'] == T0 and info['storage_identifier'] == 'mcap'
    assert info['topics_with_message_count'][0]['topic_metadata']['type'] == 'smart_msgs/msg/WorldState'
    w.close()  # twice: nothing happens
    empty = bag.metadata_dict('x.mcap', [], None, None)
    assert empty['message_count'] == 0 and empty['duration'] == {'nanoseconds': 0}


def test_a_topic_added_twice_is_refused(store, tmp_path):
    w = bag.BagWriter(tmp_path / 'r', store)
    w.add_topic(WORLD, 'smart_msgs/msg/WorldState')
    with pytest.raises(BagError, match='added twice'):
        w.add_topic(WORLD, 'smart_msgs/msg/WorldState')
    w.close()

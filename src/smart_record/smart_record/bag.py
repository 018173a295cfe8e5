"""rosbag2 directories with MCAP storage, written from and read back as serialized (CDR) bytes. No ROS.

A recording is what ``ros2 bag record -s mcap`` makes: a folder with
``metadata.yaml`` (rosbag2 version 9) and one MCAP file (profile ``ros2``,
``ros2msg`` schemas with their dependencies, ``cdr`` channels carrying the
offered QoS profiles, the ``rosbag2`` metadata record). ``ros2 bag info``,
``ros2 bag play``, Foxglove, the ``mcap`` readers and ``rosbags`` open it.

Crash safety: :class:`BagWriter` closes its chunk and rewrites
``metadata.yaml`` (atomically) every ``checkpoint_interval`` seconds. A
recorder killed with SIGKILL leaves an MCAP file whose chunks are whole but
that has no summary and footer; :func:`iter_messages` reads such a file as it
is (streaming), and :func:`reindex` rewrites it complete (the job of ``ros2 bag
reindex``), after which every reader opens it.

Message definitions and RIHS01 type hashes come from the ``rosbags`` type
store of ROS 2 Jazzy plus the ``smart_msgs`` ``.msg`` files found on
``AMENT_PREFIX_PATH``; they equal the hashes rosidl generates (a test checks).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
import contextlib
from dataclasses import dataclass
import errno
import os
from pathlib import Path
import struct
import time

from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.writer import CompressionType, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
import yaml

from smart_record.exceptions import BagError, DiskFullError

MCAP_MAGIC = b'\x89MCAP0\r\n'
# What the mcap readers raise on bytes that are not whole, valid records (a cut or damaged file).
_BROKEN = (McapError, EOFError, ValueError, OverflowError, KeyError, IndexError, struct.error)
ROSBAG2_VERSION = 9
LIBRARY = 'smart_record'
# The project's interfaces beside the standard ones; more packages can be added by the caller.
MSG_PACKAGES = ('smart_msgs',)


# ---------------------------------------------------------------------- QoS
@dataclass(frozen=True)
class Qos:
    """An offered QoS profile as rosbag2 stores it (the policies ``ros2 bag play`` re-offers)."""

    reliability: str = 'reliable'  # reliable | best_effort
    durability: str = 'volatile'  # volatile | transient_local
    history: str = 'keep_last'
    depth: int = 10

    def to_dict(self) -> dict:
        """The rosbag2 v9 form (``metadata.yaml`` and the MCAP channel's ``offered_qos_profiles``)."""
        zero = {'sec': 0, 'nsec': 0}
        return {
            'history': self.history, 'depth': self.depth, 'reliability': self.reliability,
            'durability': self.durability, 'deadline': dict(zero), 'lifespan': dict(zero),
            'liveliness': 'automatic', 'liveliness_lease_duration': dict(zero),
            'avoid_ros_namespace_conventions': False,
        }

    @classmethod
    def from_dict(cls, data: dict) -> Qos:
        return cls(reliability=str(data.get('reliability', 'reliable')),
                   durability=str(data.get('durability', 'volatile')),
                   history=str(data.get('history', 'keep_last')), depth=int(data.get('depth', 10)))


SENSOR_QOS = Qos(reliability='best_effort', depth=5)
LATCHED_QOS = Qos(durability='transient_local', depth=1)


# ---------------------------------------------------------------------- types
def msg_dirs(packages: Iterable[str] = MSG_PACKAGES) -> dict[str, Path]:
    """``share/<pkg>/msg`` of each package, looked up on ``AMENT_PREFIX_PATH`` (first prefix wins)."""
    found: dict[str, Path] = {}
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        for pkg in packages:
            folder = Path(prefix) / 'share' / pkg / 'msg'
            if pkg not in found and folder.is_dir():
                found[pkg] = folder
    return found


def smart_typestore(packages: Iterable[str] = MSG_PACKAGES):
    """The Jazzy type store with the project's messages registered (from their ``.msg`` files)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict = {}
    for pkg, folder in msg_dirs(packages).items():
        for path in sorted(folder.glob('*.msg')):
            types.update(get_types_from_msg(path.read_text(encoding='utf-8'), f'{pkg}/msg/{path.stem}'))
    store.register(types)
    return store


def known_type(store, msgtype: str) -> bool:
    try:
        store.get_msgdef(msgtype)
    except Exception:
        return False
    return True


# ---------------------------------------------------------------------- writing
@dataclass
class TopicInfo:
    """One topic of a recording."""

    name: str
    msgtype: str
    qos: list[Qos]
    type_hash: str
    count: int = 0


class BagWriter:
    """Writes one rosbag2 directory (MCAP storage) from serialized messages; not thread safe.

    ``path`` must not exist (a recording is never overwritten). Log times are
    nanoseconds since the epoch (the receive time, as ``ros2 bag record``).
    """

    def __init__(self, path: Path | str, store=None, checkpoint_interval: float = 0.5,
                 chunk_size: int = 4 * 1024 * 1024, file_name: str | None = None) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f'{self.path} exists already: a recording is never overwritten')
        self.store = store if store is not None else smart_typestore()
        self.checkpoint_interval = checkpoint_interval
        try:
            self.path.mkdir(parents=True)
            self.mcap_path = self.path / (file_name or f'{self.path.name}_0.mcap')
            self._stream = open(self.mcap_path, 'xb')  # noqa: SIM115 - closed in close()
        except OSError as err:
            raise _os_error(self.path, err) from err
        # No compression (zstd/lz4 in-process cannot keep up with images) and no data CRCs (~80 MB/s of them).
        self._writer = Writer(self._stream, chunk_size=chunk_size, compression=CompressionType.NONE,
                              enable_crcs=True, enable_data_crcs=False)
        self._writer.start(profile='ros2', library=LIBRARY)
        self.topics: dict[str, TopicInfo] = {}
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self.first_ns: int | None = None
        self.last_ns: int | None = None
        self.bytes_written = 0
        self._last_checkpoint = time.monotonic()
        self._dirty = False
        self.closed = False
        self._write_metadata()

    def add_topic(self, topic: str, msgtype: str, qos: Iterable[Qos] = (Qos(),)) -> None:
        """Declare a topic before its first message; the same topic twice is refused."""
        if topic in self.topics:
            raise BagError(f'topic {topic} was added twice to {self.path}')
        if not known_type(self.store, msgtype):
            raise BagError(f'message type {msgtype} of {topic} is unknown (no .msg definition found)')
        qos = list(qos)
        msgdef, _ = self.store.generate_msgdef(msgtype, ros_version=2)
        type_hash = self.store.hash_rihs01(msgtype)
        try:
            if msgtype not in self._schemas:
                self._schemas[msgtype] = self._writer.register_schema(msgtype, 'ros2msg', msgdef.encode())
            qos_text = yaml.safe_dump([q.to_dict() for q in qos], sort_keys=False).strip()
            self._channels[topic] = self._writer.register_channel(
                topic, 'cdr', self._schemas[msgtype], {'offered_qos_profiles': qos_text})
        except OSError as err:
            raise _os_error(self.path, err) from err
        self.topics[topic] = TopicInfo(topic, msgtype, qos, type_hash)
        self._dirty = True

    def write(self, topic: str, log_time_ns: int, data: bytes | memoryview) -> None:
        """Append one serialized message of a declared topic."""
        channel = self._channels.get(topic)
        if channel is None:
            raise BagError(f'topic {topic} was not added to {self.path}')
        try:
            self._writer.add_message(channel, log_time_ns, bytes(data), log_time_ns, 0)
        except OSError as err:
            raise _os_error(self.path, err) from err
        self._dirty = True
        info = self.topics[topic]
        info.count += 1
        self.bytes_written += len(data)
        self.first_ns = log_time_ns if self.first_ns is None else min(self.first_ns, log_time_ns)
        self.last_ns = log_time_ns if self.last_ns is None else max(self.last_ns, log_time_ns)
        if time.monotonic() - self._last_checkpoint >= self.checkpoint_interval:
            self.checkpoint()

    def checkpoint(self) -> None:
        """Close the open chunk, push it to the OS and rewrite ``metadata.yaml`` for what is on disk."""
        self._last_checkpoint = time.monotonic()
        if not self._dirty:
            return
        self._dirty = False
        try:
            self._writer.flush()
            self._write_metadata()
        except OSError as err:
            raise _os_error(self.path, err) from err

    def close(self) -> None:
        """Write the summary and footer and the final ``metadata.yaml``. Safe to call twice."""
        if self.closed:
            return
        self.closed = True
        try:
            self._writer.add_metadata('rosbag2', {'serialized_metadata': yaml.safe_dump(
                self._info(), sort_keys=False)})
            self._writer.finish()
            self._stream.close()
            self._write_metadata()
        except OSError as err:
            self._stream.close()
            raise _os_error(self.path, err) from err

    def abort(self) -> None:
        """Stop after an error: keep the chunks already written, close the file without a footer."""
        if not self.closed:
            self.closed = True
            # on a full disk the close fails: what is on it stays readable by iter_messages and reindex
            with contextlib.suppress(OSError):
                self._stream.close()

    def _info(self) -> dict:
        return metadata_dict(self.mcap_path.name, self.topics.values(), self.first_ns, self.last_ns)

    def _write_metadata(self) -> None:
        write_metadata(self.path, self._info())


def metadata_dict(file_name: str, topics: Iterable[TopicInfo], first_ns: int | None, last_ns: int | None) -> dict:
    """The ``rosbag2_bagfile_information`` of rosbag2 version 9."""
    topics = list(topics)
    start = first_ns or 0
    duration = (last_ns - first_ns) if first_ns is not None and last_ns is not None else 0
    count = sum(t.count for t in topics)
    return {
        'version': ROSBAG2_VERSION,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': count,
        'topics_with_message_count': [
            {'topic_metadata': {'name': t.name, 'type': t.msgtype, 'serialization_format': 'cdr',
                                'offered_qos_profiles': [q.to_dict() for q in t.qos],
                                'type_description_hash': t.type_hash},
             'message_count': t.count}
            for t in topics
        ],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [file_name],
        'files': [{'path': file_name, 'starting_time': {'nanoseconds_since_epoch': start},
                   'duration': {'nanoseconds': duration}, 'message_count': count}],
        'custom_data': {'recorded_by': LIBRARY},
        'ros_distro': 'jazzy',
    }


def write_metadata(path: Path, info: dict) -> None:
    """Replace ``metadata.yaml`` atomically (a crash leaves the old or the new one, never half)."""
    tmp = path / 'metadata.yaml.tmp'
    tmp.write_text(yaml.safe_dump({'rosbag2_bagfile_information': info}, sort_keys=False), encoding='utf-8')
    tmp.replace(path / 'metadata.yaml')


def _os_error(path: Path, err: OSError) -> BagError:
    if err.errno in (errno.ENOSPC, errno.EDQUOT):
        return DiskFullError(f'disk full while writing {path}: the recording ends here')
    if err.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        return BagError(f'cannot write {path}: {err.strerror} (choose a folder you may write)')
    return BagError(f'cannot write {path}: {err.strerror or err}')


# ---------------------------------------------------------------------- reading
@dataclass(frozen=True)
class Message:
    """One recorded message: topic, type, log time (ns since the epoch) and its CDR bytes."""

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes


def read_metadata(path: Path | str) -> dict:
    """``rosbag2_bagfile_information`` of a recording."""
    meta = Path(path) / 'metadata.yaml'
    try:
        data = yaml.safe_load(meta.read_text(encoding='utf-8'))
    except OSError as err:
        raise BagError(f'{path} is not a recording: cannot read {meta} ({err.strerror})') from err
    except yaml.YAMLError as err:
        raise BagError(f'{meta} is not valid YAML: {err}') from err
    info = data.get('rosbag2_bagfile_information') if isinstance(data, dict) else None
    if not isinstance(info, dict):
        raise BagError(f'{meta} has no rosbag2_bagfile_information')
    return info


def storage_files(path: Path | str) -> list[Path]:
    """The MCAP files of a recording, in order."""
    path = Path(path)
    info = read_metadata(path)
    if info.get('storage_identifier') != 'mcap':
        raise BagError(f'{path}: storage {info.get("storage_identifier")!r} is not mcap')
    return [path / name for name in info.get('relative_file_paths', [])]


def is_complete(mcap_file: Path) -> bool:
    """Whether an MCAP file ends with its footer (it was closed, not cut off by a crash)."""
    try:
        with open(mcap_file, 'rb') as f:
            f.seek(0, os.SEEK_END)
            if f.tell() < 2 * len(MCAP_MAGIC):
                return False
            f.seek(-len(MCAP_MAGIC), os.SEEK_END)
            return f.read() == MCAP_MAGIC
    except OSError as err:
        raise BagError(f'cannot read {mcap_file}: {err.strerror}') from err


def iter_messages(path: Path | str, topics: Iterable[str] | None = None) -> Iterator[Message]:
    """Every message of a recording in log-time order (optionally only ``topics``).

    A file cut off by a crash is read as a stream up to its last whole record.
    """
    wanted = set(topics) if topics is not None else None
    for mcap_file in storage_files(path):
        complete = is_complete(mcap_file)
        with open(mcap_file, 'rb') as f:
            reader = SeekingReader(f) if complete else NonSeekingReader(f)
            try:
                for schema, channel, message in reader.iter_messages(
                        topics=list(wanted) if (wanted is not None and complete) else None, log_time_order=complete):
                    if wanted is not None and channel.topic not in wanted:
                        continue
                    yield Message(channel.topic, schema.name if schema else '', message.log_time, message.data)
            except _BROKEN as err:
                if complete:
                    raise BagError(f'{mcap_file} is damaged: {err}') from err
                # a crashed recorder's last chunk was cut off: everything before it was read


def topic_table(path: Path | str) -> dict[str, TopicInfo]:
    """The topics of ``metadata.yaml`` with their types, QoS and message counts."""
    table = {}
    for entry in read_metadata(path).get('topics_with_message_count', []):
        meta = entry['topic_metadata']
        qos = meta.get('offered_qos_profiles') or []
        if isinstance(qos, str):  # rosbag2 version < 9 stores a YAML string
            qos = yaml.safe_load(qos) or []
        table[meta['name']] = TopicInfo(meta['name'], meta['type'], [Qos.from_dict(q) for q in qos],
                                        meta.get('type_description_hash', ''), int(entry.get('message_count', 0)))
    return table


def reindex(path: Path | str) -> dict[str, int]:
    """Make a crashed recording whole again (as ``ros2 bag reindex``); return the messages per topic.

    Every message of an incomplete MCAP file up to its last whole record is
    copied into a new complete file, which then replaces it, and
    ``metadata.yaml`` is written for what was kept. A complete recording is
    left as it is.
    """
    path = Path(path)
    files = storage_files(path)
    if all(is_complete(f) for f in files):
        return {name: t.count for name, t in topic_table(path).items()}
    if len(files) != 1:
        raise BagError(f'{path}: reindex handles one-file recordings (this one has {len(files)})')
    broken = files[0]
    old_topics = topic_table(path)
    tmp = path / 'reindex.tmp'
    if tmp.exists():
        for leftover in tmp.iterdir():
            leftover.unlink()
        tmp.rmdir()
    copy = BagWriter(tmp, smart_typestore(), checkpoint_interval=1e9, file_name=broken.name)
    with open(broken, 'rb') as f:
        try:
            for schema, channel, message in NonSeekingReader(f).iter_messages(log_time_order=False):
                if channel.topic not in copy.topics:
                    qos = old_topics[channel.topic].qos if channel.topic in old_topics else [Qos()]
                    copy.add_topic(channel.topic, schema.name if schema else '', qos)
                copy.write(channel.topic, message.log_time, message.data)
        except _BROKEN:
            pass  # the file was cut off here
    copy.close()
    (tmp / broken.name).replace(broken)
    write_metadata(path, metadata_dict(broken.name, copy.topics.values(), copy.first_ns, copy.last_ns))
    for leftover in tmp.iterdir():
        leftover.unlink()
    tmp.rmdir()
    return {name: t.count for name, t in copy.topics.items()}

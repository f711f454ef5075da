"""Record and read rosbag2-compatible MCAP bags without rosbag2.

A bag is a directory ``<bag>/`` holding ``<bag>_0.mcap`` and ``metadata.yaml``, laid out the way
rosbag2 (Jazzy) lays it out, so that ``ros2 bag info``/``ros2 bag play``, ``rosbags`` and
``mcap_ros2`` all open it:

* MCAP profile ``ros2``; one schema per message type, named ``pkg/msg/Type``, encoding
  ``ros2msg``, whose text is the type's ``.msg`` file followed by each dependency once (depth
  first, sorted within a file, each preceded by a line of 80 ``=`` and ``MSG: pkg/Type``), read
  from the installed ``share/<pkg>/msg`` folders found through ``AMENT_PREFIX_PATH``; one channel
  per topic with message encoding ``cdr`` and the channel metadata rosbag2 writes
  (``offered_qos_profiles``, ``topic_type_hash``).
* Chunks are zstd-compressed and closed at least every ``flush_period`` seconds (0.1 s by
  default, of wall-clock or of log time, whichever comes first) or when they exceed
  ``chunk_size`` bytes. A flush writes the chunk followed by a footer (no summary), then
  rewrites ``metadata.yaml`` (atomically) with what the file holds: the folder opens at any
  moment, also after a SIGKILL, which loses only what came since the last flush. The close
  writes the last chunk, the summary (index) and the footer in one write. A file a crash cut
  short raises :class:`BagNeedsRecovery`, naming ``auv-ppsmc recover BAG``; :func:`recover`
  repairs it (docs/recording.md).
* ``metadata.yaml`` is version 9 (Jazzy): offered QoS profiles as a YAML sequence with policy
  names, type description hashes (RIHS01) from the installed ``.json`` type descriptions.

:class:`BagWriter` takes one message (``write``) or a topic's batch (``write_batch``, the same
bytes); :class:`BagReader` iterates ``(topic, type_name, cdr_bytes, log_time_ns)`` and
deserializes with rclpy. Anything wrong with a bag on the way in raises :class:`BagError`,
naming the file. Only :meth:`BagReader.deserialize` and :func:`qos_profile_to_dict` touch
rclpy objects; the rest works without a ROS context.
"""

from __future__ import annotations

import functools
import io
import json
import os
import re
import shlex
import struct
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, Iterator, List, Optional, Sequence, Tuple, Union

import yaml
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType

from auv_ppsmc.ros.mcap_writer import FastWriter

__all__ = [
    'BagError',
    'BagNeedsRecovery',
    'BagReader',
    'BagWriter',
    'DEFAULT_CHUNK_SIZE',
    'DEFAULT_FLUSH_PERIOD',
    'MessageDefinitionError',
    'TopicInfo',
    'message_definition',
    'qos_profile_to_dict',
    'recover',
    'type_description_hash',
]

METADATA_FILE = 'metadata.yaml'
METADATA_VERSION = 9
ROS_DISTRO = 'jazzy'
PROFILE = 'ros2'
SCHEMA_ENCODING = 'ros2msg'
MESSAGE_ENCODING = 'cdr'
LIBRARY = 'auv_ppsmc.ros.bag (mcap-python)'
DEFAULT_CHUNK_SIZE = 256 * 1024
DEFAULT_FLUSH_PERIOD = 0.1
_INT, _BYTES = {int}, {bytes}                   # write_batch's fast path takes these
_MAGIC = b'\x89MCAP0\r\n'
_DELIMITER = '=' * 80 + '\n'
_PRIMITIVES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'))
# A field type at the start of a line of a .msg file: "pkg/Type[] name", the rule rosbag2 uses.
_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_NAME = r'[a-zA-Z][a-zA-Z0-9_]*'
_TYPE_NAME = re.compile(rf'^({_NAME})/(?:({_NAME})/)?({_NAME})$')


class BagError(ValueError):
    """A bag is missing, malformed or used wrongly; the message names the file."""


class BagNeedsRecovery(BagError):
    """A bag a crash left unreadable (an MCAP file cut short, ``metadata.yaml`` broken or
    listing missing files); :func:`recover` (``auv-ppsmc recover BAG``) repairs it. The
    message names that command; :attr:`bag` is the bag's path."""

    def __init__(self, bag, message: str):
        super().__init__(message)
        self.bag = Path(bag)


class MessageDefinitionError(LookupError):
    """No installed ``.msg`` definition was found for a message type."""


# --------------------------------------------------------------------------- definitions


def _split_type(type_name: str) -> Tuple[str, str, str]:
    """``pkg/msg/Type`` or ``pkg/Type`` -> (package, interface folder, type)."""
    match = _TYPE_NAME.match(type_name)
    if not match:
        raise MessageDefinitionError(f'not a ROS message type name: {type_name!r}')
    package, folder, name = match.groups()
    return package, folder or 'msg', name


def _share_directory(package: str) -> Path:
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    try:
        return Path(get_package_share_directory(package))
    except (PackageNotFoundError, LookupError, OSError) as err:
        prefix = os.environ.get('AMENT_PREFIX_PATH', '<unset>')
        raise MessageDefinitionError(
            f'package {package!r} not found (AMENT_PREFIX_PATH={prefix}): {err}') from None


def _interface_file(type_name: str, suffix: str) -> Path:
    package, folder, name = _split_type(type_name)
    return _share_directory(package) / folder / f'{name}{suffix}'


@functools.lru_cache(maxsize=None)
def _msg_text(type_name: str) -> str:
    path = _interface_file(type_name, '.msg')
    try:
        return path.read_text(encoding='utf-8')
    except OSError as err:
        raise MessageDefinitionError(
            f'no message definition for {type_name!r}: {path}: {err.strerror}') from None


@functools.lru_cache(maxsize=None)
def _message_class(type_name: str):
    import importlib
    package, folder, name = _split_type(type_name)
    if not _interface_file(type_name, '.msg').is_file():
        raise MessageDefinitionError(f'{type_name}: no installed interface definition '
                                     f'(share/{package}/{folder}/{name}.msg); not imported')
    try:
        return getattr(importlib.import_module(f'{package}.{folder}'), name)
    except (ImportError, AttributeError) as err:
        raise MessageDefinitionError(f'cannot import {type_name}: {err}') from None


def _dependencies(text: str, package: str) -> List[str]:
    """Non-primitive field types named in a .msg text, as sorted ``pkg/Type`` names."""
    found = set()
    for match in _FIELD_TYPE.finditer(text):
        name = match.group(1)
        if name in _PRIMITIVES:
            continue
        found.add(name if '/' in name else f'{package}/{name}')
    return sorted(found)


@functools.lru_cache(maxsize=None)
def message_definition(type_name: str) -> str:
    """Full ``ros2msg`` schema text for ``pkg/msg/Type``, as rosbag2 writes it (cached).

    The root ``.msg`` text, then each dependency once, depth first, each after a line of 80
    ``=`` and ``MSG: pkg/Type``. ``message_definition.cache_clear()`` resets the cache.
    """
    seen = set()

    def expand(name: str) -> str:
        text = _msg_text(name)
        out = [text]
        for dep in _dependencies(text, _split_type(name)[0]):
            if dep not in seen:
                seen.add(dep)
                out.append(f'\n{_DELIMITER}MSG: {dep}\n{expand(dep)}')
        return ''.join(out)

    return expand(type_name)


@functools.lru_cache(maxsize=None)
def type_description_hash(type_name: str) -> str:
    """RIHS01 hash of a type from its installed ``.json`` description, or '' if unknown."""
    try:
        path = _interface_file(type_name, '.json')
        hashes = json.loads(path.read_text(encoding='utf-8'))['type_hashes']
    except (MessageDefinitionError, OSError, ValueError, KeyError, TypeError):
        return ''
    for entry in hashes:
        if entry.get('type_name') == type_name:
            return str(entry.get('hash_string', ''))
    return ''


# --------------------------------------------------------------------------- QoS


def _duration_dict(duration) -> Dict[str, int]:
    nanoseconds = int(getattr(duration, 'nanoseconds', duration))
    return {'sec': nanoseconds // 1_000_000_000, 'nsec': nanoseconds % 1_000_000_000}


def qos_profile_to_dict(qos) -> dict:
    """An rclpy ``QoSProfile`` as one entry of rosbag2's v9 ``offered_qos_profiles``."""
    return {
        'history': qos.history.name.lower(),
        'depth': int(qos.depth),
        'reliability': qos.reliability.name.lower(),
        'durability': qos.durability.name.lower(),
        'deadline': _duration_dict(qos.deadline),
        'lifespan': _duration_dict(qos.lifespan),
        'liveliness': qos.liveliness.name.lower(),
        'liveliness_lease_duration': _duration_dict(qos.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': bool(qos.avoid_ros_namespace_conventions),
    }


def _normalize_qos(profiles) -> List[dict]:
    """'' / YAML text / sequence of dicts or QoSProfiles -> list of v9 QoS dicts."""
    if not profiles:
        return []
    if isinstance(profiles, str):
        try:
            loaded = yaml.safe_load(profiles)
        except yaml.YAMLError as err:
            raise ValueError(f'offered_qos_profiles is not YAML: {err}') from None
        return [dict(x) for x in loaded or []]
    return [dict(x) if isinstance(x, dict) else qos_profile_to_dict(x) for x in profiles]


def _qos_yaml(profiles: List[dict]) -> str:
    return yaml.safe_dump(profiles, sort_keys=False).strip() if profiles else ''


# --------------------------------------------------------------------------- metadata


@dataclass
class TopicInfo:
    """A topic of a bag: name, type, message count and the QoS its publishers offered."""

    name: str
    type: str
    message_count: int = 0
    offered_qos_profiles: List[dict] = field(default_factory=list)
    type_description_hash: str = ''


def _metadata_info(file_names: Sequence[str], topics: Sequence[TopicInfo], count: int,
                   start_ns: int, duration_ns: int) -> dict:
    """The ``rosbag2_bagfile_information`` mapping of metadata.yaml (v9)."""
    return {
        'version': METADATA_VERSION,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': duration_ns},
        'starting_time': {'nanoseconds_since_epoch': start_ns},
        'message_count': count,
        'topics_with_message_count': [{
            'topic_metadata': {
                'name': t.name,
                'type': t.type,
                'serialization_format': MESSAGE_ENCODING,
                'offered_qos_profiles': t.offered_qos_profiles,
                'type_description_hash': t.type_description_hash,
            },
            'message_count': t.message_count,
        } for t in topics],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': list(file_names),
        'files': [{
            'path': name,
            'starting_time': {'nanoseconds_since_epoch': start_ns},
            'duration': {'nanoseconds': duration_ns},
            'message_count': count,
        } for name in file_names],
        'custom_data': None,
        'ros_distro': ROS_DISTRO,
    }


def _span(count: int, start_ns: int, end_ns: int) -> Tuple[int, int]:
    """(starting time, duration) as rosbag2 writes them: both 0 for a bag without messages."""
    return (start_ns, max(0, end_ns - start_ns)) if count else (0, 0)


def _metadata_dict(file_names: Sequence[str], topics: Sequence[TopicInfo],
                   start_ns: int, end_ns: int) -> dict:
    count = sum(t.message_count for t in topics)
    info = _metadata_info(file_names, topics, count, *_span(count, start_ns, end_ns))
    return {'rosbag2_bagfile_information': info}


# A placeholder integer of the metadata template: no real field prints like it (counts and times
# are >= 0, and ROS names cannot hold a '-').
_SLOT_BASE = 10 ** 20
_SLOT = re.compile(r'-1\d{20}')


class _MetadataText:
    """metadata.yaml (and the MCAP's ``serialized_metadata``) rendered fast, for every flush.

    ``yaml.safe_dump`` of a bag's metadata takes about a millisecond; between two topics being
    added only integers change (counts, start, duration). So the text is dumped once per topic
    set with a placeholder in each integer field, cut at the placeholders, and a flush joins
    the pieces with the current numbers: the same bytes ``yaml.safe_dump`` gives.
    """

    def __init__(self, file_names: Sequence[str]):
        self._files = list(file_names)
        self._topics: List[TopicInfo] = []
        self._pieces: Dict[bool, Tuple[List[str], List[int]]] = {}

    def add_topic(self, info: TopicInfo) -> None:
        self._topics.append(info)
        self._pieces.clear()

    def _template(self, inner: bool) -> Tuple[List[str], List[int]]:
        if inner not in self._pieces:
            n = len(self._topics)
            slots = [-(_SLOT_BASE + k) for k in range(n + 3)]   # topics, count, start, duration
            topics = [TopicInfo(t.name, t.type, slots[k], t.offered_qos_profiles,
                                t.type_description_hash) for k, t in enumerate(self._topics)]
            info = _metadata_info(self._files, topics, *slots[n:])
            text = yaml.safe_dump(info if inner else {'rosbag2_bagfile_information': info},
                                  sort_keys=False)
            order = [-int(m.group()) - _SLOT_BASE for m in _SLOT.finditer(text)]
            self._pieces[inner] = (_SLOT.split(text), order)
        return self._pieces[inner]

    def render(self, start_ns: int, end_ns: int, inner: bool = False) -> str:
        """The text for the topics' current counts; ``inner``: without the top-level key."""
        pieces, order = self._template(inner)
        count = sum(t.message_count for t in self._topics)
        values = [t.message_count for t in self._topics]
        values += [count, *_span(count, start_ns, end_ns)]
        out = [pieces[0]]
        for slot, piece in zip(order, pieces[1:]):
            out.append(str(values[slot]))
            out.append(piece)
        return ''.join(out)


def _write_text(path: Path, text: str, sync: bool = False) -> None:
    """Replace ``path`` by ``text`` atomically (temporary file, then rename); ``sync``: fsync
    the file first, so that the new content is on disk before the name points to it."""
    tmp = path.with_name(path.name + '.tmp')
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    try:
        os.write(fd, text.encode('utf-8'))
        if sync:
            os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, path)


def _write_metadata(bag_dir: Path, metadata: dict) -> None:
    """Write ``metadata.yaml`` atomically."""
    _write_text(bag_dir / METADATA_FILE, yaml.safe_dump(metadata, sort_keys=False), sync=True)


# --------------------------------------------------------------------------- writer

# What ends the MCAP file after every flush: a Data End record and a Footer announcing no
# summary section (summary_start 0), then the magic. The file is then a complete MCAP without
# index, which readers scan from the start (mcap, rosbags, rosbag2's fallback scan).
_DATA_END = struct.pack('<BQI', 0x0F, 4, 0)
_EMPTY_FOOTER = struct.pack('<BQQQI', 0x02, 20, 0, 0, 0)
_OPEN_TAIL = _DATA_END + _EMPTY_FOOTER + _MAGIC
_FOOTER_SIZE = len(_EMPTY_FOOTER) + len(_MAGIC)


class _CommitFile:
    """The MCAP file as the mcap ``Writer`` sees it (``write``, ``tell``, ``flush``).

    Writes collect in memory and reach the file only in :meth:`commit`, as one ``pwrite`` of
    them followed by a tail (:data:`_OPEN_TAIL`) that ends the file validly; the next commit
    writes over that tail. So the file is, at any time, what the last commit left: a valid
    MCAP (short of a write cut by a crash or a power loss, which :func:`recover` repairs).
    """

    def __init__(self, path: Path):
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._committed = 0
        self._pending = bytearray()

    def write(self, data) -> int:
        self._pending += data
        return len(data)

    def tell(self) -> int:
        return self._committed + len(self._pending)

    def flush(self) -> None:
        """Nothing: what is written waits for :meth:`commit`."""

    @property
    def pending(self) -> int:
        return len(self._pending)

    def commit(self, tail: bytes = b'') -> None:
        """Write what is pending, then ``tail`` (which the next commit overwrites). If the
        write fails, nothing pending is lost: the next commit writes it again."""
        data = memoryview(self._pending + tail)
        offset = self._committed
        while data:
            written = os.pwrite(self._fd, data, offset)
            data, offset = data[written:], offset + written
        self._committed += len(self._pending)
        self._pending = bytearray()

    def sync(self) -> None:
        os.fsync(self._fd)

    def close(self) -> None:
        os.close(self._fd)


@dataclass
class _Topic:
    info: TopicInfo
    channel_id: int


class BagWriter:
    """Write a rosbag2 directory ``bag_dir/`` with one MCAP file and ``metadata.yaml``.

    ``bag_dir`` must not exist yet or be empty. Messages are CDR bytes as rclpy hands them to a
    ``raw=True`` subscription (with the 4-byte encapsulation header). Use as a context manager
    or call :meth:`close`.

    The bag can be opened at any time, whatever becomes of the writer: from the start, and
    after each :meth:`flush` (at least every ``flush_period`` seconds of wall-clock or log
    time), the MCAP file ends with a footer (an MCAP without index, which readers scan) and
    ``metadata.yaml`` lists what it holds (written atomically). :meth:`close` writes the
    last chunk, the index (summary) and the footer in one write, then the final
    ``metadata.yaml``: the bag on disk is either as the last flush left it or complete. A
    writer killed (SIGKILL) loses only what arrived since the last flush; :func:`recover`
    adds the index to such a bag, and repairs a file that a crash cut short.
    """

    def __init__(self, bag_dir: Union[str, os.PathLike], *,
                 chunk_size: int = DEFAULT_CHUNK_SIZE,
                 flush_period: float = DEFAULT_FLUSH_PERIOD):
        self.bag_dir = Path(bag_dir)
        _prepare_empty_dir(self.bag_dir)
        self.file_name = f'{self.bag_dir.name}_0.mcap'
        self.path = self.bag_dir / self.file_name
        self._flush_period = float(flush_period)
        self._flush_period_ns = int(self._flush_period * 1e9)
        self._file = _CommitFile(self.path)
        self._writer = FastWriter(self._file, chunk_size=chunk_size,
                                  compression=CompressionType.ZSTD)
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._metadata = _MetadataText([self.file_name])
        self._topics: Dict[str, _Topic] = {}
        self._schemas: Dict[str, int] = {}
        self._start_ns: Optional[int] = None
        self._end_ns = 0
        self._pending = 0
        self._flushed = 0
        self._topics_added = False
        self._last_flush_wall = time.monotonic()
        self._last_flush_log: Optional[int] = None
        self._closing = False
        self._final_metadata: Optional[str] = None
        self._flushed_metadata = ''
        self._closed = False
        self._commit()  # a valid, empty bag from the start

    # -- topics and messages

    def add_topic(self, name: str, type_name: str, offered_qos_profiles='') -> TopicInfo:
        """Register a topic (once) with its type and the QoS profiles its publishers offer.

        ``offered_qos_profiles`` may be '', rosbag2 YAML text, or a sequence of rclpy
        ``QoSProfile`` or dicts. Raises :class:`MessageDefinitionError` for an unknown type.
        """
        self._check_open()
        if name in self._topics:
            existing = self._topics[name].info
            if existing.type != type_name:
                raise BagError(f'{self.path}: topic {name} already added with type '
                               f'{existing.type}, not {type_name}')
            return existing
        schema_id = self._schema_id(type_name)
        profiles = _normalize_qos(offered_qos_profiles)
        info = TopicInfo(name, type_name, 0, profiles, type_description_hash(type_name))
        channel_id = self._writer.register_channel(
            topic=name, message_encoding=MESSAGE_ENCODING, schema_id=schema_id,
            metadata={'offered_qos_profiles': _qos_yaml(profiles),
                      'topic_type_hash': info.type_description_hash})
        self._topics[name] = _Topic(info, channel_id)
        self._metadata.add_topic(info)
        self._topics_added = True
        return info

    def _schema_id(self, type_name: str) -> int:
        if type_name not in self._schemas:
            text = message_definition(type_name)
            self._schemas[type_name] = self._writer.register_schema(
                name=type_name, encoding=SCHEMA_ENCODING, data=text.encode('utf-8'))
        return self._schemas[type_name]

    def write(self, topic: str, cdr_bytes: bytes, log_time_ns: int,
              publish_time_ns: Optional[int] = None) -> None:
        """Append one serialized message received at ``log_time_ns``; flush if due."""
        if self._closed or self._closing:
            self._check_open()
        entry = self._topics.get(topic)
        if entry is None:
            raise BagError(f'{self.path}: topic {topic} was not added before writing')
        log_time_ns = int(log_time_ns)
        if log_time_ns < 0:
            raise BagError(f'{self.path}: negative log time {log_time_ns} on {topic}')
        publish = log_time_ns if publish_time_ns is None else int(publish_time_ns)
        info = entry.info
        self._writer.add_message(entry.channel_id, log_time_ns,
                                 cdr_bytes if type(cdr_bytes) is bytes else bytes(cdr_bytes),
                                 publish, info.message_count)
        info.message_count += 1
        self._pending += 1
        if self._start_ns is None or log_time_ns < self._start_ns:
            self._start_ns = log_time_ns
        if log_time_ns > self._end_ns:
            self._end_ns = log_time_ns
        last_log = self._last_flush_log
        if last_log is None:
            self._last_flush_log = last_log = log_time_ns
        if (log_time_ns - last_log >= self._flush_period_ns        # flush_if_due, inline
                or time.monotonic() - self._last_flush_wall >= self._flush_period):
            self.flush()

    def write_batch(self, topic: str, messages) -> None:
        """:meth:`write` of each ``(log_time_ns, cdr_bytes, publish_time_ns)`` of ``messages``
        (ints, bytes, ints) in order: the same file, byte for byte, flushed after the message
        where :meth:`write` would flush (the wall-clock period judged once per run between
        flushes), with the per-message work done once per run (the recorder's poll of one
        topic). Anything else (another type, a negative time) is written by :meth:`write`, one
        message at a time. On an error, the exception's ``written`` says how many of them are
        in the bag and its ``rejected`` whether the next one was refused (1) or not (0)."""
        if self._closed or self._closing:
            self._check_open()
        entry = self._topics.get(topic)
        if entry is None:
            raise BagError(f'{self.path}: topic {topic} was not added before writing')
        if not messages:
            return
        logs, datas, publishes = zip(*messages)
        if ({*map(type, logs)} != _INT or {*map(type, datas)} != _BYTES
                or {*map(type, publishes)} != _INT or min(logs) < 0):
            for done, (log, cdr, publish) in enumerate(messages):
                count = entry.info.message_count
                try:
                    self.write(topic, cdr, log, publish)
                except Exception as exc:
                    added = entry.info.message_count - count    # 1: a flush after it failed
                    exc.written, exc.rejected = done + added, 1 - added
                    raise
            return
        info, channel, written, n = entry.info, entry.channel_id, 0, len(logs)
        try:
            while written < n:
                last_log = self._last_flush_log
                if last_log is None:
                    self._last_flush_log = last_log = logs[written]
                due = last_log + self._flush_period_ns
                if time.monotonic() - self._last_flush_wall >= self._flush_period:
                    end = written + 1                     # due now: after this message
                elif max(logs[written:]) < due:
                    end = None                            # not due within the batch
                else:
                    end = next(k + 1 for k in range(written, n) if logs[k] >= due)
                stop = n if end is None else end
                first, last = self._writer.add_messages(
                    channel, logs[written:stop], datas[written:stop], publishes[written:stop],
                    info.message_count)
                info.message_count += stop - written
                self._pending += stop - written
                if self._start_ns is None or first < self._start_ns:
                    self._start_ns = first
                if last > self._end_ns:
                    self._end_ns = last
                written = stop
                if end is not None:
                    self.flush()
        except Exception as exc:
            exc.written, exc.rejected = written, 0
            raise

    # -- durability

    def flush_if_due(self, log_time_ns: Optional[int] = None, early: float = 0.0) -> bool:
        """Flush if ``flush_period`` of wall-clock or log time passed since the last flush
        (of wall-clock time: ``flush_period - early`` s, for a caller on a timer)."""
        if self._closed or not self._pending:
            return False
        wall_due = time.monotonic() - self._last_flush_wall >= self._flush_period - early
        log_due = (log_time_ns is not None and self._last_flush_log is not None
                   and log_time_ns - self._last_flush_log >= self._flush_period_ns)
        if wall_due or log_due:
            self.flush()
            return True
        return False

    def flush(self) -> None:
        """Close the chunk in progress and write it to the file, followed by a footer, then
        ``metadata.yaml`` with what the file now holds (the OS writes both to disk; no fsync)."""
        self._check_open()
        self._writer.flush()
        if self._file.pending or self._pending or self._topics_added:
            self._commit()
        self._pending = 0
        self._last_flush_wall = time.monotonic()
        self._last_flush_log = self._end_ns if self._start_ns is not None else None

    def _commit(self) -> None:
        self._file.commit(_OPEN_TAIL)
        self._topics_added = False
        self._flushed = self.message_count
        self._flushed_metadata = self._metadata.render(self._start_ns or 0, self._end_ns)
        _write_text(self.bag_dir / METADATA_FILE, self._flushed_metadata)

    # -- state

    @property
    def topics(self) -> Dict[str, TopicInfo]:
        """Topics added so far, by name (message counts are live)."""
        return {name: t.info for name, t in self._topics.items()}

    def has_topic(self, name: str) -> bool:
        return name in self._topics

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return sum(t.info.message_count for t in self._topics.values())

    @property
    def flushed_count(self) -> int:
        """Messages in the file and in ``metadata.yaml`` (at the last flush)."""
        return self._flushed

    @property
    def closed(self) -> bool:
        return self._closed

    def _check_open(self) -> None:
        if self._closed or self._closing:
            raise BagError(f'{self.path}: bag writer is closed')

    def metadata(self) -> dict:
        """The ``metadata.yaml`` content for what was written so far."""
        return _metadata_dict([self.file_name], [t.info for t in self._topics.values()],
                              self._start_ns or 0, self._end_ns)

    def close(self) -> None:
        """Write the last chunk, the summary and the footer, then ``metadata.yaml``, and fsync
        both; safe to call twice.

        Everything is prepared in memory and reaches the file in one write: an exception
        before it (even a KeyboardInterrupt) leaves the bag as the last flush left it, and a
        second call then closes the file without the messages since that flush.
        """
        if self._closed:
            return
        if self._final_metadata is None:
            if self._closing:   # interrupted before its write: the file is as last flushed
                self._final_metadata = self._flushed_metadata
            else:
                self._closing = True
                start, end = self._start_ns or 0, self._end_ns
                self._writer.add_metadata('rosbag2', {
                    'serialized_metadata': self._metadata.render(start, end, inner=True),
                    'ROS_DISTRO': ROS_DISTRO})      # what rosbag2's MCAP plugin reads
                self._writer.finish()
                self._file.commit()
                self._flushed = self.message_count
                self._final_metadata = self._metadata.render(start, end)
        self._file.sync()
        self._file.close()
        self._closed = True
        _write_text(self.bag_dir / METADATA_FILE, self._final_metadata, sync=True)

    def __enter__(self) -> 'BagWriter':
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()


def _prepare_empty_dir(bag_dir: Path) -> None:
    if bag_dir.exists():
        if not bag_dir.is_dir():
            raise BagError(f'{bag_dir}: exists and is not a directory')
        if any(bag_dir.iterdir()):
            raise BagError(f'{bag_dir}: bag directory already exists and is not empty')
    bag_dir.mkdir(parents=True, exist_ok=True)


# --------------------------------------------------------------------------- reader


def _recover_hint(bag: Path) -> str:
    """The command that repairs ``bag`` (a bag directory, or the one holding an .mcap file)."""
    bag_dir = bag if bag.is_dir() or bag.suffix != '.mcap' else bag.parent
    return f'repair it with: auv-ppsmc recover {shlex.quote(str(bag_dir))}'


def _needs_recovery(bag: Path, problem: str) -> 'BagNeedsRecovery':
    return BagNeedsRecovery(bag, f'{problem} - {_recover_hint(bag)}')


def _mcap_files(path: Path) -> List[Path]:
    """MCAP files of a bag directory (from metadata.yaml if present) or of one .mcap file."""
    if not path.exists():
        raise BagError(f'{path}: no such bag (neither a directory nor an .mcap file)')
    if path.is_file():
        return [path]
    meta_path = path / METADATA_FILE
    files = sorted(path.glob('*.mcap'))
    if meta_path.exists():
        try:
            info = _load_metadata(meta_path)
        except BagError as err:
            if files:     # recover() rebuilds metadata.yaml from them
                raise _needs_recovery(path, str(err)) from None
            raise
        listed = [path / Path(str(name)).name for name in info['relative_file_paths']]
        missing = [str(f) for f in listed if not f.is_file()]
        if missing:
            problem = f'{meta_path}: lists missing files {missing}'
            if files:
                raise _needs_recovery(path, problem)
            raise BagError(problem)
        return listed
    if not files:
        raise BagError(f'{path}: not a bag: no {METADATA_FILE} and no .mcap file')
    return files


def _load_metadata(meta_path: Path) -> dict:
    try:
        loaded = yaml.safe_load(meta_path.read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        raise BagError(f'{meta_path}: unreadable metadata: {err}') from None
    info = loaded.get('rosbag2_bagfile_information') if isinstance(loaded, dict) else None
    if not isinstance(info, dict) or not isinstance(info.get('relative_file_paths'), list):
        raise BagError(f'{meta_path}: not rosbag2 metadata (no rosbag2_bagfile_information '
                       'with relative_file_paths)')
    if info.get('storage_identifier') != 'mcap':
        raise BagError(f'{meta_path}: storage {info.get("storage_identifier")!r} is not mcap')
    return info


def _is_indexed(path: Path, bag: Optional[Path] = None) -> bool:
    """Whether the MCAP file ``path`` has a summary (index); False: a valid MCAP without one
    (its writer did not close it). Raises BagError if it is not MCAP, and
    :class:`BagNeedsRecovery` if it has no valid footer (cut short)."""
    try:
        with open(path, 'rb') as stream:
            head = stream.read(len(_MAGIC))
            size = stream.seek(0, os.SEEK_END)
            stream.seek(max(0, size - _FOOTER_SIZE))
            tail = stream.read(_FOOTER_SIZE)
    except OSError as err:
        raise BagError(f'{path}: cannot read: {err.strerror}') from None
    if head != _MAGIC and not (len(head) < len(_MAGIC) and _MAGIC.startswith(head)):
        raise BagError(f'{path}: not an MCAP file (bad magic)')
    if (head != _MAGIC or size < len(_MAGIC) + _FOOTER_SIZE or tail[-len(_MAGIC):] != _MAGIC
            or tail[:9] != _EMPTY_FOOTER[:9]):
        raise _needs_recovery(bag or path, f'{path}: incomplete MCAP (no footer: its writer '
                                           'died while writing, or the file was cut short)')
    return struct.unpack_from('<Q', tail, 9)[0] != 0


# Malformed input makes the mcap library raise many kinds of exceptions (its own, struct,
# zstandard, EOF, index and key errors); each read path turns any of them into BagError.
_READ_ERRORS = (Exception,)


def _read_topics(path: Path) -> Dict[str, TopicInfo]:
    """Topics with counts from an MCAP summary."""
    try:
        with open(path, 'rb') as stream:
            summary = make_reader(stream).get_summary()
    except _READ_ERRORS as err:
        raise BagError(f'{path}: malformed MCAP: {err!r}') from None
    if summary is None:
        raise BagError(f'{path}: MCAP without summary section')
    counts = summary.statistics.channel_message_counts if summary.statistics else {}
    topics = {}
    for channel in summary.channels.values():
        schema = summary.schemas.get(channel.schema_id)
        type_name = schema.name if schema else ''
        topics[channel.topic] = _topic_from_channel(channel, type_name,
                                                    counts.get(channel.id, 0))
    return topics


def _scan_topics(path: Path) -> Tuple[Dict[str, TopicInfo], bool]:
    """Topics with counts of an MCAP without summary, read through; and whether its log times
    never go back (then the file order is the log-time order)."""
    schemas: Dict[int, Schema] = {}
    channels: Dict[int, Channel] = {}
    counts: Dict[int, int] = {}
    ordered, last = True, -1
    try:
        with open(path, 'rb') as stream:
            for record in StreamReader(stream, record_size_limit=None).records:
                if isinstance(record, Message):
                    counts[record.channel_id] = counts.get(record.channel_id, 0) + 1
                    ordered = ordered and record.log_time >= last
                    last = max(last, record.log_time)
                elif isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
    except _READ_ERRORS as err:
        raise BagError(f'{path}: malformed MCAP: {err!r}') from None
    topics = {}
    for channel in channels.values():
        schema = schemas.get(channel.schema_id)
        topics[channel.topic] = _topic_from_channel(channel, schema.name if schema else '',
                                                    counts.get(channel.id, 0))
    return topics, ordered


def _topic_from_channel(channel: Channel, type_name: str, count: int) -> TopicInfo:
    try:
        profiles = _normalize_qos(channel.metadata.get('offered_qos_profiles', ''))
    except ValueError:
        profiles = []
    digest = channel.metadata.get('topic_type_hash') or type_description_hash(type_name)
    return TopicInfo(channel.topic, type_name, count, profiles, digest)


class BagReader:
    """Read a bag directory (or one ``.mcap`` file) written by rosbag2 or :class:`BagWriter`.

    Iterating yields ``(topic, type_name, cdr_bytes, log_time_ns)`` in log-time order. A bag
    its writer did not close (killed after a flush) is read too, by scanning its files
    (:attr:`indexed` False); one a crash cut short raises :class:`BagNeedsRecovery`.
    """

    def __init__(self, bag: Union[str, os.PathLike]):
        self.path = Path(bag)
        self.files = _mcap_files(self.path)
        indexed = {path: _is_indexed(path, self.path) for path in self.files}
        #: False if a file has no index (its writer did not close it): read by a linear scan.
        self.indexed = all(indexed.values())
        self._ordered: Dict[Path, bool] = {}
        self._topics: Dict[str, TopicInfo] = {}
        for path in self.files:
            if indexed[path]:
                topics, self._ordered[path] = _read_topics(path), True
            else:
                topics, self._ordered[path] = _scan_topics(path)
            for name, info in topics.items():
                known = self._topics.setdefault(name, TopicInfo(
                    name, info.type, 0, info.offered_qos_profiles, info.type_description_hash))
                known.message_count += info.message_count

    @property
    def topics(self) -> Dict[str, TopicInfo]:
        """Topics by name, with type, message count and offered QoS."""
        return dict(self._topics)

    @property
    def message_count(self) -> int:
        return sum(t.message_count for t in self._topics.values())

    def messages(self, topics: Optional[Sequence[str]] = None
                 ) -> Iterator[Tuple[str, str, bytes, int]]:
        """Yield ``(topic, type_name, cdr_bytes, log_time_ns)``, optionally for some topics."""
        for path in self.files:
            yield from self._file_messages(path, topics)

    def _file_messages(self, path: Path, topics):
        try:
            with open(path, 'rb') as stream:
                reader = make_reader(stream)
                # Without an index the mcap reader sorts a whole file in memory: only if needed.
                for schema, channel, message in reader.iter_messages(
                        topics=list(topics) if topics is not None else None,
                        log_time_order=not self._ordered[path]):
                    type_name = schema.name if schema else self._topics[channel.topic].type
                    yield channel.topic, type_name, message.data, message.log_time
        except _READ_ERRORS as err:
            raise BagError(f'{path}: malformed MCAP while reading messages: {err!r}') from None

    def __iter__(self):
        return self.messages()

    @staticmethod
    def message_class(type_name: str):
        """The Python class of ``pkg/msg/Type``, imported from ``pkg.msg``.

        Type names come from bags and from the graph (any participant can advertise one), so
        only a type with an installed interface definition (``share/pkg/msg/Type.msg`` in the
        ament index) is imported: a name never makes this import an arbitrary module.
        """
        return _message_class(type_name)

    @classmethod
    def deserialize(cls, type_name: str, cdr_bytes: bytes):
        """CDR bytes -> message object of ``type_name`` (rclpy.serialization)."""
        from rclpy.serialization import deserialize_message
        return deserialize_message(bytes(cdr_bytes), cls.message_class(type_name))

    def __enter__(self) -> 'BagReader':
        return self

    def __exit__(self, *exc_info) -> None:
        return None


# --------------------------------------------------------------------------- recovery


def _complete_records(data: bytes) -> int:
    """Offset just past the last whole top-level record of an MCAP byte string."""
    offset = len(_MAGIC)
    while offset + 9 <= len(data):
        length = struct.unpack_from('<Q', data, offset + 1)[0]
        end = offset + 9 + length
        if end > len(data):
            break
        offset = end
    return offset


def _salvage_records(data: bytes) -> Iterator[Union[Schema, Channel, Message]]:
    """Schemas, channels and messages of the whole records and chunks of a broken MCAP."""
    end = _complete_records(data)
    reader = StreamReader(io.BytesIO(data[len(_MAGIC):end]), skip_magic=True,
                          emit_chunks=True, record_size_limit=None)
    records = reader.records
    while True:
        try:
            record = next(records)
        except StopIteration:
            return
        except _READ_ERRORS:
            return
        if isinstance(record, Chunk):
            try:
                yield from breakup_chunk(record, validate_crc=True)
            except _READ_ERRORS:  # a corrupt chunk is skipped, later ones may be whole
                continue
        elif isinstance(record, (Schema, Channel, Message)):
            yield record


def _rewrite(path: Path, records) -> Tuple[List[TopicInfo], int, int]:
    """Write salvaged records to a complete MCAP replacing ``path``."""
    tmp = path.with_name(path.name + '.recovering')
    schemas: Dict[int, Schema] = {}
    channels: Dict[int, Tuple[int, TopicInfo]] = {}
    new_schema_ids: Dict[int, int] = {}
    start, end = None, 0
    with open(tmp, 'wb') as stream:
        writer = FastWriter(stream, chunk_size=DEFAULT_CHUNK_SIZE,
                            compression=CompressionType.ZSTD)
        writer.start(profile=PROFILE, library=LIBRARY)
        for record in records:
            if isinstance(record, Schema):
                schemas.setdefault(record.id, record)
            elif isinstance(record, Channel) and record.id not in channels:
                schema = schemas.get(record.schema_id)
                if schema is None:
                    continue
                if schema.id not in new_schema_ids:
                    new_schema_ids[schema.id] = writer.register_schema(
                        schema.name, schema.encoding, schema.data)
                new_id = writer.register_channel(record.topic, record.message_encoding,
                                                 new_schema_ids[schema.id], record.metadata)
                channels[record.id] = (new_id, _topic_from_channel(record, schema.name, 0))
            elif isinstance(record, Message) and record.channel_id in channels:
                new_id, info = channels[record.channel_id]
                writer.add_message(new_id, record.log_time, record.data, record.publish_time,
                                   record.sequence)
                info.message_count += 1
                start = record.log_time if start is None else min(start, record.log_time)
                end = max(end, record.log_time)
        writer.finish()
        stream.flush()
        os.fsync(stream.fileno())
    os.replace(tmp, path)
    return [info for _, info in channels.values()], start or 0, end


def _recover_file(path: Path) -> Tuple[List[TopicInfo], int, int]:
    """Topics, first and last log time of one MCAP file, repairing it if incomplete: cut
    short, or without index (rewritten with one)."""
    try:
        if not _is_indexed(path):
            raise BagError(f'{path}: no index')
        topics = list(_read_topics(path).values())
        with open(path, 'rb') as stream:
            stats = make_reader(stream).get_summary().statistics
        return topics, stats.message_start_time, stats.message_end_time
    except _READ_ERRORS:  # incomplete or unreadable summary: salvage below
        pass
    data = path.read_bytes()
    if len(data) < len(_MAGIC) and _MAGIC.startswith(data):
        return _rewrite(path, [])  # killed before anything reached the file: an empty bag
    if not data.startswith(_MAGIC):
        raise BagError(f'{path}: not an MCAP file (bad magic); nothing to recover')
    return _rewrite(path, _salvage_records(data))


def _files_to_recover(bag_dir: Path) -> List[Path]:
    meta_path = bag_dir / METADATA_FILE
    if meta_path.exists():
        try:
            return _mcap_files(bag_dir)
        except BagError:
            pass
    files = sorted(bag_dir.glob('*.mcap'))
    if not files:
        raise BagError(f'{bag_dir}: no .mcap file to recover')
    return files


def recover(bag_dir: Union[str, os.PathLike]) -> int:
    """Make a bag whose writer died readable again; return the number of messages it holds.

    Each MCAP file without a valid footer/summary is rewritten from its complete records
    (whole, CRC-valid chunks); then ``metadata.yaml`` is rebuilt from the files. On a complete
    bag this only rewrites ``metadata.yaml`` with the same content, so it is idempotent.
    """
    bag_dir = Path(bag_dir)
    if not bag_dir.is_dir():
        raise BagError(f'{bag_dir}: no such bag directory')
    merged: Dict[str, TopicInfo] = {}
    start, end, names = None, 0, []
    for path in _files_to_recover(bag_dir):
        topics, first, last = _recover_file(path)
        names.append(path.name)
        for info in topics:
            known = merged.setdefault(info.name, TopicInfo(
                info.name, info.type, 0, info.offered_qos_profiles, info.type_description_hash))
            known.message_count += info.message_count
        if any(t.message_count for t in topics):
            start = first if start is None else min(start, first)
            end = max(end, last)
    _write_metadata(bag_dir, _metadata_dict(names, list(merged.values()), start or 0, end))
    return sum(t.message_count for t in merged.values())

"""Write rosbag2 Jazzy bag directories: ``metadata.yaml`` (v9) + MCAP files (profile ros2).

Every MCAP file has the ``ros2`` profile, one ``ros2msg`` schema per type (the full definition
text with its dependencies), one ``cdr`` channel per topic whose metadata holds
``offered_qos_profiles`` and ``topic_type_hash`` (RIHS01), zstd chunks, message indexes, a
summary with Statistics and a ``rosbag2`` metadata record - what rosbag2's MCAP storage writes.

Crash safety: chunks are small (``chunk_size`` bytes) and :meth:`BagWriter.flush_if_older`
closes the open chunk once it is older than ``chunk_interval_s``; a closed chunk is handed to
the operating system at once (unbuffered file), so after ``kill -9`` every closed chunk is on
disk and readable
(the summary and metadata.yaml are missing until ``los_mpc_bag recover``).
"""

from __future__ import annotations

import os
import struct
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, Iterable, Sequence

from mcap._chunk_builder import ChunkBuilder
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import Channel, Message, MessageIndex, Schema
from mcap.writer import CompressionType, Writer as McapWriter

from los_mpc_guidance import __version__
from los_mpc_guidance.bag import types as bagtypes
from los_mpc_guidance.bag.metadata import (
    FileRecord, QosDict, TopicRecord, build_metadata, dump_metadata, qos_to_yaml,
    write_metadata)
from los_mpc_guidance.errors import BagError

LIBRARY = f'los_mpc_guidance/{__version__} (mcap-python)'


class _DirectFile:
    """A write-only file without a user-space buffer: every ``write`` is a ``write(2)``.

    The MCAP writer writes a whole chunk (and its message indexes) per call, so a chunk is in
    the operating system as soon as it is closed - also when closed by size, between two
    :meth:`BagWriter.flush` calls - and survives ``kill -9``.
    """

    def __init__(self, path: Path) -> None:
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self._pos = 0

    def write(self, data: bytes | bytearray | memoryview) -> int:
        view = memoryview(data)
        while view:
            n = os.write(self._fd, view)
            view = view[n:]
            self._pos += n
        return len(data)

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        """Nothing is buffered here."""

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


#: a Message record's head: opcode, record length, channel id, sequence, log time, publish time
_MESSAGE_HEAD = struct.Struct('<BQHIQQ')
#: a MessageIndex record's head: opcode, record length, channel id, length of the entries
_INDEX_HEAD = struct.Struct('<BQHI')


class _FastMessageIndex(MessageIndex):
    """A MessageIndex written in one ``pack`` (the same bytes as mcap's entry-by-entry write)."""

    def write(self, stream: RecordBuilder) -> None:
        n = len(self.records)
        flat = [v for entry in self.records for v in entry]
        stream.write(_INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 6 + 16 * n, self.channel_id, 16 * n)
                     + struct.pack(f'<{2 * n}Q', *flat))


class _FastChunkBuilder(ChunkBuilder):
    """mcap's ChunkBuilder with a message appended by one ``pack`` into a bytearray (mcap's
    writes each field through a BytesIO and seeks back for the length). Same chunk bytes."""

    def __init__(self) -> None:
        super().__init__()
        self.buf = bytearray()

    @property
    def count(self) -> int:
        return len(self.buf)

    def end(self) -> bytes:
        data = bytes(self.buf)
        self.buf = bytearray()
        return data

    def add_channel(self, channel: Channel) -> None:
        rb = RecordBuilder()
        channel.write(rb)
        self.buf += rb.end()

    def add_schema(self, schema: Schema) -> None:
        rb = RecordBuilder()
        schema.write(rb)
        self.buf += rb.end()

    def add_message(self, message: Message) -> None:
        self.add_raw(message.channel_id, message.sequence, message.log_time,
                     message.publish_time, message.data)

    def add_raw(self, channel_id: int, sequence: int, log_time: int, publish_time: int,
                data: bytes) -> None:
        """Append one Message record (what ``add_message`` does, without the dataclass)."""
        if self.num_messages == 0:
            self.message_start_time = log_time
        elif log_time < self.message_start_time:
            self.message_start_time = log_time
        if log_time > self.message_end_time:
            self.message_end_time = log_time
        index = self.message_indices.get(channel_id)
        if index is None:
            index = self.message_indices[channel_id] = _FastMessageIndex(channel_id, [])
        buf = self.buf
        index.records.append((log_time, len(buf)))
        self.num_messages += 1
        buf += _MESSAGE_HEAD.pack(Opcode.MESSAGE, 22 + len(data), channel_id, sequence,
                                  log_time, publish_time)
        buf += data

    def reset(self) -> None:
        self.message_end_time = 0
        self.message_indices.clear()
        self.message_start_time = 0
        self.buf = bytearray()
        self.num_messages = 0


class _FastMcapWriter(McapWriter):
    """mcap's Writer with :class:`_FastChunkBuilder` and an ``add_message`` without the Message
    dataclass; the same bytes as mcap's Writer (``test/bag/test_fast_writer.py`` compares
    them). It uses the Writer's private chunk builder, statistics and chunk size by name:
    mcap is pinned (requirements.txt) and that test fails if a version changes them."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._fast = _FastChunkBuilder()
        self._Writer__chunk_builder = self._fast
        self._stats = self._Writer__statistics
        self._limit = self._Writer__chunk_size

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int,
                    sequence: int = 0) -> None:
        st = self._stats
        if st.message_count == 0:
            st.message_start_time = log_time
        elif log_time < st.message_start_time:
            st.message_start_time = log_time
        if log_time > st.message_end_time:
            st.message_end_time = log_time
        st.channel_message_counts[channel_id] += 1
        st.message_count += 1
        b = self._fast
        b.add_raw(channel_id, sequence, log_time, publish_time, data)
        if len(b.buf) > self._limit:
            self._Writer__finalize_chunk()


@dataclass
class _Topic:
    record: TopicRecord
    msgdef: str


@dataclass
class _OpenFile:
    path: Path
    stream: _DirectFile
    mcap: McapWriter
    channel_ids: dict[str, int] = field(default_factory=dict)
    schema_ids: dict[str, int] = field(default_factory=dict)
    start_ns: int | None = None
    end_ns: int = 0
    count: int = 0
    counts: dict[str, int] = field(default_factory=dict)


class BagWriter:
    """A rosbag2 bag directory being written (use as a context manager, or open()/close()).

    Args:
        path: the bag directory; it must not exist yet.
        chunk_size: close a chunk once its uncompressed size exceeds this many bytes.
        chunk_interval_s: :meth:`flush_if_older` closes a chunk older than this (0 = never).
        compression: ``'zstd'`` or ``'none'``.
        split_size: start a new MCAP file once the current one exceeds this many bytes (0 = off).
        split_duration_ns: start a new file once the current one spans this much log time
            (0 = off).
        custom_data: string pairs stored in metadata.yaml ``custom_data``.
    """

    def __init__(self, path: Path | str, *, chunk_size: int = 64 * 1024,
                 chunk_interval_s: float = 1.0, compression: str = 'zstd',
                 split_size: int = 0, split_duration_ns: int = 0,
                 custom_data: dict[str, str] | None = None) -> None:
        if compression not in ('zstd', 'none'):
            raise BagError(f"compression must be 'zstd' or 'none', not {compression!r}")
        if chunk_size <= 0 or chunk_interval_s < 0 or split_size < 0 or split_duration_ns < 0:
            raise BagError('chunk_size must be > 0; chunk_interval_s, split_size and '
                           'split_duration_ns must be >= 0')
        self.path = Path(path)
        self.chunk_size = chunk_size
        self.chunk_interval_s = chunk_interval_s
        self.compression = CompressionType.ZSTD if compression == 'zstd' else CompressionType.NONE
        self.split_size = split_size
        self.split_duration_ns = split_duration_ns
        self.custom_data = dict(custom_data or {})
        self._topics: dict[str, _Topic] = {}
        #: topic -> offered QoS lists seen after the topic was added (not written to any
        #: channel or metadata: the first list stays the topic's one truth)
        self.later_qos: dict[str, list[list[QosDict]]] = {}
        self._files: list[FileRecord] = []
        self._file: _OpenFile | None = None
        self._chunk_opened_at: float | None = None
        self._closed = False

    # -- life cycle -----------------------------------------------------------------------
    def open(self) -> None:
        """Create the bag directory and its first MCAP file.

        Raises:
            BagError: the directory exists already or cannot be created.
        """
        if self.path.exists():
            raise BagError(f'{self.path}: exists already, not overwriting')
        try:
            self.path.mkdir(parents=True)
        except OSError as err:
            raise BagError(f'{self.path}: cannot create the bag directory: {err}') from err
        self._open_file()

    def close(self) -> None:
        """Finish the open MCAP file (summary, Statistics) and write metadata.yaml."""
        if self._closed or self._file is None:
            return
        self._finish_file()
        self._closed = True
        write_metadata(self.path, self._metadata())

    def __enter__(self) -> 'BagWriter':
        self.open()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    # -- topics and messages --------------------------------------------------------------
    @property
    def topics(self) -> dict[str, TopicRecord]:
        """The topics added so far (message counts included)."""
        return {k: v.record for k, v in self._topics.items()}

    @property
    def message_count(self) -> int:
        """Messages written so far (all files)."""
        return sum(t.record.message_count for t in self._topics.values())

    @property
    def files(self) -> list[Path]:
        """The MCAP files of the bag so far (the open one last)."""
        done = [self.path / f.path for f in self._files]
        return done + ([self._file.path] if self._file is not None and not self._closed else [])

    def add_topic(self, name: str, typename: str, offered_qos: Sequence[QosDict] = (),
                  msgdef: str | None = None, type_hash: str | None = None) -> None:
        """Add a topic (a channel in every MCAP file). Adding it again with the same type is a
        no-op: like rosbag2, a topic keeps the offered QoS profiles it was added with, in its
        MCAP channels (also those of later split files), the per-file ``rosbag2`` record and
        metadata.yaml alike. (rosbags' Reader matches a metadata.yaml topic to a channel by
        topic, type, serialization format and QoS: two versions of one topic's QoS would make
        every message of it invisible.) :attr:`later_qos` keeps what was offered afterwards.

        Raises:
            BagError: the topic exists with another type, or the type is unknown and no
                ``msgdef``/``type_hash`` are given.
        """
        typename = bagtypes.normalise_type(typename)
        if name in self._topics:
            known = self._topics[name]
            if known.record.typename != typename:
                raise BagError(f'{self.path}: topic {name} is recorded as '
                               f'{known.record.typename}, cannot add it as {typename}')
            if offered_qos and list(offered_qos) != known.record.offered_qos_profiles:
                later = self.later_qos.setdefault(name, [])
                if list(offered_qos) not in later:
                    later.append(list(offered_qos))
            return
        if msgdef is None:
            msgdef = bagtypes.msgdef(typename)
        if type_hash is None:
            type_hash = bagtypes.rihs01(typename)
        self._topics[name] = _Topic(TopicRecord(name, typename, 0, 'cdr', list(offered_qos),
                                                type_hash), msgdef)
        if self._file is not None:
            self._register(self._file, name)

    def write(self, topic: str, log_time_ns: int, data: bytes | memoryview,
              publish_time_ns: int | None = None) -> None:
        """Append one serialized (CDR) message; may close a chunk or start a new file.

        Raises:
            BagError: the bag is not open or the topic was not added.
        """
        self.write_many(((topic, log_time_ns, data,
                          log_time_ns if publish_time_ns is None else publish_time_ns),))

    def write_many(self, messages: Iterable[tuple[str, int, bytes | memoryview, int]]) -> None:
        """Append serialized (CDR) messages, each ``(topic, log time ns, data, publish time
        ns)``, in order: :meth:`write` for each, with the per-call work done once. May close
        chunks or start new files; on an error, the messages before the failing one are in.

        Raises:
            BagError: the bag is not open or a topic was not added.
            OSError: a chunk cannot be written (disk full, the file removed).
        """
        f = self._file
        if f is None or self._closed:
            raise BagError(f'{self.path}: bag is not open for writing')
        topics = self._topics
        split = bool(self.split_size or self.split_duration_ns)
        for topic, log_time_ns, data, publish_time_ns in messages:
            t = topics.get(topic)
            if t is None:
                raise BagError(f'{self.path}: topic {topic} was not added')
            if split and f.count and self._should_split(f, log_time_ns):
                self._finish_file()
                f = self._open_file()
            if self._chunk_opened_at is None:
                self._chunk_opened_at = time.monotonic()
            log_time_ns = int(log_time_ns)
            rec = t.record
            f.mcap.add_message(f.channel_ids[topic], log_time_ns, bytes(data),
                               int(publish_time_ns), rec.message_count)
            rec.message_count += 1
            f.count += 1
            f.counts[topic] = f.counts.get(topic, 0) + 1
            if f.start_ns is None or log_time_ns < f.start_ns:
                f.start_ns = log_time_ns
            if log_time_ns > f.end_ns:
                f.end_ns = log_time_ns

    def flush(self) -> None:
        """Close the open chunk and hand everything written so far to the operating system."""
        if self._file is not None and not self._closed:
            self._file.mcap.flush()
            self._chunk_opened_at = None

    def flush_if_older(self, max_age_s: float | None = None) -> bool:
        """Flush if the open chunk holds a message older than ``max_age_s`` (default
        ``chunk_interval_s``). Returns True if it flushed."""
        age = self.chunk_interval_s if max_age_s is None else max_age_s
        if self._chunk_opened_at is None or age <= 0:
            return False
        if time.monotonic() - self._chunk_opened_at >= age:
            self.flush()
            return True
        return False

    # -- internals ------------------------------------------------------------------------
    def _should_split(self, f: _OpenFile, log_time_ns: int) -> bool:
        if self.split_size and f.stream.tell() >= self.split_size:
            return True
        return bool(self.split_duration_ns and f.start_ns is not None
                    and log_time_ns - f.start_ns >= self.split_duration_ns)

    def _open_file(self) -> _OpenFile:
        index = len(self._files)
        path = self.path / f'{self.path.name}_{index}.mcap'
        try:
            stream = _DirectFile(path)   # closed in _finish_file
        except OSError as err:
            raise BagError(f'{path}: cannot create: {err}') from err
        writer = _FastMcapWriter(stream, chunk_size=self.chunk_size, compression=self.compression)
        writer.start(profile='ros2', library=LIBRARY)
        f = _OpenFile(path, stream, writer)
        self._file = f
        for name in self._topics:
            self._register(f, name)
        writer.flush()
        return f

    def _register(self, f: _OpenFile, name: str) -> None:
        t = self._topics[name]
        typename = t.record.typename
        if typename not in f.schema_ids:
            f.schema_ids[typename] = f.mcap.register_schema(
                name=typename, encoding='ros2msg', data=t.msgdef.encode('utf8'))
        f.channel_ids[name] = f.mcap.register_channel(
            topic=name, message_encoding='cdr', schema_id=f.schema_ids[typename],
            metadata={'offered_qos_profiles': qos_to_yaml(t.record.offered_qos_profiles),
                      'topic_type_hash': t.record.type_description_hash})

    def _finish_file(self) -> None:
        f = self._file
        assert f is not None
        start = f.start_ns or 0
        rec = FileRecord(f.path.name, start, max(0, f.end_ns - start), f.count)
        per_file_topics = [TopicRecord(t.record.name, t.record.typename, f.counts.get(n, 0),
                                       'cdr', t.record.offered_qos_profiles,
                                       t.record.type_description_hash)
                           for n, t in self._topics.items()]
        f.mcap.add_metadata('rosbag2', {'serialized_metadata': dump_metadata(
            build_metadata(per_file_topics, [rec], self.custom_data)).strip()})
        f.mcap.finish()
        f.stream.close()
        self._files.append(rec)
        self._file = None
        self._chunk_opened_at = None

    def _metadata(self) -> dict[str, object]:
        return build_metadata([t.record for t in self._topics.values()], self._files,
                              self.custom_data)

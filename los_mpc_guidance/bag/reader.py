"""Read rosbag2 bags (directories with metadata.yaml, or bare ``.mcap`` files), tolerantly.

:func:`open_bag` scans every MCAP file record by record (``mcap.StreamReader``): schemas and
channels are collected wherever they are, every chunk whose CRC checks is kept, and reading
stops at the first incomplete record - a file cut by ``kill -9`` yields every chunk closed
before the kill; a corrupt chunk (CRC or decompression error) is skipped and reading goes on. What was wrong is kept in :attr:`Bag.problems` (named :mod:`errors
<los_mpc_guidance.errors>`), so a tool can print what it read and then fail clearly.

Raised at once (nothing usable): :class:`BagNotFoundError` (missing path, directory without
MCAP), :class:`BagCorruptError` (not MCAP at all), :class:`BagEmptyError` (zero bytes).
"""

from __future__ import annotations

import struct
import sys
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator

import zstandard
from mcap.exceptions import EndOfFile, McapError, RecordLengthLimitExceeded
from mcap.records import Channel, Chunk, Footer, Header, Message, Schema, Statistics
from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk

from los_mpc_guidance.bag import types as bagtypes
from los_mpc_guidance.bag.metadata import QosDict, qos_from_yaml, read_metadata
from los_mpc_guidance.progress import ProgressBar
from los_mpc_guidance.errors import (
    BagCorruptError, BagEmptyError, BagError, BagNotFoundError, BagTruncatedError)

#: errors the mcap stream reader raises on damaged input
_READ_ERRORS = (McapError, CRCValidationError, struct.error, zstandard.ZstdError, ValueError,
                UnicodeDecodeError, MemoryError, EOFError)

ProgressFn = Callable[[int, int], None]


@dataclass
class TopicInfo:
    """A topic as found in the bag's MCAP channels."""

    name: str
    typename: str
    count: int = 0
    serialization_format: str = 'cdr'
    offered_qos_profiles: list[QosDict] = field(default_factory=list)
    type_hash: str = ''
    msgdef: str = ''
    first_ns: int | None = None
    last_ns: int | None = None

    @property
    def rate_hz(self) -> float | None:
        """Mean rate: (count - 1) / (last - first); None with fewer than two messages."""
        if self.count < 2 or self.first_ns is None or self.last_ns is None \
                or self.last_ns <= self.first_ns:
            return None
        return (self.count - 1) / ((self.last_ns - self.first_ns) * 1e-9)


@dataclass(frozen=True)
class RawMessage:
    """One serialized message: topic, type, log time (ns), publish time (ns), CDR bytes."""

    topic: str
    typename: str
    log_time: int
    publish_time: int
    data: bytes


@dataclass
class FileScan:
    """What one MCAP file holds (filled by a scan)."""

    path: Path
    size: int = 0
    header: Header | None = None
    complete: bool = False          # footer and closing magic read
    has_summary: bool = False       # a Statistics record was found
    chunks: int = 0
    bad_chunks: int = 0
    good_bytes: int = 0             # offset after the last record read completely
    messages: int = 0
    errors: list[BagError] = field(default_factory=list)   # corrupt chunks (skipped)


class Bag:
    """An opened bag: topics, counts and times from a scan of all its files.

    Use :func:`open_bag`. Iterate with :meth:`messages`; decode with :meth:`decode`.
    """

    def __init__(self, path: Path, files: list[Path], metadata: dict[str, Any] | None) -> None:
        self.path = path
        self.files = files
        self.metadata = metadata
        self.topics: dict[str, TopicInfo] = {}
        self.scans: list[FileScan] = []
        self.problems: list[BagError] = []
        self.start_ns: int | None = None
        self.end_ns: int | None = None
        self.message_count = 0
        self._channels: dict[tuple[int, int], TopicInfo] = {}
        #: (file index, message record) of every message read by the scan, when kept
        self._kept: list[tuple[int, Message]] | None = None

    # -- summary --------------------------------------------------------------------------
    @property
    def duration_ns(self) -> int:
        """end - start of the messages read (0 without messages)."""
        if self.start_ns is None or self.end_ns is None:
            return 0
        return self.end_ns - self.start_ns

    @property
    def truncated(self) -> bool:
        """True if a file ended early (no footer) or had unreadable chunks."""
        return any(isinstance(p, (BagTruncatedError, BagCorruptError)) for p in self.problems)

    def raise_problems(self) -> None:
        """Raise the first problem found (if any): for tools that must not hide damage."""
        if self.problems:
            raise self.problems[0]

    # -- messages -------------------------------------------------------------------------
    def messages(self, topics: Iterable[str] | None = None,
                 progress: ProgressFn | None = None) -> Iterator[RawMessage]:
        """Every readable message in file order (log-time order for a recorded bag).

        Args:
            topics: only these topics (None: all).
            progress: called as ``progress(bytes_done, bytes_total)`` after each chunk.
        """
        wanted = None if topics is None else set(topics)
        total = sum(s.size for s in self.scans)
        if self._kept is not None:     # kept by the scan: no second read of the files
            channels = self._channels
            for fi, rec in self._kept:
                info = channels[(fi, rec.channel_id)]
                if wanted is None or info.name in wanted:
                    yield RawMessage(info.name, info.typename, rec.log_time, rec.publish_time,
                                     rec.data)
            if progress is not None:
                progress(total, total)
            return
        done = 0
        for fi, scan in enumerate(self.scans):
            for rec in _scan_records(scan.path, None):
                if isinstance(rec, _ChunkDone):
                    if progress is not None:
                        progress(done + rec.offset, total)
                    continue
                if not isinstance(rec, Message):
                    continue
                info = self._channels.get((fi, rec.channel_id))
                if info is None or (wanted is not None and info.name not in wanted):
                    continue
                yield RawMessage(info.name, info.typename, rec.log_time, rec.publish_time,
                                 rec.data)
            done += scan.size
        if progress is not None:
            progress(total, total)

    def decode(self, msg: RawMessage) -> Any:
        """The rosbags dataclass of a message (types registered from the bag's schemas).

        Raises:
            BagCorruptError: the bytes do not decode.
        """
        return bagtypes.deserialize(msg.data, msg.typename)

    # -- scanning -------------------------------------------------------------------------
    def _scan(self, progress: ProgressFn | None = None, keep: bool = False) -> None:
        total = sum(p.stat().st_size for p in self.files)
        kept: list[tuple[int, Message]] | None = [] if keep else None
        done = 0
        for fi, path in enumerate(self.files):
            scan = FileScan(path, size=path.stat().st_size)
            self.scans.append(scan)
            if scan.size == 0:
                self.problems.append(BagEmptyError(f'{path}: file is empty (0 bytes)'))
                continue
            schemas: dict[int, Schema] = {}
            stats_count: int | None = None
            try:
                for rec in _scan_records(path, scan):
                    if isinstance(rec, _ChunkDone):
                        if progress is not None:
                            progress(done + rec.offset, total)
                    elif isinstance(rec, Schema):
                        schemas[rec.id] = rec
                    elif isinstance(rec, Channel):
                        self._add_channel(fi, rec, schemas)
                    elif isinstance(rec, Message):
                        if self._count(fi, rec) and kept is not None:
                            kept.append((fi, rec))
                    elif isinstance(rec, Statistics):
                        scan.has_summary = True
                        stats_count = rec.message_count
            except _Damage as dmg:
                self.problems.append(dmg.error)
            self.problems.extend(scan.errors)
            done += scan.size
            if not scan.complete and not any(str(path) in str(p) for p in self.problems):
                self.problems.append(BagTruncatedError(
                    f'{path}: truncated at byte {scan.good_bytes} of {scan.size} (no footer); '
                    f'{scan.messages} messages in {scan.chunks} complete chunks are readable'))
            elif stats_count is not None and stats_count != scan.messages:
                self.problems.append(BagCorruptError(
                    f'{path}: {scan.messages} messages readable but its Statistics record '
                    f'counts {stats_count} (damaged records were skipped)'))
            elif scan.complete and not scan.has_summary:
                self.problems.append(BagTruncatedError(
                    f'{path}: no summary/Statistics record'))
        if progress is not None:
            progress(total, total)
        self._kept = kept
        if self.message_count == 0 and not any(isinstance(p, (BagCorruptError, BagEmptyError))
                                               for p in self.problems):
            why = f' ({self.problems[0]})' if self.problems else ''
            self.problems.insert(0, BagEmptyError(f'{self.path}: holds no readable message{why}'))

    def _add_channel(self, fi: int, ch: Channel, schemas: dict[int, Schema]) -> None:
        if (fi, ch.id) in self._channels:
            return
        schema = schemas.get(ch.schema_id)
        typename = bagtypes.normalise_type(schema.name) if schema else ''
        msgdef = schema.data.decode('utf8', 'replace') if schema else ''
        if schema and schema.encoding == 'ros2msg' and msgdef:
            try:
                bagtypes.register_schema_text(typename, msgdef)
            except BagError as err:
                self.problems.append(BagCorruptError(f'{self.files[fi]}: {err}'))
        info = self.topics.get(ch.topic)
        if info is None:
            info = TopicInfo(ch.topic, typename, 0, ch.message_encoding,
                             qos_from_yaml(ch.metadata.get('offered_qos_profiles', '')),
                             ch.metadata.get('topic_type_hash', ''), msgdef)
            self.topics[ch.topic] = info
        self._channels[(fi, ch.id)] = info

    def _count(self, fi: int, msg: Message) -> bool:
        """Count a message; False (and a problem noted) if its channel is unknown."""
        info = self._channels.get((fi, msg.channel_id))
        if info is None:
            self.problems.append(BagCorruptError(
                f'{self.files[fi]}: message on unknown channel {msg.channel_id}'))
            return False
        info.count += 1
        t = msg.log_time
        info.first_ns = t if info.first_ns is None else min(info.first_ns, t)
        info.last_ns = t if info.last_ns is None else max(info.last_ns, t)
        self.start_ns = t if self.start_ns is None else min(self.start_ns, t)
        self.end_ns = t if self.end_ns is None else max(self.end_ns, t)
        self.message_count += 1
        self.scans[fi].messages += 1
        return True


@dataclass(frozen=True)
class _ChunkDone:
    offset: int


class _Damage(Exception):
    """Internal: a scan met damage; carries the named error for Bag.problems."""

    def __init__(self, error: BagError) -> None:
        super().__init__(str(error))
        self.error = error


def _scan_records(path: Path, scan: FileScan | None) -> Iterator[Any]:
    """Records of one MCAP file with chunks expanded; stops cleanly at the first damage.

    With ``scan``, fills it and raises :class:`_Damage` for damage that is not a clean
    truncation; without it (second pass, :meth:`Bag.messages`) it just stops.
    """
    size = path.stat().st_size
    with open(path, 'rb') as fh:
        reader = StreamReader(fh, emit_chunks=True, record_size_limit=max(size, 1))
        records = reader.records
        n_chunks = 0
        while True:
            try:
                rec = next(records)
            except StopIteration:
                return
            except _READ_ERRORS as err:
                pos = fh.tell()
                if scan is None:
                    return
                if isinstance(err, McapError) and 'invalid magic' in str(err) \
                        and scan.good_bytes == 0:
                    raise _Damage(BagCorruptError(
                        f'{path}: not an MCAP file (bad magic bytes)')) from err
                if pos >= size or isinstance(err, (EndOfFile, RecordLengthLimitExceeded,
                                                   struct.error, EOFError)):
                    return  # a clean truncation: reported by the caller (no footer)
                raise _Damage(BagCorruptError(
                    f'{path}: corrupt record after byte {scan.good_bytes}: '
                    f'{type(err).__name__}: {err}; {scan.messages} messages before it are '
                    'readable')) from err
            if scan is not None:
                scan.good_bytes = fh.tell()
            if isinstance(rec, Header) and scan is not None:
                scan.header = rec
            if isinstance(rec, Footer) and scan is not None:
                scan.complete = True
            if isinstance(rec, Chunk):
                n_chunks += 1
                try:
                    inner = breakup_chunk(rec, validate_crc=True)
                except (*_READ_ERRORS, zlib.error) as err:
                    # the record framing is intact: skip this chunk, read on
                    if scan is not None:
                        scan.bad_chunks += 1
                        scan.errors.append(BagCorruptError(
                            f'{path}: chunk {n_chunks} (ending at byte {fh.tell()}) is corrupt '
                            f'({type(err).__name__}) and was skipped; the chunks around it '
                            'are read'))
                    continue
                if scan is not None:
                    scan.chunks += 1
                yield from inner
                yield _ChunkDone(fh.tell())
            else:
                yield rec


def bag_files(path: Path, missing: list[Path] | None = None
              ) -> tuple[list[Path], dict[str, Any] | None]:
    """The MCAP files of a bag (directory or ``.mcap``) and its metadata (None if absent).
    Files metadata.yaml lists but that do not exist are appended to ``missing``.

    Raises:
        BagNotFoundError: the path does not exist, or a directory has no MCAP file.
        BagCorruptError: metadata.yaml is unreadable.
    """
    if missing is None:
        missing = []
    if not path.exists():
        raise BagNotFoundError(f'{path}: no such bag (file or directory)')
    if path.is_file():
        return [path], None
    metadata = read_metadata(path)
    files: list[Path] = []
    storage = (metadata or {}).get('storage_identifier', 'mcap')
    if storage != 'mcap':
        raise BagError(f'{path}: storage {storage!r} is not supported (MCAP bags only; '
                       'convert with rosbags-convert)')
    if metadata is not None:
        for rel in metadata.get('relative_file_paths') or []:
            p = path / str(rel)
            if p.is_file():
                files.append(p)
            else:
                missing.append(p)
    for p in sorted(path.glob('*.mcap'), key=_split_index):
        if p not in files:
            files.append(p)
    if not files:
        raise BagNotFoundError(f'{path}: directory holds no .mcap file')
    return files, metadata


def _split_index(p: Path) -> tuple[int, str]:
    stem = p.stem
    tail = stem.rsplit('_', 1)[-1]
    return (int(tail) if tail.isdigit() else sys.maxsize, stem)


#: ``open_bag(keep_messages=True)`` keeps the messages of bags up to this size on disk (bytes;
#: about 800 simulated s of the stack, some 10 times that in memory); larger ones are read again
KEEP_LIMIT_BYTES = 16 * 1024 * 1024


def open_bag(path: Path | str, strict: bool = False,
             progress: ProgressFn | None = None, keep_messages: bool = False) -> Bag:
    """Open and scan a bag (see module docstring).

    Args:
        path: a bag directory or an ``.mcap`` file.
        strict: raise the first problem instead of keeping it in :attr:`Bag.problems`.
        progress: called as ``progress(bytes_done, bytes_total)`` during the scan.
        keep_messages: keep the messages the scan reads (a bag up to
            :data:`KEEP_LIMIT_BYTES`), so that :meth:`Bag.messages` serves them without reading
            and decompressing the files again: the report, the audit and the twin check of a
            run in one pass over the files.

    Raises:
        BagNotFoundError, BagCorruptError, BagEmptyError, BagTruncatedError: see above; the
            last three only with ``strict`` unless nothing at all is readable.
    """
    p = Path(path)
    missing: list[Path] = []
    files, metadata = bag_files(p, missing)
    bag = Bag(p, files, metadata)
    keep = keep_messages and sum(f.stat().st_size for f in files) <= KEEP_LIMIT_BYTES
    bag._scan(progress, keep=keep)
    bag.problems.extend(BagNotFoundError(f'{m}: listed in metadata.yaml but missing')
                        for m in missing)
    if bag.problems and (strict or bag.message_count == 0 and not bag.topics):
        raise bag.problems[0]
    return bag


def Progress(label: str) -> ProgressFn:  # noqa: N802 (a factory used like a class)
    """The progress of a scan or a read in MB: a tqdm bar on a terminal, nothing otherwise."""
    return ProgressBar(label, unit='MB', scale=1e-6)

"""Rebuild a damaged bag: a complete MCAP file (summary, Statistics, indexes) from every
readable chunk, and a fresh ``metadata.yaml``.

Typical input: the bag of a recorder killed with ``kill -9`` (MCAP without footer, no
metadata.yaml). Each damaged file is rewritten in place; the original is kept beside it as
``<name>.mcap.orig`` (never deleted) unless ``backup=False``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from mcap.records import Channel, Message, Schema
from mcap.writer import CompressionType, Writer as McapWriter

from los_mpc_guidance.bag.metadata import (
    FileRecord, TopicRecord, build_metadata, dump_metadata, qos_from_yaml, write_metadata)
from los_mpc_guidance.bag.reader import FileScan, _Damage, _scan_records, bag_files
from los_mpc_guidance.bag.types import normalise_type
from los_mpc_guidance.bag.writer import LIBRARY
from los_mpc_guidance.errors import BagEmptyError, BagError


@dataclass
class RecoveredFile:
    """What recovery did to one MCAP file."""

    path: Path
    messages: int
    rewritten: bool
    bytes_before: int
    bytes_dropped: int
    backup: Path | None
    problem: str = ''


@dataclass
class RecoverReport:
    """Result of :func:`recover`."""

    bag_dir: Path | None
    metadata: Path | None
    files: list[RecoveredFile] = field(default_factory=list)

    @property
    def messages(self) -> int:
        """Messages in the recovered bag."""
        return sum(f.messages for f in self.files)


def _recover_file(path: Path, backup: bool, topics: dict[str, TopicRecord],
                  chunk_size: int = 256 * 1024) -> tuple[RecoveredFile, FileRecord]:
    """Rewrite one MCAP file from its readable records if it is damaged."""
    scan = FileScan(path, size=path.stat().st_size)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    per_channel: dict[int, int] = {}
    start_ns: int | None = None
    end_ns = 0
    problem = ''
    try:   # pass 1: what is readable (no message kept in memory)
        for rec in _scan_records(path, scan):
            if isinstance(rec, Schema):
                schemas.setdefault(rec.id, rec)
            elif isinstance(rec, Channel):
                channels.setdefault(rec.id, rec)
            elif isinstance(rec, Message) and rec.channel_id in channels:
                per_channel[rec.channel_id] = per_channel.get(rec.channel_id, 0) + 1
                scan.messages += 1
                start_ns = rec.log_time if start_ns is None else min(start_ns, rec.log_time)
                end_ns = max(end_ns, rec.log_time)
    except _Damage as dmg:
        problem = str(dmg.error)
    if scan.errors:
        problem = '; '.join([problem] * bool(problem) + [str(e) for e in scan.errors])
    if not problem and not scan.complete:
        problem = f'{path}: truncated at byte {scan.good_bytes} of {scan.size} (no footer)'
    file_topics: list[TopicRecord] = []
    for cid_old, ch in channels.items():
        schema = schemas.get(ch.schema_id)
        typename = normalise_type(schema.name) if schema else ''
        t = topics.setdefault(ch.topic, TopicRecord(
            ch.topic, typename, 0, ch.message_encoding,
            qos_from_yaml(ch.metadata.get('offered_qos_profiles', '')),
            ch.metadata.get('topic_type_hash', '')))
        n = per_channel.get(cid_old, 0)
        t.message_count += n
        file_topics.append(TopicRecord(t.name, t.typename, n, ch.message_encoding,
                                       t.offered_qos_profiles, t.type_description_hash))
    start = start_ns or 0
    frec = FileRecord(path.name, start, max(0, end_ns - start), scan.messages)
    if not problem:
        return RecoveredFile(path, scan.messages, False, scan.size, 0, None), frec
    if not scan.messages and not channels:
        raise BagEmptyError(f'{problem}; nothing is readable, nothing to recover')
    tmp = path.with_name(path.name + '.recovering')
    with open(tmp, 'wb') as out:   # pass 2: stream the readable records into a new file
        w = McapWriter(out, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        w.start(profile='ros2', library=LIBRARY)
        sid: dict[int, int] = {}
        cid: dict[int, int] = {}
        for rec in _scan_records(path, None):
            if isinstance(rec, Schema) and rec.id not in sid:
                sid[rec.id] = w.register_schema(rec.name, rec.encoding, rec.data)
            elif isinstance(rec, Channel) and rec.id not in cid:
                cid[rec.id] = w.register_channel(rec.topic, rec.message_encoding,
                                                 sid.get(rec.schema_id, 0), dict(rec.metadata))
            elif isinstance(rec, Message) and rec.channel_id in cid:
                w.add_message(cid[rec.channel_id], rec.log_time, rec.data, rec.publish_time,
                              rec.sequence)
        w.add_metadata('rosbag2', {'serialized_metadata': dump_metadata(
            build_metadata(file_topics, [frec])).strip()})
        w.finish()
    bak: Path | None = None
    if backup:
        bak = path.with_name(path.name + '.orig')
        n = 1
        while bak.exists():
            bak = path.with_name(f'{path.name}.orig{n}')
            n += 1
        path.replace(bak)
    tmp.replace(path)
    return (RecoveredFile(path, scan.messages, True, scan.size, scan.size - scan.good_bytes,
                          bak, problem), frec)


def recover(bag_or_mcap: Path | str, backup: bool = True) -> RecoverReport:
    """Recover a bag directory (every MCAP file, then metadata.yaml) or a single MCAP file.

    For a single file inside a rosbag2 directory (the directory name is the file's prefix,
    as the recorder writes ``NAME/NAME_0.mcap``) the directory's metadata.yaml is rebuilt too.

    Raises:
        BagNotFoundError: nothing at that path / no MCAP file.
        BagEmptyError: a file holds nothing readable.
        BagCorruptError: metadata.yaml or the MCAP magic are unreadable.
    """
    p = Path(bag_or_mcap)
    if p.is_file():
        bag_dir: Path | None = p.parent if p.name.startswith(p.parent.name + '_') else None
        files = [p] if bag_dir is None else bag_files(bag_dir)[0]
    else:
        files, _ = bag_files(p)
        bag_dir = p
    topics: dict[str, TopicRecord] = {}
    report = RecoverReport(bag_dir, None)
    frecs: list[FileRecord] = []
    for f in files:
        if f.stat().st_size == 0:
            raise BagEmptyError(f'{f}: file is empty (0 bytes), nothing to recover')
        rf, frec = _recover_file(f, backup, topics)
        report.files.append(rf)
        frecs.append(frec)
    if bag_dir is not None:
        try:
            report.metadata = write_metadata(bag_dir, build_metadata(list(topics.values()),
                                                                     frecs))
        except OSError as err:
            raise BagError(f'{bag_dir}: cannot write metadata.yaml: {err}') from err
    return report

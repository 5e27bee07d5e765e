"""One truth about each topic: read a bag with rosbags' Reader and AnyReader (all connections
and per topic), with mcap, and compare each with the Statistics and metadata.yaml."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import yaml
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import Stores, get_typestore


def check_agreement(bag: Path) -> dict[str, int]:
    """Assert every reader sees every message; returns the per-topic counts."""
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    listed = {t['topic_metadata']['name']: t for t in meta['topics_with_message_count']}
    meta_counts = {k: v['message_count'] for k, v in listed.items()}
    assert meta['message_count'] == sum(meta_counts.values())
    # mcap: every message, the Statistics, and the channel metadata vs metadata.yaml
    stats: Counter[str] = Counter()
    read: Counter[str] = Counter()
    for f in sorted(bag.glob('*.mcap')):
        with open(f, 'rb') as fh:
            r = make_reader(fh)
            summary = r.get_summary()
            assert summary is not None and summary.statistics is not None
            chans = summary.channels
            for cid, n in summary.statistics.channel_message_counts.items():
                stats[chans[cid].topic] += n
            for ch in chans.values():
                tm = listed[ch.topic]['topic_metadata']
                assert summary.schemas[ch.schema_id].name == tm['type'], ch.topic
                assert ch.message_encoding == tm['serialization_format'], ch.topic
                assert ch.metadata['topic_type_hash'] == tm['type_description_hash'], ch.topic
                assert (yaml.safe_load(ch.metadata['offered_qos_profiles'] or '[]')
                        == tm['offered_qos_profiles']), ch.topic
            for _schema, ch, _msg in r.iter_messages():
                read[ch.topic] += 1
            # the per-file rosbag2 record lists the same topics with the same QoS and hash
            for m in r.iter_metadata():
                if m.name == 'rosbag2':
                    rec = yaml.safe_load(m.metadata['serialized_metadata'])
                    for t in rec['topics_with_message_count']:
                        tm = listed[t['topic_metadata']['name']]['topic_metadata']
                        assert t['topic_metadata'] == tm, t['topic_metadata']['name']
    assert dict(read) == dict(stats) == {k: v for k, v in meta_counts.items() if v}, \
        (dict(read), dict(stats), meta_counts)
    # rosbags Reader: all, and per topic
    with RosbagsReader(bag) as r:
        assert r.message_count == sum(meta_counts.values())
        got = Counter(c.topic for c, _, _ in r.messages())
        assert dict(got) == dict(read)
        for c in r.connections:
            n = sum(1 for _ in r.messages(connections=[c]))
            assert n == meta_counts[c.topic] == c.msgcount, (c.topic, n)
    # rosbags AnyReader: all, and per topic
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as ar:
        got = Counter(c.topic for c, _, _ in ar.messages())
        assert dict(got) == dict(read)
        for topic in meta_counts:
            conns = [c for c in ar.connections if c.topic == topic]
            n = sum(1 for _ in ar.messages(connections=conns))
            assert n == meta_counts[topic], (topic, n)
    return dict(read)

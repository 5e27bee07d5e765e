"""The bag writer's fast MCAP path: the same bytes as mcap's own Writer, and a batch of messages
written at once the same as one at a time. No DDS."""

from __future__ import annotations

import random
import struct
from pathlib import Path

import pytest
from conftest import F64_TYPE, GOLDEN, f64_cdr

from los_mpc_guidance.bag import writer as bag_writer
from los_mpc_guidance.bag.reader import open_bag
from los_mpc_guidance.bag.writer import BagWriter
from los_mpc_guidance.errors import BagError

QOS: list[dict[str, object]] = []


def _messages(n: int = 3000) -> list[tuple[str, int, bytes, int]]:
    """Messages of three topics with sizes from 12 to ~900 bytes, log times not monotonic
    across topics (a /clock-stamped topic lags the header-stamped ones)."""
    rnd = random.Random(7)
    out = []
    for i in range(n):
        t = 10**9 + i * 20_000_000
        out.append(('/x', t, f64_cdr(float(i)), t + 5))
        if i % 3 == 0:
            out.append(('/blob', t - 10_000_000, b'\x00\x01\x00\x00' + bytes(
                rnd.getrandbits(8) for _ in range(rnd.randrange(8, 900))), t + 7))
        if i % 50 == 0:
            out.append(('/y', t, f64_cdr(-float(i)), t))
    return out


def _late(msgs: list[tuple[str, int, bytes, int]]) -> int:
    """The index (a multiple of 64) from which /y is recorded."""
    return len(msgs) // 2 // 64 * 64


def _write(path: Path, msgs: list[tuple[str, int, bytes, int]], batch: int,
           **kw: object) -> list[Path]:
    w = BagWriter(path, chunk_size=4096, compression='zstd',  # type: ignore[arg-type]
                  custom_data={'k': 'v'}, **kw)
    w.open()
    w.add_topic('/x', F64_TYPE, QOS)
    w.add_topic('/blob', 'std_msgs/msg/String', QOS)
    for k in range(0, len(msgs), batch):
        if k == _late(msgs):
            w.add_topic('/y', F64_TYPE, QOS)   # a channel registered mid-file (in a chunk)
            w.flush()
        part = [m for m in msgs[k:k + batch] if m[0] != '/y' or k >= _late(msgs)]
        if batch == 1:
            for topic, t, data, pub in part:
                w.write(topic, t, data, pub)
        else:
            w.write_many(part)
    w.close()
    return w.files


@pytest.mark.parametrize('split', [{}, {'split_size': 40_000}])
def test_fast_path_writes_the_bytes_of_mcaps_writer(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch,
                                                    split: dict[str, int]) -> None:
    """Every MCAP file (chunks, message indexes, summary, statistics, metadata record) is
    byte-for-byte what mcap's own Writer writes for the same calls, with and without split
    files, for single writes and for batches."""
    msgs = _messages()
    fast_one = _write(tmp_path / 'a' / 'bag', msgs, 1, **split)
    fast_batch = _write(tmp_path / 'b' / 'bag', msgs, 64, **split)
    monkeypatch.setattr(bag_writer, '_FastMcapWriter', bag_writer.McapWriter)
    stock = _write(tmp_path / 'c' / 'bag', msgs, 1, **split)
    assert len(stock) == len(fast_one) == len(fast_batch) >= (2 if split else 1)
    for a, b, c in zip(stock, fast_one, fast_batch):
        assert a.read_bytes() == b.read_bytes(), f'{b.name} differs from mcap\'s writer'
        assert a.read_bytes() == c.read_bytes(), f'{c.name} (batched) differs'
    bag = open_bag(tmp_path / 'b' / 'bag')
    assert not bag.problems
    got = [(m.topic, m.log_time, m.data, m.publish_time) for m in bag.messages()]
    want = [m for k, m in enumerate(msgs) if m[0] != '/y' or k >= _late(msgs)]
    assert sorted(got) == sorted(want)


def test_golden_bag_rewritten_through_the_fast_path(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """A real stack bag (the golden bag's messages and QoS) rewritten by both writers: the same
    bytes."""
    src = open_bag(GOLDEN)
    msgs = [(m.topic, m.log_time, m.data, m.publish_time) for m in src.messages()]
    assert len(msgs) > 1000

    def rewrite(path: Path) -> bytes:
        with BagWriter(path, chunk_size=64 * 1024) as w:
            for name, info in src.topics.items():
                w.add_topic(name, info.typename, info.offered_qos_profiles)
            w.write_many(msgs)
        return b''.join(f.read_bytes() for f in sorted(path.glob('*.mcap')))
    fast = rewrite(tmp_path / 'a' / 'bag')
    monkeypatch.setattr(bag_writer, '_FastMcapWriter', bag_writer.McapWriter)
    assert rewrite(tmp_path / 'b' / 'bag') == fast


def test_write_many_names_an_unknown_topic_and_keeps_what_came_before(tmp_path: Path) -> None:
    w = BagWriter(tmp_path / 'b')
    w.open()
    w.add_topic('/x', F64_TYPE)
    with pytest.raises(BagError, match='topic /nope was not added'):
        w.write_many([('/x', 1, f64_cdr(1.0), 1), ('/nope', 2, f64_cdr(2.0), 2),
                      ('/x', 3, f64_cdr(3.0), 3)])
    w.close()
    bag = open_bag(tmp_path / 'b')
    assert [struct.unpack('<d', m.data[4:])[0] for m in bag.messages()] == [1.0]

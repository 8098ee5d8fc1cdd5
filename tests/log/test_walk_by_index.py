"""The chunk walk through MessageIndex records (`mcap_scan._walk_by_index`) against the
plain record walk (`_walk`): the same messages in the same order on real logs (golden,
an imported PX4 flight), on random chunks, and None (the walk then) wherever the index
does not match the records. And the readers above it give what the walk alone gives."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest

from airobots.log import flight, mcap_scan
from airobots.log.flight import load_flight
from airobots.log.info import log_info
from airobots.log.mcap_scan import (
    OP_CHANNEL,
    OP_MESSAGE,
    OP_MESSAGE_INDEX,
    OP_SCHEMA,
    ChannelSlice,
    ChunkMessages,
    ChunkRef,
    Payloads,
    _chunk_records,
    _walk,
    _walk_by_index,
    open_mapped,
    read_summary,
)
from airobots.log.reader import open_log

GOLDEN = Path(__file__).resolve().parents[1] / "golden"


@pytest.fixture(autouse=True)
def every_chunk_by_index(monkeypatch: pytest.MonkeyPatch) -> None:
    """The fast paths taken however few the messages (they pay from a few hundred a chunk,
    a few dozen a channel), so that small logs and chunks hold them against the walk."""
    monkeypatch.setattr(mcap_scan, "WALK_BY_INDEX_MIN", 0)
    monkeypatch.setattr(flight, "FIXED_ROWS_MIN", 1)


GOLDEN_LOGS = sorted(GOLDEN.glob("*.mcap"))
U64_END = 1 << 64


def as_lists(messages: ChunkMessages | None) -> list[tuple[int, list[int], list[bytes], list[int]]]:
    assert messages is not None
    return [
        (cid, part.times, [bytes(p) for p in part.payloads], part.offsets)
        for cid, part in messages.items()
    ]


def windows(ref: ChunkRef) -> list[tuple[int, int]]:
    mid = (ref.start_ns + ref.end_ns) // 2
    return [(0, U64_END), (mid, U64_END), (0, mid), (mid, mid + 1), (ref.end_ns + 1, U64_END)]


def check_log(path: Path) -> int:
    """Every chunk of `path` both ways; how many went through the index."""
    mm = open_mapped(path)
    try:
        summary = read_summary(mm, str(path))
        ids = sorted(summary.channels)
        indexed = 0
        for ref in summary.chunks:
            records = _chunk_records(mm[ref.offset : ref.offset + ref.length])
            for wanted in (set(ids), set(ids[::3]), set(ids[1::2]), {max(ids) + 1}):
                for lo, hi in windows(ref):
                    fast = _walk_by_index(mm, ref, records, wanted, lo, hi)
                    if fast is None:
                        continue
                    indexed += 1
                    assert as_lists(fast) == as_lists(_walk(records, wanted, lo, hi))
            del records
        return indexed
    finally:
        mm.close()


@pytest.mark.parametrize("path", GOLDEN_LOGS, ids=lambda p: p.name)
def test_golden_logs_walk_the_same_through_their_index(path: Path) -> None:
    assert check_log(path) > 0  # the recorder's logs do take the indexed path


def test_an_imported_px4_flight_walks_the_same(shared_data: Path, tmp_path: Path) -> None:
    from airobots.recorder.importers import import_file

    _, recorder = import_file(shared_data / "sample.ulg", tmp_path / "px4.mcap")
    recorder.close()
    assert check_log(tmp_path / "px4.mcap") > 0


# -- random chunks, built record by record -------------------------------------------------


def record(opcode: int, body: bytes) -> bytes:
    return struct.pack("<BQ", opcode, len(body)) + body


def message(cid: int, seq: int, t: int, payload: bytes) -> bytes:
    return record(OP_MESSAGE, struct.pack("<HIQQ", cid, seq, t, t) + payload)


def random_chunk(rng: np.random.Generator) -> tuple[bytes, dict[int, list[tuple[int, int]]]]:
    """Records (schemas and channels among messages) and each channel's (time, offset)."""
    out = bytearray()
    index: dict[int, list[tuple[int, int]]] = {}
    t = int(rng.integers(0, 1 << 40))
    for seq in range(int(rng.integers(1, 200))):
        if rng.random() < 0.05:  # a schema or channel record between messages
            opcode = OP_SCHEMA if rng.random() < 0.5 else OP_CHANNEL
            out += record(opcode, bytes(rng.integers(0, 256, int(rng.integers(0, 40)), np.uint8)))
        cid = int(rng.integers(1, 9))
        t += int(rng.integers(0, 3))  # ties too
        index.setdefault(cid, []).append((t, len(out)))
        payload = bytes(rng.integers(0, 256, int(rng.integers(0, 60)), np.uint8))
        out += message(cid, seq, t, payload)
    return bytes(out), index


def with_index(records: bytes, index: dict[int, list[tuple[int, int]]]) -> tuple[bytes, ChunkRef]:
    """A 'file' holding the records' MessageIndex records, and the chunk's ref to them."""
    file = bytearray(b"\0" * 8)
    pairs = b""
    for cid, entries in index.items():
        pairs += struct.pack("<HQ", cid, len(file))
        body = b"".join(struct.pack("<QQ", t, o) for t, o in entries)
        file += record(OP_MESSAGE_INDEX, struct.pack("<HI", cid, len(body)) + body)
    ids = frozenset(index)
    return bytes(file), ChunkRef(0, 1 << 62, 0, len(records), ids, pairs)


def test_random_chunks_walk_the_same() -> None:
    rng = np.random.default_rng(20)
    taken = 0
    for _ in range(300):
        records, index = random_chunk(rng)
        if rng.random() < 0.3:  # an index in time order, not file order, within a channel
            for entries in index.values():
                rng.shuffle(entries)
        file, ref = with_index(records, index)
        times = [t for entries in index.values() for t, _ in entries]
        lo, hi = sorted(int(x) for x in rng.choice(times, 2))
        for window in ((0, U64_END), (lo, hi), (lo, U64_END)):
            for wanted in ({1, 2, 3, 4, 5, 6, 7, 8}, {2, 5}, set()):
                fast = _walk_by_index(file, ref, records, wanted, *window)
                assert fast is not None
                assert as_lists(fast) == as_lists(_walk(records, wanted, *window))
                taken += 1
    assert taken == 300 * 9


def damaged(
    rng: np.random.Generator, records: bytes, index: dict[int, list[tuple[int, int]]]
) -> tuple[bytes, dict[int, list[tuple[int, int]]]]:
    """One way for an index and its records to disagree."""
    index = {c: list(e) for c, e in index.items()}
    cid = int(rng.choice(list(index)))
    way = int(rng.integers(0, 5))
    if way == 0 and len(index) > 1:  # a channel's MessageIndex left out: its messages unlisted
        del index[cid]
    elif way == 1:  # one message unlisted
        index[cid].pop(int(rng.integers(0, len(index[cid]))))
        if not index[cid]:
            del index[cid]
    elif way == 2:  # an offset off by one byte
        t, o = index[cid][0]
        index[cid][0] = (t, o + 1)
    elif way == 3:  # the record's channel id is another's
        _, o = index[cid][0]
        buf = bytearray(records)
        buf[o + 9 : o + 11] = struct.pack("<H", cid + 100)
        records = bytes(buf)
    else:  # the last record cut short
        records = records[:-1]
    return records, index


def test_an_index_that_disagrees_with_its_records_falls_back_to_the_walk() -> None:
    rng = np.random.default_rng(21)
    for _ in range(300):
        records, index = random_chunk(rng)
        bad_records, bad_index = damaged(rng, records, index)
        if not bad_index:
            continue
        file, ref = with_index(bad_records, bad_index)
        fast = _walk_by_index(file, ref, bad_records, set(range(1, 9)), 0, U64_END)
        if fast is not None:  # only where the index still describes every message exactly
            assert as_lists(fast) == as_lists(_walk(bad_records, set(range(1, 9)), 0, U64_END))
        listed = sum(len(e) for e in bad_index.values())
        if listed < sum(len(e) for e in index.values()):
            assert fast is None  # an unlisted message is never dropped


def test_payloads_are_views_made_when_asked() -> None:
    buf = bytearray(b"abcdefghij")
    starts, ends = np.array([0, 4, 9], np.int64), np.array([2, 7, 10], np.int64)
    payloads = Payloads(memoryview(buf), starts, ends)
    assert len(payloads) == 3
    assert [bytes(p) for p in payloads] == [b"ab", b"efg", b"j"]
    assert bytes(payloads[1]) == b"efg" and bytes(payloads[-1]) == b"j"
    assert [bytes(p) for p in payloads[1:]] == [b"efg", b"j"]
    view, s, e = payloads.bounds()
    assert bytes(view) == bytes(buf) and s is starts and e is ends
    assert not mcap_scan.unexported(buf)  # held: never reused under a reader
    assert ChannelSlice([1], payloads, [0]).payloads is payloads


# -- the readers above it ----------------------------------------------------------------


def walk_only(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(mcap_scan, "_walk_by_index", lambda *args: None)


@pytest.mark.parametrize("path", GOLDEN_LOGS, ids=lambda p: p.name)
def test_load_flight_and_info_as_the_walk_gives_them(
    path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    fast = load_flight(path)
    with open_log(path) as log:
        fast_info = log_info(log).as_dict()
    walk_only(monkeypatch)
    monkeypatch.setattr(flight, "FIXED_ROWS_MIN", 1 << 62)
    slow = load_flight(path)
    with open_log(path) as log:
        assert log_info(log).as_dict() == fast_info
    assert fast.channels.keys() == slow.channels.keys()
    for key, ch in fast.channels.items():
        other = slow.channels[key]
        assert np.array_equal(ch.time_ns, other.time_ns)
        assert np.array_equal(ch.sim_ns, other.sim_ns)
        assert ch.records.tobytes() == other.records.tobytes()
    assert fast.events == slow.events
    assert [(w.time_ns, w.ids) for w in fast.waypoint_lists] == [
        (w.time_ns, w.ids) for w in slow.waypoint_lists
    ]
    for name, images in fast.images.items():
        assert np.array_equal(images.time_ns, slow.images[name].time_ns)
        assert images.data == slow.images[name].data


def test_a_chunk_of_few_messages_is_walked() -> None:
    rng = np.random.default_rng(22)
    records, index = random_chunk(rng)
    file, ref = with_index(records, index)
    assert _walk_by_index(file, ref, records, set(index), 0, U64_END) is not None
    mcap_scan.WALK_BY_INDEX_MIN = sum(len(e) for e in index.values()) + 1  # undone by the fixture
    assert _walk_by_index(file, ref, records, set(index), 0, U64_END) is None

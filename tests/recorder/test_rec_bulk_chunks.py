"""The recorder's layout: camera frames and IMAGE fragments in chunks of their own, closed by
the same size and age bounds as the telemetry's; a split recording within 2 % of its size
and datagram for datagram the unsplit one; a log with frames and telemetry in the same
chunks (the layout before) read as it always was."""

from __future__ import annotations

import contextlib
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from mcap.exceptions import EndOfFile
from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import StreamReader
from rec_helpers import T0_NS, flight

from airobots.codecs import Wrench
from airobots.log import layout
from airobots.log.flight import load_flight, load_overview
from airobots.log.info import log_info
from airobots.log.mcap_out import ChunkPolicy, McapSink
from airobots.log.mcap_scan import select_chunks
from airobots.log.reader import open_log
from airobots.recorder.flight_recorder import FlightRecorder, RecorderConfig


class _MixedSink(McapSink):
    """The layout before bulk chunks: every channel in the same chunks."""

    def add_channel(self, *args: object, bulk: bool = False, **kw: object) -> int:
        return super().add_channel(*args, **kw)  # type: ignore[arg-type]


_QUICK = ChunkPolicy(fsync=False)  # the same bytes, without an fsync a chunk


def _record(path: Path, items: list, config: RecorderConfig | None = None, mixed: bool = False):
    cfg = config or RecorderConfig(chunk=_QUICK)
    factory = None
    if mixed:
        policy = cfg.chunk

        def factory(p: str) -> McapSink:
            return _MixedSink(p, compression=cfg.compression, policy=policy)

    rec = FlightRecorder(path, cfg, sink_factory=factory)
    for item in items:
        rec.record(*item)
    return rec.close()


def _wire(spec: object) -> list[tuple[object, ...]]:
    with open_log(spec) as log:  # type: ignore[arg-type]
        return [(d.receive_time_ns, d.direction, d.packet_type, d.data) for d in log.datagrams()]


def _chunk_topics(path: Path) -> list[set[str]]:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    topic = {cid: ch.topic for cid, ch in summary.channels.items()}
    return [{topic[c] for c in ci.message_index_offsets} for ci in summary.chunk_indexes]


def _frames(n: int, every: int = 10, tie: bool = False) -> list:
    """`flight` with 64x48 frames; `tie`: each fragment at the time of the JOYSTICK before
    it (the same receive time, still in arrival order)."""
    items = flight(n, frames_every=every, width=64, height=48)
    if tie:
        items = [(*i[:4], i[4] - 1) if len(i[1]) > 200 else i for i in items]
    return items


def test_frames_and_fragments_sit_in_chunks_of_their_own(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    _record(path, _frames(300))
    kinds = [{layout.is_bulk_topic(t) for t in topics} for topics in _chunk_topics(path)]
    assert {True} in kinds and {False} in kinds
    assert all(len(k) == 1 for k in kinds), kinds
    with open_log(path) as log, log._pieces[0].opened() as piece:
        assert any(layout.is_bulk_topic(t) for t in piece.topic_ids)
        telemetry = {c for t, c in piece.topic_ids.items() if not layout.is_bulk_topic(t)}
        rows = select_chunks(piece.summary, telemetry, None, None)
        # a reader of the telemetry visits none of the frames' chunks
        visited = {int(r) for r in rows}
        table = piece.summary.chunks
        for i in range(len(table)):
            bulk = all(layout.is_bulk_topic(piece.topic_of[c]) for c in table[i].channels)
            assert (i in visited) == (not bulk)
    frames = load_flight(path).images["left"]
    assert len(frames.time_ns) == 30 and frames.width == 64


def test_both_kinds_of_chunk_close_by_age_and_by_the_callers_clock(tmp_path: Path) -> None:
    path = tmp_path / "x.mcap"
    sink = McapSink(path, policy=ChunkPolicy(max_bytes=1 << 30, max_age_ns=500_000_000))
    sid = sink.add_schema("s", "", b"")
    tele = sink.add_channel("/raw/out/POSE", sid, "raw")
    image = sink.add_channel("/raw/out/IMAGE", sid, "raw", bulk=True)
    for k in range(300):  # 3 s: telemetry at 100 Hz, a 20 kB frame at 10 Hz
        sink.add_message(tele, k * 10_000_000, b"p%d" % k)
        if k % 10 == 0:
            sink.add_message(image, k * 10_000_000 + 1, bytes(20_000))
    sink.flush()
    # an idle recorder: one message of each kind, closed on the caller's clock alone
    sink.add_message(tele, 4_000_000_000, b"last")
    sink.add_message(image, 4_000_000_001, b"last frame")
    sink.tick(0)
    sink.tick(600_000_000)
    messages = 0
    # the file as a SIGKILL now would leave it: no summary
    with open(path, "rb") as f, contextlib.suppress(EndOfFile):
        for r in StreamReader(f, emit_chunks=False).records:
            messages += isinstance(r, Message)
    assert messages == 300 + 30 + 2
    sink.close()
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    spans = [c.message_end_time - c.message_start_time for c in summary.chunk_indexes]
    assert max(spans) <= 500_000_000
    kinds = [set(c.message_index_offsets) for c in summary.chunk_indexes]
    assert kinds.count({image}) >= 6 and kinds.count({tele}) >= 6


def test_a_killed_recording_loses_under_half_a_second_of_either_kind(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    rec = FlightRecorder(path, RecorderConfig())
    items = _frames(400, every=5)
    for item in items:
        rec.record(*item)
    side = rec.writing
    assert side is not None
    cut = tmp_path / "killed.mcap"
    shutil.copyfile(side, cut)  # what a SIGKILL now leaves on disk
    rec.close()
    with open_log(cut, warn=None) as log:
        got = [(d.receive_time_ns, d.packet_type) for d in log.datagrams()]
    last = {"IMAGE": 0, "POSE": 0}
    for t, ptype in got:
        if ptype in last:
            last[ptype] = max(last[ptype], t)
    sent = {
        "IMAGE": max(i[4] for i in items if len(i[1]) > 200),
        "POSE": max(i[4] for i in items if len(i[1]) <= 200),
    }
    for ptype, t in last.items():
        assert sent[ptype] - t < 500_000_000 + 20_000_000, (ptype, sent[ptype] - t)


def test_split_size_with_frames_within_2_percent(tmp_path: Path) -> None:
    """Each kind of chunk in progress weighed at its own compression (frames hardly
    compress, telemetry does) when the rotation decides."""
    target = 200_000
    stats = _record(
        tmp_path / "f.mcap", _frames(1500), RecorderConfig(split_bytes=target, chunk=_QUICK)
    )
    sizes = [os.path.getsize(name) for name in stats.files]
    assert len(sizes) >= 3
    for size in sizes[:-1]:  # the last piece holds what was left
        assert abs(size - target) <= 0.02 * target, sizes


@pytest.mark.parametrize("tie", [False, True])
def test_a_split_recording_with_frames_is_the_unsplit_one(tmp_path: Path, tie: bool) -> None:
    """Datagram for datagram, frames tied in time with telemetry included: the two kinds of
    chunk close at other moments in a split recording (smaller chunks), the order read does
    not follow them."""
    items = _frames(600, tie=tie)
    _record(tmp_path / "whole.mcap", items)
    (tmp_path / "split").mkdir()
    stats = _record(
        tmp_path / "split" / "f.mcap", items, RecorderConfig(split_bytes=60_000, chunk=_QUICK)
    )
    assert len(stats.files) >= 3
    whole = _wire(tmp_path / "whole.mcap")
    assert len(whole) == len(items)
    assert _wire(tmp_path / "split") == whole
    # the order they were recorded in (at a tie, the telemetry came first)
    assert [w[3] for w in whole] == [i[1] for i in items]


def test_a_log_of_the_layout_before_reads_as_the_new_one(tmp_path: Path) -> None:
    items = _frames(600)
    _record(tmp_path / "mixed.mcap", items, mixed=True)
    _record(tmp_path / "bulk.mcap", items)
    # the old layout: frames and telemetry in the same chunks
    assert any(
        len({layout.is_bulk_topic(t) for t in topics}) == 2
        for topics in _chunk_topics(tmp_path / "mixed.mcap")
    )
    assert _wire(tmp_path / "mixed.mcap") == _wire(tmp_path / "bulk.mcap")
    a, b = load_flight(tmp_path / "mixed.mcap"), load_flight(tmp_path / "bulk.mcap")
    assert set(a.channels) == set(b.channels)
    for key, ch in a.channels.items():
        assert np.array_equal(ch.time_ns, b.channels[key].time_ns)
        assert np.array_equal(ch.records, b.channels[key].records)
    fa, fb = a.images["left"], b.images["left"]
    assert np.array_equal(fa.time_ns, fb.time_ns) and np.array_equal(fa.sim_ns, fb.sim_ns)
    assert [bytes(d) for d in fa.data] == [bytes(d) for d in fb.data]
    oa, ob = load_overview(tmp_path / "mixed.mcap"), load_overview(tmp_path / "bulk.mcap")
    for key, ch in oa.channels.items():
        assert np.array_equal(ch.sim_ns, ob.channels[key].sim_ns)
    assert a.start_ns == b.start_ns == T0_NS


def test_info_of_either_layout_is_the_same(tmp_path: Path) -> None:
    """A decoded message takes the sim time of its datagram in the telemetry chunk before
    it, whatever chunks of frames lie between the two."""
    # WRENCH stamped 0.25 s ahead of POSE: a decoded WRENCH that missed its datagram would
    # take the POSE's clock, a quarter of a second off, and the rates per second would show
    items, k = [], 0
    for item in _frames(3000):
        if item[0] == "in" and len(item[1]) == 44:
            item = (item[0], Wrench(0.1, -0.2, -9.81, 0, 0, 0, 0, k * 100 + 2500).pack(), *item[2:])
            k += 1
        items.append(item)
    _record(tmp_path / "mixed.mcap", items, mixed=True)
    _record(tmp_path / "bulk.mcap", items)
    figures = []
    for name in ("mixed", "bulk"):
        with open_log(tmp_path / f"{name}.mcap") as log:
            d = log_info(log).as_dict()
        d.pop("path")
        d["metadata"]["airobots"].pop("start_time_ns")
        figures.append(d)
    assert figures[0] == figures[1]

"""The summary's chunk index as a compact table (`airobots.log.chunk_table`): a chunk costs
~50 B held, not the ~0.45 kB of a Python object with its ints and index bytes (17 MB for an
hour of stereo, 400 MB for a day); a scan builds the ChunkRef of the chunk it is on, not
one for every chunk; and the table says what the `mcap` library reads from the same file,
whether it comes from the summary or from a linear read of a file without one."""

from __future__ import annotations

import gc
import struct
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import numpy as np
import pytest
from mcap.reader import make_reader

from airobots.codecs import Omega, Pose, Wrench
from airobots.errors import LogError
from airobots.log.chunk_table import ChunkRef, ChunkTableBuilder
from airobots.log.mcap_out import ChunkPolicy
from airobots.log.mcap_scan import (
    OP_CHUNK_INDEX,
    OP_DATA_END,
    open_mapped,
    read_linear,
    read_summary,
    scan_chunks,
    select_chunks,
)
from airobots.log.reader import open_log
from airobots.recorder.flight_recorder import FlightRecorder, RecorderConfig

T = TypeVar("T")
PERIODS = 3000
T0_NS = 1_000_000_000
PERIOD_NS = 10_000_000
# held by read_summary, a chunk: the table's columns are 48 B; the objects were ~450 B
MAX_HELD_BYTES_PER_CHUNK = 100
# a scan's peak over that: its rows (8 B each) and masks; a ChunkRef a chunk is ~300 B
MAX_SCAN_BYTES_PER_CHUNK = 40


@pytest.fixture(scope="module")
def many_chunks(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A flight in chunks of one period (WRENCH in, POSE and OMEGA out: 8 channels a chunk
    with their decoded twins and the recorder's own), ~3,000 of them."""
    path = tmp_path_factory.mktemp("chunks") / "many.mcap"
    config = RecorderConfig(chunk=ChunkPolicy(max_age_ns=PERIOD_NS // 2))
    with FlightRecorder(path, config, force=True) as rec:
        for k in range(PERIODS):
            t = T0_NS + k * PERIOD_NS
            rec.record("in", Wrench(0.0, 0.0, -17.0, 0.0, 0.0, 0.0, 0, k).pack(), time_ns=t)
            rec.record("out", Pose(0.1, 0.0, -1.0, 0.0, 0.0, 0.0, k).pack(), time_ns=t + 200_000)
            rec.record("out", Omega(512, 512, 512, k & 0xFFFF).pack(), time_ns=t + 200_000)
    return path


def _traced(run: Callable[[], T]) -> tuple[T, int, int]:
    """What `run()` returns, the traced bytes it leaves held and its peak over the start."""
    gc.collect()
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        out = run()
        held, peak = tracemalloc.get_traced_memory()
        return out, held - base, peak - base
    finally:
        tracemalloc.stop()


def test_a_chunk_costs_under_100_bytes_held(many_chunks: Path) -> None:
    mm = open_mapped(many_chunks)
    try:
        read_summary(mm, str(many_chunks))  # imports and caches warmed
        summary, held, peak = _traced(lambda: read_summary(mm, str(many_chunks)))
        n = len(summary.chunks)
        assert n > PERIODS // 2
        assert held < MAX_HELD_BYTES_PER_CHUNK * n, f"{held / n:.0f} B a chunk held"
        assert summary.chunks.nbytes == 48 * n
        # and no copy of the summary (~160 B a chunk) or objects a chunk while parsing
        assert peak < 1.5 * MAX_HELD_BYTES_PER_CHUNK * n, f"{peak / n:.0f} B a chunk at peak"
    finally:
        del summary
        mm.close()


def test_a_scan_builds_the_ref_of_the_chunk_it_is_on_only(many_chunks: Path) -> None:
    mm = open_mapped(many_chunks)
    try:
        summary = read_summary(mm, str(many_chunks))
        ids = set(summary.channels)
        n = len(summary.chunks)

        def scan() -> int:
            return sum(len(chunk) for chunk in scan_chunks(mm, summary, ids))

        scan()
        visited, _, peak = _traced(scan)
        table = summary.chunks
        assert visited == sum(len(table.sets[i]) for i in table.set_id)  # every channel's
        assert peak < MAX_SCAN_BYTES_PER_CHUNK * n, f"{peak / n:.0f} B a chunk at peak"
    finally:
        mm.close()


def test_the_table_says_what_the_mcap_library_reads(many_chunks: Path) -> None:
    with many_chunks.open("rb") as f:
        mcap_summary = make_reader(f).get_summary()
    assert mcap_summary is not None
    indexes = sorted(mcap_summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    mm = open_mapped(many_chunks)
    try:
        table = read_summary(mm, str(many_chunks)).chunks
        assert len(table) == len(indexes)
        assert len(table.sets) <= 4  # shared, not one a chunk
        for ref, index in zip(table, indexes, strict=True):
            assert isinstance(ref, ChunkRef)
            assert (ref.start_ns, ref.end_ns) == (index.message_start_time, index.message_end_time)
            assert (ref.offset, ref.length) == (index.chunk_start_offset, index.chunk_length)
            assert ref.index_offsets == index.message_index_offsets
            assert ref.channels == set(index.message_index_offsets)
        last = table[-1]
        assert last.offset == indexes[-1].chunk_start_offset
        with pytest.raises(IndexError):
            table[len(table)]
    finally:
        mm.close()


def _unindexed(path: Path, out: Path) -> Path:
    """The file cut at its DataEnd record: every chunk, no summary (a recorder killed)."""
    data = path.read_bytes()
    summary_start = struct.unpack_from("<Q", data, len(data) - 8 - 29 + 9)[0]
    assert data[summary_start - 13] == OP_DATA_END
    out.write_bytes(data[: summary_start - 13])
    return out


def test_a_linear_read_builds_the_same_table(many_chunks: Path, tmp_path: Path) -> None:
    cut = _unindexed(many_chunks, tmp_path / "cut.mcap")
    full, linear = open_mapped(many_chunks), open_mapped(cut)
    try:
        indexed = read_summary(full, str(many_chunks)).chunks
        walked, truncation = read_linear(linear, str(cut))
        table = walked.chunks
        assert truncation.chunks == len(table) == len(indexed)
        for column in ("start_ns", "end_ns", "offset", "length"):
            assert np.array_equal(getattr(table, column), getattr(indexed, column)), column
        assert [table.sets[i] for i in table.set_id] == [indexed.sets[i] for i in indexed.set_id]
        assert not table.map_len.any() and table[0].index_map == b""
        assert table.start_ns.dtype == np.uint64 and table.set_id.dtype == np.uint32
    finally:
        full.close()
        linear.close()


def test_select_is_the_filter_of_every_row(many_chunks: Path) -> None:
    mm = open_mapped(many_chunks)
    try:
        summary = read_summary(mm, str(many_chunks))
        refs = list(summary.chunks)
        ids = sorted(summary.channels)
        rng = np.random.default_rng(20)
        end = T0_NS + PERIODS * PERIOD_NS
        windows: list[tuple[int | None, int | None]] = [(None, None), (-5, 0), (0, 1 << 64)]
        windows += [(end, None), (None, T0_NS), ((1 << 64) + 1, None), (None, -1)]
        for _ in range(40):
            a, b = sorted(int(x) for x in rng.integers(T0_NS - PERIOD_NS, end + PERIOD_NS, 2))
            windows.append((a, b))
        channel_sets = [set(ids), {ids[0]}, set(ids[::3]), {max(ids) + 1}, set()]
        for lo, hi in windows:
            for wanted in channel_sets:
                low = lo if lo is not None else 0
                high = hi if hi is not None else 1 << 64
                want = [
                    i
                    for i, r in enumerate(refs)
                    if r.end_ns >= low and r.start_ns < high and wanted & r.channels
                ]
                got = select_chunks(summary, wanted, lo, hi)
                assert got.tolist() == want, (lo, hi, wanted)
    finally:
        mm.close()


def test_a_chunk_of_unknown_channels_is_selected_for_any(tmp_path: Path) -> None:
    """Chunks found by walking the data (a summary without chunk indexes) know no channels:
    every channel's scan visits them."""
    builder = ChunkTableBuilder()
    builder.add(10, 20, 100, 50, frozenset())
    builder.add(30, 40, 150, 50, (1, 2))
    builder.add(5, 6, 50, 50, (2, 1))  # out of file order, the same set in another order
    table = builder.build()
    assert table.offset.tolist() == [50, 100, 150]
    assert table.sets[table.set_id[0]] is table.sets[table.set_id[2]]
    assert table.select({3}, None, None).tolist() == [1]
    assert table.select({1}, 15, None).tolist() == [1, 2]
    assert table.select({2}, None, 6).tolist() == [0]


def test_a_damaged_chunk_index_is_one_log_error(many_chunks: Path, tmp_path: Path) -> None:
    data = bytearray(many_chunks.read_bytes())
    footer = len(data) - 8 - 29
    summary_start = struct.unpack_from("<Q", data, footer + 9)[0]
    struct.pack_into("<I", data, footer + 9 + 16, 0)  # no summary CRC: the index is read
    pos = summary_start
    while data[pos] != OP_CHUNK_INDEX:
        pos += 9 + struct.unpack_from("<Q", data, pos + 1)[0]
    struct.pack_into("<I", data, pos + 9 + 32, 7)  # a map of 7 bytes: no (u16, u64) pairs
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(LogError, match=f"chunk index at byte {pos} is damaged"):
        open_log(bad)

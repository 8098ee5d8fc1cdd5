"""A long read does not keep the log's pages: the summary's go once parsed, and each chunk
read takes with it the pages behind it that a fault mapped again (a large folio's fault maps
the whole folio, up to 2 MiB, chunks read before it included: on ext4 under Linux 6 a
30-minute flight's info held 6 MB of the file, 3 MB more than a 5-minute one's).

The faults are played here by touching the MiB before each chunk as it is read, so the test
does not depend on the kernel's folio sizes; residency is read from /proc/self/pagemap."""

from __future__ import annotations

import mmap
import random
from pathlib import Path

import numpy as np
import pytest

from airobots.log.mcap_out import ChunkPolicy
from airobots.log.mcap_scan import open_mapped, read_summary, scan_chunks
from airobots.recorder.flight_recorder import FlightRecorder, RecorderConfig

PAGEMAP = Path("/proc/self/pagemap")
pytestmark = pytest.mark.skipif(
    not PAGEMAP.exists() or not hasattr(mmap, "MADV_DONTNEED"), reason="Linux pagemap, madvise"
)
BEHIND = 1 << 20  # what a fault maps again before the chunk it reads, here


def _resident_pages(path: Path, lo: int, hi: int) -> int:
    """Pages of the file's mapping in this process, [lo, hi) of the file, that are resident."""
    for line in Path("/proc/self/maps").read_text().splitlines():
        if line.endswith(str(path)):
            start = int(line.split()[0].split("-")[0], 16)
            break
    else:
        raise AssertionError(f"{path} is not mapped")
    page = mmap.PAGESIZE
    with PAGEMAP.open("rb") as f:
        f.seek((start + lo) // page * 8)
        entries = np.frombuffer(f.read(-(-(hi - lo) // page) * 8), "<u8")
    return int(np.count_nonzero(entries >> np.uint64(63)))


@pytest.fixture(scope="module")
def big_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """~8 MB of incompressible untyped datagrams in chunks of ~64 kB."""
    path = tmp_path_factory.mktemp("pages") / "big.mcap"
    rng = random.Random(7)
    config = RecorderConfig(chunk=ChunkPolicy(max_bytes=64 * 1024))
    with FlightRecorder(path, config, force=True) as rec:
        for k in range(6000):
            rec.record("in", rng.randbytes(1300), time_ns=1_000_000_000 + k * 10_000_000)
    assert path.stat().st_size > 6 * BEHIND
    return path


def test_the_summary_pages_go_once_parsed(big_log: Path) -> None:
    mm = open_mapped(big_log)
    try:
        summary = read_summary(mm, str(big_log))
        assert len(summary.chunks) > 50
        # from the table's columns: a ChunkRef reads its chunk's index map from the file
        last = len(summary.chunks) - 1
        tail = len(mm) - int(summary.chunks.offset[last] + summary.chunks.length[last])
        assert _resident_pages(big_log, len(mm) - tail, len(mm)) == 0
    finally:
        mm.close()


def test_a_chunk_read_releases_the_pages_mapped_behind_it(big_log: Path) -> None:
    mm = open_mapped(big_log)
    try:
        summary = read_summary(mm, str(big_log))
        ids = set(summary.channels)
        touched = 0
        for ref, _ in zip(summary.chunks, scan_chunks(mm, summary, ids), strict=True):
            for at in range(max(0, ref.offset - BEHIND), ref.offset, mmap.PAGESIZE):
                touched += mm[at]  # a fault, as a large folio's would map them
        end = summary.chunks[-1].offset + summary.chunks[-1].length
        # a release that reached only the fault-around window (64 KiB) before each chunk
        # left ~all the pages touched: the whole file
        left = _resident_pages(big_log, 0, end)
        assert left <= 16, f"{left} pages of {end // mmap.PAGESIZE} still resident"
    finally:
        mm.close()


def test_a_scan_releases_the_summary_pages_it_reads_again(big_log: Path) -> None:
    """Each chunk visited has its message index offsets read from its ChunkIndex record, in
    the summary: those pages leave the resident set again, whether the scan ends or is
    abandoned."""
    mm = open_mapped(big_log)
    try:
        summary = read_summary(mm, str(big_log))
        table = summary.chunks
        first = int(table.map_at.min())
        ids = set(summary.channels)
        assert first > int(table.offset[-1])  # the maps lie in the summary, after the data
        for _ in scan_chunks(mm, summary, ids):
            pass
        assert _resident_pages(big_log, first, len(mm)) == 0
        scan = scan_chunks(mm, summary, ids)
        next(scan)
        assert _resident_pages(big_log, first, len(mm)) > 0  # the first map, read
        del scan  # abandoned: CPython closes it at once
        assert _resident_pages(big_log, first, len(mm)) == 0
    finally:
        mm.close()

"""A set of many pieces opens in time linear in their number and keeps a few numbers a
piece: one listing of the folder however many pieces (not one a piece), one opening of each
file to open the set and one a pass, and the memory of the open set bounded by a small
amount a piece (no piece's summary, chunk table or attachments kept)."""

from __future__ import annotations

import os
import tracemalloc
from collections.abc import Iterator
from pathlib import Path

import pytest

from airobots.log import layout, reader
from airobots.log.mcap_out import ChunkPolicy, McapSink
from airobots.log.reader import open_log

N = 250  # the small set; the large one is 4x
_ATTACHMENT = b"mass_kg = 1.0\n" * 300  # ~4 kB a piece, as the recorder's vehicle.toml


def _write_pieces(folder: Path, count: int) -> None:
    folder.mkdir()
    for i in range(count):
        path = folder / f"s_{i:03d}.mcap"
        sink = McapSink(path, compression="none", policy=ChunkPolicy(fsync=False))
        schema = sink.add_schema("test.Blob", "protobuf", b"")
        a, b = sink.add_channel("/a", schema), sink.add_channel("/b", schema)
        for k in range(3):
            t = 1_000_000_000 + (3 * i + k) * 1_000_000
            sink.add_message(a if k % 2 else b, t, b"x%d" % k)
        sink.add_metadata(layout.METADATA_NAME, {"start_time_ns": "7", "file_index": str(i)})
        sink.add_attachment("vehicle.toml", "application/toml", _ATTACHMENT, 1_000_000_000)
        sink.close()


@pytest.fixture(scope="module")
def sets(tmp_path_factory: pytest.TempPathFactory) -> dict[int, Path]:
    root = tmp_path_factory.mktemp("many")
    _write_pieces(root / "large", 4 * N)
    small = root / "small"
    small.mkdir()
    for i in range(N):  # the first N pieces of the same recording: a whole flight
        os.link(root / "large" / f"s_{i:03d}.mcap", small / f"s_{i:03d}.mcap")
    return {N: small, 4 * N: root / "large"}


class _Counts:
    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.listings = self.opened = 0
        listdir, scandir, mapped = os.listdir, os.scandir, reader.open_mapped

        def counted_listdir(path: object = ".") -> list[str]:
            self.listings += 1
            return listdir(path)  # type: ignore[arg-type]

        def counted_scandir(path: object = ".") -> Iterator[os.DirEntry[str]]:
            self.listings += 1
            return scandir(path)  # type: ignore[arg-type, return-value]

        def counted_mapped(path: Path) -> object:
            self.opened += 1
            return mapped(path)

        monkeypatch.setattr(os, "listdir", counted_listdir)
        monkeypatch.setattr(os, "scandir", counted_scandir)
        monkeypatch.setattr(reader, "open_mapped", counted_mapped)


def test_opening_a_set_lists_its_folder_once_and_opens_each_piece_once(
    sets: dict[int, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    seen = {}
    for count, folder in sets.items():
        counts = _Counts(monkeypatch)
        with open_log(folder, warn=None) as log:
            opening = (counts.listings, counts.opened)
            messages = sum(1 for _ in log.raw_messages())
            passing = counts.opened - opening[1]
            assert log.complete and log.warning is None
            assert messages == log.message_count == 3 * count
            assert log.channels["/a"].message_count == count
        seen[count] = (*opening, passing)
        monkeypatch.undo()
    (list1, open1, pass1), (list4, open4, pass4) = seen[N], seen[4 * N]
    # folder listings do not grow with the pieces (one a piece before: O(pieces^2) names)
    assert list4 == list1 <= 3, seen
    # each file opened once to open the set, once a pass: linear
    assert (open1, open4, pass1, pass4) == (N, 4 * N, N, 4 * N), seen


def _peak_bytes(folder: Path) -> int:
    """The peak of Python's allocations while the set opens (a pass's are one piece's at a
    time: `test_opening_a_set_lists...` counts its openings)."""
    tracemalloc.start()
    try:
        with open_log(folder, warn=None) as log:
            assert log.message_count
            return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_an_open_set_keeps_a_few_numbers_a_piece(sets: dict[int, Path]) -> None:
    small, large = _peak_bytes(sets[N]), _peak_bytes(sets[4 * N])
    per_piece = (large - small) / (3 * N)
    # a piece's summary kept (its chunk table, channels and ~4 kB attachment) took 9.3 kB
    # a piece; its path and a few numbers (and their names while the set opens) 1.15 kB
    assert per_piece < 2000, (small, large, per_piece)

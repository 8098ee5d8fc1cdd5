"""A recording cut short (Ctrl-C, an error, its parent killed) never replaces a complete
file: it stays readable at its side name (`flight.partial.mcap`), where `recover` finds it."""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import pytest
from rec_helpers import flight

from airobots.log.reader import open_log
from airobots.outputs import side_path
from airobots.recorder.flight_recorder import FlightRecorder, RecorderConfig
from airobots.recorder.offload import RecorderProcess

GOLDEN = Path(__file__).parents[1] / "golden"


def _earlier(tmp_path: Path) -> tuple[Path, str]:
    out = tmp_path / "flight.mcap"
    shutil.copyfile(GOLDEN / "hover.mcap", out)
    return out, hashlib.sha256(out.read_bytes()).hexdigest()


def _assert_kept(out: Path, digest: str, datagrams: int) -> None:
    assert hashlib.sha256(out.read_bytes()).hexdigest() == digest  # the earlier log stands
    with open_log(side_path(out), warn=None) as log:  # closed: summary and all, readable
        assert log.complete
        assert len(list(log.datagrams())) == datagrams


@pytest.mark.parametrize("where", ["here", "child"])
def test_an_exception_in_the_with_block_leaves_the_partial_file(tmp_path: Path, where: str) -> None:
    out, digest = _earlier(tmp_path)
    items = flight(300)
    kind = FlightRecorder if where == "here" else RecorderProcess
    with pytest.raises(KeyboardInterrupt), kind(out, force=True) as rec:
        for item in items:
            rec.record(*item)
        raise KeyboardInterrupt
    assert rec.closed
    _assert_kept(out, digest, len(items))


def test_close_incomplete_names_the_partial_file(tmp_path: Path) -> None:
    out, digest = _earlier(tmp_path)
    rec = FlightRecorder(out, force=True)
    for item in flight(50):
        rec.record(*item)
    stats = rec.close(complete=False)
    assert stats.partial == str(side_path(out)) and stats.files == [stats.partial]
    _assert_kept(out, digest, len(flight(50)))


def test_a_split_recording_cut_short_keeps_its_closed_pieces(tmp_path: Path) -> None:
    out = tmp_path / "s.mcap"
    rec = FlightRecorder(out, RecorderConfig(split_bytes=30_000))
    items = flight(600)
    for item in items:
        rec.record(*item)
    stats = rec.close(complete=False)
    closed = sorted(tmp_path.glob("s_[0-9][0-9][0-9].mcap"))
    assert len(closed) >= 2 and stats.partial is not None
    assert Path(stats.partial).name == f"s_{len(closed):03d}.partial.mcap"
    got = 0
    for piece in [*closed, Path(stats.partial)]:
        with open_log(piece, warn=None) as log:
            got += len(list(log.datagrams()))
    assert got == len(items)


def test_the_child_keeps_a_partial_file_when_its_parent_goes(tmp_path: Path) -> None:
    """What a SIGKILL of the parent leaves the child: the end of its stream, no None."""
    import os
    import socket
    import time

    out, digest = _earlier(tmp_path)
    rec = RecorderProcess(out, force=True)
    items = flight(700)  # more than one batch through the pipe
    for item in items:
        rec.record(*item)
    rec._conn.send(rec._batch)  # what reached the child before the parent died
    with socket.socket(fileno=os.dup(rec._conn.fileno())) as sock:
        sock.shutdown(socket.SHUT_RDWR)
    rec._process.wait(60)
    deadline = time.monotonic() + 5
    while not side_path(out).exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    _assert_kept(out, digest, len(items))

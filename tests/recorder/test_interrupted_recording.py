"""A recording cut short (Ctrl-C, an error, its parent killed) never replaces a complete
file: it stays readable at its side name (`flight.partial.mcap`), where `recover` finds it."""

from __future__ import annotations

import hashlib
import os
import re
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner
from rec_helpers import flight

from airobots.log.reader import open_log
from airobots.outputs import find_side_file, newer_side_files, side_files, side_path
from airobots.recorder.flight_recorder import FlightRecorder, RecorderConfig
from airobots.recorder.offload import RecorderProcess
from airobots_cli.main import cli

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


def test_a_killed_recordings_name_points_at_its_side_file_and_force_writes_beside_it(
    tmp_path: Path,
) -> None:
    """`info k.mcap` after a SIGKILL names `k.partial.mcap`; once recovered into `k.mcap`,
    `record -o k.mcap --force` starts, and the side file stays as it was (never destroyed);
    without --force a new recording is refused while the side file is there."""
    import socket

    from click.testing import CliRunner

    from airobots_cli.main import cli

    out = tmp_path / "k.mcap"
    rec = FlightRecorder(out)
    for item in flight(200):
        rec.record(*item)
    rec.flush()  # what a SIGKILL leaves: the side file, chunks on disk, no summary
    side = side_path(out)
    runner = CliRunner()
    info = runner.invoke(cli, ["info", str(out)])
    assert info.exit_code != 0 and "k.partial.mcap" in info.output, info.output
    assert f"airobots recover {out}" in info.output and "Traceback" not in info.output
    fixed = runner.invoke(cli, ["recover", str(out), "-o", str(out)])
    assert fixed.exit_code == 0 and out.is_file(), fixed.output
    digest = hashlib.sha256(side.read_bytes()).hexdigest()
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = str(s.getsockname()[1])
    s.close()
    again = ["record", "-o", str(out), "--listen", port, "--duration", "0.2"]
    refused = runner.invoke(cli, again)
    assert refused.exit_code == 1 and "--force" in refused.output, refused.output
    forced = runner.invoke(cli, [*again, "--force"])
    assert forced.exit_code == 0, forced.output
    with open_log(out, warn=None) as log:
        assert log.complete and log.message_count == 0  # the new, empty recording
    assert hashlib.sha256(side.read_bytes()).hexdigest() == digest
    rec.discard()


def _two_side_files(tmp_path: Path) -> tuple[Path, Path, Path]:
    """`rec.partial.mcap` (50 datagrams), then a --force recording beside it cut short:
    `rec.partial-PID.mcap` (200), the newer."""
    out = tmp_path / "rec.mcap"
    rec = FlightRecorder(out)
    for item in flight(50):
        rec.record(*item)
    older = Path(rec.close(complete=False).partial or "")
    os.utime(older, ns=(older.stat().st_mtime_ns - 10**9,) * 2)
    rec = FlightRecorder(out, force=True)
    for item in flight(200):
        rec.record(*item)
    newer = Path(rec.close(complete=False).partial or "")
    assert older == side_path(out) and newer.name == f"rec.partial-{os.getpid()}.mcap"
    return out, older, newer


def _datagrams(path: Path) -> int:
    with open_log(path, warn=None) as log:
        return len(list(log.datagrams()))


def test_every_side_file_is_named_and_recover_takes_the_newest(tmp_path: Path) -> None:
    out, older, newer = _two_side_files(tmp_path)
    assert _datagrams(newer) > _datagrams(older) > 0
    assert side_files(out) == [newer, older] and find_side_file(out) == newer
    res = CliRunner().invoke(cli, ["info", str(out)])
    assert res.exit_code == 2
    assert newer.name in res.output and older.name in res.output
    assert res.output.index(newer.name) < res.output.index(older.name)  # the newest first
    fixed = tmp_path / "fixed.mcap"
    res = CliRunner().invoke(cli, ["recover", str(out), "-o", str(fixed)])
    assert res.exit_code == 0, res.output
    assert f"newest of 2 side files: {newer}" in res.output and str(older) in res.output
    assert _datagrams(fixed) == _datagrams(newer)
    other = tmp_path / "other.mcap"  # another one, named as itself
    res = CliRunner().invoke(cli, ["recover", str(older), "-o", str(other)])
    assert res.exit_code == 0, res.output
    assert _datagrams(other) == _datagrams(older)


def test_a_complete_log_with_a_newer_side_file_says_so(tmp_path: Path) -> None:
    out, digest = _earlier(tmp_path)
    os.utime(out, ns=(out.stat().st_mtime_ns - 10**9,) * 2)
    rec = FlightRecorder(out, force=True)  # a later recording of it, cut short
    for item in flight(50):
        rec.record(*item)
    rec.close(complete=False)
    side = side_path(out)
    assert newer_side_files(out) == [side]
    res = CliRunner().invoke(cli, ["info", str(out)])
    assert res.exit_code == 0, res.output
    assert f"note: {side} is newer than {out}" in res.output
    res = CliRunner().invoke(cli, ["recover", str(out), "-o", str(tmp_path / "c.mcap")])
    assert res.exit_code == 0 and f"`airobots recover {side} -o FILE`" in res.output
    os.utime(side, ns=(out.stat().st_mtime_ns - 1,) * 2)  # an older one: no note
    res = CliRunner().invoke(cli, ["info", str(out)])
    assert res.exit_code == 0 and "note:" not in res.output
    assert hashlib.sha256(out.read_bytes()).hexdigest() == digest


def test_a_forced_split_side_file_is_never_read_as_a_closed_piece(tmp_path: Path) -> None:
    """A split recording killed mid-piece (`s_NNN.partial.mcap`), then one forced beside it,
    killed too: its side file is `s_NNN.partial-PID.mcap`, which a folder or a glob read as
    a closed piece before; now the reader and the writer agree it is a piece never closed."""
    from airobots.log.pieces import flight_files, is_piece_side, unclosed_pieces

    out = tmp_path / "s.mcap"
    sides = []
    for force in (False, True):
        rec = FlightRecorder(out, RecorderConfig(split_bytes=30_000), force=force)
        for item in flight(300):
            rec.record(*item)
        sides.append(Path(rec.close(complete=False).partial or ""))
    older, newer = sides
    assert newer.name == older.name.replace(".partial", f".partial-{os.getpid()}")
    assert is_piece_side(older) and is_piece_side(newer)
    closed = sorted(tmp_path.glob("s_[0-9][0-9][0-9].mcap"))
    assert closed
    for spec in (str(tmp_path), str(tmp_path / "s_*.mcap"), str(out)):
        assert flight_files(spec) == closed, spec
    assert set(unclosed_pieces(closed)) == {older, newer}
    res = CliRunner().invoke(cli, ["info", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert f"{newer.name}" in res.output and "never closed" in res.output


def test_a_forced_writers_side_file_alone_still_stops_a_new_recording(tmp_path: Path) -> None:
    """Once `rec.partial.mcap` is moved away, `rec.partial-PID.mcap` is the side file: a new
    recording without --force refuses to start beside it, as beside the first."""
    from airobots.errors import OutputError

    out, older, newer = _two_side_files(tmp_path)
    older.rename(tmp_path / "moved_away.mcap")
    with pytest.raises(OutputError, match=re.escape(newer.name)):
        FlightRecorder(out)
    FlightRecorder(out, force=True).discard()  # --force writes beside it, as before
    assert newer.is_file()

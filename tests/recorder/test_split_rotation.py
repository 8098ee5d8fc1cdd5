"""A split recording's rotation costs its caller (the simulator's lockstep loop) only a
hand-over: the old piece is closed (summary, fsync, rename) and the file in progress
fsync'd in the closer's thread, with every guarantee kept (each piece complete, no
datagram lost or repeated, a failed close raised as LogError, close waits for all)."""

from __future__ import annotations

import errno
import io
import os
import tempfile
import threading
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from airobots.errors import LogError
from airobots.log.mcap_out import McapSink
from airobots.log.pieces import flight_files
from airobots.log.reader import open_log
from airobots.recorder.flight_recorder import FlightRecorder, RecorderConfig
from airobots_cli.main import cli
from tests.recorder.rec_helpers import flight


def _wire(spec: object) -> list[bytes]:
    with open_log(spec) as log:  # type: ignore[arg-type]
        return [d.data for d in log.datagrams()]


def test_a_rotation_returns_before_the_old_piece_is_closed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """fsync blocks until released (a disk that never answers): the record() call that
    rotates returns while the old piece still waits for its fsync and rename."""
    release = threading.Event()
    on_caller: list[str] = []
    real_fsync = os.fsync
    caller = threading.current_thread()

    def stuck_fsync(fd: int) -> None:
        if threading.current_thread() is caller:
            on_caller.append("fsync")
        release.wait(20.0)  # without the closer the caller waits here: the test fails
        real_fsync(fd)

    monkeypatch.setattr(os, "fsync", stuck_fsync)
    out = tmp_path / "s.mcap"
    items = flight(120)
    rec = FlightRecorder(out, RecorderConfig(split_duration_ns=300_000_000, batch_max=16))
    fed = 0
    for item in items:
        rec.record(*item)
        fed += 1
        if len(rec.stats.files) == 2:
            break
    assert len(rec.stats.files) == 2, "no rotation"
    # the rotation is done for the caller, not for the disk: piece 0 is not renamed yet
    assert not (tmp_path / "s_000.mcap").exists() and (tmp_path / "s_000.partial.mcap").exists()
    assert on_caller == []  # no fsync on the caller's thread, neither closing nor opening
    for item in items[fed:]:
        rec.record(*item)
    release.set()
    stats = rec.close()
    assert stats.partial is None and all(Path(f).is_file() for f in stats.files)
    assert not list(tmp_path.glob("*.partial*"))
    assert _wire(out) == [i[1] for i in items]  # nothing lost or repeated across the rotations


def test_a_failed_close_stops_the_recording_with_one_log_error(tmp_path: Path) -> None:
    """A full disk met by the closer (the old piece's summary) is raised to the caller at
    its next batch, as a rotation on its own thread raised it; the pieces stay readable."""

    class FullForTheCloser(io.FileIO):
        def write(self, data: object) -> int:
            if threading.current_thread().name == "piece-closer":
                raise OSError(errno.ENOSPC, "No space left on device")
            return super().write(data)  # type: ignore[arg-type]

    out = tmp_path / "s.mcap"
    rec = FlightRecorder(
        out,
        RecorderConfig(split_duration_ns=300_000_000, batch_max=16),
        sink_factory=lambda p: McapSink(stream=FullForTheCloser(p, "w+b"), compression="none"),
    )
    items = flight(200)
    with pytest.raises(LogError, match="disk full"):
        for item in items:
            rec.record(*item)
            time.sleep(0.001)  # the closer's turn
        rec.close()  # a closer not scheduled until now: close raises what it met
    rec.close()  # no second error: it was raised once
    assert rec.error is not None and rec.closed
    got = _wire(sorted(tmp_path.glob("s_*.mcap"))[0])
    assert got == [i[1] for i in items[: len(got)]] and got


def test_close_waits_for_every_piece(tmp_path: Path) -> None:
    out = tmp_path / "s.mcap"
    items = flight(400)
    rec = FlightRecorder(out, RecorderConfig(split_duration_ns=100_000_000, batch_max=8))
    for item in items:
        rec.record(*item)
    stats = rec.close()
    assert len(stats.files) >= 30 and all(Path(f).is_file() for f in stats.files)
    assert not list(tmp_path.glob("*.partial*"))
    assert _wire(out) == [i[1] for i in items]


def test_a_rotation_by_the_batches_close_processes_is_closed_before_close_returns(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The batch still waiting at close may rotate: close waited for the closer before it
    processed that batch, and a CLI exiting right after left that piece `.partial` (seen
    once in CI: `sim --record --split-duration`). The closer's fsync is slowed so that a
    close which does not wait for it always shows it."""
    items = flight(200)

    def rotations_in_close(n: int, root: Path) -> tuple[int, FlightRecorder]:
        rec = FlightRecorder(
            root / "s.mcap", RecorderConfig(split_duration_ns=300_000_000, batch_max=16)
        )
        for item in items[:n]:
            rec.record(*item)
        before = len(rec.stats.files)
        return len(rec.close().files) - before, rec

    # a flight length whose last batch rotates when close processes it
    n = next(
        k for k in range(80, 200) if rotations_in_close(k, Path(tempfile.mkdtemp(dir=tmp_path)))[0]
    )
    real_fsync = os.fsync

    def slow_closer_fsync(fd: int) -> None:
        if threading.current_thread().name == "piece-closer":
            time.sleep(0.3)
        real_fsync(fd)

    monkeypatch.setattr(os, "fsync", slow_closer_fsync)
    root = tmp_path / "slow"
    root.mkdir()
    rotated, rec = rotations_in_close(n, root)
    assert rotated == 1
    assert all(Path(f).is_file() for f in rec.stats.files) and rec.stats.partial is None
    assert not list(root.glob("*.partial*"))
    assert _wire(root / "s.mcap") == [i[1] for i in items[:n]]


def test_force_over_a_series_of_more_than_1000_pieces_leaves_none_behind(tmp_path: Path) -> None:
    for k in range(1003):  # an earlier, longer series: s_000 .. s_1002
        (tmp_path / f"s_{k:03d}.mcap").write_bytes(b"old")
    out = tmp_path / "s.mcap"
    with pytest.raises(Exception, match="exists"):
        FlightRecorder(out, RecorderConfig(split_duration_ns=1_000_000_000))
    items = flight(150)
    rec = FlightRecorder(out, RecorderConfig(split_duration_ns=1_000_000_000), force=True)
    for item in items:
        rec.record(*item)
    stats = rec.close()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(Path(f).name for f in stats.files)
    assert len(flight_files(tmp_path)) == len(stats.files)  # the folder reads as one flight
    assert _wire(tmp_path) == [i[1] for i in items]


@pytest.mark.parametrize(
    ("command", "option", "value"),
    [
        ("record", "--split-duration", "1e300"),
        ("record", "--split-size", "0.01"),
        ("sim", "--split-duration", "1e300"),
        ("sim", "--split-size", "0.05"),
    ],
)
def test_split_bounds_are_one_error_line_and_exit_2(
    tmp_path: Path, command: str, option: str, value: str
) -> None:
    out = str(tmp_path / "x.mcap")
    args = ["-o", out, "--listen", "19557"] if command == "record" else ["--record", out]
    result = CliRunner().invoke(cli, [command, *args, option, value])
    assert result.exit_code == 2, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)
    assert option in result.output and "Traceback" not in result.output
    assert not list(tmp_path.iterdir())


def _killed_series(tmp_path: Path, unclosed: int) -> Path:
    """A split recording whose last `unclosed` pieces stayed at their side names, as a
    SIGKILL leaves them (chunks written, no summary, no rename)."""
    out = tmp_path / "k" / "k.mcap"
    out.parent.mkdir()
    rec = FlightRecorder(out, RecorderConfig(split_duration_ns=500_000_000, batch_max=16))
    for item in flight(200):
        rec.record(*item)
    stats = rec.close()
    for f in stats.files[len(stats.files) - unclosed :]:
        p = Path(f)
        data = p.read_bytes()
        p.unlink()
        (p.with_name(f"{p.stem}.partial{p.suffix}")).write_bytes(data[: len(data) * 2 // 3])
    return out


@pytest.mark.parametrize("named", ["series", "folder"])
def test_recover_of_a_killed_series_recovers_its_unclosed_piece(tmp_path: Path, named: str) -> None:
    out = _killed_series(tmp_path, 1)
    last = sorted(out.parent.glob("k_*.partial.mcap"))[0]
    fixed = last.with_name(last.name.replace(".partial", ""))
    spec = str(out) if named == "series" else str(out.parent)
    result = CliRunner().invoke(cli, ["recover", spec, "-o", str(fixed)])
    assert result.exit_code == 0, result.output
    assert fixed.is_file() and fixed.name in result.output
    # again: every piece closed now, nothing to recover, one line
    again = CliRunner().invoke(cli, ["recover", spec, "-o", str(tmp_path / "x.mcap")])
    assert again.exit_code == 1 and "nothing to recover" in again.output
    assert len(again.output.strip().splitlines()) == 1


def test_recover_of_a_series_with_several_unclosed_pieces_names_each_command(
    tmp_path: Path,
) -> None:
    out = _killed_series(tmp_path, 2)
    result = CliRunner().invoke(cli, ["recover", str(out), "-o", str(tmp_path / "x.mcap")])
    assert result.exit_code == 1 and len(result.output.strip().splitlines()) == 1
    first = sorted(out.parent.glob("k_*.partial.mcap"))[0]
    assert f"airobots recover {first} -o {first.with_name(first.name.replace('.partial', ''))}" in (
        result.output
    )
    assert not (tmp_path / "x.mcap").exists()


FSYNC_S = 0.3  # a slow disk: every fsync takes this long
RESEND_NS = 250_000_000  # the ground station knocks again after this (default 30 ms)


def _udp_flight(path: Path, config: RecorderConfig) -> int:
    """A 4 s lockstep flight over UDP on 127.0.0.1, the recorder on the simulator's tap;
    returns the ground station's re-sends."""
    from airobots.codecs import DEFAULT_PORTS
    from airobots.control.gains import load_gains
    from airobots.control.station import StationCore
    from airobots.control.udp import GroundStation, GroundStationOptions
    from airobots.models.scene import load_scene
    from airobots.models.vehicle import load_vehicle
    from airobots.net import free_port_offset
    from airobots.sim.server import ServerOptions, SimServer
    from airobots.sim.simulator import Simulator

    vehicle = load_vehicle()
    ports = DEFAULT_PORTS.with_offset(free_port_offset())
    sim = Simulator(vehicle, load_scene())
    rec = FlightRecorder(path, config)
    server = SimServer(sim, ServerOptions(ports=ports, lockstep=True), packet_tap=rec)
    options = GroundStationOptions(
        ports=ports, duration_ns=4_000_000_000, resend_ns=RESEND_NS, publish_plan=False
    )
    gs = GroundStation(StationCore(vehicle, load_gains(), None), options)
    thread = server.start()
    try:
        gs.kick()
        stats = gs.run(lockstep=True)
        time.sleep(0.5)  # the station's last command reaches the simulator (and its log)
    finally:
        server.stop()
        thread.join(5.0)
        server.close()
        gs.close()
        sim.close()
        rec.close()
    return stats.resends


@pytest.mark.slow
def test_a_split_lockstep_flight_on_a_slow_disk_equals_the_unsplit_one(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every fsync takes FSYNC_S, longer than the ground station waits before it re-sends:
    only fsyncs on the simulator's loop (a chunk's, a rotation's close and rename) would
    make it re-send, and a re-sent command lands in one log and not the other."""
    from airobots.flows.diff import diff_logs

    real_fsync = os.fsync

    def slow_fsync(fd: int) -> None:
        time.sleep(FSYNC_S)
        real_fsync(fd)

    monkeypatch.setattr(os, "fsync", slow_fsync)
    whole = tmp_path / "whole.mcap"
    (tmp_path / "split").mkdir()
    split = tmp_path / "split" / "s.mcap"
    assert _udp_flight(whole, RecorderConfig(watchdog_ns=None)) == 0
    # ~230 kB: about four pieces however fast the flight goes (each close takes the closer
    # three fsyncs), small chunks that the sink would each have fsync'd
    assert _udp_flight(split, RecorderConfig(watchdog_ns=None, split_bytes=60_000)) == 0
    assert len(flight_files(tmp_path / "split")) >= 3
    # two flights: their receive times differ, every packet and field is the same
    report = diff_logs(whole, tmp_path / "split", {"log_time_s": 60.0})
    assert report.identical, [c for c in report.channels if c.differs]

"""A split recording is one flight: its pieces read back datagram for datagram as the unsplit
log, through the one reader, whichever way the set is named (pieces, folder, glob, stem)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from airobots.codecs import Wrench
from airobots.errors import LogError
from airobots.flows.diff import diff_logs
from airobots.flows.lockstep_flight import StickEvent, fly_lockstep, script_pilot
from airobots.log.flight import load_flight
from airobots.log.pieces import flight_files, series_path
from airobots.log.reader import open_log
from airobots.recorder.flight_recorder import RecorderConfig
from airobots_cli.main import cli

STICKS = (StickEvent(0.0, 8), StickEvent(0.1, 0), StickEvent(0.2, 160))


def _wire(log_spec: object) -> list[tuple[object, ...]]:
    with open_log(log_spec) as log:  # type: ignore[arg-type]
        return [
            (d.receive_time_ns, d.direction, d.packet_type, d.data, d.src, d.dst, d.valid)
            for d in log.datagrams()
        ]


@pytest.fixture(scope="module")
def flights(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("split")
    whole = fly_lockstep(root / "whole.mcap", script_pilot(STICKS), 3.0).path
    (root / "by_time").mkdir()
    (root / "by_size").mkdir()
    fly_lockstep(
        root / "by_time" / "f.mcap",
        script_pilot(STICKS),
        3.0,
        recorder_config=RecorderConfig(split_duration_ns=700_000_000),
    )
    fly_lockstep(
        root / "by_size" / "f.mcap",
        script_pilot(STICKS),
        3.0,
        recorder_config=RecorderConfig(split_bytes=40_000),
    )
    return {"whole": whole, "by_time": root / "by_time", "by_size": root / "by_size"}


@pytest.mark.parametrize("split", ["by_time", "by_size"])
def test_split_lockstep_flight_reads_back_datagram_for_datagram(
    flights: dict[str, Path], split: str
) -> None:
    folder = flights[split]
    pieces = sorted(folder.glob("f_*.mcap"))
    assert len(pieces) >= 3, pieces
    unsplit = _wire(flights["whole"])
    assert len(unsplit) > 1000
    # every piece is a complete MCAP on its own
    for piece in pieces:
        with open_log(piece, warn=None) as log:
            assert log.complete and log.message_count > 0
    # the set, named every way, is the unsplit flight: nothing lost, nothing twice
    for spec in (folder, folder / "f.mcap", str(folder / "f_*.mcap"), list(reversed(pieces))):
        assert _wire(spec) == unsplit, spec
    assert diff_logs(flights["whole"], folder).identical


def test_split_flight_loads_as_the_unsplit_one(flights: dict[str, Path]) -> None:
    a, b = load_flight(flights["whole"]), load_flight(flights["by_time"])
    assert (a.start_ns, a.end_ns) == (b.start_ns, b.end_ns)
    assert a.channels.keys() == b.channels.keys()
    for key, ch in a.channels.items():
        assert np.array_equal(ch.time_ns, b.channels[key].time_ns)
        assert np.array_equal(ch.sim_ns, b.channels[key].sim_ns)
        assert np.array_equal(ch.records, b.channels[key].records)
    assert a.attachments.keys() == b.attachments.keys()


def test_info_and_dump_of_the_set(flights: dict[str, Path]) -> None:
    runner = CliRunner()
    whole = json.loads(runner.invoke(cli, ["info", "--json", str(flights["whole"])]).output)
    result = runner.invoke(cli, ["info", "--json", str(flights["by_size"] / "f.mcap")])
    assert result.exit_code == 0, result.output
    split = json.loads(result.output)
    assert split["datagrams"] == whole["datagrams"]
    assert split["duration_s"] == whole["duration_s"]
    counts = {c["topic"]: c["count"] for c in split["channels"]}
    assert counts == {c["topic"]: c["count"] for c in whole["channels"]}
    dumped = runner.invoke(cli, ["dump", "--type", "POSE", str(flights["by_size"])])
    plain = runner.invoke(cli, ["dump", "--type", "POSE", str(flights["whole"])])
    assert dumped.exit_code == 0 and dumped.output == plain.output


def test_names_of_a_set(tmp_path: Path) -> None:
    with pytest.raises(LogError, match="no such file"):
        flight_files(tmp_path / "none.mcap")
    with pytest.raises(LogError, match="no file matches"):
        flight_files(str(tmp_path / "x_*.mcap"))
    with pytest.raises(LogError, match="is a folder"):
        flight_files(tmp_path)
    for i in range(3):
        (tmp_path / f"run_{i:03d}.mcap").write_bytes(b"")
    (tmp_path / "run_notes.mcap").write_bytes(b"")  # not a piece of run.mcap
    pieces = flight_files(tmp_path / "run.mcap")
    assert [p.name for p in pieces] == ["run_000.mcap", "run_001.mcap", "run_002.mcap"]
    assert series_path(pieces) == tmp_path / "run.mcap"
    assert flight_files([pieces[0], pieces[0], pieces[1]]) == pieces[:2]  # read once each
    result = CliRunner().invoke(cli, ["info", str(tmp_path / "nothing_*.mcap")])
    assert result.exit_code == 2 and "no file matches" in result.output
    (tmp_path / "k_000.partial.mcap").write_bytes(b"")  # killed before its first piece closed
    with pytest.raises(LogError, match=r"k_000\.partial\.mcap was never closed"):
        flight_files(tmp_path / "k.mcap")


@pytest.mark.slow
def test_sim_record_split_duration_pieces_read_as_one_flight(tmp_path: Path) -> None:
    """`airobots sim --lockstep --record F --split-duration S` over real UDP: every WRENCH
    sent and every POSE answered is in the set, once, in order."""
    import os
    import socket
    import subprocess
    import sys

    from airobots.codecs import DEFAULT_PORTS, Wrench

    # long enough in wall time for several batches (the recorder rotates when it writes one)
    steps = 2000
    offset = 20000 + (os.getpid() * 7) % 20000
    ports = DEFAULT_PORTS.with_offset(offset)
    rx = {}
    for name in ("telemetry", "mstate"):
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", getattr(ports, name)))
        sock.settimeout(20)
        rx[name] = sock
    out = tmp_path / "sim.mcap"
    airobots = str(Path(sys.executable).parent / "airobots")
    sim = subprocess.Popen(
        [
            *(airobots, "sim", "--lockstep", "--port-offset", str(offset)),
            *("--record", str(out), "--split-duration", "0.05", "--duration", str(steps / 100)),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert sim.stderr is not None
    while "simulator lockstep on" not in (line := sim.stderr.readline()):
        assert line, "the simulator ended before it listened"
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sent = []
    for k in range(steps):
        data = Wrench(0.0, 0.0, -30.0, 0.0, 0.0, 0.0, 0, k * 100).pack()
        tx.sendto(data, ("127.0.0.1", ports.vehicle))
        sent.append(data)
        rx["telemetry"].recvfrom(65535)  # POSE
        rx["telemetry"].recvfrom(65535)  # OMEGA
        rx["mstate"].recvfrom(65535)
    sim.communicate(timeout=30)
    for sock in (*rx.values(), tx):
        sock.close()
    assert sim.returncode == 0
    pieces = sorted(tmp_path.glob("sim_*.mcap"))
    assert len(pieces) >= 2 and not out.exists()
    with open_log(out) as log:
        assert [d.data for d in log.datagrams(["WRENCH"], "in")] == sent
        assert len(log.packets("POSE", "out")) == steps


def test_files_of_different_flights_are_refused_and_a_missing_piece_is_said(
    flights: dict[str, Path], tmp_path: Path
) -> None:
    pieces = sorted(flights["by_size"].glob("f_*.mcap"))
    assert len(pieces) >= 3, pieces
    mixed = tmp_path / "mixed"
    mixed.mkdir()
    for p in (flights["whole"], *pieces):
        (mixed / p.name).write_bytes(p.read_bytes())
    with pytest.raises(LogError, match="not the pieces of one recording"):
        open_log(mixed)
    res = CliRunner().invoke(cli, ["info", str(mixed)])
    assert res.exit_code != 0 and "not the pieces of one recording" in res.output
    gappy = tmp_path / "gappy"
    gappy.mkdir()
    for p in (pieces[0], *pieces[2:]):  # piece 001 lost
        (gappy / p.name).write_bytes(p.read_bytes())
    warned: list[str] = []
    with open_log(gappy, warn=warned.append) as log:
        assert log.warning is not None and "piece 001 of the recording is missing" in log.warning
    assert warned == [log.warning]
    with open_log(flights["by_size"]) as log:  # the whole series: no warning
        assert log.warning is None


def test_a_piece_never_closed_is_said_failed_and_recovered_by_the_series_name(
    flights: dict[str, Path], tmp_path: Path
) -> None:
    """A split recording killed mid-flight: its last piece is `f_NNN.partial.mcap`, cut.
    Every reading command says so (one line), `check` fails it, and `recover f.mcap` finds
    that side file; recovered beside the others under its closed name, the set is whole."""
    pieces = sorted(flights["by_size"].glob("f_*.mcap"))
    for p in pieces[:-1]:
        (tmp_path / p.name).write_bytes(p.read_bytes())
    last = pieces[-1].read_bytes()
    side = tmp_path / pieces[-1].name.replace(".mcap", ".partial.mcap")
    side.write_bytes(last[: len(last) * 2 // 3])
    name = tmp_path / "f.mcap"
    warned: list[str] = []
    with open_log(name, warn=warned.append) as log:
        assert not log.complete and log.incomplete is not None
    (line,) = warned
    assert side.name in line and "never closed" in line and "airobots recover" in line
    runner = CliRunner()
    info = runner.invoke(cli, ["info", str(name)])
    assert info.exit_code == 0 and info.output.count("never closed") == 1, info.output
    check = runner.invoke(cli, ["check", str(name)])
    assert check.exit_code == 1 and "the log is incomplete" in check.output, check.output
    closed = tmp_path / pieces[-1].name
    rec = runner.invoke(cli, ["recover", str(name), "-o", str(closed)])
    assert rec.exit_code == 0 and closed.is_file(), rec.output
    assert side.is_file()  # the input is kept
    for spec in (name, tmp_path, str(tmp_path / "f_*.mcap")):
        warned.clear()
        with open_log(spec, warn=warned.append) as log:
            assert log.complete and log.incomplete is None and not warned, (spec, warned)
            assert len(log.paths) == len(pieces)


def test_a_set_is_named_in_piece_order(flights: dict[str, Path]) -> None:
    pieces = sorted(flights["by_size"].glob("f_*.mcap"))
    with open_log(list(reversed(pieces))) as log:
        assert log.name.startswith(str(pieces[0])) and f".. {pieces[-1].name}" in log.name


def test_compare_planned_takes_a_set(flights: dict[str, Path], tmp_path: Path) -> None:
    """`compare LOG --planned SET`: a split set as the plan, named any way, is its flight."""
    runner = CliRunner()
    whole = str(flights["whole"])

    def planned(spec: str) -> dict[str, object]:
        res = runner.invoke(cli, ["compare", whole, "--planned", spec, "--json", "-q"])
        assert res.exit_code == 0, (spec, res.output)
        return dict(json.loads(res.output))

    want = planned(whole)
    folder = flights["by_size"]
    for spec in (str(folder / "f.mcap"), str(folder), str(folder / "f_*.mcap")):
        got = planned(spec)
        assert got["error_m"] == want["error_m"] and got["samples"] == want["samples"], spec
    res = runner.invoke(cli, ["compare", whole, "--planned", str(tmp_path / "none.mcap")])
    assert res.exit_code == 2 and "no such file" in res.output and "Traceback" not in res.output


def test_an_empty_piece_of_the_recording_is_not_missing(
    flights: dict[str, Path], tmp_path: Path
) -> None:
    """A piece with no message (its recorder rotated before its first batch) is there: the
    series is whole, no `piece 000 ... is missing`."""
    from airobots.log.mcap_out import McapSink

    pieces = sorted(flights["by_size"].glob("f_*.mcap"))
    with open_log(pieces[0], warn=None) as first:
        meta = first.metadata["airobots"]
    for p in pieces[1:]:
        (tmp_path / p.name).write_bytes(p.read_bytes())
    empty = McapSink(tmp_path / pieces[0].name)
    empty.add_metadata("airobots", meta)
    empty.close()
    for spec in (tmp_path, tmp_path / "f.mcap"):
        warned: list[str] = []
        with open_log(spec, warn=warned.append) as log:
            assert log.warning is None and not warned, warned
            assert log.complete and log.incomplete is None
            assert len(log.paths) == len(pieces)


def test_a_split_size_below_a_piece_header_makes_no_empty_piece(tmp_path: Path) -> None:
    """`--split-size 1e-6`: every piece holds a batch, the first too."""
    from airobots.recorder.flight_recorder import FlightRecorder

    out = tmp_path / "t.mcap"
    sent = []
    with FlightRecorder(out, RecorderConfig(split_bytes=1)) as rec:
        for k in range(20):
            pose = Wrench(0.0, 0.0, -9.8, 0.0, 0.0, 0.0, 0, k).pack()
            rec.record("in", pose, ("127.0.0.1", 5000), ("127.0.0.1", 9020), 10**9 + k * 10**7)
            sent.append(pose)
            rec.flush()
    pieces = sorted(tmp_path.glob("t_*.mcap"))
    assert len(pieces) >= 2
    for piece in pieces:
        with open_log(piece, warn=None) as log:
            assert log.message_count > 0, piece
    warned: list[str] = []
    with open_log(out, warn=warned.append) as log:
        assert [d.data for d in log.datagrams()] == sent and not warned


def test_a_piece_never_closed_reads_the_same_however_the_set_is_named(
    flights: dict[str, Path], tmp_path: Path
) -> None:
    """The name, the folder, a quoted glob, the files (a shell's glob, the side file among
    them): one flight, the closed pieces, and one warning naming the piece never closed."""
    pieces = sorted(flights["by_size"].glob("f_*.mcap"))
    for p in pieces[:-1]:
        (tmp_path / p.name).write_bytes(p.read_bytes())
    last = pieces[-1].read_bytes()
    side = tmp_path / pieces[-1].name.replace(".mcap", ".partial.mcap")
    side.write_bytes(last[: len(last) * 2 // 3])
    shell = sorted(tmp_path.glob("f_*.mcap"))
    assert side in shell
    answers = set()
    for spec in (tmp_path / "f.mcap", tmp_path, str(tmp_path / "f_*.mcap"), shell):
        warned: list[str] = []
        with open_log(spec, warn=warned.append) as log:
            answers.add((log.message_count, log.start_ns, log.end_ns, len(log.paths)))
            assert not log.complete and log.incomplete is not None
        (line,) = warned
        assert side.name in line and "never closed" in line, (spec, line)
    assert len(answers) == 1 and answers.pop()[3] == len(pieces) - 1
    with open_log(side, warn=None) as alone:  # named alone, it is read as what it is
        assert alone.message_count > 0 and not alone.complete
    only = tmp_path / "only"
    only.mkdir()
    side.rename(only / side.name)
    for spec in (only, str(only / "f_*.mcap"), only / "f.mcap"):
        with pytest.raises(LogError, match="was never closed"):
            flight_files(spec)

"""The record_cmds CLI: info, dump, recover, import, and recording errors as one red line."""

from __future__ import annotations

import csv
import errno
import io
import json
import struct

import pytest
from click.testing import CliRunner
from rec_helpers import GS, SIM, T0_NS, flight

from airobots.codecs import Wrench
from airobots.errors import LogError
from airobots.log.dump import DumpFilter
from airobots.log.mcap_out import ChunkPolicy, McapSink
from airobots.log.reader import open_log
from airobots.recorder.flight_recorder import FlightRecorder, RecorderConfig
from airobots_cli.main import cli


@pytest.fixture
def log_path(tmp_path):
    items = flight(300, frames_every=50)
    bad = bytearray(Wrench(1, 2, 3, 0, 0, 0, 0, 5).pack())
    bad[-4] ^= 0xFF
    items.append(("in", bytes(bad), GS, SIM, T0_NS + 1_500_000_000))
    # a 0.5 s hole in the telemetry: drop POSE between 1.0 s and 1.5 s
    items = [
        i
        for i in items
        if not (i[1][4:6] == b"Y\x02" and T0_NS + 1_000_000_000 < i[4] < T0_NS + 1_500_000_000)
    ]
    rec = FlightRecorder(tmp_path / "f.mcap")
    for item in sorted(items, key=lambda i: i[4]):
        rec.record(*item)
    rec.close()
    return tmp_path / "f.mcap"


def test_info_json(log_path):
    result = CliRunner().invoke(cli, ["info", str(log_path), "--json"])
    assert result.exit_code == 0, result.output
    info = json.loads(result.output)
    chans = {c["topic"]: c for c in info["channels"]}
    assert chans["/raw/in/WRENCH"]["count"] == 301
    assert chans["/raw/out/OMEGA"]["rate_hz"]["mean"] == pytest.approx(100.0, rel=1e-3)
    assert chans["/raw/out/OMEGA"]["rate_hz"]["min"] == pytest.approx(100.0, rel=1e-3)
    assert chans["/raw/out/OMEGA"]["rate_hz"]["max"] == pytest.approx(100.0, rel=1e-3)
    gaps = chans["/raw/out/POSE"]["gaps"]
    assert (
        len(gaps) == 1
        and gaps[0]["start_s"] == pytest.approx(1.0, abs=0.011)
        and gaps[0]["length_s"] == pytest.approx(0.5, abs=0.011)
    )
    assert info["rejections"] == {"bad_crc": 1}
    assert info["frames"] == {"complete": 6, "incomplete": 0}
    assert info["duration_s"] == pytest.approx(2.99, abs=0.01)
    assert info["metadata"]["airobots"]["protocol_version"] == "1.0"


def test_info_text(log_path):
    result = CliRunner().invoke(cli, ["info", str(log_path)])
    assert result.exit_code == 0
    assert "/raw/in/WRENCH" in result.output and "rejections: bad_crc=1" in result.output
    # POSE's hole, from the last pose before it (0.99 s); "gap at 1.0" matched the camera's
    # bursts of fragments once, which are judged for no gaps now
    assert "gap at 0.990 s (log time) for 0.510 s (sim time)" in result.output
    image = next(line for line in result.output.splitlines() if line.startswith("/raw/out/IMAGE"))
    assert image.split()[-1] == "-"


def test_dump_text_filters(log_path):
    result = CliRunner().invoke(
        cli,
        [
            "dump",
            str(log_path),
            "--type",
            "WRENCH,omega",
            "--direction",
            "in",
            "--start",
            "0.5",
            "--end",
            "0.6",
        ],
    )
    assert result.exit_code == 0
    lines = result.output.splitlines()
    assert len(lines) == 10 and all(" WRENCH " in ln for ln in lines)  # k = 50..59 (+1 ns each)
    assert lines[0].split()[0] == "0.500000"


def test_dump_json_one_object_a_line_in_arrival_order(log_path):
    result = CliRunner().invoke(cli, ["dump", str(log_path), "--format", "json", "--end", "0.02"])
    rows = [json.loads(ln) for ln in result.output.splitlines()]
    assert [r["type"] for r in rows[:6]] == [
        "WAYPOINTS",
        "WRENCH",
        "MINPUTS",
        "POSE",
        "OMEGA",
        "MSTATE",
    ]
    assert rows[1]["fields"]["fz_n"] == pytest.approx(-9.81)
    assert [r["time_ns"] for r in rows] == sorted(r["time_ns"] for r in rows)


def test_dump_bad_only_csv_hex(log_path):
    result = CliRunner().invoke(
        cli, ["dump", str(log_path), "--bad-only", "--format", "csv", "--hex"]
    )
    rows = list(csv.DictReader(io.StringIO(result.output)))
    assert len(rows) == 1 and rows[0]["reason"] == "bad_crc" and rows[0]["valid"] == "False"
    assert bytes.fromhex(rows[0]["hex"])[:4] == struct.pack("<I", 44)


def test_recover_cli_reports_the_loss(tmp_path, log_path):
    data = log_path.read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) // 2])
    result = CliRunner().invoke(
        cli, ["recover", str(tmp_path / "cut.mcap"), "-o", str(tmp_path / "fixed.mcap")]
    )
    assert result.exit_code == 0, result.output
    assert "recovered" in result.output and "lost the last" in result.output
    with open_log(tmp_path / "fixed.mcap") as log:
        assert log.message_count > 0


def test_errors_are_one_red_line(tmp_path):
    (tmp_path / "junk.mcap").write_bytes(b"junk")
    result = CliRunner().invoke(cli, ["info", str(tmp_path / "junk.mcap")])
    assert result.exit_code == 2 and result.output.count("\n") == 1 and "error:" in result.output
    result = CliRunner().invoke(
        cli, ["import", str(tmp_path / "junk.mcap"), "-o", str(tmp_path / "o.mcap")]
    )  # a .mcap is a ROS 2 bag to import
    assert result.exit_code == 1 and result.output.count("\n") == 1
    assert "not a readable ROS 2 bag" in result.output and not (tmp_path / "o.mcap").exists()
    (tmp_path / "junk.xyz").write_bytes(b"junk")
    result = CliRunner().invoke(
        cli, ["import", str(tmp_path / "junk.xyz"), "-o", str(tmp_path / "o.mcap")]
    )
    assert result.exit_code == 1 and "unknown extension" in result.output


def test_record_needs_something_to_capture(tmp_path):
    result = CliRunner().invoke(cli, ["record", "-o", str(tmp_path / "o.mcap")])
    assert result.exit_code != 0 and "--listen" in result.output


def test_relay_argument_parsing():
    from airobots_cli.record_cmds import parse_relay

    assert parse_relay("9020:10.0.0.2:9020") == (("127.0.0.1", 9020), ("10.0.0.2", 9020))
    assert parse_relay("0.0.0.0:9021:vehicle:9021") == (("0.0.0.0", 9021), ("vehicle", 9021))
    assert parse_relay("[::1]:9020:[::1]:9120") == (("::1", 9020), ("::1", 9120))


def test_full_disk_stops_the_recorder_and_keeps_the_file_readable(tmp_path):
    class TinyDisk(io.FileIO):
        def write(self, data):
            if self.tell() + len(data) > 60_000:
                raise OSError(errno.ENOSPC, "No space left on device")
            return super().write(data)

    path = tmp_path / "f.mcap"
    cfg = RecorderConfig(batch_max=100, chunk=ChunkPolicy(max_bytes=5000))
    rec = FlightRecorder(
        path,
        cfg,
        sink_factory=lambda p: McapSink(
            stream=TinyDisk(p, "w+b"), compression="none", policy=cfg.chunk
        ),
    )
    items = flight(2000)
    with pytest.raises(LogError, match="disk full"):
        for item in items:
            rec.record(*item)
    rec.record(*items[-1])  # after the error: ignored, no second error
    stats = rec.close()
    # a failed recording never replaces a file at its name: it stays beside it, for recover
    assert not path.exists() and stats.partial == str(tmp_path / "f.partial.mcap")
    with open_log(stats.partial, warn=None) as log:  # the summary did not fit on the full disk
        got = [d.data for d in log.datagrams()]
        assert not log.complete
    assert 0 < len(got) < len(items) and got == [i[1] for i in items[: len(got)]]


@pytest.mark.slow
def test_record_listen_takes_several_ports_after_one_flag(tmp_path):
    """`airobots record -o F --listen PORT...`, as the issue writes it, over loopback."""
    import signal
    import socket
    import subprocess
    import sys

    from airobots.net import free_udp_port

    ports = [free_udp_port(), free_udp_port()]
    out = tmp_path / "two.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-m", "airobots_cli", "record", "-o", str(out),
         "--listen", str(ports[0]), str(ports[1]), "--duration", "3"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    # wait until it says it is bound (a loaded machine takes seconds to start Python)
    assert proc.stderr is not None
    while "recording listen on" not in (line := proc.stderr.readline()):
        assert line, "the recorder ended before it listened"
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        for port in ports:
            tx.sendto(Wrench(0, 0, -1, 0, 0, 0, 0, port % 1000).pack(), ("127.0.0.1", port))
    # in the sockets now: SIGTERM ends it as its --duration (an upper bound) would, backlog
    # drained and the file closed
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    with open_log(out) as log:
        assert sorted(d.dst[1] for d in log.datagrams()) == sorted(ports)
    both = CliRunner().invoke(
        cli, ["record", "-o", str(tmp_path / "x.mcap"), "--listen", "1", "--relay", "2:h:3", "4"]
    )
    assert both.exit_code != 0 and "repeat the option" in both.output


def test_dump_unknown_type_is_one_error_line(log_path):
    result = CliRunner().invoke(cli, ["dump", str(log_path), "--type", "WRENCH,NOPE"])
    assert result.exit_code == 2  # bad input, as info, check and diff say it
    assert "unknown packet type 'NOPE'" in result.output
    assert "Traceback" not in result.output


def test_dump_end_before_start_is_one_error_line(log_path):
    result = CliRunner().invoke(cli, ["dump", str(log_path), "--start", "10", "--end", "2"])
    assert result.exit_code == 2
    assert "--end (2.0 s) is before --start (10.0 s)" in result.output
    assert "Traceback" not in result.output
    assert len(result.output.strip().splitlines()) == 1
    same = CliRunner().invoke(cli, ["dump", str(log_path), "--start", "1", "--end", "1"])
    assert same.exit_code == 0, same.output


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"start_s": 10.0, "end_s": 2.0}, r"--end \(2.0 s\) is before --start \(10.0 s\)"),
        ({"start_s": float("nan")}, "--start must be a finite time"),
        ({"end_s": float("inf")}, "--end must be a finite time"),
    ],
)
def test_dump_filter_rejects_a_bad_range(kwargs, match):
    with pytest.raises(LogError, match=match):
        DumpFilter(**kwargs)
    DumpFilter(start_s=2.0, end_s=2.0)

"""Issue 14's reproductions: no command destroys the log or capture it was given.

Each runs the real command on a copy of a log; the source's sha256 is the same
after, the error is one line, the exit code is 1.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import socket
from pathlib import Path

import pytest
from click.testing import CliRunner, Result
from test_import_optitrack import write_take
from test_rec_pcap import _payloads, ipv4, pcap

from airobots.log.reader import open_log
from airobots.outputs import OutputPolicy, prepare_output, same_file, side_path
from airobots_cli.main import cli

GOLDEN = Path(__file__).parents[1] / "golden"


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def run(args: list[str]) -> Result:
    return CliRunner().invoke(cli, [str(a) for a in args])


# a reading command's refused output or bad input is exit 2 (README, "Exit codes")
READING = {"info", "dump", "replay", "compare", "export", "check", "diff"}


def one_error_line(result: Result, *words: str, code: int = 1) -> str:
    """The one `error:` line of a failed command, holding every word; exit `code`."""
    assert result.exit_code == code, result.output
    assert isinstance(result.exception, SystemExit), result.exception  # no traceback
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    errors = [ln for ln in lines if ln.startswith("error:")]
    assert len(errors) == 1 and lines[-1] == errors[0], result.output
    for word in words:
        assert word in errors[0], errors[0]
    return errors[0]


def free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return int(port)


@pytest.fixture
def log(tmp_path: Path) -> Path:
    """A copy of a demo-like log (the hover golden flight)."""
    out = tmp_path / "same.mcap"
    shutil.copyfile(GOLDEN / "hover.mcap", out)
    return out


def _capture(tmp_path: Path) -> Path:
    frames = [(t, b"\0\0\0\2" + ipv4("127.0.0.1", "127.0.0.1", p)) for t, p in _payloads(30)]
    cap = tmp_path / "cap.pcap"
    cap.write_bytes(pcap(0, frames))
    return cap


def _take(tmp_path: Path) -> Path:
    take = tmp_path / "take.csv"
    write_take(take, [(0.01 * k, (0.0, 0.0, 0.0, 1.0), (0.0, 1000.0, 0.0)) for k in range(20)])
    return take


@pytest.mark.parametrize("make", [_capture, _take], ids=["pcap", "optitrack"])
def test_import_onto_its_source_is_refused(tmp_path: Path, make) -> None:
    src = make(tmp_path)
    before = sha(src)
    one_error_line(run(["import", src, "-o", src]), "is an input", src.name)
    assert sha(src) == before
    one_error_line(run(["import", src, "-o", src, "--force"]), "is an input")
    assert sha(src) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [src.name]  # no side file left


def test_import_through_a_symlink_or_hard_link_is_refused(tmp_path: Path) -> None:
    src = _capture(tmp_path)
    before = sha(src)
    (tmp_path / "link.mcap").symlink_to(src)
    os.link(src, tmp_path / "hard.mcap")
    for out in ("link.mcap", "hard.mcap"):
        one_error_line(run(["import", src, "-o", tmp_path / out, "--force"]), "is an input")
    assert sha(src) == before


def test_replay_save_onto_its_log_is_refused(log: Path) -> None:
    before = sha(log)
    one_error_line(run(["replay", "-q", log, "--save", log]), "is an input", code=2)
    one_error_line(run(["replay", "-q", log, "--save", log, "--force"]), "is an input", code=2)
    assert sha(log) == before


def test_record_keeps_an_existing_log_when_the_port_is_taken(log: Path) -> None:
    before = sha(log)
    taken = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    taken.bind(("127.0.0.1", 0))
    port = taken.getsockname()[1]
    try:
        # without --force an existing log is never a recording's output
        one_error_line(run(["record", "-o", log, "--listen", port]), "exists", "--force")
        # with it, the bind fails before anything touches the file
        one_error_line(run(["record", "-o", log, "--listen", port, "--force"]), "in use")
    finally:
        taken.close()
    assert sha(log) == before
    assert not side_path(log).exists()


def test_recover_onto_a_hard_link_of_its_input_is_refused(log: Path) -> None:
    before = sha(log)
    twin = log.with_name("h2.mcap")
    os.link(log, twin)
    one_error_line(run(["recover", log, "-o", twin]), "is an input")
    one_error_line(run(["recover", log, "-o", twin, "--force"]), "is an input")
    assert sha(log) == before


def test_record_onto_its_attachment_is_refused(tmp_path: Path) -> None:
    vehicle = tmp_path / "v.toml"
    vehicle.write_text("[body]\nmass_kg = 1.8\n")
    before = sha(vehicle)
    args = [
        "record",
        "-o",
        vehicle,
        "--attach",
        vehicle,
        "--listen",
        free_port(),
        "--duration",
        "0",
    ]
    one_error_line(run([*args, "--force"]), "is an input")
    assert sha(vehicle) == before


@pytest.mark.parametrize(
    "args",
    [
        ["import", "{cap}", "-o", "{out}"],
        ["recover", "{log}", "-o", "{out}"],
        ["replay", "-q", "{log}", "--save", "{out}"],
        ["dump", "{log}", "-o", "{out}"],
        ["record", "-o", "{out}", "--listen", "{port}", "--duration", "0"],
    ],
    ids=lambda a: a[0],
)
def test_an_existing_output_is_replaced_only_with_force(
    tmp_path: Path, log: Path, args: list[str]
) -> None:
    cap = _capture(tmp_path)
    out = tmp_path / "existing.mcap"
    out.write_bytes(b"precious")
    argv = [a.format(cap=cap, log=log, out=out, port=free_port()) for a in args]
    one_error_line(run(argv), "exists", "--force", code=2 if args[0] in READING else 1)
    assert out.read_bytes() == b"precious"
    result = run([*argv, "--force"])
    assert result.exit_code == 0, result.output
    assert out.read_bytes() != b"precious"
    assert not side_path(out).exists()


def test_replaced_outputs_are_complete(tmp_path: Path, log: Path) -> None:
    out = tmp_path / "fixed.mcap"
    out.write_bytes(b"old")
    assert run(["recover", log, "-o", out, "--force"]).exit_code == 0
    with open_log(out) as a, open_log(log) as b:
        assert [d.data for d in a.datagrams()] == [d.data for d in b.datagrams()]


def test_compare_plot_onto_its_log_is_refused(log: Path) -> None:
    before = sha(log)
    plan = Path(__file__).parents[2] / "airobots" / "data" / "mission" / "inspection.toml"
    compare = ["compare", "-q", log, "--planned", plan, "--plot", log]
    one_error_line(run(compare), "is an input", code=2)
    assert sha(log) == before


def test_an_import_with_no_usable_datagram_is_an_error_and_leaves_no_file(
    tmp_path: Path,
) -> None:
    src = tmp_path / "empty.pcap"
    src.write_bytes(pcap(0, []))
    out = tmp_path / "out.mcap"
    one_error_line(run(["import", src, "-o", out]), "no usable datagram", "no file written")
    assert not out.exists() and not side_path(out).exists()


def test_a_killed_recording_leaves_its_side_file_and_recover_finds_it(tmp_path: Path) -> None:
    from rec_helpers import flight

    from airobots.recorder.flight_recorder import FlightRecorder

    out = tmp_path / "flight.mcap"
    rec = FlightRecorder(out)
    for item in flight(200):
        rec.record(*item)
    rec.flush()  # what a SIGKILL leaves: the side file, chunks on disk, no summary
    assert not out.exists() and side_path(out).is_file()
    # a second recording to the same name would clobber it: refused, naming recover
    one_error_line(run(["record", "-o", out, "--listen", free_port()]), "recover", "partial")
    result = run(["recover", out, "-o", tmp_path / "fixed.mcap"])
    assert result.exit_code == 0, result.output
    assert "side file" in result.output
    with open_log(tmp_path / "fixed.mcap") as log:
        assert len(list(log.datagrams())) > 0
    rec.discard()


def test_diff_names_a_folder_as_a_folder(tmp_path: Path, log: Path) -> None:
    folder = tmp_path / "adir.mcap"
    folder.mkdir()
    result = run(["diff", folder, log])
    assert result.exit_code == 2
    assert "is a folder" in result.output and "no such file" not in result.output


def test_replay_of_an_empty_file_speaks_of_the_log(tmp_path: Path) -> None:
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    line = one_error_line(run(["replay", "-q", empty]), "empty.mcap", code=2)
    assert ".rrd" not in line
    assert not (tmp_path / "empty.rrd").exists()


def test_policy_by_identity(tmp_path: Path) -> None:
    a = tmp_path / "a.mcap"
    a.write_bytes(b"x")
    assert same_file(a, tmp_path / "." / "a.mcap")
    assert not same_file(a, tmp_path / "b.mcap")
    assert same_file(tmp_path / "new.mcap", tmp_path / "sub" / ".." / "new.mcap")
    with pytest.raises(Exception, match="is a folder"):
        OutputPolicy().check(tmp_path)
    with pytest.raises(Exception, match="does not exist"):
        OutputPolicy().check(tmp_path / "nope" / "x.mcap")
    with pytest.raises(RuntimeError), prepare_output(tmp_path / "c.mcap") as tmp:
        tmp.write_bytes(b"half")
        raise RuntimeError("killed")
    assert not (tmp_path / "c.mcap").exists() and not side_path(tmp_path / "c.mcap").exists()
    with prepare_output(a, force=True) as tmp:
        assert a.read_bytes() == b"x"  # untouched while the new one is written
        tmp.write_bytes(b"new")
    assert a.read_bytes() == b"new"


def test_disk_full_at_start_says_nothing_was_recorded_and_leaves_no_file(tmp_path: Path) -> None:
    import errno
    import io

    from airobots.errors import LogError
    from airobots.log.mcap_out import McapSink
    from airobots.recorder.flight_recorder import FlightRecorder

    class FullDisk(io.FileIO):
        def write(self, data):  # type: ignore[no-untyped-def]
            raise OSError(errno.ENOSPC, "No space left on device")

    out = tmp_path / "f.mcap"
    with pytest.raises(LogError, match="nothing was recorded") as err:
        FlightRecorder(out, sink_factory=lambda p: McapSink(stream=FullDisk(p, "w+b")))
    assert "recover" not in str(err.value)
    assert list(tmp_path.iterdir()) == []


def test_optitrack_times_past_a_log_are_one_error_line(tmp_path: Path) -> None:
    take = tmp_path / "late.csv"
    write_take(take, [(1e18, (0.0, 0.0, 0.0, 1.0), (0.0, 1000.0, 0.0))])
    before = sha(take)
    out = tmp_path / "late.mcap"
    one_error_line(run(["import", take, "-o", out]), "no usable datagram", "time_out_of_range")
    assert not out.exists() and sha(take) == before
    # some frames in range, one not: imported, the bad one counted
    write_take(
        take,
        [(0.0, (0.0, 0.0, 0.0, 1.0), (0.0, 1000.0, 0.0))] * 3 + [(1e18, (0, 0, 0, 1), (0, 0, 0))],
    )
    result = run(["import", take, "-o", out])
    assert result.exit_code == 0 and "time_out_of_range=1" in result.output, result.output


def test_optitrack_start_date_in_year_9999_is_one_error_line(tmp_path: Path) -> None:
    take = tmp_path / "y9999.csv"
    write_take(take, [(0.0, (0.0, 0.0, 0.0, 1.0), (0.0, 1000.0, 0.0))])
    take.write_text(take.read_text().replace("2024-03-05", "9999-03-05"))
    before = sha(take)
    one_error_line(
        run(["import", take, "-o", tmp_path / "y.mcap"]), "y9999.csv", "Capture Start Time", "9999"
    )
    assert sha(take) == before and not (tmp_path / "y.mcap").exists()


def test_sim_record_onto_an_existing_log_or_its_vehicle_file_is_refused(
    tmp_path: Path, log: Path
) -> None:
    before = sha(log)
    one_error_line(run(["sim", "--record", log, "--duration", "0"]), "exists", "--force")
    vehicle = tmp_path / "v.toml"
    vehicle.write_text("[body]\nmass_kg = 1.8\n")
    args = ["sim", "--vehicle", vehicle, "--record", vehicle, "--force", "--duration", "0"]
    one_error_line(run(args), "is an input")
    assert sha(log) == before and vehicle.read_text() == "[body]\nmass_kg = 1.8\n"


def test_view_save_keeps_the_frames_of_an_earlier_run(tmp_path: Path) -> None:
    frames = tmp_path / "frames"
    frames.mkdir()
    (frames / "left_000001.png").write_bytes(b"earlier")
    args = ["view", "--port", free_port(), "--save", frames, "--duration", "0"]
    one_error_line(run(args), "already holds 1 files", "--force")
    assert run([*args, "--force"]).exit_code == 0
    assert (frames / "left_000001.png").read_bytes() == b"earlier"  # no frame came


def test_dump_to_a_file(tmp_path: Path, log: Path) -> None:
    out = tmp_path / "wrench.csv"
    result = run(["dump", log, "--type", "WRENCH", "--format", "csv", "-o", out])
    assert result.exit_code == 0, result.output
    lines = out.read_text().splitlines()
    assert len(lines) == 601 and "WRENCH" in lines[1]
    one_error_line(run(["dump", log, "-o", log, "--force"]), "is an input", code=2)


def test_recover_a_side_file_into_its_own_name(tmp_path: Path) -> None:
    """The command the refusal suggests: `recover NAME.partial.mcap -o NAME.mcap`."""
    from rec_helpers import flight

    from airobots.recorder.flight_recorder import FlightRecorder

    out = tmp_path / "flight.mcap"
    rec = FlightRecorder(out)
    for item in flight(100):
        rec.record(*item)
    rec.flush()
    side = side_path(out)
    before = sha(side)
    result = run(["recover", side, "-o", out])
    assert result.exit_code == 0, result.output
    assert sha(side) == before  # the input stays until the user removes it
    with open_log(out) as log:
        assert len(list(log.datagrams())) > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["flight.mcap", "flight.partial.mcap"]
    rec.discard()


@pytest.mark.parametrize("command", ["dump", "replay"])
def test_a_device_or_pipe_is_never_renamed_over_even_with_force(
    tmp_path: Path, log: Path, command: str
) -> None:
    """`--save /dev/null --force` once replaced the machine's /dev/null with a regular file
    (the new file is renamed over the output): a FIFO stands in for the device here."""
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    args = ["dump", log, "-o", fifo] if command == "dump" else ["replay", log, "--save", fifo]
    one_error_line(run([*args, "--force"]), "not a regular file", code=2)
    assert fifo.exists() and not fifo.is_file()
    assert not list(tmp_path.glob("pipe.partial*"))
    with pytest.raises(Exception, match="not a regular file"):
        OutputPolicy.of([], force=True).check(fifo)

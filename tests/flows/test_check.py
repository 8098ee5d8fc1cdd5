"""`airobots check`: divergences found where put, bad input refused, UDP logs re-flown."""

from __future__ import annotations

import dataclasses
import threading
from pathlib import Path

import pytest
from click.testing import CliRunner
from flow_helpers import GOLDEN, copy_log, wrench_first

from airobots.codecs import DEFAULT_PORTS, Pose, decode
from airobots.control.gains import load_gains
from airobots.control.pilot import MissionPilot
from airobots.control.station import StationCore
from airobots.control.udp import GroundStation, GroundStationOptions
from airobots.flows.check import EXIT_BAD_INPUT, check_log
from airobots.log.reader import Datagram
from airobots.models.scene import load_scene
from airobots.models.vehicle import load_vehicle
from airobots.net import free_port_offset
from airobots.recorder.flight_recorder import FlightRecorder
from airobots.sim import ServerOptions, SimServer, Simulator
from airobots_cli.main import cli

HOVER = GOLDEN / "hover.mcap"


def _shift_pose(index_wanted: int, dx_m: float):  # type: ignore[no-untyped-def]
    """An edit that moves the `index_wanted`-th POSE by dx_m north; records its time."""
    seen = {"n": -1}
    hit: dict[str, float] = {}

    def edit(i: int, dg: Datagram) -> list[Datagram]:
        if dg.packet_type != "POSE":
            return [dg]
        seen["n"] += 1
        if seen["n"] != index_wanted:
            return [dg]
        p = decode(dg.data)
        assert isinstance(p, Pose)
        hit.update(t=p.timestamp * 1e-4, x=p.x_m)
        moved = dataclasses.replace(p, x_m=p.x_m + dx_m)
        return [dataclasses.replace(dg, data=moved.pack())]

    return edit, hit


@pytest.mark.parametrize("route", ["closed", "open"])
def test_a_moved_pose_is_the_first_divergence_with_both_values(tmp_path: Path, route: str) -> None:
    edit, hit = _shift_pose(300, 0.01)
    log = copy_log(HOVER, tmp_path / "moved.mcap", edit)
    report = check_log(log, route=route)
    assert report.route == route
    assert report.exit_code == 1
    d = report.first_divergence
    assert d is not None
    assert (d.channel, d.field) == ("POSE", "x_m")
    assert d.sim_time_s == pytest.approx(hit["t"])
    assert d.recorded == pytest.approx(hit["x"] + 0.01, abs=1e-6)
    assert d.reflown == pytest.approx(hit["x"], abs=1e-6)
    pose = report.channels[0]
    assert pose.max_error["position"] == pytest.approx(0.01, abs=2e-6)
    assert pose.identical == pose.compared - 1
    # the station re-flown saw the re-flown POSE, not the moved one: all else stays identical
    assert all(ch.identical == ch.compared for ch in report.channels[1:])


def test_a_small_offset_passes_within_tolerance_but_not_exact(tmp_path: Path) -> None:
    edit, _ = _shift_pose(100, 2e-4)
    log = copy_log(HOVER, tmp_path / "nudged.mcap", edit)
    runner = CliRunner()
    loose = runner.invoke(cli, ["check", str(log)])
    assert loose.exit_code == 0, loose.output
    exact = runner.invoke(cli, ["check", str(log), "--exact"])
    assert exact.exit_code == 1
    assert "first divergence: POSE at 1.01 s, x_m" in exact.output
    tight = runner.invoke(cli, ["check", str(log), "--tolerance-pos", "1e-4"])
    assert tight.exit_code == 1


def test_arrival_order_within_a_step_does_not_matter(tmp_path: Path) -> None:
    """Over UDP the lockstep server may read WRENCH before it drains EEFORCE (applied first)."""
    log = copy_log(GOLDEN / "contact.mcap", tmp_path / "swapped.mcap", reorder=wrench_first)
    report = check_log(log, exact=True)
    assert report.exit_code == 0, "\n".join(report.lines())


def test_a_log_without_its_files_flies_with_the_defaults_and_says_so(tmp_path: Path) -> None:
    log = copy_log(HOVER, tmp_path / "bare.mcap", attachments=False)
    report = check_log(log, exact=True)
    assert report.exit_code == 0  # hover was flown with the default files
    assert any("no vehicle file" in w for w in report.warnings)
    assert report.vehicle_source == "default"


def test_an_imported_log_points_at_the_open_loop_check(tmp_path: Path) -> None:
    meta = {"mode": "import", "source_format": "pcap"}
    log = copy_log(HOVER, tmp_path / "imported.mcap", metadata=meta)
    report = check_log(log, exact=True)
    assert report.exit_code == 0
    assert any("imported from pcap" in w and "--open-loop" in w for w in report.warnings)


def test_stale_gains_do_not_stop_a_re_flight_of_commands(tmp_path: Path) -> None:
    """Recorded commands need no ground station: with a gains file of an older schema the
    check falls back to the open route and says why."""
    stale = {"default.toml": b"[position]\nno_longer_a_key = 1.0\n"}
    log = copy_log(HOVER, tmp_path / "old_gains.mcap", replace_files=stale)
    report = check_log(log, exact=True)
    assert report.exit_code == 0
    assert report.route == "open" and "station files do not load" in report.route_reason
    joy = copy_log(GOLDEN / "joystick.mcap", tmp_path / "old_joy.mcap", replace_files=stale)
    report = check_log(joy)
    assert report.exit_code == EXIT_BAD_INPUT
    assert report.error is not None and "the attached default.toml" in report.error


def _only(types: set[str]):  # type: ignore[no-untyped-def]
    return lambda i, dg: [dg] if dg.packet_type in types else []


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda tmp: tmp / "missing.mcap", "cannot open"),
        (lambda tmp: _write(tmp / "junk.mcap", b"not an mcap file at all"), "MCAP"),
        (
            lambda tmp: copy_log(HOVER, tmp / "telemetry.mcap", _only({"POSE", "OMEGA"})),
            "--open-loop",
        ),
        (
            lambda tmp: copy_log(HOVER, tmp / "commands.mcap", _only({"WRENCH", "EEFORCE"})),
            "no simulator outputs",
        ),
    ],
)
def test_bad_input_exits_2_with_one_line(tmp_path: Path, make, message: str) -> None:  # type: ignore[no-untyped-def]
    path = make(tmp_path)
    assert check_log(path).exit_code == EXIT_BAD_INPUT
    result = CliRunner().invoke(cli, ["check", str(path)])
    assert result.exit_code == 2
    errors = [line for line in result.output.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and message in errors[0]


def _write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


def test_a_bad_vehicle_file_is_bad_input(tmp_path: Path) -> None:
    bad = _write(tmp_path / "bad.toml", b"[body]\nmass_kgg = 2.0\n")
    result = CliRunner().invoke(cli, ["check", str(HOVER), "--vehicle", str(bad)])
    assert result.exit_code == 2
    assert "mass_kgg" in result.output


@pytest.mark.slow
def test_a_lockstep_flight_recorded_over_udp_re_flies_exactly(tmp_path: Path) -> None:
    """The real pipeline: SimServer and GroundStation on sockets, the recorder on the sim's tap."""
    ports = DEFAULT_PORTS.with_offset(free_port_offset())
    vehicle, scene = load_vehicle(), load_scene()
    path = tmp_path / "udp.mcap"
    recorder = FlightRecorder(path)
    lock = threading.Lock()

    def tap(direction: str, data: bytes, src, dst, time_ns: int, reason=None) -> None:  # type: ignore[no-untyped-def]
        with lock:
            recorder.record(direction, data, src, dst, time_ns, reason)

    with Simulator(vehicle, scene) as sim:
        server = SimServer(sim, ServerOptions(ports=ports, lockstep=True), packet_tap=tap)
        gs = GroundStation(
            StationCore(vehicle, load_gains()),
            GroundStationOptions(ports=ports, duration_ns=2_500_000_000),
            pilot=MissionPilot(),
        )
        server.start()
        try:
            gs.kick()
            gs.run(lockstep=True)
        finally:
            server.stop()
            server.join(5.0)
            server.close()
            gs.close()
    recorder.close()
    report = check_log(path, exact=True)
    assert report.exit_code == 0, "\n".join(report.lines())
    pose = report.channels[0]
    assert pose.compared >= 240 and pose.identical == pose.compared
    # the ground station's pilot input was not on the simulator's tap: the recorded commands
    assert report.route == "open" and "no pilot input (JOYSTICK)" in report.route_reason


@pytest.mark.slow
def test_json_on_stdout_is_json_alone(tmp_path: Path) -> None:
    """PyBullet prints on the C stdout when it connects; `--json | jq` must still parse."""
    import json
    import subprocess
    import sys

    exe = Path(sys.executable).parent / "airobots"
    out = subprocess.run(
        [str(exe), "check", str(GOLDEN / "joystick.mcap"), "--json"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["reports"][0]["route"] == "closed"


def test_a_16_bit_channel_heard_late_is_matched_on_the_one_time_base(tmp_path: Path) -> None:
    """OMEGA recorded only from 7 s on (past a 16-bit wrap): its own sequence alone would put
    it 6.55 s early; anchored to POSE every sample meets its step, and exactly."""
    seen = {"pose_ts": 0}

    def late_omega(i: int, dg: Datagram) -> list[Datagram]:
        if dg.packet_type == "POSE":
            seen["pose_ts"] = decode(dg.data).timestamp  # type: ignore[attr-defined]
        if dg.packet_type == "OMEGA" and seen["pose_ts"] < 70_000:
            return []
        return [dg]

    log = copy_log(GOLDEN / "contact.mcap", tmp_path / "late_omega.mcap", late_omega)
    report = check_log(log, exact=True)
    omega = next(c for c in report.channels if c.channel == "OMEGA")
    assert omega.compared > 600 and omega.missing == 0
    assert omega.identical == omega.compared
    assert report.exit_code == 0, report.first_divergence

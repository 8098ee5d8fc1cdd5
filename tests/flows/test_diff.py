"""`airobots diff`: nothing between a log and itself, a known offset between two flights."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
from click.testing import CliRunner
from flow_helpers import GOLDEN, copy_log

from airobots.codecs import Pose, decode
from airobots.errors import LogError
from airobots.flows.diff import diff_logs, parse_tolerances
from airobots.log.reader import Datagram
from airobots_cli.main import cli

HOVER = GOLDEN / "hover.mcap"
OFFSET_M = 0.25


def _offset_down(i: int, dg: Datagram) -> list[Datagram]:
    if dg.packet_type != "POSE":
        return [dg]
    p = decode(dg.data)
    assert isinstance(p, Pose)
    return [dataclasses.replace(dg, data=dataclasses.replace(p, z_m=p.z_m + OFFSET_M).pack())]


@pytest.fixture(scope="module")
def offset_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return copy_log(HOVER, tmp_path_factory.mktemp("diff") / "offset.mcap", _offset_down)


def test_a_log_against_itself_has_no_difference() -> None:
    result = CliRunner().invoke(cli, ["diff", str(HOVER), str(HOVER)])
    assert result.exit_code == 0
    assert "no difference" in result.output


def test_a_known_offset_is_reported_as_that_offset(offset_log: Path) -> None:
    report = diff_logs(HOVER, offset_log)
    assert not report.identical
    pose = report.channel("out/POSE")
    by_name = {f.field: f for f in pose.fields}
    z = by_name["z_m"]
    assert z.max_abs == pytest.approx(OFFSET_M, abs=1e-6)
    assert z.mean == pytest.approx(OFFSET_M, abs=1e-6)
    assert z.differing == pose.count_a == 600
    assert z.first_index == 0 and z.first_time_s is not None
    assert z.b_value == pytest.approx(z.a_value + OFFSET_M, abs=1e-6)  # type: ignore[operator]
    for name in ("x_m", "y_m", "roll_rad", "pitch_rad", "yaw_rad", "timestamp", "log_time_s"):
        assert by_name[name].differing == 0 and by_name[name].max_abs == 0.0
    # every other channel is untouched
    # the end-effector, relative to the vehicle, does not see the shift
    mstate = {f.field: f for f in report.channel("out/MSTATE").fields}
    assert all(mstate[n].differing == 0 for n in ("px_m", "py_m", "pz_m"))


def test_json_and_a_tolerance_above_the_offset(offset_log: Path) -> None:
    runner = CliRunner()
    r = runner.invoke(cli, ["diff", str(HOVER), str(offset_log), "--json"])
    assert r.exit_code == 1
    payload = json.loads(r.output)
    assert payload["identical"] is False
    pose = next(c for c in payload["channels"] if c["channel"] == "out/POSE")
    z = next(f for f in pose["fields"] if f["field"] == "z_m")
    assert z["max_abs"] == pytest.approx(OFFSET_M, abs=1e-6)
    text = runner.invoke(cli, ["diff", str(HOVER), str(offset_log)])
    assert "out/POSE" in text.output and "z_m: max |B-A| 0.25" in text.output
    ok = runner.invoke(cli, ["diff", str(HOVER), str(offset_log), "--tolerance", "z_m=0.3"])
    assert ok.exit_code == 0, ok.output
    scoped = runner.invoke(
        cli, ["diff", str(HOVER), str(offset_log), "--tolerance", "out/POSE:z_m=0.3"]
    )
    assert scoped.exit_code == 0
    under = runner.invoke(cli, ["diff", str(HOVER), str(offset_log), "--tolerance", "0.2"])
    assert under.exit_code == 1


def test_missing_packets_show_as_counts(tmp_path: Path) -> None:
    seen = {"n": 0}

    def drop_last_omegas(i: int, dg: Datagram) -> list[Datagram]:
        if dg.packet_type == "OMEGA":
            seen["n"] += 1
            if seen["n"] > 590:
                return []
        return [dg]

    short = copy_log(HOVER, tmp_path / "short.mcap", drop_last_omegas)
    omega = diff_logs(HOVER, short).channel("out/OMEGA")
    assert (omega.count_a, omega.count_b) == (600, 590)
    assert omega.differs and all(f.differing == 0 for f in omega.fields)


def test_tolerance_parsing() -> None:
    assert parse_tolerances(("x_m=0.1", "out/POSE:z_m=2", "0.5")) == (
        {"x_m": 0.1, "out/POSE:z_m": 2.0},
        0.5,
    )
    with pytest.raises(LogError, match="FIELD=VALUE"):
        parse_tolerances(("x_m=big",))
    r = CliRunner().invoke(cli, ["diff", str(HOVER), "nope.mcap"])
    assert r.exit_code == 2 and "nope.mcap" in r.output


def test_two_flights_from_starts_half_a_metre_apart_differ_by_that(tmp_path: Path) -> None:
    """The same joypad flight from x = 0 and x = 0.5 m: the poses differ by 0.5 m north."""
    from airobots.flows.lockstep_flight import StickEvent, fly_lockstep, script_pilot

    sticks = (StickEvent(0.0, 8), StickEvent(0.1, 0), StickEvent(0.2, 160))
    shifted = tmp_path / "shifted.toml"
    shifted.write_text("[start]\nposition_ned_m = [0.5, 0.0, 0.0]\n", encoding="utf-8")
    a = fly_lockstep(tmp_path / "a.mcap", script_pilot(sticks), 2.0).path
    b = fly_lockstep(
        tmp_path / "b.mcap", script_pilot(sticks), 2.0, files={"vehicle": shifted}
    ).path
    # rounding differs with the position, so allow a millimetre of drift apart from the offset
    report = diff_logs(a, b, {"x_m": 0.0}, default_tolerance=1e-3)
    pose = {f.field: f for f in report.channel("out/POSE").fields}
    assert pose["x_m"].mean == pytest.approx(0.5, abs=1e-3)
    assert pose["x_m"].max_abs == pytest.approx(0.5, abs=1e-3)
    assert pose["x_m"].differing == 200
    for name in ("y_m", "z_m", "timestamp", "log_time_s"):
        assert pose[name].differing == 0
    # the end-effector, relative to the vehicle, does not see the shift
    mstate = {f.field: f for f in report.channel("out/MSTATE").fields}
    assert all(mstate[n].differing == 0 for n in ("px_m", "py_m", "pz_m"))

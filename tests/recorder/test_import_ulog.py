"""PX4 ULog import: the real flights of ../shared/data against what `ulog_info` says."""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from airobots.codecs import PacketType
from airobots.log.reader import open_log
from airobots.recorder.importers import import_file
from airobots.recorder.importers.ulog import euler_zyx_from_quat_wxyz, project_to_local
from airobots_cli.main import cli

ULOG_INFO = Path(sys.executable).with_name("ulog_info")
LOGS = ("sample_log_small.ulg", "sample.ulg")


def ulog_info(path: Path) -> tuple[int, dict[str, int]]:
    """(duration in whole s, data points of each multi_id 0 topic) as `ulog_info` prints them."""
    out = subprocess.run([str(ULOG_INFO), str(path)], capture_output=True, text=True, check=True)
    h, m, s = re.search(r"duration: (\d+):(\d\d):(\d\d)", out.stdout).groups()  # type: ignore[union-attr]
    counts = {
        name: int(n)
        for name, n in re.findall(r"^ (\w+) \(0, \d+\)\s+(\d+)\s+\d+$", out.stdout, re.MULTILINE)
    }
    return int(h) * 3600 + int(m) * 60 + int(s), counts


@pytest.mark.parametrize("name", LOGS)
def test_real_px4_log_imports_with_ulog_info_durations_and_counts(
    shared_data: Path, tmp_path: Path, name: str
) -> None:
    src = shared_data / name
    duration_s, counts = ulog_info(src)
    out = tmp_path / "flight.mcap"
    report, _ = import_file(src, out)
    assert report.format == "ulog"
    assert report.frames_read == counts["vehicle_local_position"]
    with open_log(out) as log:
        # the log spans the ULog exactly: its start and end events are its first and last stamps
        assert int(log.duration_s) == duration_s
        pose = log.packets(PacketType.POSE)
        assert len(pose) == counts["vehicle_local_position"] - report.skipped.get(
            "invalid_position", 0
        )
        assert len(pose) > 600
        assert "planned_attitude.csv" in log.attachments  # both logs have attitude setpoints
        rows = log.attachments["planned_attitude.csv"].data.decode().strip().splitlines()
        assert len(rows) - 1 == counts["vehicle_attitude_setpoint"]
        names = [e.message for e in log.events()]
        assert names[0].startswith("ULog start") and names[-1].startswith("ULog end")


def test_first_pose_is_the_first_local_position_with_its_attitude(
    shared_data: Path, tmp_path: Path
) -> None:
    from pyulog import ULog

    src = shared_data / "sample.ulg"
    ulog = ULog(str(src), ["vehicle_local_position", "vehicle_attitude"])
    lp = next(d for d in ulog.data_list if d.name == "vehicle_local_position").data
    att = next(d for d in ulog.data_list if d.name == "vehicle_attitude").data
    out = tmp_path / "flight.mcap"
    import_file(src, out)
    with open_log(out) as log:
        pose = log.packets(PacketType.POSE)
    assert pose.time_ns[0] == int(lp["timestamp"][0]) * 1000
    r = pose.records[0]
    assert (r["x_m"], r["y_m"], r["z_m"]) == pytest.approx(
        (lp["x"][0], lp["y"][0], lp["z"][0]), abs=1e-6
    )
    k = int(np.argmin(np.abs(att["timestamp"].astype(np.int64) - int(lp["timestamp"][0]))))
    w, x, y, z = (float(att[f"q[{i}]"][k]) for i in range(4))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    assert r["yaw_rad"] == pytest.approx(yaw, abs=1e-6)


def test_quaternion_to_euler_by_hand() -> None:
    half = math.radians(30) / 2
    # 30 deg about z, then separately 30 deg about x
    e = euler_zyx_from_quat_wxyz(
        [[math.cos(half), 0, 0, math.sin(half)], [math.cos(half), math.sin(half), 0, 0]]
    )
    np.testing.assert_allclose(e[0], [0, 0, math.radians(30)], atol=1e-12)
    np.testing.assert_allclose(e[1], [math.radians(30), 0, 0], atol=1e-12)


def test_projection_of_small_offsets() -> None:
    # 1e-4 deg of latitude is 2 pi R / 360 * 1e-4 m north; longitude shrinks by cos(lat)
    north, east = project_to_local([47.0001, 47.0], [8.0, 8.0001], 47.0, 8.0)
    metre = 2 * math.pi * 6_371_000.0 / 360 * 1e-4
    assert north[0] == pytest.approx(metre, rel=1e-6) and east[0] == pytest.approx(0, abs=1e-6)
    assert east[1] == pytest.approx(metre * math.cos(math.radians(47)), rel=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("name", LOGS)
def test_real_px4_log_replays_and_compares(shared_data: Path, tmp_path: Path, name: str) -> None:
    runner = CliRunner()
    mcap = tmp_path / "flight.mcap"
    rrd = tmp_path / "flight.rrd"
    res = runner.invoke(cli, ["import", str(shared_data / name), "-o", str(mcap)])
    assert res.exit_code == 0, res.output
    res = runner.invoke(cli, ["replay", str(mcap), "--save", str(rrd), "-q"])
    assert res.exit_code == 0, res.output
    verify = subprocess.run(
        [str(Path(sys.executable).with_name("rerun")), "rrd", "verify", str(rrd)],
        capture_output=True,
        text=True,
    )
    assert verify.returncode == 0, verify.stderr
    res = runner.invoke(cli, ["compare", str(mcap), "--json", "-q"])
    assert res.exit_code == 0, res.output
    import json

    report = json.loads(res.output)
    _, counts = ulog_info(shared_data / name)
    assert report["samples"] == counts["vehicle_local_position"]
    assert report["attitude_rms_rad"] is not None


def test_import_and_info_say_the_same_log_time(shared_data: Path, tmp_path: Path) -> None:
    """Log time is when datagrams were received: the POSE span, not the ULog's start and
    end events (1174 s apart in this file); `info` puts the sim-time gap of the raw POSE on
    every topic of it."""
    out = tmp_path / "px4s.mcap"
    imported = CliRunner().invoke(
        cli, ["import", str(shared_data / "sample_log_small.ulg"), "-o", str(out)]
    )
    assert imported.exit_code == 0, imported.output
    [said] = re.findall(r"([\d.]+) s of log time", imported.output)
    info = CliRunner().invoke(cli, ["info", str(out)])
    assert info.exit_code == 0, info.output
    assert info.output.startswith(f"{out}: {said} s of log time")
    rows = {r.split()[0]: r.split()[-1] for r in info.output.splitlines() if r.startswith("/")}
    gaps = {rows[t] for t in ("/raw/out/POSE", "/airobots/POSE", "/tf", "/vehicle/pose")}
    assert gaps == {"1"}

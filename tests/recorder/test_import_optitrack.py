"""OptiTrack Motive CSV (format 1.2x) import: small exports built here, values worked by hand."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from airobots.codecs import PacketType
from airobots.errors import LogError
from airobots.log.reader import open_log
from airobots.recorder.flight_recorder import FlightRecorder
from airobots.recorder.importers import import_file
from airobots.recorder.importers.optitrack import import_optitrack, read_take

INFO = (
    "Format Version,1.23,Take Name,hover,Take Notes,,Capture Frame Rate,120.000000,"
    "Export Frame Rate,100.000000,Capture Start Time,2024-03-05 02.10.20.500 PM,"
    "Capture Start Frame,0,Total Frames in Take,{n},Total Exported Frames,{n},"
    "Rotation Type,{rot},Length Units,{units},Coordinate Space,Global"
)


def _quat_about_y(deg: float) -> tuple[float, float, float, float]:
    h = math.radians(deg) / 2
    return (0.0, math.sin(h), 0.0, math.cos(h))


def write_take(
    path: Path,
    rows: list[tuple[float, tuple[float, ...], tuple[float, float, float] | None]],
    bodies: tuple[str, ...] = ("dfmav",),
    rot: str = "Quaternion",
    units: str = "Millimeters",
) -> None:
    """A Motive export: every body gets the same rows; None positions are untracked frames."""
    nrot = 4 if rot == "Quaternion" else 3
    rot_axes = ["X", "Y", "Z", "W"][:nrot]
    per_body = nrot + 4  # rotation, position, mean marker error
    lines = [INFO.format(n=len(rows), rot=rot, units=units), ""]
    lines.append(",Type," + ",".join(["Rigid Body"] * per_body * len(bodies) + ["Marker"] * 3))
    lines.append(",Name," + ",".join([b for b in bodies for _ in range(per_body)] + ["loose"] * 3))
    lines.append(
        ",ID,"
        + ",".join([str(i + 1) for i in range(len(bodies)) for _ in range(per_body)] + ["9"] * 3)
    )
    lines.append(
        ",,"
        + ",".join((["Rotation"] * nrot + ["Position"] * 3 + ["Mean Marker Error"]) * len(bodies))
        + ",Position,Position,Position"
    )
    lines.append(
        "Frame,Time (Seconds)," + ",".join([*rot_axes, "X", "Y", "Z", ""] * len(bodies)) + ",X,Y,Z"
    )
    for frame, (t, r, p) in enumerate(rows):
        cells: list[str] = []
        for _ in bodies:
            if p is None:
                cells += [""] * per_body
            else:
                cells += [f"{v:.9f}" for v in (*r, *p)] + ["0.0002"]
        lines.append(f"{frame},{t:.6f}," + ",".join(cells) + ",1,2,3")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _poses(path: Path) -> tuple[list[int], list[tuple[float, ...]]]:
    with open_log(path) as log:
        pose = log.packets(PacketType.POSE)
    fields = ("x_m", "y_m", "z_m", "roll_rad", "pitch_rad", "yaw_rad")
    return pose.time_ns.tolist(), [tuple(float(r[f]) for f in fields) for r in pose.records]


def test_axes_units_yaw_and_untracked_frames(tmp_path: Path) -> None:
    take = tmp_path / "take.csv"
    write_take(
        take,
        [
            (0.00, _quat_about_y(0.0), (1000.0, 2000.0, 3000.0)),
            (0.01, _quat_about_y(30.0), (1000.0, 2000.0, 3010.0)),
            (0.02, _quat_about_y(30.0), None),  # marker occlusion: no rigid body solution
            (0.03, _quat_about_y(-90.0), (0.0, 500.0, 0.0)),
        ],
    )
    report, _ = import_file(take, tmp_path / "take.mcap")
    assert report.frames_read == 4 and report.datagrams == 3
    assert report.skipped == {"untracked": 1}
    times, poses = _poses(tmp_path / "take.mcap")
    # 2024-03-05 14:10:20.5 UTC
    start = 1709647820_500_000_000
    assert times == [start, start + 10_000_000, start + 30_000_000]
    # y-up Motive (x, y, z) mm -> NED (x, z, -y) m
    assert poses[0][:3] == pytest.approx((1.0, 3.0, -2.0), abs=1e-6)
    assert poses[1][:3] == pytest.approx((1.0, 3.01, -2.0), abs=1e-6)
    assert poses[2][:3] == pytest.approx((0.0, 0.0, -0.5), abs=1e-6)
    # +30 deg about Motive's up axis turns the nose from north towards west: yaw -30 deg NED
    assert poses[0][3:] == pytest.approx((0.0, 0.0, 0.0), abs=1e-6)
    assert poses[1][3:] == pytest.approx((0.0, 0.0, math.radians(-30)), abs=1e-6)
    assert poses[2][5] == pytest.approx(math.radians(90), abs=1e-6)


def test_euler_export_in_metres(tmp_path: Path) -> None:
    take = tmp_path / "euler.csv"
    write_take(take, [(0.0, (0.0, 45.0, 0.0), (0.5, 1.0, -0.25))], rot="XYZ", units="Meters")
    import_file(take, tmp_path / "euler.mcap")
    _, poses = _poses(tmp_path / "euler.mcap")
    assert poses[0] == pytest.approx((0.5, -0.25, -1.0, 0.0, 0.0, math.radians(-45)), abs=1e-6)


def test_z_up_axes(tmp_path: Path) -> None:
    take = tmp_path / "zup.csv"
    # z up: 30 deg about +z (the up axis) is again -30 deg of NED yaw; (x, y, z) -> (x, -y, -z)
    h = math.radians(30) / 2
    write_take(take, [(0.0, (0.0, 0.0, math.sin(h), math.cos(h)), (100.0, 200.0, 300.0))])
    with FlightRecorder(tmp_path / "zup.mcap") as rec:
        import_optitrack(take, rec, up_axis="z")
    _, poses = _poses(tmp_path / "zup.mcap")
    assert poses[0] == pytest.approx((0.1, -0.2, -0.3, 0.0, 0.0, math.radians(-30)), abs=1e-6)


def test_choosing_among_rigid_bodies(tmp_path: Path) -> None:
    take = tmp_path / "two.csv"
    write_take(take, [(0.0, _quat_about_y(0.0), (0.0, 1000.0, 0.0))], bodies=("dfmav", "wall"))
    with pytest.raises(LogError, match=r"2 rigid bodies \(dfmav, wall\); choose one"):
        import_file(take, tmp_path / "x.mcap")
    assert read_take(take, "wall").name == "wall"
    with pytest.raises(LogError, match="no rigid body 'arm'"):
        read_take(take, "arm")


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("Frame,Time\n0,0\n", "not a Motive CSV export"),
        ("Format Version,1.10\n\nFrame,Time (Seconds)\n", "format 1.10 is not supported"),
        ("Format Version,1.23\n\n,,\nFrame,Time (Seconds)\n", "missing the 'Type' and 'Name'"),
    ],
)
def test_malformed_exports(tmp_path: Path, text: str, match: str) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text(text, encoding="utf-8")
    with pytest.raises(LogError, match=match):
        read_take(bad)


def test_cli_picks_the_rigid_body(tmp_path: Path) -> None:
    from click.testing import CliRunner

    from airobots_cli.main import cli

    take = tmp_path / "two.csv"
    write_take(take, [(0.0, _quat_about_y(0.0), (0.0, 1000.0, 0.0))], bodies=("dfmav", "wall"))
    out = tmp_path / "two.mcap"
    runner = CliRunner()
    res = runner.invoke(cli, ["import", str(take), "-o", str(out)])
    assert res.exit_code == 1 and "choose one" in res.output
    res = runner.invoke(cli, ["import", str(take), "-o", str(out), "--rigid-body", "wall"])
    assert res.exit_code == 0, res.output
    _, poses = _poses(out)
    assert poses[0][:3] == pytest.approx((0.0, 0.0, -1.0), abs=1e-6)

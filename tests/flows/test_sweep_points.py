"""Sweep keys, values, grids and zips, the checks before anything flies, one point flown."""

from __future__ import annotations

import csv
import io
import json
import socket
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

from airobots.codecs import PacketType
from airobots.errors import ConfigError
from airobots.flows import sweep
from airobots.flows.cluster import Session, TaskRun
from airobots.flows.sweep import PointTask, fly_point, results_csv
from airobots.flows.sweep_points import Axis, parse_set, point_files, sweep_points
from airobots.log import layout
from airobots.log.flight import load_flight
from airobots.viewers.compare import phases


def test_values_and_ranges() -> None:
    a = parse_set("body.mass_kg=1.8,2,2.25")
    assert (a.role, a.key, a.values) == ("vehicle", "body.mass_kg", (1.8, 2, 2.25))
    r = parse_set("body.mass_kg=1:2:5")
    assert r.values == pytest.approx((1.0, 1.25, 1.5, 1.75, 2.0))
    assert parse_set("body.mass_kg=3:4:1").values == (3.0,)


def test_keys_resolve_to_the_vehicle_first_then_the_gains() -> None:
    # both files have a [manipulator] table
    assert parse_set("manipulator.ee_mass_kg=0.1").role == "vehicle"
    g = parse_set("manipulator.position_wn_rad_s=5,6")
    assert (g.role, g.key, g.name) == ("gains", "manipulator.position_wn_rad_s", "gains." + g.key)
    assert parse_set("gains.position.horizontal_wn_rad_s=1").role == "gains"
    assert parse_set("vehicle.body.mass_kg=2").key == "body.mass_kg"


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("body.mas_kg=1,2", r"unknown sweep key 'body.mas_kg'"),
        ("gains.body.mass_kg=1", r"unknown sweep key 'gains.body.mass_kg'"),
        ("body=1", r"'body' is not a number"),
        ("body.inertia_kg_m2=1", r"not a number \(a table or a vector\)"),
        ("body.mass_kg=1,heavy", r"'heavy' is not a number"),
        ("body.mass_kg=nan", r"not a finite number"),
        ("body.mass_kg", r"KEY=V1,V2"),
        ("body.mass_kg=1:2", r"START:STOP:COUNT"),
        ("body.mass_kg=1:2:0", r"COUNT must be an integer"),
        ("body.mass_kg=1:2:2.5", r"COUNT must be an integer"),
    ],
)
def test_bad_sets_are_named(text: str, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        parse_set(text)


def test_grid_and_zip() -> None:
    m = Axis("vehicle", "body.mass_kg", (1.8, 2.0))
    e = Axis("vehicle", "manipulator.ee_mass_kg", (0.1, 0.2))
    grid = sweep_points([m, e])
    assert [p.params for p in grid] == [
        (("body.mass_kg", 1.8), ("manipulator.ee_mass_kg", 0.1)),
        (("body.mass_kg", 1.8), ("manipulator.ee_mass_kg", 0.2)),
        (("body.mass_kg", 2.0), ("manipulator.ee_mass_kg", 0.1)),
        (("body.mass_kg", 2.0), ("manipulator.ee_mass_kg", 0.2)),
    ]
    assert [p.index for p in grid] == [0, 1, 2, 3]
    zipped = sweep_points([m, e], zip_axes=True)
    assert [dict(p.params) for p in zipped] == [
        {"body.mass_kg": 1.8, "manipulator.ee_mass_kg": 0.1},
        {"body.mass_kg": 2.0, "manipulator.ee_mass_kg": 0.2},
    ]
    with pytest.raises(ConfigError, match="same number of values"):
        sweep_points([m, Axis("vehicle", "manipulator.ee_mass_kg", (0.1,))], zip_axes=True)
    with pytest.raises(ConfigError, match="swept twice"):
        sweep_points([m, m])
    with pytest.raises(ConfigError, match="nothing to sweep"):
        sweep_points([])


def test_point_files_carry_the_overrides() -> None:
    axes = [parse_set("body.mass_kg=2.5"), parse_set("gains.position.vertical_zeta=0.9")]
    (point,) = sweep_points(axes)
    files = point_files(point, axes)
    assert "mass_kg = 2.5" in files.vehicle_toml
    assert "vertical_zeta = 0.9" in files.gains_toml


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("body.mass_kg=2,-1", r"sweep point 1 \(body.mass_kg=-1\): 'body.mass_kg' .* > 0"),
        (
            "body.mass_kg=40",
            r"sweep point 0 .*'body.mass_kg' .* out of range.* hover thrust .* aero.thrust_max_n",
        ),
        ("gains.position.vertical_zeta=-0.5", r"'position.vertical_zeta' in the sweep overrides"),
    ],
)
def test_values_out_of_range_are_named(text: str, match: str) -> None:
    axes = [parse_set(text)]
    with pytest.raises(ConfigError, match=match):
        for point in sweep_points(axes):
            point_files(point, axes)


def test_every_task_carries_the_drivers_command_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    argv = ["/usr/bin/airobots", "sweep", "--set", "body.mass_kg=1.9,2.0", "--out", "sw"]
    monkeypatch.setattr(sys, "argv", argv)
    cfg = sweep.SweepConfig((parse_set("body.mass_kg=1.9,2.0"),), tmp_path / "sw")
    _, tasks = sweep.plan_tasks(cfg)
    assert [t.command_line for t in tasks] == [
        "airobots sweep --set body.mass_kg=1.9,2.0 --out sw"
    ] * 2


def test_csv_rows_match_the_columns() -> None:
    axes = [parse_set("body.mass_kg=2")]
    row = {"index": 0, "body.mass_kg": 2.0, "cross_track_max_m": 0.1, "passed": None}
    rows = list(csv.DictReader(io.StringIO(results_csv([row], axes).decode())))
    assert rows[0]["body.mass_kg"] == "2.0" and rows[0]["passed"] == ""
    assert list(rows[0])[:3] == ["index", "body.mass_kg", "cross_track_max_m"]


def _sweep(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "airobots_cli", "sweep", *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--set", "body.mas_kg=1,2"], "unknown sweep key 'body.mas_kg'"),
        (["--set", "body.mass_kg=2,0"], "'body.mass_kg' in overrides must be > 0.0, got 0"),
        (["--set", "body.mass_kg=2", "--mission", "/nonexistent.toml"], "nonexistent.toml"),
    ],
)
def test_cli_bad_sweep_is_one_line_before_anything_flies(
    tmp_path: Path, args: list[str], match: str
) -> None:
    out = tmp_path / "sweep"
    result = _sweep(*args, "--out", str(out))
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and match in lines[0], result.stderr
    assert "Traceback" not in result.stderr
    assert not out.exists()  # nothing flew, nothing was written


def test_cli_refuses_a_directory_holding_a_sweep(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    out.mkdir()
    (out / "results.json").write_text("{}\n")
    result = _sweep("--set", "body.mass_kg=2", "--out", str(out))
    assert result.returncode == 2
    assert "already holds a sweep (results.json); give --force" in result.stderr
    assert (out / "results.json").read_text() == "{}\n"
    file_out = tmp_path / "file"
    file_out.write_text("x")
    result = _sweep("--set", "body.mass_kg=2", "--out", str(file_out))
    assert result.returncode == 2 and "is not a directory" in result.stderr


def test_cli_names_an_address_where_no_cluster_listens(tmp_path: Path) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # closed again: nothing listens there
    out = tmp_path / "sweep"
    result = _sweep(
        "--set", "body.mass_kg=2", "--out", str(out), "--ray-address", f"127.0.0.1:{port}"
    )
    assert result.returncode == 2
    assert result.stderr.strip() == (
        f"error: no Ray cluster at 127.0.0.1:{port}: Connection refused "
        "(is `ray start --head` running?)"
    )
    assert not out.exists()


CONTACT_SCENE = """\
[[box]]
name = "mockup_wall"
size_m = [0.1, 2.0, 2.5]
center_ned_m = [1.05, 0.0, -1.25]
yaw_rad = 0.0
friction = 0.3
texture = "mockup"
rgba = [0.75, 0.72, 0.68, 1.0]
"""

CONTACT_MISSION = """\
name = "sweep contact"
cruise_speed_mps = 0.5
climb_speed_mps = 0.5
descent_speed_mps = 0.3
takeoff_altitude_m = 0.8
land = false

[[step]]
kind = "contact"
wall_point_ned_m = [1.0, 0.0, -1.0]
normal_ned = [-1.0, 0.0, 0.0]
force_n = 1.5
slide_ned_m = [0.0, 0.2, 0.0]
slide_speed_mps = 0.1
dwell_s = 0.5
retract_m = 0.2
"""


@pytest.mark.slow
def test_a_contact_point_reports_the_slide_force_and_logs_its_phases() -> None:
    axes = [parse_set("manipulator.ee_mass_kg=0.08")]
    (point,) = sweep_points(axes)
    files = point_files(point, axes)
    task = PointTask(
        0, point.params, files.vehicle_toml, files.gains_toml, CONTACT_MISSION,
        CONTACT_SCENE, "cinputs", 0.5, "airobots sweep --set manipulator.ee_mass_kg=0.08",
    )  # fmt: skip
    result = fly_point(task)
    row = result.row
    assert row["mission_done"] and row["error"] is None and row["passed"] is True
    # the station holds 1.5 N on the wall while sliding
    assert row["slide_force_mean_n"] == pytest.approx(1.5, abs=0.3)
    assert 0.0 < row["slide_force_std_n"] < 0.5
    assert row["manipulator.ee_mass_kg"] == 0.08
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "point.mcap"
        log.write_bytes(result.log)
        flight = load_flight(log, images=False)
        assert "slide" in phases(flight)[1]
        # the driver's command, not the worker's (Ray's default_worker.py)
        meta = flight.metadata[layout.METADATA_NAME]
        assert meta["command_line"] == task.command_line and meta["sweep_point"] == "0"
        assert flight.channel(PacketType.CINPUTS) is not None


@pytest.mark.slow
def test_the_default_point_flies_to_engine_off_as_the_demo_does(demo_flight: Path) -> None:
    # a point used to stop 0.5 s after the mission's end, in the air, and call it done
    from airobots.models.mission import DEFAULT_MISSION_PATH
    from airobots.models.scene import load_scene, scene_to_toml
    from airobots.models.vehicle import load_vehicle

    mass_kg = load_vehicle().body.mass_kg
    axes = [parse_set(f"body.mass_kg={mass_kg!r}")]
    (point,) = sweep_points(axes)
    files = point_files(point, axes)
    mission = DEFAULT_MISSION_PATH.read_text(encoding="utf-8")
    task = PointTask(
        0, point.params, files.vehicle_toml, files.gains_toml, mission,
        scene_to_toml(load_scene()), "wrench", None,
    )  # fmt: skip
    row = fly_point(task).row
    # the session's demo flight (tests/conftest.py), its summary as written
    demo = json.loads((demo_flight / "summary.json").read_text(encoding="utf-8"))
    assert row["mission_done"] and row["final_mode"] == "engine_off"
    assert row["sim_time_s"] == pytest.approx(demo["sim_time_s"], abs=0.05)
    assert row["flight_time_s"] == pytest.approx(demo["flight_time_s"], abs=0.05)


def test_cli_workers_reach_the_ray_session_and_the_summary(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """`--workers 2` asks for a local cluster of 2 (tests/flows/test_sweep_ray.py starts Ray
    for 1 worker and for a 2-CPU cluster only); the summary says the session's CPUs."""
    asked: list[tuple[int, str | None]] = []

    @contextmanager
    def session(workers: int, address: str | None) -> Iterator[Session]:
        asked.append((workers, address))
        yield Session(None, workers)

    def no_points(fn: Any, tasks: Any, on_result: Any, **_: Any) -> TaskRun:
        return TaskRun()

    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    monkeypatch.setattr(sweep, "ray_session", session)
    monkeypatch.setattr(sweep, "run_tasks", no_points)
    out = tmp_path / "w2"
    from airobots_cli.sweep_cmd import command

    result = CliRunner().invoke(
        command, ["--set", "body.mass_kg=1.9,2.0", "--out", str(out), "--workers", "2"]
    )
    assert asked == [(2, None)], result.output
    assert "on 2 CPU(s)" in result.output

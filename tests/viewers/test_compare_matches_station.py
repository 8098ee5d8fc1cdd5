"""`compare` on flights of the real ground station: the path the station planned, and the
figures the demo summary prints."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from airobots.control.sequencer import expand_mission, planned_path
from airobots.log.flight import load_flight
from airobots.models import trajectory as tr
from airobots.models.mission import load_mission
from airobots.viewers.compare import compare_flight, flown_positions
from airobots.viewers.plan import load_plan
from airobots_cli.main import cli


@pytest.mark.parametrize("name", ["contact", "waypoints"])
def test_mission_plan_and_figures_match_the_station(
    golden_dir: Path, tmp_path: Path, name: str
) -> None:
    flight = load_flight(golden_dir / f"{name}.mcap", images=False)
    plan = load_plan(flight)
    assert plan is not None and plan.source.startswith("mission")
    mission_file = next(n for n in flight.attachments if n.endswith("mission.toml"))
    (tmp_path / "mission.toml").write_bytes(flight.attachments[mission_file])
    mission = load_mission(tmp_path / "mission.toml")
    gains_file = next(n for n, b in flight.attachments.items() if b"approach_gap_m" in b)
    gap_m = tomllib.loads(flight.attachments[gains_file].decode())["manipulator"]["approach_gap_m"]
    m = flight.vehicle().manipulator
    tip = np.asarray(m.mount_frd_m) + np.asarray(m.home_base_m) + np.array([m.ee_radius_m, 0, 0])
    _, pos = flown_positions(flight)
    station_path = planned_path(
        expand_mission(mission, tip, gap_m),
        pos[0],
        mission.takeoff_altitude_m,
        mission.land,
    )
    np.testing.assert_allclose(plan.pos_ned_m, station_path, atol=1e-12)
    report, _ = compare_flight(flight, plan)
    assert report.cross_track_max_m == pytest.approx(
        float(tr.cross_track_m(pos, station_path).max()), abs=1e-12
    )
    if name == "contact":
        assert report.contact.samples > 100


@pytest.mark.slow
def test_compare_reports_what_the_demo_summary_reports(demo_flight: Path) -> None:
    out = demo_flight  # the session's one demo flight (tests/conftest.py)
    summary = json.loads((out / "summary.json").read_text())
    res = CliRunner().invoke(cli, ["compare", str(out / "flight.mcap"), "--json", "-q"])
    assert res.exit_code == 0, res.output
    report = json.loads(res.output)
    assert report["flight_time_s"] == pytest.approx(summary["flight_time_s"], abs=1e-9)
    assert report["cross_track_max_m"] == pytest.approx(summary["max_path_deviation_m"], abs=1e-9)
    flown_wps = [w["closest_m"] for w in report["waypoints"] if w["label"].startswith("wp ")]
    assert flown_wps == pytest.approx(summary["waypoint_errors_m"], abs=1e-9)
    for key in ("mean_n", "std_n", "min_n", "max_n", "samples", "lost_samples"):
        assert report["slide_force"][key] == pytest.approx(summary["slide_force"][key], abs=1e-9)
    assert summary["slide_force"]["samples"] > 100

"""`airobots sim --lockstep --record` and `airobots gs --lockstep --autopilot` as two processes
on loopback: the ground station publishes its plan (WAYPOINTS) and reference (REFERENCE) to the
simulator, whose recording then carries them, so `compare` holds the flight against them as it
does the demo's log, on the simulated clock."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from airobots.codecs import PacketType
from airobots.codecs.facts import IN, OUT
from airobots.log.flight import Flight, load_flight
from airobots.net import free_port_offset
from airobots_cli.main import cli

pytestmark = pytest.mark.slow

# a short inspection: one waypoint, a touch with a short slide, one more waypoint, land
MISSION = """
name = "short"
cruise_speed_mps = 0.8
climb_speed_mps = 0.6
descent_speed_mps = 0.5
takeoff_altitude_m = 1.0
land = true

[[step]]
kind = "waypoint"
pos_ned_m = [2.0, -0.25, -1.2]
yaw_rad = 0.0
hold_s = 0.3

[[step]]
kind = "contact"
wall_point_ned_m = [3.0, -0.25, -1.2]
normal_ned = [-1.0, 0.0, 0.0]
force_n = 2.0
slide_ned_m = [0.0, 0.2, 0.0]
slide_speed_mps = 0.1
dwell_s = 0.3
retract_m = 0.2

[[step]]
kind = "waypoint"
pos_ned_m = [0.5, 0.0, -1.0]
yaw_rad = 0.0
hold_s = 0.3
"""


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict, dict]:
    """The two-process flight: (log, simulator stats, ground station stats)."""
    tmp = tmp_path_factory.mktemp("two")
    mission, log, sim_json = tmp / "short.toml", tmp / "flight.mcap", tmp / "sim.json"
    mission.write_text(MISSION)
    offset = str(free_port_offset())
    run = [sys.executable, "-m", "airobots_cli"]
    sim = subprocess.Popen(
        [*run, "sim", "--lockstep", "--port-offset", offset, "--record", str(log),
         "--stats-json", str(sim_json)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        gs = subprocess.run(
            [*run, "gs", "--autopilot", "--lockstep", "--port-offset", offset,
             "--mission", str(mission), "--stats-json", "-"],
            capture_output=True, text=True, timeout=240,
        )  # fmt: skip
    finally:
        sim.terminate()
        _, err = sim.communicate(timeout=60)
    assert gs.returncode == 0, gs.stderr
    assert sim.returncode == 0, err
    return log, json.loads(sim_json.read_text()), json.loads(gs.stdout.strip().splitlines()[-1])


def test_the_simulator_records_the_plan_and_reference_and_does_nothing_else(
    flown: tuple[Path, dict, dict],
) -> None:
    log, sim_stats, gs_stats = flown
    assert gs_stats["sent"]["REFERENCE"] == gs_stats["steps"]
    assert sim_stats["rejected"] == {}
    assert sim_stats["received"]["REFERENCE"] == gs_stats["sent"]["REFERENCE"]
    assert sim_stats["received"]["WAYPOINTS"] == gs_stats["sent"]["WAYPOINTS"] >= 2
    flight: Flight = load_flight(log, images=False)
    plans = [w for w in flight.waypoint_lists if w.direction == IN]
    released = [w for w in flight.waypoint_lists if w.direction == OUT]
    assert plans and released  # the station's plan beside the simulator's own (empty) list
    plan = plans[-1]
    # anchored where the take-off started, mission steps 1..3 among the path's vertices
    pose = flight.channel(PacketType.POSE)
    assert pose is not None
    start = pose.records[0]
    home = [start["x_m"], start["y_m"], start["z_m"]]
    np.testing.assert_allclose(plan.pos_ned_m[0], home, atol=1e-3)
    assert [i for i in plan.ids if i] == [1, 2, 3]
    ref = flight.channel(PacketType.REFERENCE)
    assert ref is not None and len(ref) == gs_stats["steps"]
    # each REFERENCE on the flight's clock, at the sim time of the POSE its period answered
    assert np.isin(ref.sim_ns, pose.sim_ns).all()


def test_compare_on_the_two_process_log(flown: tuple[Path, dict, dict]) -> None:
    log, _, _ = flown
    res = CliRunner().invoke(cli, ["compare", str(log), "--json", "-q"])
    assert res.exit_code == 0, res.output
    report = json.loads(res.output)
    assert report["plan"] == "ground station plan (WAYPOINTS)"
    assert report["duration_clock"] == "sim"
    assert report["error_kind"] == "time-aligned"
    assert report["timed_samples"] > 0.95 * report["samples"]
    assert report["timed_max_m"] < 0.2 and report["cross_track_max_m"] < 0.1
    assert [w["label"] for w in report["waypoints"]] == ["wp 1", "wp 2", "wp 3"]
    reached = [w["reached_at_s"] for w in report["waypoints"]]
    assert all(r is not None for r in reached) and reached == sorted(reached)
    (segment,) = report["contact_segments"]  # one slide
    assert segment["end_s"] - segment["start_s"] > 2.0
    # the slide found by the phases of the REFERENCE packets, at the mission's force
    assert report["slide_force"]["samples"] > 100
    assert abs(report["slide_force"]["mean_n"] - 2.0) < 0.1
    # flight times on the simulated clock, not the (shorter or longer) wall time
    info = CliRunner().invoke(cli, ["info", str(log)])
    assert info.exit_code == 0, info.output
    sim_s = float(info.output.split("(")[1].split(" s of sim time")[0])
    assert abs(report["duration_s"] - sim_s) < 0.05

"""Regenerate the golden logs of tests/golden/: `python tests/golden/make_golden.py [NAME...]`.

Each is a short lockstep flight of the real simulator and ground station,
recorded by the real FlightRecorder (`airobots.flows.lockstep_flight`),
carrying its vehicle, scene, mission and gains files as attachments:

- hover: joypad take-off to 1 m and a hover with a short forward push (WRENCH, EEFORCE).
- waypoints: the mission pilot flies two waypoints (WRENCH, EEFORCE).
- contact: take-off, approach a wall 1 m ahead, touch it at 1.5 N and slide along it.
- cinputs: the hover flight with servo commands (CINPUTS) and joint torques (MINPUTS).
- joystick: a joypad flight recorded with JOYSTICK only, re-flown through the ground station.

Log times are a fixed epoch plus simulation time, so a regenerated log
holds the same datagrams as the committed one (`airobots diff` shows none).
"""

from __future__ import annotations

import sys
import tempfile
from collections.abc import Callable
from importlib import resources
from pathlib import Path

from airobots.control.station import StationConfig, StationStep, ToolOutput, VehicleOutput
from airobots.flows.lockstep_flight import (
    FlightResult,
    StickEvent,
    fly_lockstep,
    mission_pilot,
    script_pilot,
)

HERE = Path(__file__).resolve().parent
DATA = resources.files("airobots") / "data"

# joypad: start engine, take off (held), release into free flight, push forward, hover
HOVER_STICKS = (
    StickEvent(0.0, 8),
    StickEvent(0.2, 0),
    StickEvent(0.4, 160),
    StickEvent(3.6, 0),
    StickEvent(4.0, 0, (512, 512, 512, 760)),
    StickEvent(4.6, 0),
)

WAYPOINT_MISSION = """\
name = "golden waypoints"
cruise_speed_mps = 0.5
climb_speed_mps = 0.5
descent_speed_mps = 0.3
takeoff_altitude_m = 0.6
land = false

[[step]]
kind = "waypoint"
pos_ned_m = [0.5, 0.0, -0.8]
yaw_rad = 0.0
hold_s = 0.5

[[step]]
kind = "waypoint"
pos_ned_m = [0.5, 0.4, -0.7]
yaw_rad = 0.3
hold_s = 0.5
"""

# the mockup wall moved to 1 m ahead of the start, so the contact comes soon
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
name = "golden contact"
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


def _default(kind: str, name: str) -> Path:
    with resources.as_file(DATA / kind / name) as p:
        return Path(p)


def _files(tmp: Path, **texts: str) -> dict[str, Path | None]:
    files: dict[str, Path | None] = {
        "vehicle": _default("vehicle", "dfmav.toml"),
        "scene": _default("scene", "arena.toml"),
        "gains": _default("gains", "default.toml"),
    }
    for role, text in texts.items():
        p = tmp / f"golden_{role}.toml"
        p.write_text(text, encoding="utf-8")
        files[role] = p
    return files


def _mission_done_after(seconds: float) -> Callable[[StationStep], bool]:
    """Stop `seconds` of simulated time after the mission reports done."""
    state: dict[str, int] = {}

    def stop(step: StationStep) -> bool:
        if step.mission_done and "done" not in state:
            state["done"] = step.time_ns
        return "done" in state and step.time_ns - state["done"] >= seconds * 1e9

    return stop


def make(name: str, out_dir: Path = HERE) -> FlightResult:
    """Fly and record the golden log `name` into `out_dir/<name>.mcap`."""
    out = out_dir / f"{name}.mcap"
    with tempfile.TemporaryDirectory(prefix="airobots-golden-") as tmp_name:
        tmp = Path(tmp_name)
        meta = {"golden": name}
        if name == "hover":
            return fly_lockstep(
                out, script_pilot(HOVER_STICKS), 6.0, files=_files(tmp), metadata=meta
            )
        if name == "waypoints":
            return fly_lockstep(
                out,
                mission_pilot(land=False),
                14.0,
                files=_files(tmp, mission=WAYPOINT_MISSION),
                metadata=meta,
                stop_when=_mission_done_after(0.5),
            )
        if name == "contact":
            return fly_lockstep(
                out,
                mission_pilot(land=False),
                20.0,
                files=_files(tmp, mission=CONTACT_MISSION, scene=CONTACT_SCENE),
                metadata=meta,
                stop_when=_mission_done_after(0.5),
            )
        if name == "cinputs":
            station = StationConfig(
                vehicle_output=VehicleOutput.CINPUTS, tool_output=ToolOutput.MINPUTS
            )
            return fly_lockstep(
                out,
                script_pilot(HOVER_STICKS),
                6.0,
                files=_files(tmp),
                station=station,
                metadata=meta,
            )
        if name == "joystick":
            sticks = (
                *HOVER_STICKS[:4],
                StickEvent(4.0, 0, (700, 512, 300, 512)),  # yaw right and slide left
                StickEvent(4.8, 0),
            )
            return fly_lockstep(
                out,
                script_pilot(sticks),
                6.0,
                files=_files(tmp),
                record_commands=False,
                metadata=meta,
            )
    raise SystemExit(f"unknown golden log {name!r}; known: {', '.join(GOLDEN_LOGS)}")


GOLDEN_LOGS = ("hover", "waypoints", "contact", "cinputs", "joystick")


def main(argv: list[str]) -> int:
    """Regenerate the named golden logs (all without arguments); prints one line each."""
    for name in argv or GOLDEN_LOGS:
        r = make(name)
        modes = " -> ".join(m.value for m in r.modes_seen)
        size_kb = r.path.stat().st_size / 1024
        print(f"{r.path.name}: {r.sim_time_ns / 1e9:.2f} s, {r.steps} steps, {size_kb:.0f} KiB")
        print(f"  modes: {modes}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

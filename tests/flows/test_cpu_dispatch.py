"""Bit-identical lockstep whatever numpy's SIMD dispatch and OpenBLAS's kernel (issue 13).

A short mission with every phase of the demo's (take-off, a waypoint, the approach
of a wall, the touch, the slide, the retreat, the landing) is flown (WRENCH + EEFORCE
and CINPUTS + MINPUTS) in a child process with the CPU's own dispatch, and again
with numpy's AVX2/AVX-512 kernels disabled (`NPY_DISABLE_CPU_FEATURES`) and OpenBLAS
forced to its oldest x86-64 kernel (`OPENBLAS_CORETYPE=Prescott`): a machine without
them.
Every datagram of the two logs must be the same bytes. Nothing on the
simulator's or the ground station's wire path may use numpy transcendentals,
reductions or BLAS (models/vec3.py), or the bytes would depend on the CPU.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader

from airobots.log.reader import open_log

ROOT = Path(__file__).resolve().parents[2]
LIMITED = {
    "NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX512_ICL AVX512_SPR",
    "OPENBLAS_CORETYPE": "Prescott",
}
# the demo mission's phases in ~19 simulated s instead of its ~42: the mockup wall 1 m
# ahead of the start (the golden contact log's scene), one waypoint on the way
MISSION = """\
name = "dispatch test"
cruise_speed_mps = 0.5
climb_speed_mps = 0.5
descent_speed_mps = 0.4
takeoff_altitude_m = 0.8
land = true

[[step]]
kind = "waypoint"
pos_ned_m = [0.4, -0.2, -1.0]
yaw_rad = 0.0
hold_s = 0.3

[[step]]
kind = "contact"
wall_point_ned_m = [1.0, 0.0, -1.0]
normal_ned = [-1.0, 0.0, 0.0]
force_n = 2.0
slide_ned_m = [0.0, 0.2, 0.0]
slide_speed_mps = 0.1
dwell_s = 0.5
retract_m = 0.2
"""
SCENE = """\
[[box]]
name = "mockup_wall"
size_m = [0.1, 2.0, 2.5]
center_ned_m = [1.05, 0.0, -1.25]
yaw_rad = 0.0
friction = 0.3
texture = "mockup"
rgba = [0.75, 0.72, 0.68, 1.0]
"""
FLY = """
import sys
from airobots.control.station import StationConfig, ToolOutput, VehicleOutput
from airobots.flows.lockstep_flight import fly_lockstep, mission_pilot
from airobots.models.mission import load_mission

out, output, tool, seconds = sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4])
files = {"mission": sys.argv[5], "scene": sys.argv[6]}
mission = load_mission(files["mission"])
station = StationConfig.for_mission(mission, VehicleOutput(output), ToolOutput(tool))
fly_lockstep(
    out, mission_pilot(mission.land), seconds, files=files, station=station,
    stop_when=lambda s: s.mission_done and not s.mode.airborne, phase_events=True,
)
"""


def _fly(
    out: Path, output: str, tool: str, seconds: float, env: dict[str, str]
) -> subprocess.Popen[bytes]:
    """Start the flight in a child process (the dispatch variables act at numpy's import)."""
    full = {**os.environ, "PYTHONPATH": str(ROOT), **env}
    mission, scene = out.with_name("mission.toml"), out.with_name("scene.toml")
    mission.write_text(MISSION, encoding="utf-8")
    scene.write_text(SCENE, encoding="utf-8")
    args = [str(out), output, tool, str(seconds), str(mission), str(scene)]
    return subprocess.Popen([sys.executable, "-c", FLY, *args], env=full)


def _wait(*flights: subprocess.Popen[bytes]) -> None:
    try:
        for proc in flights:
            assert proc.wait(timeout=1800) == 0, proc.args
    finally:
        for proc in flights:
            if proc.poll() is None:
                proc.kill()
                proc.wait()


def _datagrams(path: Path) -> list[tuple[str, bytes]]:
    """(topic, raw message body) of every raw datagram, in log order."""
    with path.open("rb") as f:
        return [
            (channel.topic, message.data)
            for _, channel, message in make_reader(f).iter_messages(log_time_order=True)
            if channel.topic.startswith("/raw/")
        ]


@pytest.mark.slow
@pytest.mark.parametrize(("output", "tool"), [("wrench", "eeforce"), ("cinputs", "minputs")])
def test_the_mission_flies_the_same_bytes_without_avx2_or_avx512(
    tmp_path: Path, output: str, tool: str
) -> None:
    native, limited = tmp_path / "native.mcap", tmp_path / "limited.mcap"
    # side by side: two processes, two cores
    _wait(_fly(native, output, tool, 60.0, {}), _fly(limited, output, tool, 60.0, LIMITED))
    a, b = _datagrams(native), _datagrams(limited)
    assert len(a) > 7_000  # the whole mission: ~1900 periods of 5-6 datagrams
    with open_log(native) as log:
        phases = [e.message.split(" at ")[0] for e in log.events() if e.name == "phase"]
        force_n = log.packets("MSTATE").records["fx_n"]
    # every phase flown, the wall pressed (the contact controller and the manipulator's
    # force on the wire path too)
    flown = {"take off", "waypoint 1", "approach", "touch", "press", "slide", "retract", "landing"}
    assert flown <= set(phases), phases
    assert force_n.max() > 1.0
    first = next((i for i, (x, y) in enumerate(zip(a, b, strict=False)) if x != y), None)
    assert first is None, f"datagram {first} differs: {a[first][0]}"
    assert len(a) == len(b)

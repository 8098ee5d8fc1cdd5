"""Bit-identical lockstep whatever numpy's SIMD dispatch and OpenBLAS's kernel (issue 13).

The demo mission is flown (WRENCH + EEFORCE and CINPUTS + MINPUTS) in a child
process with the CPU's own dispatch, and again with numpy's AVX2/AVX-512
kernels disabled (`NPY_DISABLE_CPU_FEATURES`) and OpenBLAS forced to its
oldest x86-64 kernel (`OPENBLAS_CORETYPE=Prescott`): a machine without them.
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

ROOT = Path(__file__).resolve().parents[2]
LIMITED = {
    "NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX512_ICL AVX512_SPR",
    "OPENBLAS_CORETYPE": "Prescott",
}
FLY = """
import sys
from airobots.control.station import StationConfig, ToolOutput, VehicleOutput
from airobots.flows.lockstep_flight import fly_lockstep, mission_pilot
from airobots.models.mission import DEFAULT_MISSION_PATH, load_mission

out, output, tool, seconds = sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4])
mission = load_mission(DEFAULT_MISSION_PATH)
station = StationConfig.for_mission(mission, VehicleOutput(output), ToolOutput(tool))
fly_lockstep(
    out, mission_pilot(mission.land), seconds, files={"mission": DEFAULT_MISSION_PATH},
    station=station, stop_when=lambda s: s.mission_done and not s.mode.airborne,
)
"""


def _fly(
    out: Path, output: str, tool: str, seconds: float, env: dict[str, str]
) -> subprocess.Popen[bytes]:
    """Start the flight in a child process (the dispatch variables act at numpy's import)."""
    full = {**os.environ, "PYTHONPATH": str(ROOT), **env}
    return subprocess.Popen(
        [sys.executable, "-c", FLY, str(out), output, tool, str(seconds)], env=full
    )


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
    assert len(a) > 20_000  # the whole mission: ~4200 periods of 5-6 datagrams
    first = next((i for i, (x, y) in enumerate(zip(a, b, strict=False)) if x != y), None)
    assert first is None, f"datagram {first} differs: {a[first][0]}"
    assert len(a) == len(b)

"""Ground-station speed: control-period compute time, and the demo's wall time.

Prints, for WRENCH and CINPUTS output:
- the time `StationCore.step` takes per 10 ms period (median, p99), on telemetry
  of a hover in the real simulator (the budget is the 10 ms period; goal: under 1 ms);
- `airobots demo` end to end (simulator + ground station + recorder + Rerun,
  lockstep over UDP): wall time (goal: under 60 s) and simulated seconds per wall second.

    .venv/bin/python bench/gs.py [--repeat N]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from airobots.codecs import Button
from airobots.control.gains import load_gains
from airobots.control.station import (
    PilotInput,
    ReceivedTelemetry,
    StationConfig,
    StationCore,
    VehicleOutput,
)
from airobots.flows.demo import fly_demo
from airobots.models.scene import load_scene
from airobots.models.vehicle import load_vehicle
from airobots.sim.simulator import Simulator


def step_times(output: str, periods: int = 1500) -> np.ndarray:
    """Seconds per StationCore.step over a take-off and hover in the simulator (in-process)."""
    vehicle = load_vehicle()
    core = StationCore(
        vehicle, load_gains(), None, StationConfig(vehicle_output=VehicleOutput(output))
    )
    sim = Simulator(vehicle, load_scene())
    tel = sim.step()
    times = []
    script = {1: Button.ENGINE_START, 2: 0, 3: Button.TAKE_OFF}
    held = 0
    for k in range(periods):
        held = script.get(k, held if k < 400 else 0)
        t0 = time.perf_counter()
        step = core.step(ReceivedTelemetry(tel.pose, tel.omega, tel.mstate), PilotInput(int(held)))
        times.append(time.perf_counter() - t0)
        sim.apply(step.tool_packet)
        tel = sim.step(step.vehicle_packet)
    sim.close()
    return np.asarray(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=1, help="demo runs per output")
    args = parser.parse_args()
    for output in ("wrench", "cinputs"):
        t = step_times(output)
        print(
            f"{output:8s} StationCore.step: median {np.median(t) * 1e6:7.1f} us, "
            f"p99 {np.percentile(t, 99) * 1e6:7.1f} us per 10 ms period"
        )
    for output in ("wrench", "cinputs"):
        walls, speeds = [], []
        for _ in range(args.repeat):
            with tempfile.TemporaryDirectory() as tmp:
                start = time.monotonic()
                result = fly_demo(Path(tmp), output, "eeforce", realtime=False, gui=False)
                walls.append(time.monotonic() - start)
                speeds.append(result["sim_time_s"] / result["wall_time_s"])
        print(
            f"{output:8s} airobots demo: wall {np.median(walls):5.1f} s end to end (goal < 60 s), "
            f"flight loop {np.median(speeds):5.1f}x real time"
        )


if __name__ == "__main__":
    main()

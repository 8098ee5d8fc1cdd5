"""Ground-station speed: control-period compute time, and the demo's wall time.

Prints, for WRENCH and CINPUTS output:
- the time `StationCore.step` takes per 10 ms period (median, p99), on telemetry
  of a hover in the real simulator (the budget is the 10 ms period; goal: under 1 ms);
- the same over the whole inspection mission (issue 23: tens of microseconds):
  the mission is flown once, its telemetry and pilot input kept, and fresh
  stations re-run on them `--rounds` times on this thread's CPU clock; the mean,
  the floor (each period's fastest round, summed: what other processes' time
  slices cannot inflate) and a hash of every step's packets and decisions, which
  two trees give alike when their arithmetic is the same (an A/B check);
- `airobots demo` end to end (simulator + ground station + recorder + Rerun,
  lockstep over UDP): wall time (goal: under 60 s) and simulated seconds per wall second.

    .venv/bin/python bench/gs.py [--repeat N] [--rounds N] [--mission-only]
"""

from __future__ import annotations

import argparse
import hashlib
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from airobots.codecs import Button, Packet
from airobots.control.gains import load_gains
from airobots.control.pilot import MissionPilot
from airobots.control.station import (
    PilotInput,
    ReceivedTelemetry,
    StationConfig,
    StationCore,
    VehicleOutput,
    kick_packets,
)
from airobots.control.station_files import make_station
from airobots.flows.demo import fly_demo
from airobots.flows.lockstep_flight import DirectLink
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


def _mission_station(output: str) -> StationCore:
    tool = "minputs" if output == "cinputs" else "eeforce"
    return make_station(None, None, None, output, tool, mission_default=True)[0]


def mission_inputs(output: str) -> list[tuple[ReceivedTelemetry, PilotInput]]:
    """Every period's telemetry and pilot input of the inspection mission, flown once."""
    core = _mission_station(output)
    assert core.mission is not None
    sim = Simulator(core.vehicle, load_scene())
    link = DirectLink(sim)
    pilot = MissionPilot(land=core.mission.land)
    tool: Packet
    vehicle: Packet
    tool, vehicle = kick_packets()
    last = None
    inputs = []
    while not pilot.done and sim.time_ns < 120_000_000_000:
        tel, _ = link.exchange(tool, vehicle)
        given = pilot.update(last)
        inputs.append((tel, given))
        last = core.step(tel, given)
        tool, vehicle = last.tool_packet, last.vehicle_packet
    sim.close()
    return inputs


def mission_step_us(output: str, rounds: int) -> tuple[float, float, str]:
    """(mean us, floor us, hash) of StationCore.step over the mission's inputs."""
    inputs = mission_inputs(output)
    clock = time.thread_time_ns
    runs: list[list[int]] = []
    digest = ""
    for _ in range(rounds):
        core = _mission_station(output)
        step = core.step
        times = []
        h = hashlib.sha256()
        for tel, given in inputs:
            t = clock()
            s = step(tel, given)
            times.append(clock() - t)
            h.update(repr((s.vehicle_packet, s.tool_packet, s.mode, s.phase, s.reference)).encode())
            h.update(repr((s.state, s.body, s.tool, s.takeoff_done, s.mission_done)).encode())
        runs.append(times)
        digest = h.hexdigest()[:16]
    means = [sum(t) / len(t) / 1e3 for t in runs]
    floor = sum(min(c) for c in zip(*runs, strict=True)) / len(inputs) / 1e3
    return min(means), floor, digest


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=1, help="demo runs per output")
    parser.add_argument("--rounds", type=int, default=5, help="station re-runs of the mission")
    parser.add_argument(
        "--mission-only", action="store_true", help="only the station over the mission"
    )
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f}")
    for output in ("wrench", "cinputs"):
        mean, floor, digest = mission_step_us(output, args.rounds)
        print(
            f"{output:8s} StationCore.step over the mission, CPU: mean {mean:6.1f} us "
            f"(best of {args.rounds}), floor {floor:6.1f} us per period; outputs {digest}"
        )
    if args.mission_only:
        return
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

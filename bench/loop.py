"""The whole closed loop's speed: the inspection mission with the real ground station (issue 23).

Prints, for each route, simulated seconds per wall second (median of `--repeat` runs):

1. in process, direct calls (`airobots demo`'s lockstep route, `DirectLink`), recorder on;
2. one process over UDP (`airobots demo --udp`: the simulator server in a thread);
3. two processes: `airobots sim --lockstep --record F` + `airobots gs --lockstep
   --autopilot`, timed from the recording's first to last datagram (start-up excluded).

Then route 1's CPU per period (this thread's clock, which other processes' slices do
not inflate: the figure to compare on a loaded machine) and PyBullet's share of it;
the per-period split of route 1 (mean us per 10 ms period: simulator and its PyBullet
steps, ground station, I/O = packing and decoding the datagrams, recorder), on the
wall and the CPU clocks, beside PyBullet's bare `stepSimulation` for this body (10
steps per period at 1 kHz physics). Figures depend on the machine and its load: the
load average is printed with them.

    .venv/bin/python bench/loop.py [--repeat 3] [--output wrench|cinputs|both]
                                   [--skip-two] [--split-only]
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pybullet as pb

from airobots.codecs import Packet
from airobots.control.pilot import MissionPilot
from airobots.control.station import kick_packets
from airobots.control.station_files import make_station
from airobots.flows.demo import fly_demo
from airobots.flows.lockstep_flight import DirectLink
from airobots.models.mission import DEFAULT_MISSION_PATH
from airobots.models.scene import load_scene
from airobots.net import free_port_offset
from airobots.recorder.flight_recorder import FlightRecorder
from airobots.recorder.offload import RecorderProcess
from airobots.sim.simulator import Simulator

PERIOD_S = 0.01


def tool_output_for(output: str) -> str:
    """The manipulator command that goes with a vehicle command in the demo's pairs."""
    return "minputs" if output == "cinputs" else "eeforce"


def demo_speed(output: str, udp: bool) -> float:
    """Simulated s per wall s of `airobots demo --no-replay` (its own timing line)."""
    with tempfile.TemporaryDirectory() as tmp:
        r = fly_demo(
            Path(tmp), output, tool_output_for(output), False, False, replay=False, udp=udp
        )
    return float(r["sim_time_s"]) / float(r["wall_time_s"])


def two_process_speed(output: str) -> float:
    """`airobots sim --lockstep --record` + `airobots gs --lockstep --autopilot`, as a user
    runs them; simulated s of POSE timestamps over the recording's wall span."""
    exe = [sys.executable, "-c", "from airobots_cli.main import cli; cli()"]
    offset = str(free_port_offset())
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "two.mcap"
        sim = subprocess.Popen(
            [*exe, "sim", "--lockstep", "--port-offset", offset, "--record", str(log)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        try:
            gs_cmd = [*exe, "gs", "--lockstep", "--autopilot", "--port-offset", offset]
            gs_cmd += ["--mission", str(DEFAULT_MISSION_PATH)]
            gs_cmd += ["--output", output, "--tool-output", tool_output_for(output)]
            subprocess.run(gs_cmd, check=True, stdout=subprocess.DEVNULL, timeout=900)
        finally:
            sim.send_signal(signal.SIGINT)  # as Ctrl-C: the recorder closes the log
            sim.wait(60)
        poses = _pose_times_ns(log)
    return (poses[-1][0] - poses[0][0]) / 1e9 / ((poses[-1][1] - poses[0][1]) / 1e9)


def _pose_times_ns(path: Path) -> list[tuple[int, int]]:
    """(simulated ns, log ns) of every recorded POSE datagram."""
    from mcap.reader import make_reader

    from airobots.codecs import Pose, decode

    out: list[tuple[int, int]] = []
    with path.open("rb") as f:
        for _, channel, message in make_reader(f).iter_messages(topics=["/raw/out/POSE"]):
            del channel
            # the raw datagram is the protobuf's bytes field: find the POSE packet's bytes
            data = _raw_payload(message.data)
            pose = decode(data)
            assert isinstance(pose, Pose)
            out.append((pose.timestamp * 100_000, message.log_time))
    return out


def _raw_payload(body: bytes) -> bytes:
    """The `data` bytes field (1) of an airobots.RawDatagram protobuf."""
    i = 0
    while i < len(body):
        key, i = _varint(body, i)
        field, kind = key >> 3, key & 7
        if kind == 2:
            n, i = _varint(body, i)
            if field == 1:
                return body[i : i + n]
            i += n
        elif kind == 0:
            _, i = _varint(body, i)
        elif kind == 1:
            i += 8
        elif kind == 5:
            i += 4
        else:
            break
    raise ValueError("no datagram bytes in a RawDatagram message")


def _varint(b: bytes, i: int) -> tuple[int, int]:
    shift = value = 0
    while True:
        c = b[i]
        i += 1
        value |= (c & 0x7F) << shift
        if c < 0x80:
            return value, i
        shift += 7


def period_split(output: str) -> dict[str, float]:
    """Mean us per period of each part of the direct route (the recorder in this
    process, as `fly_lockstep` has it), PyBullet's own steps within the simulator's
    share, and PyBullet's bare ten steps (median).

    Each part is timed on the wall clock and on this thread's CPU clock: on a loaded
    machine the wall figures take in other processes' time slices, the CPU ones much less.
    """
    core, mission = make_station(
        None, None, None, output, tool_output_for(output), mission_default=True
    )
    assert mission is not None
    sim = Simulator(core.vehicle, load_scene())
    names = ("simulator", "of which PyBullet steps", "ground station", "I/O", "recorder")
    wall = dict.fromkeys(names, 0)
    cpu = dict.fromkeys(names, 0)
    clock, cpu_clock = time.perf_counter_ns, time.thread_time_ns
    spent = {"recorder": [0, 0], "simulator": [0, 0], "steps": [0, 0]}

    def timed(key: str, f: Callable[..., Any]) -> Callable[..., Any]:
        acc = spent[key]

        def run(*args: Any, **kwargs: Any) -> Any:
            t, c = clock(), cpu_clock()
            out = f(*args, **kwargs)
            acc[0] += clock() - t
            acc[1] += cpu_clock() - c
            return out

        return run

    periods = 0
    bare_step = pb.stepSimulation
    with tempfile.TemporaryDirectory() as tmp:
        recorder = FlightRecorder(Path(tmp) / "split.mcap")
        recorder.record = timed("recorder", recorder.record)  # type: ignore[method-assign]
        link = DirectLink(sim, recorder, waypoints=True)
        sim.advance = timed("simulator", sim.advance)  # type: ignore[method-assign]
        sim.telemetry = timed("simulator", sim.telemetry)  # type: ignore[method-assign]
        # Simulator.advance looks pybullet's functions up at each call
        pb.stepSimulation = timed("steps", bare_step)
        try:
            pilot = MissionPilot(land=mission.land)
            tool: Packet
            vehicle: Packet
            tool, vehicle = kick_packets()
            last = None
            while not pilot.done and sim.time_ns < 120_000_000_000:
                t0, c0 = clock(), cpu_clock()
                tel, _ = link.exchange(tool, vehicle)
                t1, c1 = clock(), cpu_clock()
                last = core.step(tel, pilot.update(last))
                t2, c2 = clock(), cpu_clock()
                tool, vehicle = last.tool_packet, last.vehicle_packet
                wall["ground station"] += t2 - t1
                cpu["ground station"] += c2 - c1
                wall["I/O"] += t1 - t0
                cpu["I/O"] += c1 - c0
                periods += 1
        finally:
            pb.stepSimulation = bare_step
        recorder.close()
    for key, name in (("simulator", "simulator"), ("steps", "of which PyBullet steps")):
        wall[name], cpu[name] = spent[key]
    wall["recorder"], cpu["recorder"] = spent["recorder"]
    for d in (wall, cpu):
        d["I/O"] -= d["simulator"] + d["recorder"]
    # means, not medians: the recorder works in batches, one period in ~170
    out = {f"{k} (wall)": v / periods / 1e3 for k, v in wall.items()}
    out.update({f"{k} (CPU)": v / periods / 1e3 for k, v in cpu.items()})
    out["bare stepSimulation x10"] = bare_step_us(sim) * 10
    sim.close()
    return out


def loop_cpu_us(output: str) -> tuple[float, float]:
    """This thread's CPU per period of the direct loop as `airobots demo` flies it (the
    recorder in its child process), and of it PyBullet's `stepSimulation` calls.

    Load-robust where the wall routes are not: other processes' time slices are
    not counted (only their cache and memory traffic is felt)."""
    core, mission = make_station(
        None, None, None, output, tool_output_for(output), mission_default=True
    )
    assert mission is not None
    sim = Simulator(core.vehicle, load_scene())
    cpu_clock = time.thread_time_ns
    step_ns = [0]
    bare_step = pb.stepSimulation

    def timed_step(*args: Any, **kwargs: Any) -> Any:
        t = cpu_clock()
        out = bare_step(*args, **kwargs)
        step_ns[0] += cpu_clock() - t
        return out

    periods = 0
    with tempfile.TemporaryDirectory() as tmp:
        recorder = RecorderProcess(Path(tmp) / "cpu.mcap")
        link = DirectLink(sim, recorder, waypoints=True)
        pb.stepSimulation = timed_step  # Simulator.advance looks it up at each call
        try:
            pilot = MissionPilot(land=mission.land)
            tool: Packet
            vehicle: Packet
            tool, vehicle = kick_packets()
            last = None
            start = cpu_clock()
            while not pilot.done and sim.time_ns < 120_000_000_000:
                tel, _ = link.exchange(tool, vehicle)
                last = core.step(tel, pilot.update(last))
                tool, vehicle = last.tool_packet, last.vehicle_packet
                periods += 1
            spent = cpu_clock() - start
        finally:
            pb.stepSimulation = bare_step
        recorder.close()
    sim.close()
    return spent / periods / 1e3, step_ns[0] / periods / 1e3


def bare_step_us(sim: Simulator, steps: int = 3000) -> float:
    """Median us of PyBullet's own `stepSimulation` for this world (no forces applied)."""
    cid = sim._cid
    step = pb.stepSimulation
    times = []
    clock = time.perf_counter_ns
    for _ in range(steps):
        t = clock()
        step(physicsClientId=cid)
        times.append(clock() - t)
    return statistics.median(times) / 1e3


def main() -> None:
    """Measure and print."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--output", choices=("wrench", "cinputs", "both"), default="both")
    ap.add_argument("--skip-two", action="store_true", help="skip the two-process route")
    ap.add_argument(
        "--split-only", action="store_true", help="only the per-period split (no routes)"
    )
    args = ap.parse_args()
    outputs = ("wrench", "cinputs") if args.output == "both" else (args.output,)
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f}; {os.cpu_count()} CPUs")
    for output in outputs:
        routes = {
            "in process, direct calls": lambda o=output: demo_speed(o, udp=False),
            "one process over UDP": lambda o=output: demo_speed(o, udp=True),
        }
        if not args.skip_two:
            routes["two processes (sim --record + gs)"] = lambda o=output: two_process_speed(o)
        if args.split_only:
            routes = {}
        for name, run in routes.items():
            runs = [run() for _ in range(args.repeat)]
            shown = ", ".join(f"{x:.1f}" for x in runs)
            print(
                f"{output:8} {name:36} median {statistics.median(runs):6.1f}x real time ({shown})"
            )
        loop_us, steps_us = loop_cpu_us(output)
        print(
            f"{output:8} direct loop, this thread's CPU: {loop_us:.0f} us per period "
            f"= {10_000 / loop_us:.1f}x, of which stepSimulation {steps_us:.0f} us, "
            f"the rest {loop_us - steps_us:.0f} us (the recorder's child apart)"
        )
        split = period_split(output)
        bare = split["bare stepSimulation x10"]
        for clock_name in ("wall", "CPU"):
            parts = {k.rsplit(" (", 1)[0]: v for k, v in split.items() if f"({clock_name})" in k}
            total = sum(v for k, v in parts.items() if not k.startswith("of which"))
            print(
                f"{output:8} per period, {clock_name:4} (mean us): "
                + ", ".join(f"{k} {v:.0f}" for k, v in parts.items())
                + f"; sum {total:.0f} us = {10_000 / total:.1f}x"
            )
        sim_cpu = split["simulator (CPU)"]
        steps_cpu = split["of which PyBullet steps (CPU)"]
        print(
            f"{output:8} simulator {sim_cpu:.0f} us CPU per period: its PyBullet steps "
            f"{steps_cpu:.0f} us (ten a period, in this flight), the rest "
            f"{sim_cpu - steps_cpu:.0f} us; PyBullet's bare 10 steps {bare:.0f} us "
            f"(no forces, the start pose); simulator / bare = {sim_cpu / bare:.2f}"
        )
    print(f"load average {os.getloadavg()[0]:.2f} after")


if __name__ == "__main__":
    main()

"""Cameras in real time: frames per second per camera, and the control loop's POSE jitter.

Goal (issue 5): the stereo pair at 320x240 and 20 Hz in real time on the
2-core machine with POSE jitter p99 under 2 ms; 640x480 reported too.

Each run starts the simulator (real time, default scene, no commands: the
vehicle sits landed) with its cameras in one process, an `ImageReceiver`
(what `airobots view` runs) in a second one, and takes the POSE arrival
times here, in a third. Printed per run:

- POSE jitter: |interval - 10 ms| (p50, p99, max) and lateness against the
  ideal 100 Hz schedule fitted to the arrivals (p99, max), in ms, as this
  process sees the datagrams and as the kernel stamped them on arrival (the
  latter leaves out this process's own scheduling delays);
- the simulator's own late steps (a step started > 1 ms after its deadline);
- frames per second received per camera (wall clock), frames lost on the
  way, frames skipped by the simulator because the renderer was busy, and
  the render time per frame (median) measured in the render workers.

Runs: no cameras (baseline), stereo only and stereo + operator view at
320x240 and at 640x480, rendering in worker processes; and, to show why the
rendering left the control path, stereo 320x240 rendered inline in the step.

Run: .venv/bin/python bench/cameras.py [--seconds S] [--only NAME]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import socket
import struct
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

PERIOD_NS = 10_000_000
SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)  # Linux; SCM_TIMESTAMPNS is the same


@dataclass(frozen=True)
class Run:
    name: str
    stereo_px: tuple[int, int] | None  # None: no cameras at all
    operator: bool
    render_in: str = "process"


RUNS = (
    Run("no cameras", None, False),
    Run("stereo 320x240", (320, 240), False),
    Run("stereo 320x240 + operator", (320, 240), True),
    Run("stereo 640x480", (640, 480), False),
    Run("stereo 640x480 + operator", (640, 480), True),
    Run("stereo 320x240 inline", (320, 240), False, "inline"),
)


def sim_process(run: Run, offset: int, seconds: float, opts_kw: dict[str, Any], out: Any) -> None:
    """The simulator with its cameras, real time, for `seconds` of simulated time."""
    from airobots.codecs import DEFAULT_PORTS
    from airobots.models.scene import load_scene
    from airobots.models.vehicle import load_vehicle
    from airobots.sim import ServerOptions, SimServer, Simulator
    from airobots.sim.render_stream import CameraStreamOptions, attach_cameras

    ports = DEFAULT_PORTS.with_offset(offset)
    overrides = {}
    if run.stereo_px is not None:
        overrides = {
            "cameras.stereo.width_px": run.stereo_px[0],
            "cameras.stereo.height_px": run.stereo_px[1],
        }
    sim = Simulator(load_vehicle(overrides=overrides), load_scene())
    streamer = None
    if run.stereo_px is not None:
        cams = (0, 1, 2) if run.operator else (0, 1)
        opts = CameraStreamOptions(
            port=ports.image, render_in=run.render_in, cameras=cams, **opts_kw
        )
        streamer = attach_cameras(sim, opts)
    server = SimServer(sim, ServerOptions(ports=ports, duration_ns=round(seconds * 1e9)))
    out.put("ready")
    try:
        stats = server.run()
        result: dict[str, Any] = {"late_steps": stats.late_steps, "steps": stats.steps}
        if streamer is not None:
            streamer.flush()
            s = streamer.stats()
            result.update(
                renderer=s.renderer,
                skipped=s.skipped,
                render_ms=s.render_ms_median,
                render_cpu_ms=s.render_cpu_ms_median,
                sent=s.frames,
                hook_p99=s.step_hook_ms_p99,
                hook_max=s.step_hook_ms_max,
            )
        out.put(result)
    finally:
        if streamer is not None:
            streamer.close()
        server.close()
        sim.close()


def view_process(port: int, stop: Any, out: Any) -> None:
    """What `airobots view` does: assemble frames, count per camera, until `stop` is set."""
    from airobots.codecs.images import CAMERA_NAMES
    from airobots.sim.render_receiver import ImageReceiver

    receiver = ImageReceiver(port)
    out.put("ready")
    receiver.run(None, stop=stop.is_set)
    out.put(
        {
            CAMERA_NAMES[cam]: (c.frames, c.fps_wall, c.lost)
            for cam, c in sorted(receiver.cameras.items())
        }
    )
    receiver.close()


def jitter(arrivals_ns: list[int]) -> dict[str, float]:
    """Interval jitter and lateness against the best-fitting 100 Hz schedule, ms."""
    t = np.asarray(arrivals_ns, dtype=np.float64)
    dt = np.diff(t)
    interval = np.abs(dt - PERIOD_NS) / 1e6
    k = np.arange(t.size)
    late = t - k * PERIOD_NS
    late = (late - late.min()) / 1e6  # 0 = the earliest arrival relative to its slot
    return {
        "int_p50": float(np.percentile(interval, 50)),
        "int_p99": float(np.percentile(interval, 99)),
        "int_max": float(interval.max()),
        "late_p99": float(np.percentile(late, 99)),
        "late_max": float(late.max()),
    }


def one(run: Run, seconds: float, opts_kw: dict[str, Any]) -> None:
    from airobots.codecs import DEFAULT_PORTS, Pose, decode

    ctx = mp.get_context("spawn")
    from airobots.net import free_port_offset

    offset = free_port_offset()
    ports = DEFAULT_PORTS.with_offset(offset)
    pose_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    pose_sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    pose_sock.bind(("127.0.0.1", ports.telemetry))
    pose_sock.settimeout(30.0)
    # kernel receive stamps: when POSE reached the socket, free of this process's own scheduling
    pose_sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    view_q: Any = ctx.Queue()
    sim_q: Any = ctx.Queue()
    stop = ctx.Event()
    view = ctx.Process(target=view_process, args=(ports.image, stop, view_q))
    view.start()
    view_q.get(timeout=60)
    sim = ctx.Process(target=sim_process, args=(run, offset, seconds, opts_kw, sim_q))
    sim.start()
    sim_q.get(timeout=120)
    arrivals: list[int] = []
    kernel: list[int] = []
    try:
        while len(arrivals) < round(seconds * 100):
            data, anc, _, _ = pose_sock.recvmsg(65536, 64)
            now = time.monotonic_ns()
            if isinstance(decode(data), Pose):
                arrivals.append(now)
                for level, kind, raw in anc:
                    if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS:
                        sec, nsec = struct.unpack("qq", raw[:16])
                        kernel.append(sec * 1_000_000_000 + nsec)
    except TimeoutError:
        pass
    result = sim_q.get(timeout=120)
    time.sleep(0.3)  # the last fragments in flight
    stop.set()
    frames = view_q.get(timeout=120)
    sim.join(30)
    view.join(30)
    pose_sock.close()
    j = jitter(arrivals[10:])  # the first steps overlap the start-up
    jk = jitter(kernel[10:]) if len(kernel) == len(arrivals) else None
    print(f"== {run.name} (rendering {run.render_in if run.stereo_px else '-'})")
    print(
        f"   POSE jitter |dt-10ms| p50 {j['int_p50']:.3f} ms, p99 {j['int_p99']:.3f} ms, "
        f"max {j['int_max']:.3f} ms; lateness p99 {j['late_p99']:.3f} ms, "
        f"max {j['late_max']:.3f} ms; late steps {result['late_steps']}/{result['steps']}"
    )
    if jk is not None:
        print(
            f"   POSE jitter, kernel stamps: |dt-10ms| p50 {jk['int_p50']:.3f} ms, "
            f"p99 {jk['int_p99']:.3f} ms, max {jk['int_max']:.3f} ms; "
            f"lateness p99 {jk['late_p99']:.3f} ms"
        )
    if run.stereo_px is not None:
        print(
            f"   renderer: {result['renderer']}; time the cameras add to a step with frames due: "
            f"p99 {result['hook_p99']:.3f} ms, max {result['hook_max']:.3f} ms"
        )
        from airobots.models.vehicle import load_vehicle

        cams = load_vehicle().cameras
        rates = {"left": cams.stereo.rate_hz, "right": cams.stereo.rate_hz}
        rates["operator"] = cams.operator.rate_hz
        need = sum(rates[n] * ms / 1e3 for n, ms in result["render_cpu_ms"].items())
        print(f"   at full rate the renders need {need:.2f} cores (rate x CPU time per frame)")
        for name, (n, fps, lost) in frames.items():
            print(
                f"   {name:8s} {fps:5.1f} fps received ({n} frames, lost {lost}), "
                f"skipped {result['skipped'].get(name, 0)}, "
                f"render {result['render_ms'].get(name, 0.0):.1f} ms median, "
                f"{result['render_cpu_ms'].get(name, 0.0):.1f} ms CPU"
            )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0, help="simulated s per run")
    parser.add_argument("--only", help="only the run of this name, or those whose name has it")
    parser.add_argument("--nice", type=int, default=0, help="stereo workers' nice increment")
    parser.add_argument("--no-batch", action="store_true", help="workers on SCHED_OTHER")
    parser.add_argument("--max-pending", type=int, default=None, help="frames a worker may hold")
    args = parser.parse_args()
    load = os.getloadavg()
    print(f"{os.cpu_count()} cores, load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    opts_kw: dict[str, Any] = {"nice": args.nice, "batch": not args.no_batch}
    if args.max_pending is not None:
        opts_kw["max_pending"] = args.max_pending
    exact = [run for run in RUNS if run.name == args.only]
    for run in exact or RUNS:
        if args.only and args.only not in run.name:
            continue
        one(run, args.seconds, opts_kw)


if __name__ == "__main__":
    main()

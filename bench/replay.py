"""Replay speed: a 10-minute lockstep flight (every channel, stereo frames at 10 Hz) into .rrd.

Goal on the 2-core machine: under 10 s. The flight is synthesised through the
real FlightRecorder (100 Hz WRENCH, CINPUTS, MINPUTS, EEFORCE, JOYSTICK in;
POSE, OMEGA, MSTATE out; WAYPOINTS every 2 s; two 320x240 RGBA cameras at
10 Hz cut into IMAGE fragments) and cached. Each repeat runs `airobots replay`
in a fresh process; prints the median wall time (whole command, imports
included) and the child's peak resident memory.

Run: python bench/replay.py [--minutes 10] [--repeats 3] [--cache FILE]
"""

from __future__ import annotations

import argparse
import math
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from airobots.codecs import (
    CInputs,
    EEForce,
    Joystick,
    MInputs,
    MState,
    Omega,
    Pose,
    Waypoint,
    Waypoints,
    Wrench,
    fragment_frame,
)
from airobots.recorder.flight_recorder import FlightRecorder

PERIOD_NS = 10_000_000
T0_NS = 1_765_000_000_000_000_000
WIDTH, HEIGHT = 320, 240
FRAME_EVERY = 10  # steps: 10 Hz


def _scene_image() -> np.ndarray:
    """A checker floor under a sky gradient, the kind of frame the simulator renders."""
    y, x = np.mgrid[0:HEIGHT, 0:WIDTH]
    img = np.zeros((HEIGHT, WIDTH, 4), np.uint8)
    img[..., 3] = 255
    sky = y < HEIGHT // 2
    img[sky, 0] = 120 + (y[sky] // 2)
    img[sky, 1] = 160 + (y[sky] // 3)
    img[sky, 2] = 230
    checker = ((x // 20 + y // 20) % 2).astype(np.uint8)
    floor = ~sky
    img[floor, 0] = img[floor, 1] = img[floor, 2] = 90 + 80 * checker[floor]
    return img


def synthesise(path: Path, minutes: float) -> None:
    """Write the flight; prints how long it took."""
    steps = int(minutes * 60 * 100)
    base = _scene_image()
    t_start = time.perf_counter()
    with FlightRecorder(path) as rec:
        for k in range(steps):
            t = T0_NS + k * PERIOD_NS
            t_s = k * 0.01
            ts32, ts16 = k * 100, (k * 100) & 0xFFFF
            north, east = 2.0 * math.sin(0.05 * t_s), 1.5 * math.sin(0.1 * t_s)
            rec.record("in", Wrench(0.1, -0.1, -17.0, 0.0, 0.01, 0.0, 0, ts32).pack(), time_ns=t)
            rec.record("in", CInputs.from_servos([2048] * 8 + [3000], ts16).pack(), time_ns=t)
            rec.record("in", MInputs(0.01, -0.02, 0.03, 0.0, ts16).pack(), time_ns=t)
            rec.record("in", EEForce(1.5, 0.0, 0.0, 0.0, ts32).pack(), time_ns=t)
            rec.record("in", Joystick(512, 600, 512, 512, 0, ts16).pack(), time_ns=t)
            pose = Pose(north, east, -1.0, 0.01, -0.02, 0.1 * t_s % 3.0, ts32)
            rec.record("out", pose.pack(), time_ns=t + 200_000)
            rec.record("out", Omega(512, 515, 509, ts16).pack(), time_ns=t + 200_000)
            force = 1.5 if (k // 1000) % 2 else 0.0
            ms = MState(0.12, 0.0, 0.0, 0.0, force, 0.0, 0.0, ts32)
            rec.record("out", ms.pack(), time_ns=t + 200_000)
            if k % 200 == 0:
                wps = Waypoints(
                    (Waypoint(1, 2.0, 0.0, -1.0, 0.0, 1.0), Waypoint(2, 0.0, 1.5, -1.0, 0.0, 1.0)),
                    ts32,
                )
                rec.record("out", wps.pack(), time_ns=t + 300_000)
            if k % FRAME_EVERY == 0:
                rgba = np.roll(base, k // FRAME_EVERY, axis=1).tobytes()
                for camera in (0, 1):
                    for frag in fragment_frame(camera, k, WIDTH, HEIGHT, rgba, ts32):
                        rec.record("out", frag.pack(), time_ns=t + 400_000)
    print(
        f"synthesised {minutes:g} min ({steps} steps) in {time.perf_counter() - t_start:.1f} s: "
        f"{path} ({path.stat().st_size / 1e6:.0f} MB)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--cache", type=Path, default=None, help="flight MCAP to (re)use")
    args = parser.parse_args()
    cache = (
        args.cache
        or Path(tempfile.gettempdir()) / f"airobots_bench_replay_{args.minutes:g}min.mcap"
    )
    if not cache.is_file():
        synthesise(cache, args.minutes)
    airobots = Path(sys.executable).with_name("airobots")
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "flight.rrd"
        for _ in range(args.repeats):
            start = time.perf_counter()
            subprocess.run(
                [str(airobots), "replay", str(cache), "--save", str(out), "-q"], check=True
            )
            times.append(time.perf_counter() - start)
            size_mb = out.stat().st_size / 1e6
            out.unlink()
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    peak_mb = usage.ru_maxrss / 1024
    cpu_s = (usage.ru_utime + usage.ru_stime) / args.repeats
    median = statistics.median(times)
    load = os.getloadavg()[0]
    print(
        f"replay {args.minutes:g} min flight -> .rrd ({size_mb:.0f} MB): median {median:.2f} s "
        f"over {args.repeats} runs (min {min(times):.2f} s), {cpu_s:.2f} s CPU a run, "
        f"peak memory {peak_mb:.0f} MB, load average {load:.1f}; "
        f"goal < 10 s: {'met' if median < 10 else 'NOT met'}"
    )


if __name__ == "__main__":
    main()

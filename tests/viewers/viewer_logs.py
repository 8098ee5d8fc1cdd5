"""Constructed flight logs with known geometry, written through the real FlightRecorder."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from airobots.codecs import (
    CInputs,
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
from airobots.models.trajectory import PLAN_ATTACHMENT, plan_csv
from airobots.recorder.events import INFO
from airobots.recorder.flight_recorder import FlightRecorder

T0_NS = 1_765_000_000_000_000_000  # a 2025 wall time
PERIOD_NS = 10_000_000  # 100 Hz
SPEED_MPS = 0.5
OFFSET_EAST_M = 0.2  # the flown path runs this far east of the plan
ALT_M = 1.0
CONTACT = range(300, 400)  # steps pressing the wall, force 1 + 0.01 (k - 300) N along +x
FRAME_EVERY = 10  # a left-camera frame every 10 steps (10 Hz)
WIDTH, HEIGHT = 16, 12


def planned_ned(t_s: np.ndarray) -> np.ndarray:
    """The plan: north at SPEED_MPS, ALT_M up, from the origin."""
    t = np.asarray(t_s, dtype=np.float64)
    return np.stack([SPEED_MPS * t, np.zeros_like(t), np.full_like(t, -ALT_M)], axis=-1)


def write_flight(
    path: Path, steps: int = 500, attach_plan: bool = True, frames: bool = True, lag_s: float = 0.0
) -> dict[str, int]:
    """A 100 Hz flight along the plan, OFFSET_EAST_M east and `lag_s` late; returns the
    number of packets of each kind it wrote."""
    counts = dict.fromkeys(
        ("POSE", "MSTATE", "WRENCH", "OMEGA", "MINPUTS", "JOYSTICK", "CINPUTS", "frames", "events"),
        0,
    )
    rgba = (np.arange(WIDTH * HEIGHT * 4) % 251).astype(np.uint8).tobytes()
    rec = FlightRecorder(path)
    wps = Waypoints(
        (Waypoint(1, 1.0, 0.0, -ALT_M, 0.0, 0.0), Waypoint(2, 2.0, 0.0, -ALT_M, 0.0, 0.0)), 0
    )
    rec.record("out", wps.pack(), time_ns=T0_NS)
    for k in range(steps):
        t = T0_NS + k * PERIOD_NS
        ts32, ts16 = k * 100, (k * 100) % (1 << 16)  # ticks of 1e-4 s
        north = SPEED_MPS * max(0.0, k * 0.01 - lag_s)
        rec.record("in", Wrench(0.0, 0.0, -9.81, 0.0, 0.0, 0.01 * k, 0, ts32).pack(), time_ns=t + 1)
        rec.record("in", MInputs(0.01, -0.02, 0.03, 0.0, ts16).pack(), time_ns=t + 2)
        rec.record("in", CInputs.from_servos([2048] * 8 + [3000], ts16).pack(), time_ns=t + 3)
        pose = Pose(north, OFFSET_EAST_M, -ALT_M, 0.0, 0.0, 0.0, ts32)
        rec.record("out", pose.pack(), time_ns=t + 4)
        rec.record("out", Omega(512, 520, 500, ts16).pack(), time_ns=t + 5)
        fx = 1.0 + 0.01 * (k - CONTACT.start) if k in CONTACT else 0.0
        rec.record("out", MState(0.12, 0.0, 0.0, 0.0, fx, 0.0, 0.0, ts32).pack(), time_ns=t + 6)
        counts["POSE"] += 1
        counts["MSTATE"] += 1
        counts["WRENCH"] += 1
        counts["OMEGA"] += 1
        counts["MINPUTS"] += 1
        counts["CINPUTS"] += 1
        if k % 10 == 0:
            rec.record("in", Joystick(512, 600, 512, 512, 0, ts16).pack(), time_ns=t + 7)
            counts["JOYSTICK"] += 1
        if frames and k % FRAME_EVERY == 0:
            for frag in fragment_frame(0, k, WIDTH, HEIGHT, rgba, ts32, max_payload=300):
                rec.record("out", frag.pack(), time_ns=t + 8)
            counts["frames"] += 1
    for k in (0, steps - 1):
        rec.log_event(T0_NS + k * PERIOD_NS, INFO, "test", f"step {k}")
        counts["events"] += 1
    if attach_plan:
        t_s = np.array([0.0, steps * 0.01])
        p = planned_ned(t_s)
        rec.attach(PLAN_ATTACHMENT, "text/csv", plan_csv("t,x,y,z", [t_s, *p.T]))
    rec.close()
    return counts

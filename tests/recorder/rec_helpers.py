"""Synthetic flights for the recorder tests: known packets with known values."""

from __future__ import annotations

import numpy as np

from airobots.codecs import (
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

T0_NS = 1_765_000_000_000_000_000  # a 2025 wall time
PERIOD_NS = 10_000_000
GS = ("127.0.0.1", 40001)
SIM = ("127.0.0.1", 9020)


def flight(steps: int, frames_every: int = 0, width: int = 32, height: int = 24):
    """(direction, datagram, src, dst, time_ns) of a small flight, 100 Hz.

    Every step: WRENCH and MINPUTS in, POSE, OMEGA and MSTATE out; a JOYSTICK
    every 10 steps with ENGINE_START pressed once; a left-camera frame every
    `frames_every` steps; one WAYPOINTS at the start.
    """
    out = []
    rgba = (np.arange(width * height * 4) % 251).astype(np.uint8).tobytes()
    wps = Waypoints(
        (Waypoint(1, 1.0, 2.0, -3.0, 0.5, 2.0), Waypoint(2, 4.0, 2.0, -3.0, 0.0, 1.0)), 0
    )
    out.append(("out", wps.pack(), SIM, GS, T0_NS))
    for k in range(steps):
        t = T0_NS + k * PERIOD_NS
        tick = k * 100  # the sender's clock: 1e-4 s ticks, 100 a period (PROTOCOL.md)
        ts = tick % (1 << 16)
        out.append(
            ("in", Wrench(0.1 * k, -0.2, -9.81, 0.01, -0.02, 0.03, 0, tick).pack(), GS, SIM, t + 1)
        )
        out.append(("in", MInputs(0.01, -0.02, 0.03, 0.0, ts).pack(), GS, SIM, t + 2))
        out.append(("out", Pose(0.01 * k, 0.5, -1.0, 0.0, 0.0, 0.25, tick).pack(), SIM, GS, t + 3))
        out.append(("out", Omega(512, 520, 500, ts).pack(), SIM, GS, t + 4))
        out.append(("out", MState(0.1, 0.0, 0.2, 0.0, 0.0, 0.0, 1.5, tick).pack(), SIM, GS, t + 5))
        if k % 10 == 0:
            buttons = 8 if k == 10 else 0
            out.append(("in", Joystick(512, 600, 512, 512, buttons, ts).pack(), GS, SIM, t + 6))
        if frames_every and k % frames_every == 0:
            for frag in fragment_frame(0, k, width, height, rgba, tick, max_payload=1000):
                out.append(("out", frag.pack(), SIM, GS, t + 7))
    return out

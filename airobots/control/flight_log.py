"""What the ground station saw and did, period by period, as arrays.

`FlightTrace` is a `GroundStation.on_step` hook: it keeps the telemetry time,
the flown and reference positions, the mode and mission phase, and the
measured tool force of every period; `summary` turns it into the demo's
figures (`airobots.control.metrics`), and `planned_path_csv` gives the
planned path as the log attachment `compare` and `replay` read.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from airobots.control.metrics import FlightSummary, summarize
from airobots.control.station import ReceivedTelemetry, StationStep
from airobots.models.mission import Mission
from airobots.models.vec3 import Vec3

FloatArray = npt.NDArray[np.float64]


class FlightTrace:
    """Per-period record of a flight; call it with each (StationStep, ReceivedTelemetry)."""

    def __init__(self) -> None:
        self._time_ns: list[int] = []
        self._pos: list[Vec3] = []
        self._ref: list[Vec3] = []
        self._force: list[float] = []
        self.phases: list[str] = []
        self.modes: list[str] = []
        self.events: list[tuple[int, str]] = []  # (time ns, text) of every mode change

    def __call__(self, step: StationStep, telemetry: ReceivedTelemetry) -> None:
        self._time_ns.append(step.time_ns)
        self._pos.append(step.state.pos_ned_m)
        self._ref.append(step.reference.pos_ned_m)
        m = telemetry.mstate
        self._force.append(0.0 if m is None else math.sqrt(m.fx_n**2 + m.fy_n**2 + m.fz_n**2))
        self.phases.append(step.phase)
        self.modes.append(step.mode.value)
        if step.transition is not None:
            tr_ = step.transition
            self.events.append(
                (
                    step.time_ns,
                    f"mode {tr_.before.value} -> {tr_.after.value} (buttons {tr_.button})",
                )
            )

    def __len__(self) -> int:
        return len(self._time_ns)

    @property
    def time_ns(self) -> npt.NDArray[np.int64]:
        """Telemetry times (ns, the simulator's clock)."""
        return np.asarray(self._time_ns, dtype=np.int64)

    @property
    def pos_ned_m(self) -> FloatArray:
        """Flown CoM positions (N, 3), NED, m."""
        return np.asarray(self._pos, dtype=np.float64).reshape(-1, 3)

    @property
    def ref_ned_m(self) -> FloatArray:
        """Reference positions (N, 3), NED, m."""
        return np.asarray(self._ref, dtype=np.float64).reshape(-1, 3)

    @property
    def force_n(self) -> FloatArray:
        """Measured tool force magnitude (N) of each period."""
        return np.asarray(self._force, dtype=np.float64)

    def in_phase(self, phase: str) -> npt.NDArray[np.bool_]:
        """Mask of the periods of one mission phase ('slide', 'press', ...)."""
        return np.array([p == phase for p in self.phases], dtype=bool)

    def summary(self, planned_path_ned_m: npt.ArrayLike, mission: Mission) -> FlightSummary:
        """The demo's figures: flight time, path deviation, waypoint errors, sliding force."""
        pos = self.pos_ned_m
        waypoints = np.array([w.pos_ned_m for w in mission.waypoints]).reshape(-1, 3)
        landed_z = float(pos[0, 2]) if len(pos) else 0.0
        return summarize(
            self.time_ns,
            pos,
            planned_path_ned_m,
            waypoints,
            self.force_n,
            self.in_phase("slide"),
            landed_z,
        )


def planned_path_csv(planned_path_ned_m: npt.ArrayLike) -> bytes:
    """The untimed planned path as the log attachment (`trajectory.PLAN_ATTACHMENT`)."""
    path = np.asarray(planned_path_ned_m, dtype=np.float64).reshape(-1, 3)
    lines = ["t,x,y,z"] + [f",{x:.6f},{y:.6f},{z:.6f}" for x, y, z in path]
    return ("\n".join(lines) + "\n").encode()


def reference_csv(time_ns: npt.ArrayLike, ref_ned_m: npt.ArrayLike) -> bytes:
    """The ground station's own timed reference as the log attachment
    (`trajectory.REFERENCE_ATTACHMENT`): rows t,x,y,z, t the sim time (s) of each period."""
    t = np.asarray(time_ns, dtype=np.int64)
    ref = np.asarray(ref_ned_m, dtype=np.float64).reshape(-1, 3)
    lines = ["t,x,y,z"] + [
        f"{ti / 1e9:.4f},{x:.6f},{y:.6f},{z:.6f}" for ti, (x, y, z) in zip(t, ref, strict=True)
    ]
    return ("\n".join(lines) + "\n").encode()

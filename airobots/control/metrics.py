"""Flight figures from arrays: the numbers `airobots demo` prints.

The planned-against-flown maths lives in `airobots.models.trajectory`, shared
with `airobots compare` and `replay`, so the demo's summary and a comparison
of its log give the same numbers. What is only the ground station's (settling
of a step, holding a point) is here. Time in ns, positions NED in m, forces in N.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from airobots.models import trajectory as tr
from airobots.models.trajectory import ForceStats

FloatArray = npt.NDArray[np.float64]
REACH_RADIUS_M = 0.05  # a waypoint counts as reached within this distance


def hold_error_m(pos_m: npt.ArrayLike, target_m: npt.ArrayLike) -> float:
    """The largest distance (m) of positions (N, 3) from one target point."""
    p = np.asarray(pos_m, dtype=np.float64).reshape(-1, 3)
    return float(np.linalg.norm(p - np.asarray(target_m, dtype=np.float64), axis=1).max())


def settling_time_s(
    time_ns: npt.ArrayLike, value: npt.ArrayLike, target: float, band: float, start_ns: int
) -> float:
    """Time (s) after `start_ns` from which `value` stays within `band` of `target`.

    inf if it never settles (or is still outside at the last sample).
    """
    t = np.asarray(time_ns, dtype=np.int64)
    v = np.asarray(value, dtype=np.float64)
    after = t >= start_ns
    t, v = t[after], v[after]
    if not len(t):
        return float("inf")
    outside = np.flatnonzero(np.abs(v - target) > band)
    if not len(outside):
        return 0.0
    last = int(outside[-1])
    if last == len(t) - 1:
        return float("inf")
    return float(t[last + 1] - start_ns) / 1e9


@dataclass(frozen=True, slots=True)
class FlightSummary:
    """The demo's figures for one flight."""

    flight_time_s: float
    max_path_deviation_m: float
    waypoint_errors_m: tuple[float, ...]
    slide_force: ForceStats


def summarize(
    time_ns: npt.ArrayLike,
    pos_ned_m: npt.ArrayLike,
    planned_path_ned_m: npt.ArrayLike,
    waypoints_ned_m: npt.ArrayLike,
    force_n: npt.ArrayLike,
    sliding: npt.ArrayLike,
    landed_z_ned_m: float,
) -> FlightSummary:
    """Flight time (s), largest distance from the planned path (m), closest approach of
    each waypoint (m), and the contact force (N, |F|) over the `sliding` samples."""
    pos = np.asarray(pos_ned_m, dtype=np.float64).reshape(-1, 3)
    approaches = tr.closest_approaches(time_ns, pos, waypoints_ned_m, REACH_RADIUS_M)
    path = np.asarray(planned_path_ned_m, dtype=np.float64).reshape(-1, 3)
    deviation = float(tr.cross_track_m(pos, path).max()) if len(path) and len(pos) else 0.0
    return FlightSummary(
        flight_time_s=tr.flight_time_s(time_ns, pos[:, 2], landed_z_ned_m),
        max_path_deviation_m=deviation,
        waypoint_errors_m=tuple(a.distance_m for a in approaches),
        slide_force=tr.force_stats(force_n, sliding),
    )

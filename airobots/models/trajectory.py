"""Planned against flown: the trajectory maths `compare`, `replay` and the demo summary share.

Plain numpy in, numbers out: times are int64 ns, positions (N, 3) world NED in
m, forces in N. The flown trajectory is a sampled curve; the plan is either a
timed series (a setpoint per instant, compared at equal times) or an untimed
polyline through waypoints (compared by distance).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

CONTACT_ON_N = 0.1  # a measured tool force above this counts as touching the wall
AIRBORNE_CLEARANCE_M = 0.02  # higher than this above the landed height = flying
_BLOCK = 4096  # points per block in the polyline distance
# point-segment pairs per block, ~100 B of temporaries each: 1M pairs (100 MB) was the peak
# of a replay or compare whose plan has over 256 segments (a 30-minute patrol: 330), so the
# peak grew with the plan up to it. 4096 pairs keep each array under glibc's 128 kB mmap
# threshold: 2^16-2^17 pairs (3-7 MB arrays) took twice the CPU in page faults (60k points
# against 330 segments: 4.2-4.5 s at 2^12, 9.4-10.6 s at 2^16), 400 kB of temporaries
_PAIRS = 1 << 12


def _points(a: npt.ArrayLike) -> FloatArray:
    return np.asarray(a, dtype=np.float64).reshape(-1, 3)


def path_length_m(pos_m: npt.ArrayLike) -> float:
    """Length (m) of the polyline through positions (N, 3)."""
    p = _points(pos_m)
    if len(p) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def _segment_distances(
    p: FloatArray, a: FloatArray, ab: FloatArray, len2: FloatArray
) -> FloatArray:
    """(N, S) distance of each point to each segment [a, a + ab]."""
    ap = p[:, None, :] - a[None, :, :]
    t = np.einsum("nij,ij->ni", ap, ab) / np.where(len2 > 0, len2, 1.0)
    t = np.clip(t, 0.0, 1.0)
    nearest = a[None, :, :] + t[:, :, None] * ab[None, :, :]
    return np.asarray(np.linalg.norm(p[:, None, :] - nearest, axis=2))


def _distinct_segments(a: FloatArray, ab: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The segments (starts, vectors) without repeats, byte for byte, in first-seen order:
    a patrol's plan goes round the same square every lap, and the nearest of a set is the
    same however often a member repeats."""
    rows = np.ascontiguousarray(np.concatenate([a, ab], axis=1))
    keys = rows.view(np.dtype((np.void, rows.itemsize * rows.shape[1]))).ravel()
    _, first = np.unique(keys, return_index=True)
    if len(first) == len(a):
        return a, ab
    first.sort()
    return a[first], ab[first]


def cross_track_m(points_m: npt.ArrayLike, path_m: npt.ArrayLike) -> FloatArray:
    """Distance (m) of each point (N, 3) to the nearest segment of a polyline (M, 3).

    A one-point path is a point; an empty path raises ValueError.
    """
    p = _points(points_m)
    path = _points(path_m)
    if not len(path):
        raise ValueError("the planned path has no points")
    if len(path) == 1:
        return np.asarray(np.linalg.norm(p - path[0], axis=1))
    a, ab = _distinct_segments(path[:-1], path[1:] - path[:-1])
    len2 = np.einsum("ij,ij->i", ab, ab)
    out = np.full(len(p), np.inf)
    # blocks of points x blocks of segments: memory stays O(_PAIRS) for any sizes
    seg_block = max(1, min(len(a), _PAIRS // _BLOCK))
    for start in range(0, len(p), _BLOCK):
        block = p[start : start + _BLOCK]
        best = out[start : start + len(block)]
        for s0 in range(0, len(a), seg_block):
            s1 = s0 + seg_block
            d = _segment_distances(block, a[s0:s1], ab[s0:s1], len2[s0:s1]).min(axis=1)
            np.minimum(best, d, out=best)
    return out


def simplify_polyline(path_m: npt.ArrayLike, tolerance_m: float) -> FloatArray:
    """Douglas-Peucker: the fewest vertices of a polyline (M, 3) that keep every dropped
    vertex within `tolerance_m` (m) of the simplified one; ends always kept."""
    path = _points(path_m)
    if len(path) < 3:
        return path.copy()
    keep = np.zeros(len(path), dtype=bool)
    keep[[0, -1]] = True
    stack = [(0, len(path) - 1)]
    while stack:
        i, j = stack.pop()
        if j - i < 2:
            continue
        inner = path[i + 1 : j]
        d = cross_track_m(inner, path[[i, j]])
        k = int(np.argmax(d))
        if d[k] > tolerance_m:
            m = i + 1 + k
            keep[m] = True
            stack += [(i, m), (m, j)]
    return path[keep]


def interpolate_positions(
    time_ns: npt.ArrayLike, plan_time_ns: npt.ArrayLike, plan_pos_m: npt.ArrayLike
) -> tuple[FloatArray, BoolArray]:
    """The plan (times ns, positions (M, 3) m) linearly interpolated at `time_ns`.

    Returns ((N, 3) positions, (N,) mask of the times inside the plan's span);
    outside the span the positions hold the nearest end.
    """
    t = np.asarray(time_ns, dtype=np.int64)
    pt = np.asarray(plan_time_ns, dtype=np.int64)
    pp = _points(plan_pos_m)
    if len(pt) != len(pp) or not len(pt):
        raise ValueError(f"plan needs one time per position, got {len(pt)} and {len(pp)}")
    order = np.argsort(pt, kind="stable")
    pt, pp = pt[order], pp[order]
    # interpolate relative to the first plan time: float64 keeps ns exact there
    x = (t - pt[0]).astype(np.float64)
    xp = (pt - pt[0]).astype(np.float64)
    out = np.stack([np.interp(x, xp, pp[:, k]) for k in range(3)], axis=-1)
    inside = (t >= pt[0]) & (t <= pt[-1])
    return out, inside


@dataclass(frozen=True, slots=True)
class TimedError:
    """Position error of the flown samples against a timed plan, at equal times."""

    time_ns: IntArray  # the flown samples inside the plan's span
    error_ned_m: FloatArray  # (N, 3) flown minus planned
    error_m: FloatArray  # (N,) its norm

    @property
    def max_m(self) -> float:
        """Largest error (m); nan when no sample overlaps the plan."""
        return float(self.error_m.max()) if self.error_m.size else float("nan")

    @property
    def rms_m(self) -> float:
        """Root mean square error (m); nan when no sample overlaps the plan."""
        return float(np.sqrt(np.mean(self.error_m**2))) if self.error_m.size else float("nan")

    @property
    def mean_m(self) -> float:
        """Mean error (m); nan when no sample overlaps the plan."""
        return float(self.error_m.mean()) if self.error_m.size else float("nan")


def time_aligned_error(
    time_ns: npt.ArrayLike,
    pos_m: npt.ArrayLike,
    plan_time_ns: npt.ArrayLike,
    plan_pos_m: npt.ArrayLike,
) -> TimedError:
    """Flown positions (N, 3) at `time_ns` minus the timed plan interpolated at the same times."""
    t = np.asarray(time_ns, dtype=np.int64)
    p = _points(pos_m)
    planned, inside = interpolate_positions(t, plan_time_ns, plan_pos_m)
    err = p[inside] - planned[inside]
    return TimedError(t[inside], err, np.asarray(np.linalg.norm(err, axis=1)))


@dataclass(frozen=True, slots=True)
class Approach:
    """How close the flight came to one waypoint, and when."""

    distance_m: float  # closest approach; inf with no flown samples
    time_ns: int | None  # when the closest approach happened
    reached_ns: int | None  # first time within the acceptance radius, None if never


def closest_approaches(
    time_ns: npt.ArrayLike,
    pos_m: npt.ArrayLike,
    waypoints_m: npt.ArrayLike,
    radius_m: float,
) -> list[Approach]:
    """Per waypoint (K, 3): closest distance (m) of the flown positions (N, 3), its time,
    and the first time the flight came within `radius_m` of it."""
    t = np.asarray(time_ns, dtype=np.int64)
    p = _points(pos_m)
    out = []
    for w in _points(waypoints_m):
        if not len(p):
            out.append(Approach(float("inf"), None, None))
            continue
        d = np.linalg.norm(p - w, axis=1)
        k = int(np.argmin(d))
        within = np.flatnonzero(d <= radius_m)
        out.append(Approach(float(d[k]), int(t[k]), int(t[within[0]]) if len(within) else None))
    return out


def segments(mask: npt.ArrayLike) -> list[tuple[int, int]]:
    """Runs of True in a boolean series as (first index, last index + 1) pairs."""
    m = np.asarray(mask, dtype=bool)
    if not m.size:
        return []
    edges = np.diff(np.concatenate([[0], m.astype(np.int8), [0]]))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1)
    return [(int(s), int(e)) for s, e in zip(starts, ends, strict=True)]


@dataclass(frozen=True, slots=True)
class ForceStats:
    """A force series (N) over some window: population mean and standard deviation, extremes."""

    mean_n: float
    std_n: float
    min_n: float
    max_n: float
    samples: int
    lost_samples: int  # samples below CONTACT_ON_N: the tool was off the wall


def force_stats(force_n: npt.ArrayLike, mask: npt.ArrayLike | None = None) -> ForceStats:
    """Mean, standard deviation (ddof 0), extremes and lost-contact count of forces (N),
    optionally only where `mask` is True; nan figures for an empty window."""
    f = np.asarray(force_n, dtype=np.float64)
    if mask is not None:
        f = f[np.asarray(mask, dtype=bool)]
    if not f.size:
        nan = float("nan")
        return ForceStats(nan, nan, nan, nan, 0, 0)
    return ForceStats(
        float(f.mean()),
        float(f.std()),
        float(f.min()),
        float(f.max()),
        int(f.size),
        int(np.count_nonzero(f < CONTACT_ON_N)),
    )


def flight_time_s(time_ns: npt.ArrayLike, z_ned_m: npt.ArrayLike, landed_z_ned_m: float) -> float:
    """Time (s) from the first to the last sample more than `AIRBORNE_CLEARANCE_M` above the
    landed height (z NED, m)."""
    t = np.asarray(time_ns, dtype=np.int64)
    up = np.flatnonzero(
        np.asarray(z_ned_m, dtype=np.float64) < landed_z_ned_m - AIRBORNE_CLEARANCE_M
    )
    if not len(up):
        return 0.0
    return float(t[up[-1]] - t[up[0]]) / 1e9


# A log carries its plan as a CSV attachment of this name: rows t,x,y,z[,yaw] with t in s
# from the flight's first POSE, x, y, z world NED in m, yaw in rad (t empty: untimed path).
PLAN_ATTACHMENT = "planned_path.csv"
ATTITUDE_PLAN_ATTACHMENT = "planned_attitude.csv"  # rows t,roll,pitch,yaw (s, rad)
# The ground station's timed reference, period by period: rows t,x,y,z with t the sim time in
# s (the POSE clock itself, not from the first POSE), x, y, z world NED in m.
REFERENCE_ATTACHMENT = "reference.csv"


def plan_csv(header: str, columns: list[npt.ArrayLike]) -> bytes:
    """A plan attachment's bytes: `header` ('t,x,y,z,yaw') then one row per sample."""
    import io

    out = io.StringIO()
    out.write(header + "\n")
    np.savetxt(
        out,
        np.stack([np.asarray(c, dtype=np.float64) for c in columns], axis=-1),
        delimiter=",",
        fmt="%.10g",
    )
    return out.getvalue().encode()

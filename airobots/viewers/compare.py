"""Planned against flown: the numbers of `airobots compare`.

Times in the report are seconds from the flight's first POSE sample on the
sim clock (the packets' own Timestamps, as the ground station sees them,
through `airobots.log.timebase`); lengths in m, forces in N. The error that
`--max-error` checks is the time-aligned one when the plan has times or the
log carries the ground station's timed reference, else the cross-track
distance to the planned path. Waypoints are counted in mission order (each
one only after the one before it was reached), and contact segments are
debounced (CONTACT_GAP_S, CONTACT_MIN_S). Means, RMS and standard deviations are summed
in blocks (`models.block_stats`): numpy's own figures for up to BLOCK samples, and the same
figures whether the flight is read whole (here) or window by window (`compare_stream`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from airobots.codecs import PacketType, phase_name
from airobots.errors import ViewerError
from airobots.log.flight import Channel, Flight
from airobots.log.timebase import segment_starts, segments_span_ns
from airobots.models import trajectory as tr
from airobots.models.block_stats import BlockStats
from airobots.viewers.plan import Plan

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
REACH_RADIUS_M = 0.10  # a waypoint counts as reached within this distance
# Contact segments are debounced: touches separated by less than CONTACT_GAP_S are one
# segment, and a segment shorter than CONTACT_MIN_S (a brush or a bounce) is no contact.
CONTACT_GAP_S = 0.25
CONTACT_MIN_S = 0.25
SIMPLIFY_ABOVE = 2000  # plans with more vertices are simplified for the cross-track distance
SIMPLIFY_TOLERANCE_M = 1e-4  # so the cross-track distance moves by at most 0.1 mm


@dataclass(frozen=True)
class WaypointResult:
    """Closest approach to one planned waypoint."""

    label: str
    pos_ned_m: tuple[float, float, float]
    closest_m: float
    closest_at_s: float | None  # s from the first POSE
    reached_at_s: float | None  # first time within REACH_RADIUS_M


@dataclass(frozen=True)
class ContactSegment:
    """One stretch of contact (tool force above CONTACT_ON_N)."""

    start_s: float
    end_s: float
    force: tr.ForceStats


@dataclass(frozen=True)
class Comparison:
    """Everything `compare` reports."""

    log: str
    plan: str
    samples: int
    duration_s: float  # first to last POSE
    flight_time_s: float  # airborne: more than 2 cm above the first pose's height
    path_length_m: float
    planned_length_m: float
    cross_track_max_m: float
    cross_track_mean_m: float
    cross_track_rms_m: float
    timed_samples: int  # 0 for an untimed plan
    timed_max_m: float
    timed_mean_m: float
    timed_rms_m: float
    attitude_rms_rad: tuple[float, float, float] | None  # roll, pitch, yaw vs setpoints
    waypoints: tuple[WaypointResult, ...]
    contact: tr.ForceStats  # over all contact samples
    contact_segments: tuple[ContactSegment, ...]
    slide_force: tr.ForceStats | None  # over the mission's 'slide' phase, when the log says
    error_kind: str  # 'time-aligned' or 'cross-track'
    # runs of the POSE clock (more than 1: it restarted or stepped back, each a segment;
    # `duration_s` adds their spans up)
    sim_segments: int = 1

    @property
    def error_m(self) -> float:
        """The largest error (m) that --max-error is checked against; nan without a path."""
        if self.error_kind == "time-aligned":
            return self.timed_max_m
        return self.cross_track_max_m if self.error_kind == "cross-track" else float("nan")

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready report (nan and inf become None)."""
        out = asdict(self)
        out["error_m"] = self.error_m
        out["duration_clock"] = "sim"  # durations and times: the POSE timestamps' clock
        if self.sim_segments == 1:  # a clock without restarts: the report as it was
            del out["sim_segments"]
        return _clean(out)


@dataclass(frozen=True)
class ErrorSeries:
    """Per-sample figures for plots and replay."""

    time_ns: IntArray  # flown POSE sim times
    log_ns: IntArray  # and their log times
    pos_ned_m: FloatArray  # (N, 3)
    cross_track_m: FloatArray  # (N,)
    timed_time_ns: IntArray  # samples inside the plan's span (sim clock)
    timed_error_m: FloatArray


def _clean(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    return value


def flown_positions(flight: Flight) -> tuple[IntArray, FloatArray]:
    """(sim times ns, (N, 3) NED m) of the flight's POSE samples, re-sent ones left out;
    ViewerError if none."""
    pose = _fresh(flight, PacketType.POSE)
    if pose is None or not len(pose):
        raise ViewerError(f"{flight.path.name} has no POSE samples: nothing was flown")
    r = pose.records
    return pose.sim_ns, np.stack([r["x_m"], r["y_m"], r["z_m"]], axis=-1).astype(np.float64)


def _fresh(flight: Flight, ptype: PacketType) -> Channel | None:
    ch = flight.channel(ptype)
    return None if ch is None else ch.fresh()


def contact_force_n(flight: Flight) -> tuple[IntArray, FloatArray]:
    """(sim times ns, |F| in N) of the end-effector force sensor (MSTATE), re-sent left out."""
    ms = _fresh(flight, PacketType.MSTATE)
    if ms is None or not len(ms):
        return np.empty(0, np.int64), np.empty(0)
    r = ms.records
    f = np.sqrt(r["fx_n"] ** 2 + r["fy_n"] ** 2 + r["fz_n"] ** 2).astype(np.float64)
    return ms.sim_ns, f


class ForceFigures:
    """`trajectory.force_stats` of forces (N) added in pieces, in blocks (BlockStats)."""

    def __init__(self) -> None:
        self.values = BlockStats()
        self.lost = 0

    def add(self, force_n: FloatArray) -> None:
        """The next forces, in time order."""
        self.values.add(force_n)
        self.lost += int(np.count_nonzero(force_n < tr.CONTACT_ON_N))

    def stats(self) -> tr.ForceStats:
        """Mean, std (ddof 0), extremes, count and lost count; NaN figures without samples."""
        v = self.values
        if not v.n:
            nan = float("nan")
            return tr.ForceStats(nan, nan, nan, nan, 0, 0)
        return tr.ForceStats(float(v.mean()), float(v.std()), v.min(), v.max(), v.n, self.lost)


def force_figures(force_n: FloatArray) -> tr.ForceStats:
    """`trajectory.force_stats(force_n)`, summed in blocks as compare sums every figure."""
    figures = ForceFigures()
    figures.add(force_n)
    return figures.stats()


def error_figures(errors: BlockStats) -> tuple[float, float, float]:
    """Max, mean and RMS (m) of per-sample errors; NaN without samples."""
    return errors.max(), float(errors.mean()), float(errors.rms())


def _blocks(values: FloatArray, width: int = 0) -> BlockStats:
    out = BlockStats(width)
    out.add(values)
    return out


def path_length_m(steps_m: BlockStats) -> float:
    """The flown path's length (m) from its steps (the distances between samples)."""
    return float(steps_m.sum()) if steps_m.n else 0.0


def no_plan() -> Plan:
    """The empty plan a flight is compared against when none is given."""
    return Plan("none", np.empty((0, 3)), None, None, np.empty((0, 3)), ())


def waypoint_results(
    plan: Plan, approaches: Sequence[tr.Approach], origin_ns: int
) -> tuple[WaypointResult, ...]:
    """Each planned waypoint with its closest approach, times relative to `origin_ns`."""

    def rel(ns: int | None) -> float | None:
        return None if ns is None else (ns - origin_ns) / 1e9

    return tuple(
        WaypointResult(
            label,
            (float(w[0]), float(w[1]), float(w[2])),
            a.distance_m,
            rel(a.time_ns),
            rel(a.reached_ns),
        )
        for label, w, a in zip(plan.waypoint_labels, plan.waypoints_ned_m, approaches, strict=True)
    )


def compare_flight(flight: Flight, plan: Plan | None) -> tuple[Comparison, ErrorSeries]:
    """Hold the flown POSE trajectory against `plan`; without a plan (or with an
    attitude-only one) only the flight's own figures are filled in."""
    t, pos = flown_positions(flight)
    origin = int(t[0])
    if plan is None:
        plan = no_plan()

    cross, timed = sample_errors(t, pos, plan, cross_track_path(plan))
    approaches = approaches_in_order(t, pos, plan.waypoints_ned_m, REACH_RADIUS_M)
    waypoints = waypoint_results(plan, approaches, origin)
    ft, force = contact_force_n(flight)
    touching = force > tr.CONTACT_ON_N
    segs = tuple(
        ContactSegment(
            (int(ft[a]) - origin) / 1e9,
            (int(ft[b - 1]) - origin) / 1e9,
            force_figures(force[a:b][touching[a:b]]),
        )
        for a, b in contact_segments(ft, touching)
    )
    cross_max, cross_mean, cross_rms = error_figures(_blocks(cross))
    timed_max, timed_mean, timed_rms = error_figures(_blocks(timed.error_m))
    report = Comparison(
        log=str(flight.path),
        plan=plan.source,
        samples=len(t),
        duration_s=segments_span_ns(t) / 1e9,
        sim_segments=len(segment_starts(t)) + 1,
        flight_time_s=tr.flight_time_s(t, pos[:, 2], float(pos[0, 2])),
        path_length_m=path_length_m(_blocks(np.linalg.norm(np.diff(pos, axis=0), axis=1))),
        planned_length_m=tr.path_length_m(plan.pos_ned_m),
        cross_track_max_m=cross_max,
        cross_track_mean_m=cross_mean,
        cross_track_rms_m=cross_rms,
        attitude_rms_rad=_attitude_rms(t, flight, plan),
        timed_samples=len(timed.time_ns),
        timed_max_m=timed_max,
        timed_mean_m=timed_mean,
        timed_rms_m=timed_rms,
        waypoints=waypoints,
        contact=force_figures(force[touching]),
        contact_segments=segs,
        slide_force=_phase_force(flight, ft, force, "slide"),
        error_kind=(
            "time-aligned" if len(timed.time_ns) else "cross-track" if plan.has_path else "none"
        ),
    )
    pose = _fresh(flight, PacketType.POSE)
    assert pose is not None
    return report, ErrorSeries(t, pose.time_ns, pos, cross, timed.time_ns, timed.error_m)


def cross_track_path(plan: Plan) -> FloatArray:
    """The polyline the cross-track distance is measured to."""
    path = plan.pos_ned_m
    if len(path) > SIMPLIFY_ABOVE:  # a dense timed plan: the same path with far fewer vertices
        path = tr.simplify_polyline(path, SIMPLIFY_TOLERANCE_M)
    return path


def sample_errors(
    t: IntArray, pos: FloatArray, plan: Plan, path: FloatArray
) -> tuple[FloatArray, tr.TimedError]:
    """Each sample's cross-track distance and time-aligned error (each its own: a block of
    samples gets the numbers the whole flight gives them)."""
    cross = tr.cross_track_m(pos, path) if plan.has_path else np.full(len(t), np.nan)
    if plan.time_ns is not None and plan.has_path:
        timed = tr.time_aligned_error(t, pos, plan.time_ns, plan.pos_ned_m)
    elif plan.reference_time_ns is not None and plan.reference_ned_m is not None:
        timed = tr.time_aligned_error(t, pos, plan.reference_time_ns, plan.reference_ned_m)
    else:
        timed = tr.TimedError(np.empty(0, np.int64), np.empty((0, 3)), np.empty(0))
    return cross, timed


ERROR_BLOCK = 16384  # POSE samples whose errors are computed at once by error_series


def error_series(flight: Flight, plan: Plan, block: int = ERROR_BLOCK) -> Iterator[ErrorSeries]:
    """compare_flight's ErrorSeries block by block of `block` POSE samples (the same
    numbers), so a long flight's errors never sit in memory whole; none without POSE."""
    pose = flight.channel(PacketType.POSE)
    if pose is None or not len(pose):
        return
    path = cross_track_path(plan)
    for start in range(0, len(pose), block):
        sl = slice(start, start + block)
        r = pose.records[sl]
        t = pose.sim_ns[sl]
        pos = np.stack([r["x_m"], r["y_m"], r["z_m"]], axis=-1).astype(np.float64)
        cross, timed = sample_errors(t, pos, plan, path)
        yield ErrorSeries(t, pose.time_ns[sl], pos, cross, timed.time_ns, timed.error_m)


def approaches_in_order(
    time_ns: IntArray, pos_ned_m: FloatArray, waypoints_ned_m: FloatArray, radius_m: float
) -> list[tr.Approach]:
    """Closest approach to each waypoint in mission order: each one is looked for only after
    the one before it was reached (never reached: after its closest approach), so a
    waypoint that lies on an earlier leg (the climb) is not counted before its turn."""
    out: list[tr.Approach] = []
    start = 0
    for w in np.asarray(waypoints_ned_m, dtype=np.float64).reshape(-1, 3):
        a = tr.closest_approaches(time_ns[start:], pos_ned_m[start:], w[None, :], radius_m)[0]
        out.append(a)
        mark = a.reached_ns if a.reached_ns is not None else a.time_ns
        if mark is not None:
            start = int(np.searchsorted(time_ns, mark, side="left"))
    return out


def contact_segments(time_ns: IntArray, touching: npt.NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Debounced runs of contact as (first index, last index + 1): runs apart by less than
    CONTACT_GAP_S merge, and merged runs shorter than CONTACT_MIN_S are dropped."""
    merged: list[tuple[int, int]] = []
    for a, b in tr.segments(touching):
        if merged and time_ns[a] - time_ns[merged[-1][1] - 1] < CONTACT_GAP_S * 1e9:
            merged[-1] = (merged[-1][0], b)
        else:
            merged.append((a, b))
    return [(a, b) for a, b in merged if time_ns[b - 1] - time_ns[a] >= CONTACT_MIN_S * 1e9]


PHASE_EVENT = re.compile(r"^(.+?) at (-?\d+) ns$")  # phase names may have spaces


def phases(flight: Flight) -> tuple[IntArray, list[str]]:
    """Mission phase changes the ground station logged (events named 'phase', message
    '<phase> at <sim time> ns'), else those of the REFERENCE packets it published
    (control.publish): (sim times ns, phase names), in time order."""
    found = []
    for e in flight.events:
        m = PHASE_EVENT.match(e.message) if e.name == "phase" else None
        if m is not None:
            found.append((int(m.group(2)), m.group(1)))
    ref = flight.channel(PacketType.REFERENCE)
    if not found and ref is not None and len(ref):
        codes = ref.records["phase"].astype(np.int64)
        changes = np.flatnonzero(np.r_[True, codes[1:] != codes[:-1]])
        found = [(int(ref.sim_ns[i]), phase_name(int(codes[i]))) for i in changes]
    found.sort()
    return np.array([t for t, _ in found], dtype=np.int64), [p for _, p in found]


def _phase_force(
    flight: Flight, time_ns: IntArray, force_n: FloatArray, phase: str
) -> tr.ForceStats | None:
    """Force statistics over the samples (sim times) of one mission phase; None when the
    log has no phase events."""
    times, names = phases(flight)
    if not len(times):
        return None
    k = np.searchsorted(times, time_ns, side="right") - 1
    named = np.array([*names, ""], dtype=object)[np.where(k >= 0, k, len(names))]
    return force_figures(force_n[named == phase])


def _attitude_rms(t: IntArray, flight: Flight, plan: Plan) -> tuple[float, float, float] | None:
    """RMS (rad) of flown minus planned roll, pitch, yaw (wrapped), at the POSE times
    inside the setpoints' span; None without attitude setpoints."""
    if plan.attitude_time_ns is None or plan.attitude_rad is None or not len(plan.attitude_rad):
        return None
    pose = _fresh(flight, PacketType.POSE)
    assert pose is not None
    flown = np.stack(
        [pose.records[k] for k in ("roll_rad", "pitch_rad", "yaw_rad")], axis=-1
    ).astype(np.float64)
    at = plan.attitude_time_ns
    inside = (t >= at[0]) & (t <= at[-1])
    if not inside.any():
        return None
    base = int(at[0])
    x = (t[inside] - base).astype(np.float64)
    xp = (at - base).astype(np.float64)
    # interpolate the setpoint angles unwrapped, so yaw does not swing through zero
    sp = np.stack([np.interp(x, xp, np.unwrap(plan.attitude_rad[:, k])) for k in range(3)], axis=-1)
    rms = _blocks(np.angle(np.exp(1j * (flown[inside] - sp))), 3).rms()
    return (float(rms[0]), float(rms[1]), float(rms[2]))


def _f(value: float | None, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value:.{digits}f}"


def format_table(c: Comparison) -> str:
    """The report as an aligned text table."""
    rows = [
        ("log", c.log),
        ("plan", c.plan),
        ("pose samples", str(c.samples)),
        ("duration, sim time (s)", _f(c.duration_s, 2)),
        ("flight time, sim time (s)", _f(c.flight_time_s, 2)),
        ("path length flown / planned (m)", f"{_f(c.path_length_m)} / {_f(c.planned_length_m)}"),
        (
            "cross-track max / mean / rms (m)",
            f"{_f(c.cross_track_max_m)} / {_f(c.cross_track_mean_m)} / {_f(c.cross_track_rms_m)}",
        ),
    ]
    if c.sim_segments > 1:
        rows.insert(4, ("sim clock restarts", f"{c.sim_segments - 1} (durations add the runs up)"))
    if c.timed_samples:
        rows.append(
            (
                "time-aligned max / mean / rms (m)",
                f"{_f(c.timed_max_m)} / {_f(c.timed_mean_m)} / {_f(c.timed_rms_m)}"
                f"  ({c.timed_samples} samples)",
            )
        )
    if c.contact.samples:
        s = c.contact
        rows.append(
            (
                "contact force mean / std / max (N)",
                f"{_f(s.mean_n)} / {_f(s.std_n)} / {_f(s.max_n)}  "
                f"({s.samples} samples, {len(c.contact_segments)} segments)",
            )
        )
    if c.slide_force is not None and c.slide_force.samples:
        s = c.slide_force
        rows.append(
            (
                "force while sliding mean / std / min (N)",
                f"{_f(s.mean_n)} / {_f(s.std_n)} / {_f(s.min_n)}  ({s.samples} samples, "
                f"{s.lost_samples} off the wall)",
            )
        )
    if c.attitude_rms_rad is not None:
        r, p, y = (math.degrees(a) for a in c.attitude_rms_rad)
        rows.append(("attitude rms roll / pitch / yaw (deg)", f"{r:.2f} / {p:.2f} / {y:.2f}"))
    if c.error_kind == "none":
        rows.append(("position error", "no planned path to compare against"))
    else:
        rows.append((f"largest {c.error_kind} error (m)", _f(c.error_m)))
    width = max(len(k) for k, _ in rows)
    lines = [f"{k:<{width}}  {v}" for k, v in rows]
    if c.waypoints:
        lines.append("")
        lines.append(
            f"{'waypoint':<10} {'N':>8} {'E':>8} {'D':>8} {'closest m':>10} "
            f"{'at s':>8} {'reached s':>10}"
        )
        for w in c.waypoints:
            n, e, d = w.pos_ned_m
            lines.append(
                f"{w.label:<10} {n:8.2f} {e:8.2f} {d:8.2f} {_f(w.closest_m):>10} "
                f"{_f(w.closest_at_s, 2):>8} {_f(w.reached_at_s, 2):>10}"
            )
    if c.contact_segments:
        lines.append("")
        lines.append(
            f"{'contact':<8} {'from s':>8} {'to s':>8} {'mean N':>8} {'std N':>8} {'max N':>8}"
        )
        for i, seg in enumerate(c.contact_segments, start=1):
            lines.append(
                f"{i:<8} {seg.start_s:8.2f} {seg.end_s:8.2f} {_f(seg.force.mean_n):>8} "
                f"{_f(seg.force.std_n):>8} {_f(seg.force.max_n):>8}"
            )
    return "\n".join(lines)

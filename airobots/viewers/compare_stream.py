"""The `compare` report streamed: the log read window by window, in memory that does not
grow with the flight's records (issue 20).

Two passes over one open log. The plan pass gathers what the plan and the mission phases
need (WAYPOINTS lists, events, the ground station's REFERENCE: the plan's own data); the
flight pass reads POSE and MSTATE a window at a time and keeps the report as running
state: counts, the flight time, the waypoint search in mission order (a state machine,
below), the debounced contact segments, and the sums behind the means, RMS and standard
deviations, taken in blocks of `block_stats.BLOCK` samples as `compare.compare_flight` takes
them (`models.block_stats`: the last block's samples are held, each summed block is a few
floats), so the report equals `compare_flight`'s to the last bit and no figure keeps a
sample per period.

The ground station's REFERENCE (100 Hz, a period's 36 B packet) is the plan's timed
reference: the plan pass keeps only its phase changes (and the whole channel while no other
plan is known: then the reference is the plan's path, needed whole for the cross-track
distance), and the flight pass reads it beside POSE, holding back each POSE sample until the
reference has passed its time (`_TimedReference`), so neither grows with the flight.

A flight the stream cannot reproduce exactly (a POSE clock that steps back, an MSTATE
clock off POSE's by more than FOREIGN_CLOCK_NS, MSTATE before any POSE) is compared on
whole arrays by `compare_flight`, as before.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
import numpy.typing as npt
from google.protobuf.message import DecodeError

from airobots.codecs import PacketType, phase_name
from airobots.codecs.facts import PACKET_FACTS
from airobots.errors import LogError, ViewerError
from airobots.log import layout
from airobots.log.attachments import by_role
from airobots.log.flight import (
    OVERVIEW_WINDOW_S,
    Channel,
    Flight,
    LogSource,
    load_overview,
    opened,
    overview_windows,
)
from airobots.log.reader import FlightLog
from airobots.log.resent import fresh_mask
from airobots.log.timebase import FOREIGN_CLOCK_NS, TickClock, unwrap_ticks
from airobots.models import trajectory as tr
from airobots.models.block_stats import BlockStats
from airobots.models.trajectory import (
    ATTITUDE_PLAN_ATTACHMENT,
    PLAN_ATTACHMENT,
    REFERENCE_ATTACHMENT,
)
from airobots.viewers.compare import (
    CONTACT_GAP_S,
    CONTACT_MIN_S,
    REACH_RADIUS_M,
    Comparison,
    ContactSegment,
    ForceFigures,
    compare_flight,
    cross_track_path,
    error_figures,
    no_plan,
    path_length_m,
    phases,
    sample_errors,
    waypoint_results,
)
from airobots.viewers.plan import Plan, load_plan

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
PLAN_TYPES = (PacketType.REFERENCE,)  # besides the WAYPOINTS lists and events, always read
FLIGHT_TYPES = (PacketType.POSE, PacketType.MSTATE)
REF_KEY = (PacketType.REFERENCE, layout.NOMINAL_DIRECTION[PacketType.REFERENCE])
POSE_KEY = (PacketType.POSE, layout.NOMINAL_DIRECTION[PacketType.POSE])
NOMINAL_RATE_HZ = 100.0  # POSE's rate on the flight's clock (PROTOCOL.md)


class _Unstreamable(Exception):
    """The stream cannot give the whole-array numbers: compare on whole arrays."""


@dataclass
class _Waypoint:
    """One waypoint's search: the running closest approach since its search started (at
    the sample where the one before it was reached, or while never reached, at that one's
    closest approach so far), and the first sample within the radius."""

    pos_ned_m: FloatArray
    started: bool = False
    closest_m: float = float("inf")
    closest_ns: int | None = None
    reached_ns: int | None = None

    def restart(self) -> None:
        self.started = True
        self.closest_m, self.closest_ns, self.reached_ns = float("inf"), None, None


class WaypointsInOrder:
    """`compare.approaches_in_order` as the samples go past (window by window, sim times
    strictly increasing): each waypoint's search restarts at each sample where the one
    before it comes closest (while that one is not reached) or is first reached; the last
    restart is the start the whole flight gives it, and from there its running minimum and
    first sample within `radius_m` are the whole flight's."""

    def __init__(self, waypoints_ned_m: npt.ArrayLike, radius_m: float = REACH_RADIUS_M) -> None:
        self.radius_m = radius_m
        self.waypoints = [_Waypoint(w) for w in np.asarray(waypoints_ned_m).reshape(-1, 3)]

    def add(self, t: IntArray, pos: FloatArray) -> None:
        """The next samples: sim times (ns), (N, 3) NED positions (m)."""
        restart: int | None = 0 if self.waypoints and not self.waypoints[0].started else None
        for wp in self.waypoints:
            if restart is not None:
                wp.restart()
            if not wp.started:
                return
            lo = restart or 0
            was_reached = wp.reached_ns is not None
            d = np.linalg.norm(pos[lo:] - wp.pos_ned_m, axis=1)
            restart = None
            if d.size:
                k = int(np.argmin(d))
                if d[k] < wp.closest_m or wp.closest_ns is None:
                    wp.closest_m, wp.closest_ns = float(d[k]), int(t[lo + k])
                    restart = lo + k
                if not was_reached:
                    within = np.flatnonzero(d <= self.radius_m)
                    if len(within):
                        wp.reached_ns = int(t[lo + within[0]])
                        restart = lo + int(within[0])
            if was_reached:
                restart = None  # the next one's start was fixed when this one was reached

    def approaches(self) -> list[tr.Approach]:
        """Each waypoint's closest approach so far, as `approaches_in_order` gives it."""
        return [tr.Approach(w.closest_m, w.closest_ns, w.reached_ns) for w in self.waypoints]


@dataclass
class _Contact:
    """Debounced contact segments as the MSTATE samples go past: the merged segment still
    open (its sim times and its forces' running figures) and those closed."""

    segments: list[tuple[int, int, tr.ForceStats]] = field(default_factory=list)
    open: list[int] | None = None  # [t0, t1] of the merged segment being built
    force: ForceFigures = field(default_factory=ForceFigures)  # the open segment's
    touching_at_end: bool = False  # the last sample seen was touching (a run may go on)

    def add(self, t: IntArray, touching: npt.NDArray[np.bool_], force_n: FloatArray) -> None:
        """A window's fresh samples: sim times, in contact or not, |F| (N)."""
        for a, b in tr.segments(touching):
            goes_on = a == 0 and self.touching_at_end and self.open is not None
            if goes_on or (
                self.open is not None and int(t[a]) - self.open[1] < CONTACT_GAP_S * 1e9
            ):
                assert self.open is not None
                self.open[1] = int(t[b - 1])
            else:
                self._close()
                self.open, self.force = [int(t[a]), int(t[b - 1])], ForceFigures()
            self.force.add(force_n[a:b])
        if len(touching):
            self.touching_at_end = bool(touching[-1])

    def _close(self) -> None:
        if self.open is not None and self.open[1] - self.open[0] >= CONTACT_MIN_S * 1e9:
            self.segments.append((self.open[0], self.open[1], self.force.stats()))
        self.open = None

    def finish(self) -> list[tuple[int, int, tr.ForceStats]]:
        self._close()
        return self.segments


class _Report:
    """The report's running state over the flight pass."""

    def __init__(self, plan: Plan, slide: bool) -> None:
        self.plan = plan
        self.path = cross_track_path(plan) if plan.has_path else plan.pos_ned_m
        self.samples = 0
        self.origin_ns = 0
        self.last_ns = 0
        self.landed_z_m = 0.0
        self.up_ns: list[int] = []  # first and last airborne sample
        self.last_pos: FloatArray | None = None
        self.steps = BlockStats()
        self.cross = BlockStats()
        self.timed = BlockStats()
        self.touch = ForceFigures()
        self.slide: ForceFigures | None = ForceFigures() if slide else None
        self.attitude: BlockStats | None = None
        self.waypoints = WaypointsInOrder(plan.waypoints_ned_m)
        self.contact = _Contact()
        self.reference: _TimedReference | None = None  # REFERENCE streamed beside POSE
        at, att = plan.attitude_time_ns, plan.attitude_rad
        self._setpoints: list[FloatArray] = []
        if at is not None and att is not None and len(att):
            self.attitude = BlockStats(3)
            self._setpoints = [np.unwrap(att[:, k]) for k in range(3)]

    def pose(self, t: IntArray, records: np.ndarray) -> None:
        """A window's fresh POSE samples (sim times strictly increasing)."""
        if not len(t):
            return
        pos = np.stack([records["x_m"], records["y_m"], records["z_m"]], axis=-1).astype(np.float64)
        if not self.samples:
            self.origin_ns, self.landed_z_m = int(t[0]), float(pos[0, 2])
        joined = pos if self.last_pos is None else np.vstack([self.last_pos[None, :], pos])
        if len(joined) > 1:
            self.steps.add(np.linalg.norm(np.diff(joined, axis=0), axis=1))
        self.last_pos, self.last_ns = pos[-1].copy(), int(t[-1])
        self.samples += len(t)
        up = np.flatnonzero(pos[:, 2] < self.landed_z_m - tr.AIRBORNE_CLEARANCE_M)
        if len(up):
            self.up_ns = [self.up_ns[0] if self.up_ns else int(t[up[0]]), int(t[up[-1]])]
        cross, timed = sample_errors(t, pos, self.plan, self.path)
        if self.plan.has_path:
            self.cross.add(cross)
        self.timed.add(timed.error_m)
        if self.reference is not None:
            self.reference.pose(t, pos)
        self.waypoints.add(t, pos)
        if self.attitude is not None:
            self._attitude(t, records)

    def _attitude(self, t: IntArray, records: np.ndarray) -> None:
        at = self.plan.attitude_time_ns
        assert at is not None and self.attitude is not None
        inside = (t >= at[0]) & (t <= at[-1])
        if not inside.any():
            return
        flown = np.stack(
            [records[k] for k in ("roll_rad", "pitch_rad", "yaw_rad")], axis=-1
        ).astype(np.float64)
        base = int(at[0])
        x = (t[inside] - base).astype(np.float64)
        xp = (at - base).astype(np.float64)
        sp = np.stack([np.interp(x, xp, s) for s in self._setpoints], axis=-1)
        self.attitude.add(np.angle(np.exp(1j * (flown[inside] - sp))))

    def mstate(
        self, t: IntArray, force_n: FloatArray, phase_ns: IntArray, names: list[str]
    ) -> None:
        """A window's fresh MSTATE samples: sim times, |F| (N)."""
        touching = force_n > tr.CONTACT_ON_N
        self.contact.add(t, touching, force_n)
        self.touch.add(force_n[touching])
        if self.slide is not None:
            k = np.searchsorted(phase_ns, t, side="right") - 1
            named = np.array([*names, ""], dtype=object)[np.where(k >= 0, k, len(names))]
            self.slide.add(force_n[named == "slide"])

    def comparison(self, log: str) -> Comparison:
        plan, origin = self.plan, self.origin_ns

        nan = float("nan")
        cross = error_figures(self.cross) if plan.has_path else (nan, nan, nan)
        timed = error_figures(self.timed)
        waypoints = waypoint_results(plan, self.waypoints.approaches(), origin)
        segments = tuple(
            ContactSegment((t0 - origin) / 1e9, (t1 - origin) / 1e9, force)
            for t0, t1, force in self.contact.finish()
        )
        attitude = None
        if self.attitude is not None and self.attitude.n:
            rms = self.attitude.rms()
            attitude = (float(rms[0]), float(rms[1]), float(rms[2]))
        n_timed = self.timed.n
        return Comparison(
            log=log,
            plan=plan.source,
            samples=self.samples,
            duration_s=(self.last_ns - origin) / 1e9,
            flight_time_s=float(self.up_ns[1] - self.up_ns[0]) / 1e9 if self.up_ns else 0.0,
            path_length_m=path_length_m(self.steps),
            planned_length_m=tr.path_length_m(plan.pos_ned_m),
            cross_track_max_m=cross[0],
            cross_track_mean_m=cross[1],
            cross_track_rms_m=cross[2],
            attitude_rms_rad=attitude,
            timed_samples=n_timed,
            timed_max_m=timed[0],
            timed_mean_m=timed[1],
            timed_rms_m=timed[2],
            waypoints=waypoints,
            contact=self.touch.stats(),
            contact_segments=segments,
            slide_force=None if self.slide is None else self.slide.stats(),
            error_kind=("time-aligned" if n_timed else "cross-track" if plan.has_path else "none"),
        )


def compare_log(
    source: LogSource,
    planned: str | os.PathLike[str] | None = None,
    window_s: float = OVERVIEW_WINDOW_S,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[Comparison, Plan | None]:
    """`compare_flight(load_overview(source), load_plan(..., planned))`'s report (and the
    plan), the same numbers, read window by window (`window_s` of log time) in memory
    bounded by a window and a block of each summed figure, whatever the flight's length."""
    with opened(source) as log:
        window_s = _sim_window_s(log, window_s)
        try:
            try:
                return _stream(log, planned, window_s, progress)
            except _Unstreamable:
                flight = load_overview(log, window_s=window_s)
                plan = load_plan(flight, planned)
                return compare_flight(flight, plan)[0], plan
        except DecodeError as err:
            raise LogError(
                f"{log.name}: a message does not parse, the file is damaged ({err}); "
                "`airobots recover` saves what comes before the damage"
            ) from err


def _sim_window_s(log: FlightLog, window_s: float) -> float:
    """`window_s` of log time, shorter for a log whose POSE came faster than 100 Hz of log
    time (a lockstep flight flown at 6x holds 6x the periods a window), so a window holds
    at most `window_s` of the flight's own periods; the numbers are the same for any
    window."""
    topic = layout.raw_topic(layout.NOMINAL_DIRECTION[PacketType.POSE], PacketType.POSE.name)
    info = log.channels.get(topic)
    span_s = (log.end_ns - log.start_ns) / 1e9
    if info is None or span_s <= 0 or not info.message_count:
        return window_s
    rate_hz = info.message_count / span_s
    return min(window_s, window_s * NOMINAL_RATE_HZ / rate_hz)


class _Anchor:
    """The POSE offsets (sim minus log time) a window's other channels are anchored to:
    this window's POSE samples and the latest one before them (`timebase.Anchor`)."""

    def __init__(self) -> None:
        self.log_ns = np.empty(0, np.int64)
        self.sim_ns = np.empty(0, np.int64)

    def advance(self, log_ns: IntArray, sim_ns: IntArray) -> None:
        """The window's POSE samples (all, log order), after the latest one before them."""
        if len(log_ns):
            self.log_ns = np.concatenate([self.log_ns[-1:], log_ns])
            self.sim_ns = np.concatenate([self.sim_ns[-1:], sim_ns])
        else:
            self.log_ns, self.sim_ns = self.log_ns[-1:], self.sim_ns[-1:]

    def on_clock(self, log_ns: IntArray, own_sim_ns: IntArray) -> bool:
        """True when samples received at `log_ns` with their own unwrapped sim times stay
        within FOREIGN_CLOCK_NS of where POSE's offset puts them: then the whole flight's
        anchoring (`timebase.channel_sim_ns`) leaves them as they are."""
        if not len(log_ns):
            return True
        if not len(self.log_ns):
            return False  # before any POSE: anchored to one still to come
        k = np.clip(np.searchsorted(self.log_ns, log_ns, side="right") - 1, 0, None)
        expected = log_ns + (self.sim_ns - self.log_ns)[k]
        return bool(np.abs(expected - own_sim_ns).max() <= FOREIGN_CLOCK_NS)


class _TimedReference:
    """`trajectory.time_aligned_error` against the ground station's REFERENCE packets as both
    stream past, its errors added to `errors` in POSE order: a POSE sample waits until the
    reference holds a later time (or has ended), and the reference keeps from the sample
    at or before the oldest waiting one. The interpolation is relative to the first kept
    sample, not the flight's first: ns below 2**53 are exact in float64, so every
    difference `np.interp` takes, and its result, is the same."""

    def __init__(self, errors: BlockStats) -> None:
        self.errors = errors
        self.ref_ns = np.empty(0, np.int64)
        self.ref_pos = np.empty((0, 3))
        self.first_ns: int | None = None  # the reference's first time: its span's start
        self.pose_ns = np.empty(0, np.int64)
        self.pose_pos = np.empty((0, 3))

    def reference(self, sim_ns: IntArray, pos: FloatArray) -> None:
        """The next REFERENCE samples (log order, on POSE's clock)."""
        if not len(sim_ns):
            return
        joined = np.concatenate([self.ref_ns[-1:], sim_ns])
        if bool(np.any(np.diff(joined) < 0)):
            raise _Unstreamable  # the whole-array interpolation sorts a clock that steps back
        if self.first_ns is None:
            self.first_ns = int(sim_ns[0])
        self.ref_ns = np.concatenate([self.ref_ns, sim_ns])
        self.ref_pos = np.concatenate([self.ref_pos, pos])

    def pose(self, sim_ns: IntArray, pos: FloatArray) -> None:
        """The next fresh POSE samples (sim times strictly increasing)."""
        self.pose_ns = np.concatenate([self.pose_ns, sim_ns])
        self.pose_pos = np.concatenate([self.pose_pos, pos])

    def flush(self, final: bool = False) -> None:
        """The errors of the samples the reference has passed (all of them when `final`)."""
        if not len(self.pose_ns) or self.first_ns is None:
            if final:
                self.pose_ns, self.pose_pos = self.pose_ns[:0], self.pose_pos[:0]
            return
        n = len(self.pose_ns)
        if not final:
            n = int(np.searchsorted(self.pose_ns, self.ref_ns[-1], side="left"))
        t, pos = self.pose_ns[:n], self.pose_pos[:n]
        if n:
            planned, _ = tr.interpolate_positions(t, self.ref_ns, self.ref_pos)
            inside = (t >= self.first_ns) & (t <= self.ref_ns[-1])
            err = pos[inside] - planned[inside]
            self.errors.add(np.asarray(np.linalg.norm(err, axis=1)))
            keep = max(0, int(np.searchsorted(self.ref_ns, t[-1], side="right")) - 1)
            self.ref_ns, self.ref_pos = self.ref_ns[keep:], self.ref_pos[keep:]
        self.pose_ns, self.pose_pos = self.pose_ns[n:], self.pose_pos[n:]


class _PlanPass:
    """What the plan pass keeps of REFERENCE: its phase changes (sim times, names), its
    first sample, and the whole channel while no other plan is known (the log's plan is
    then the reference itself, whose path the cross-track distance needs whole)."""

    def __init__(self, log: FlightLog, planned: str | os.PathLike[str] | None) -> None:
        names = set(log.attachments)
        self.other_plan = (  # plan.log_plan's sources besides REFERENCE (a guess: see _stream)
            planned is not None
            or bool(names & {PLAN_ATTACHMENT, ATTITUDE_PLAN_ATTACHMENT, REFERENCE_ATTACHMENT})
            or "mission" in by_role(log.attachments)
        )
        self.clock = TickClock(PACKET_FACTS[PacketType.REFERENCE].width)
        self.changes: list[tuple[int, str]] = []
        self.last_code: int | None = None
        self.first: Channel | None = None
        self.kept: list[Channel] = []

    def window(self, part: Flight) -> None:
        """One window of the plan pass (on_window of load_overview)."""
        if not self.other_plan and any(len(w.ids) for w in part.waypoint_lists):
            self.other_plan, self.kept = True, []
        ch = part.channel(PacketType.REFERENCE)
        if ch is None or not len(ch):
            return
        sim = self.clock.ns(ch.records["timestamp"])
        codes = ch.records["phase"].astype(np.int64)
        head = codes[:1] if self.last_code is None else np.array([self.last_code])
        changed = np.flatnonzero(np.concatenate([head, codes[:-1]]) != codes)
        if self.last_code is None:
            changed = np.concatenate([[0], changed[changed > 0]])
        self.changes += [(int(sim[i]), phase_name(int(codes[i]))) for i in changed]
        self.last_code = int(codes[-1])
        if self.first is None:
            self.first = Channel(PacketType.REFERENCE, ch.time_ns[:1], sim[:1], ch.records[:1])
        if not self.other_plan:
            self.kept.append(Channel(PacketType.REFERENCE, ch.time_ns, sim, ch.records))

    def whole(self) -> Channel | None:
        """The whole REFERENCE channel when it may be the plan, else None."""
        if self.other_plan or not self.kept:
            return None
        t = np.concatenate([c.time_ns for c in self.kept])
        records = np.concatenate([c.records for c in self.kept])
        bits = PACKET_FACTS[PacketType.REFERENCE].width
        return Channel(PacketType.REFERENCE, t, unwrap_ticks(records["timestamp"], bits), records)


def _stream(
    log: FlightLog,
    planned: str | os.PathLike[str] | None,
    window_s: float,
    progress: Callable[[int, int], None] | None,
) -> tuple[Comparison, Plan | None]:
    plan_pass = _PlanPass(log, planned)
    base = load_overview(
        log, window_s=window_s, types=PLAN_TYPES, fields={}, on_window=plan_pass.window
    )
    ref = plan_pass.whole()  # the reference may be the plan: held whole, checked as read
    if ref is not None:
        base = replace(base, channels={**base.channels, REF_KEY: ref})
    phase_ns, names = phases(base)  # the phase events, else the REFERENCE's changes
    if ref is None and not len(phase_ns) and plan_pass.changes:
        found = sorted(plan_pass.changes)
        phase_ns, names = np.array([t for t, _ in found], np.int64), [n for _, n in found]
    streamed = ref is None and plan_pass.first is not None  # REFERENCE read beside POSE
    ref_clock = TickClock(PACKET_FACTS[PacketType.REFERENCE].width)
    ref_checked = 0  # REFERENCE samples found on POSE's clock so far
    plan: Plan | None = None
    report: _Report | None = None
    pose_clock = TickClock(PACKET_FACTS[PacketType.POSE].width)
    ms_clock = TickClock(PACKET_FACTS[PacketType.MSTATE].width)
    anchor = _Anchor()
    last_pose_sim: int | None = None
    last_ms_sim: int | None = None
    types = (*FLIGHT_TYPES, PacketType.REFERENCE) if streamed else FLIGHT_TYPES
    windows = overview_windows(log, types, log.start_ns, log.end_ns + 1, window_s, True, progress)
    for part, _ in windows:
        pose = part.channel(PacketType.POSE)
        ms = part.channel(PacketType.MSTATE)
        if pose is not None and len(pose):
            sim = pose_clock.ns(pose.records["timestamp"])
            if report is None:  # the plan needs the first POSE (home, the plan's origin)
                first = Channel(PacketType.POSE, pose.time_ns[:1], sim[:1], pose.records[:1])
                probe = plan_pass.first if streamed else None
                report, plan = _first_report(base, first, probe, planned, len(phase_ns) > 0)
            keep = fresh_mask(sim, last_pose_sim)
            last_pose_sim = int(sim[-1])
            t = sim[keep]
            if bool(np.any(np.diff(t) <= 0)) or (
                report.samples and len(t) and int(t[0]) <= report.last_ns
            ):
                raise _Unstreamable  # the search in time order needs a clock that goes on
            report.pose(t, pose.records[keep])
            anchor.advance(pose.time_ns, sim)
        else:
            anchor.advance(np.empty(0, np.int64), np.empty(0, np.int64))
        if ref is not None and len(anchor.log_ns):  # the plan pass's REFERENCE: POSE's clock?
            upto = int(np.searchsorted(ref.time_ns, part.end_ns, side="left"))
            sl = slice(ref_checked, upto)
            if not anchor.on_clock(ref.time_ns[sl], ref.sim_ns[sl]):
                raise _Unstreamable
            ref_checked = upto
        window_ref = part.channel(PacketType.REFERENCE) if streamed else None
        if window_ref is not None and len(window_ref):
            own = ref_clock.ns(window_ref.records["timestamp"])
            if not anchor.on_clock(window_ref.time_ns, own):
                raise _Unstreamable  # before any POSE, or on a clock of its own
            if report is not None and report.reference is not None:
                r = window_ref.records
                pos = np.stack([r["x_m"], r["y_m"], r["z_m"]], axis=-1).astype(np.float64)
                report.reference.reference(own, pos)
        if report is not None and report.reference is not None:
            report.reference.flush()
        if ms is None or not len(ms):
            continue
        own = ms_clock.ns(ms.records["timestamp"])
        if report is None or not anchor.on_clock(ms.time_ns, own):
            raise _Unstreamable
        keep = fresh_mask(own, last_ms_sim)
        last_ms_sim = int(own[-1])
        r = ms.records[keep]
        f = np.sqrt(r["fx_n"] ** 2 + r["fy_n"] ** 2 + r["fz_n"] ** 2).astype(np.float64)
        report.mstate(own[keep], f, phase_ns, names)
    if report is None:  # no POSE: the plan's own errors first, as compare_flight's caller
        plan = load_plan(base, planned)
        raise ViewerError(f"{base.path.name} has no POSE samples: nothing was flown")
    if ref is not None and not anchor.on_clock(ref.time_ns[ref_checked:], ref.sim_ns[ref_checked:]):
        raise _Unstreamable
    if report.reference is not None:
        report.reference.flush(final=True)
    return report.comparison(str(base.path)), plan


def _first_report(
    base: Flight,
    first_pose: Channel,
    probe: Channel | None,
    planned: str | os.PathLike[str] | None,
    slide: bool,
) -> tuple[_Report, Plan | None]:
    """The report's state and its plan, built at the first POSE. `probe` (REFERENCE's first
    sample, when it streams) stands for the reference: a plan that took it as its timed
    reference gets the reference streamed instead; one that took it as its path (no other
    plan after all) is compared on whole arrays."""
    channels = {**base.channels, POSE_KEY: first_pose}
    if probe is not None:
        channels[REF_KEY] = probe
    plan = load_plan(replace(base, channels=channels), planned)
    streams = False
    if probe is not None and plan is not None:
        if plan.time_ns is probe.sim_ns:
            raise _Unstreamable  # the reference is the plan's path
        if plan.reference_time_ns is probe.sim_ns:
            plan = replace(plan, reference_time_ns=None, reference_ned_m=None)
            streams = plan.time_ns is None or not plan.has_path  # else the plan's own times
    report = _Report(plan or no_plan(), slide)
    if streams:
        report.reference = _TimedReference(report.timed)
    return report, plan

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

from airobots.codecs import PacketType
from airobots.codecs.facts import PACKET_FACTS
from airobots.errors import LogError, ViewerError
from airobots.log import layout
from airobots.log.flight import (
    OVERVIEW_WINDOW_S,
    Channel,
    LogSource,
    load_overview,
    opened,
    overview_windows,
)
from airobots.log.reader import FlightLog
from airobots.log.resent import fresh_mask
from airobots.log.timebase import FOREIGN_CLOCK_NS, TickClock
from airobots.models import trajectory as tr
from airobots.models.block_stats import BlockStats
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


def _stream(
    log: FlightLog,
    planned: str | os.PathLike[str] | None,
    window_s: float,
    progress: Callable[[int, int], None] | None,
) -> tuple[Comparison, Plan | None]:
    base = load_overview(log, window_s=window_s, types=PLAN_TYPES)
    phase_ns, names = phases(base)
    ref = base.channel(PacketType.REFERENCE)
    ref_checked = 0  # REFERENCE samples found on POSE's clock so far
    plan: Plan | None = None
    report: _Report | None = None
    pose_clock = TickClock(PACKET_FACTS[PacketType.POSE].width)
    ms_clock = TickClock(PACKET_FACTS[PacketType.MSTATE].width)
    anchor = _Anchor()
    last_pose_sim: int | None = None
    last_ms_sim: int | None = None
    windows = overview_windows(
        log, FLIGHT_TYPES, log.start_ns, log.end_ns + 1, window_s, True, progress
    )
    for part, _ in windows:
        pose = part.channel(PacketType.POSE)
        ms = part.channel(PacketType.MSTATE)
        if pose is not None and len(pose):
            sim = pose_clock.ns(pose.records["timestamp"])
            if report is None:  # the plan needs the first POSE (home, the plan's origin)
                first = Channel(PacketType.POSE, pose.time_ns[:1], sim[:1], pose.records[:1])
                key = (PacketType.POSE, layout.NOMINAL_DIRECTION[PacketType.POSE])
                plan = load_plan(replace(base, channels={**base.channels, key: first}), planned)
                report = _Report(plan or no_plan(), len(phase_ns) > 0)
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
    return report.comparison(str(base.path)), plan

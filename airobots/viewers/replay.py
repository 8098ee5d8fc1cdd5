"""A flight log into a Rerun recording laid out for the DFMAV, bulk data through send_columns.

Two timelines: `sim_time` (each packet's own Timestamp, unwrapped: the
simulation clock in a simulated flight; things without a Timestamp, such as
events and images, are mapped onto it through the POSE samples) and
`log_time` (the MCAP log time; a timestamp when it is wall time, a duration
from boot for imported real flights).

Entities (the 3D world is the log's z-up NWU world, the body FLU):
  /world/scene/{floor,arena,boxes}      the scene file's floor, arena walls and boxes
  /world/vehicle                        pose over time; body model below it
  /world/vehicle/end_effector           the tool tip (MSTATE), /ee_force the measured force
  /world/vehicle/haptic_{force,handle}  HAPTIC and HAPTICDEV (viewers/replay_haptic.py)
  /world/trajectory/flown               the flown path
  /world/plan/{path,waypoints,setpoint} planned path, labelled waypoints, timed setpoint
  /camera/<name>                        camera images
  /plots/<channel>/...                  time series
  /plots/force/{measured,commanded,target}  tool force |F| (MSTATE, EEFORCE, the mission's)
  /plots/phases                         a marker at each mission phase change
  /events                               text log (mission phases in s)

`review_blueprint` lays them out once the flight is read; every time is on the flight's
clock of `airobots.log.timebase`.
"""

from __future__ import annotations

import bisect
import ctypes
import os
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb

from airobots.codecs import PacketType
from airobots.codecs.facts import PACKET_FACTS
from airobots.errors import ViewerError
from airobots.log import layout
from airobots.log.flight import (
    Channel,
    Flight,
    Images,
    LoggedImage,
    camera_names,
    load_flight,
    load_overview,
)
from airobots.log.mcap_scan import RecordBuffers
from airobots.log.pieces import FlightSpec, flight_path
from airobots.log.reader import FlightLog, open_log
from airobots.log.timebase import Anchor, TickClock
from airobots.models.frames import ee_pose_flu, pose_zup_from_ned, quat_xyzw_from_euler_zyx
from airobots.models.scene import Scene, arena_wall_boxes
from airobots.models.vehicle import VehicleParams
from airobots.outputs import written_name
from airobots.viewers.compare import ERROR_BLOCK, PHASE_EVENT, error_series, phases
from airobots.viewers.plan import Plan, scene_of
from airobots.viewers.replay_haptic import log_haptic

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
APPLICATION_ID = "airobots"
FORCE_ARROW_M_PER_N = 0.1  # contact force arrows: 10 cm per newton, 20 cm at the demo's 2 N
# frames per send_columns call: 16 stereo frames are 4.9 MB, a size Rerun's allocator
# (mimalloc) serves from memory it keeps, where the writer's copy of a 64-frame batch (20
# MB) was mapped afresh and faulted in each time: 7 million page faults an hour of stereo,
# a third of the writer's CPU; measured on the 5-minute stereo log, 16 against 64: page
# faults 0.07 against 0.6 million, CPU 6.0-6.2 against 6.6-7.6 s, peak 214-261 against
# 377-396 MB, the main thread's CPU the same (docs/performance.md, Seventh pass)
IMAGE_BATCH = 16
# image batches sent between waits for the .rrd writer: Rerun queues what it has not yet
# written without bound, and on a loaded machine its writer falls behind the reader
BATCHES_IN_FLIGHT = 8
WINDOW_S = 60.0  # log time replayed at once: memory bounded whatever the flight's length
# ... and at most this many POSE samples (a window's edges found by the first pass): a
# lockstep flight runs 5-8x faster than real time, so 60 s of its log held up to 58,000
# periods (9.7 minutes) of a 30-minute flight, twice the whole of a 5-minute one
WINDOW_POSES = 16384
# the first pass's windows of log time: what it reads of each (POSE, MSTATE, REFERENCE,
# all fields) is dropped once gathered; shorter ones cost no time (15 s against 60 s:
# 4.7 against 5.7-6.7 s on the 30-minute flown flight, load 4.7)
FIRST_PASS_WINDOW_S = 15.0
WALL_CLOCK_NS = 10**17  # log times past 1973 are wall time, earlier ones time since boot
_BLOB_TYPE = rr.components.ImageBufferBatch._ARROW_DATATYPE
_LEVELS = {1: "DEBUG", 2: "INFO", 3: "WARN", 4: "ERROR", 5: "CRITICAL"}
# series colours: x, y, z (red, green, blue as the axes), then a norm or a fourth (black) and
# more, so that the series of one plot never look alike
PALETTE = (
    (228, 26, 28),
    (77, 175, 74),
    (55, 126, 184),
    (40, 40, 40),
    (255, 127, 0),
    (152, 78, 163),
    (166, 86, 40),
    (247, 129, 191),
    (0, 190, 190),
)
MEASURED, COMMANDED, TARGET = (228, 26, 28), (55, 126, 184), (40, 40, 40)
CONTACT_PHASES = ("touch", "press", "slide")  # the phases in which the tool holds a force
PHASE_MARKERS = "/plots/phases"  # a marker at each mission phase change, shown on every plot
SETPOINT = "/world/plan/setpoint"


@dataclass
class ReplayStats:
    """Rows sent per entity on the timelines (static data not counted)."""

    rows: dict[str, int] = field(default_factory=dict)

    def add(self, entity: str, n: int) -> None:
        """Count `n` rows sent to `entity`."""
        self.rows[entity] = self.rows.get(entity, 0) + n


def reuse_freed_memory() -> bool:
    """Ask glibc to keep freed blocks of up to 64 MB for reuse: by default it maps each block
    over 128 kB-32 MB afresh and hands it back to the kernel when freed, so every batch of
    frames Rerun copies faults in fresh zeroed pages (a stereo hour: 22 GB, much of the
    replay's system time). Measured on the 5-minute stereo log: wall -10 %, system time
    -15 %, peak about the same. Process-wide; False (nothing done) without glibc."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):  # musl and others: no mallopt
        return False
    m_trim_threshold, m_mmap_threshold = -1, -3  # glibc's malloc.h
    return bool(mallopt(m_mmap_threshold, 64 << 20)) and bool(mallopt(m_trim_threshold, 256 << 20))


class WriterStopped(ViewerError):
    """Rerun's writer gave up (a full disk, a file size limit, a closed viewer): the .rrd
    or the stream is incomplete. `stuck`: its threads are blocked behind it for good, so
    the recording's finaliser and Rerun's exit handler, which flush without a timeout,
    would hold the process (the command ends with os._exit)."""

    def __init__(self, message: str, stuck: bool = False) -> None:
        super().__init__(message)
        self.stuck = stuck


# A flush waits in steps: when the file sink dies behind a full queue (a full disk under a
# stereo replay's 5 MB frame batches), Rerun's batcher blocks and an unbounded flush never
# returns. No flush done in WRITER_STALL_S means the writer is stuck, not slow: a batch
# queue (2 x BATCHES_IN_FLIGHT batches, ~80 MB) drains in under a second when it works.
FLUSH_STEP_S = 5.0
WRITER_STALL_S = 60.0


def flush_writer(rec: rr.RecordingStream, stall_s: float | None = None) -> None:
    """`rec.flush()`, its failure a ViewerError: the bindings raise a bare RuntimeError
    ("File-writer thread shut down prematurely") once their writer has stopped, and a
    writer stuck for `stall_s` (default WRITER_STALL_S) is one that stopped too."""
    stall_s = WRITER_STALL_S if stall_s is None else stall_s
    waited_s = 0.0
    while True:
        step_s = min(FLUSH_STEP_S, max(stall_s - waited_s, 0.001))
        try:
            rec.flush(timeout_sec=step_s)
            return
        except RuntimeError as err:
            if "timed out" not in str(err):
                raise WriterStopped(f"Rerun's writer stopped ({err})") from err
        waited_s += step_s
        if waited_s >= stall_s:
            raise WriterStopped(f"Rerun's writer took nothing for {stall_s:.0f} s", stuck=True)


def ned_to_zup(pos_ned_m: npt.ArrayLike) -> FloatArray:
    """(N, 3) NED positions (m) -> the log's z-up NWU world (m)."""
    p = np.asarray(pos_ned_m, dtype=np.float64).reshape(-1, 3)
    return np.stack([p[:, 0], -p[:, 1], -p[:, 2]], axis=-1)


class _Clock:
    """Maps log times onto sim time through the flight's POSE anchor (airobots.log.timebase):
    the offset of the latest POSE at each moment, clipped to the flight's span."""

    def __init__(self, anchor: Anchor | None, wall: bool | None) -> None:
        self.anchor = anchor
        self.wall = wall  # None: decided by each batch's first time
        # the anchor's span and order, found once: Anchor's own look-ups build arrays of
        # the flight's length a call (its offsets, its sim order), and the streamed
        # replay asks the whole flight's clock once a window
        self._span: tuple[int, int] | None = None
        self._sim_sorted: bool | None = None

    def _bounds(self) -> tuple[int, int]:
        assert self.anchor is not None
        if self._span is None:
            self._span = (self.anchor.start_ns, self.anchor.end_ns)
        return self._span

    def _offset(self, k: IntArray) -> IntArray:
        """Sim minus log time (ns) of the anchor's samples `k` (Anchor.offset_at's values)."""
        assert self.anchor is not None
        return self.anchor.sim_ns[k] - self.anchor.log_ns[k]

    @classmethod
    def of(cls, flight: Flight) -> _Clock:
        """The clock of a loaded flight."""
        return cls(flight.anchor, flight.start_ns >= WALL_CLOCK_NS)

    @classmethod
    def empty(cls) -> _Clock:
        """A clock for samples that bring their own sim times."""
        return cls(None, None)

    def sim_of(self, log_ns: IntArray) -> IntArray:
        """Sim time (ns) at log times (ns); the log time itself without POSE samples."""
        t = np.asarray(log_ns, dtype=np.int64)
        a = self.anchor
        if a is None:
            return t
        k = np.clip(np.searchsorted(a.log_ns, t, side="right") - 1, 0, len(a.log_ns) - 1)
        lo, hi = self._bounds()
        return np.clip(t + self._offset(k), lo, hi)  # Anchor.sim_at, clipped

    def log_of(self, sim_ns: IntArray) -> IntArray:
        """Log time (ns) at sim times (ns), the inverse of `sim_of`."""
        t = np.asarray(sim_ns, dtype=np.int64)
        a = self.anchor
        if a is None:
            return t
        if self._sim_sorted is None:
            self._sim_sorted = bool(np.all(a.sim_ns[1:] >= a.sim_ns[:-1]))
        if not self._sim_sorted:
            return a.log_at(t)
        # sim times in order: Anchor.log_at's stable sort is the identity
        k = np.clip(np.searchsorted(a.sim_ns, t, side="right") - 1, 0, len(a.sim_ns) - 1)
        return t - self._offset(k)

    def inside(self, sim_ns: IntArray) -> npt.NDArray[np.bool_]:
        """Which sim times (ns) lie inside the flight (all of them without POSE)."""
        t = np.asarray(sim_ns, dtype=np.int64)
        if self.anchor is None:
            return np.ones(len(t), dtype=bool)
        lo, hi = self._bounds()
        return (t >= lo) & (t <= hi)

    def indexes(self, log_ns: IntArray, sim_ns: IntArray | None = None) -> list[rr.TimeColumn]:
        """The two time columns of a batch of samples."""
        t = np.asarray(log_ns, dtype=np.int64)
        sim = self.sim_of(t) if sim_ns is None else np.asarray(sim_ns, dtype=np.int64)
        wall = self.wall if self.wall is not None else bool(len(t) and t[0] >= WALL_CLOCK_NS)
        log_col = (
            rr.TimeColumn("log_time", timestamp=t.astype("datetime64[ns]"))
            if wall
            else rr.TimeColumn("log_time", duration=t.astype("timedelta64[ns]"))
        )
        return [rr.TimeColumn("sim_time", duration=sim.astype("timedelta64[ns]")), log_col]


class _Sender:
    """send_columns with row counting."""

    def __init__(self, rec: rr.RecordingStream, clock: _Clock, stats: ReplayStats) -> None:
        self.rec, self.clock, self.stats = rec, clock, stats

    def columns(
        self,
        entity: str,
        log_ns: IntArray,
        columns: Any,
        sim_ns: IntArray | None = None,
    ) -> None:
        if not len(log_ns):
            return
        self.rec.send_columns(entity, indexes=self.clock.indexes(log_ns, sim_ns), columns=columns)
        self.stats.add(entity, len(log_ns))

    def scalars(
        self,
        entity: str,
        ch_log: IntArray,
        ch_sim: IntArray | None,
        values: FloatArray,
        names: list[str],
        colors: Sequence[Sequence[int]] | None = None,
    ) -> None:
        """A (N, k) block of scalars as k series of one plot entity, in distinct colours."""
        if not len(ch_log):
            return
        v = np.asarray(values, dtype=np.float64).reshape(len(ch_log), -1)
        k = v.shape[1]
        palette = (
            list(colors) if colors is not None else [PALETTE[i % len(PALETTE)] for i in range(k)]
        )
        self.rec.log(entity, rr.SeriesLines(names=names, colors=palette), static=True)
        cols = rr.Scalars.columns(scalars=v.reshape(-1)).partition([k] * len(ch_log))
        self.columns(entity, ch_log, cols, ch_sim)

    def fields(
        self, entity: str, ch: Channel, fields: list[str], names: list[str] | None = None
    ) -> None:
        """Record fields of a channel as series of one plot entity, named `names` (default:
        the field names)."""
        self.scalars(
            entity,
            ch.time_ns,
            ch.sim_ns,
            _stack(ch.records, fields),
            names if names is not None else fields,
        )


def _stack(records: np.ndarray, names: list[str]) -> FloatArray:
    return np.stack([np.asarray(records[n], dtype=np.float64) for n in names], axis=-1)


def _log_scene(rec: rr.RecordingStream, scene: Scene) -> None:
    rec.log("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    lx, ly, _ = scene.arena.size_m
    cx, cy = scene.arena.center_ne_m
    rec.log(
        "/world/scene/floor",
        rr.Boxes3D(
            centers=[[cx, -cy, -0.005]],
            half_sizes=[[lx / 2 + 1.0, ly / 2 + 1.0, 0.005]],
            colors=[[150, 150, 150, 255]],
            fill_mode="solid",
        ),
        static=True,
    )
    for entity, boxes, alpha in (
        ("/world/scene/arena", arena_wall_boxes(scene.arena), 40),
        ("/world/scene/boxes", scene.box, 200),
    ):
        if not boxes:
            continue
        centers = ned_to_zup([b.center_ned_m for b in boxes])
        halves = np.array([b.size_m for b in boxes], dtype=np.float64) / 2
        # yaw about NED down is the negative yaw about z up
        quats = quat_xyzw_from_euler_zyx(
            np.zeros(len(boxes)), np.zeros(len(boxes)), -np.array([b.yaw_rad for b in boxes])
        )
        colors = [[int(255 * c) for c in b.rgba[:3]] + [alpha] for b in boxes]
        rec.log(
            entity,
            rr.Boxes3D(
                centers=centers,
                half_sizes=halves,
                quaternions=quats,
                colors=colors,
                labels=[b.name for b in boxes],
                show_labels=False,
                fill_mode="solid",
            ),
            static=True,
        )


def _log_body(rec: rr.RecordingStream, vehicle: VehicleParams) -> tuple[float, float, float]:
    """A body model under /world/vehicle; returns the manipulator base offset (FLU, m)."""
    body = vehicle.body
    top, bottom = -body.hull_top_z_frd_m, -body.hull_bottom_z_frd_m  # FLU heights
    rec.log(
        "/world/vehicle/body",
        rr.Cylinders3D(
            lengths=[abs(top - bottom)],
            radii=[body.hull_radius_m],
            centers=[[0.0, 0.0, (top + bottom) / 2]],
            colors=[[60, 110, 200, 160]],
            fill_mode="solid",
        ),
        static=True,
    )
    m = vehicle.manipulator.mount_frd_m
    base_flu = (m[0], -m[1], -m[2])
    rec.log(
        "/world/vehicle/axes",
        rr.Arrows3D(
            vectors=[[0.25, 0, 0], [0, 0.25, 0], [0, 0, 0.25]],
            colors=[[255, 0, 0], [0, 255, 0], [0, 0, 255]],
        ),
        static=True,
    )
    rec.log(
        "/world/vehicle/manipulator_base",
        rr.Points3D([base_flu], radii=[vehicle.manipulator.base_radius_m], colors=[[90, 90, 90]]),
        static=True,
    )
    return base_flu


class _FlownPath:
    """The flown path built window by window in float32, as Rerun stores it (12 B a POSE
    sample, sized once from the summary's count; negating commutes with the rounding: the
    same values as from float64, a quarter of the bytes)."""

    def __init__(self, capacity: int = 0) -> None:
        self._pos = np.empty((capacity, 3), dtype=np.float32)
        self.n = 0

    def add(self, pose: Channel) -> None:
        """The next POSE samples (log-time order)."""
        n, m = self.n, len(pose)
        if n + m > len(self._pos):  # more than the summary counted: grow
            grown = np.empty((max(2 * len(self._pos), n + m), 3), dtype=np.float32)
            grown[:n] = self._pos[:n]
            self._pos = grown
        r, pos = pose.records, self._pos[n : n + m]
        pos[:, 0] = r["x_m"]
        np.negative(r["y_m"], out=pos[:, 1], casting="same_kind")
        np.negative(r["z_m"], out=pos[:, 2], casting="same_kind")
        self.n = n + m

    def log(self, rec: rr.RecordingStream) -> None:
        """The whole path as one static line strip."""
        rec.log(
            "/world/trajectory/flown",
            rr.LineStrips3D([self._pos[: self.n]], colors=[[40, 120, 255]], radii=[0.01]),
            static=True,
        )


def _log_flown_path(rec: rr.RecordingStream, pose: Channel) -> None:
    """The whole flown path as one static line strip."""
    path = _FlownPath(len(pose))
    path.add(pose)
    path.log(rec)


def _log_pose(s: _Sender, pose: Channel, flown_path: bool = True) -> FloatArray:
    r = pose.records
    pos, quat = pose_zup_from_ned(
        r["x_m"], r["y_m"], r["z_m"], r["roll_rad"], r["pitch_rad"], r["yaw_rad"]
    )
    s.columns(
        "/world/vehicle",
        pose.time_ns,
        rr.Transform3D.columns(translation=pos, quaternion=quat),
        pose.sim_ns,
    )
    if flown_path:  # a streamed replay draws it once, from the whole flight
        _log_flown_path(s.rec, pose)
    s.fields(
        "/plots/pose/position", pose, ["x_m", "y_m", "z_m"], ["north (m)", "east (m)", "down (m)"]
    )
    s.fields(
        "/plots/pose/attitude",
        pose,
        ["roll_rad", "pitch_rad", "yaw_rad"],
        ["roll (rad)", "pitch (rad)", "yaw (rad)"],
    )
    return np.asarray(pos)


def _log_mstate(s: _Sender, ms: Channel, base_flu: tuple[float, float, float]) -> None:
    r = ms.records
    pos, quat = ee_pose_flu(r["px_m"], r["py_m"], r["pz_m"], r["yaw_rad"], base_flu)
    s.columns(
        "/world/vehicle/end_effector",
        ms.time_ns,
        rr.Transform3D.columns(translation=pos, quaternion=quat),
        ms.sim_ns,
    )
    s.rec.log(
        "/world/vehicle/end_effector/tip",
        rr.Points3D([[0.0, 0.0, 0.0]], radii=[0.015], colors=[[255, 160, 0]]),
        static=True,
    )
    force_flu = np.stack([r["fx_n"], -r["fy_n"], -r["fz_n"]], axis=-1).astype(np.float64)
    # the arrow ends at the tool tip: the force it presses into the wall with, drawn on the
    # near side of the wall, where it can be seen
    vectors = force_flu * FORCE_ARROW_M_PER_N
    s.columns(
        "/world/vehicle/ee_force",
        ms.time_ns,
        rr.Arrows3D.columns(origins=pos - vectors, vectors=vectors),
        ms.sim_ns,
    )
    s.rec.log(
        "/world/vehicle/ee_force",
        rr.Arrows3D.from_fields(colors=[[230, 30, 30]], radii=[0.008]),
        static=True,
    )
    force = _stack(r, ["fx_n", "fy_n", "fz_n"])
    s.scalars(
        "/plots/mstate/force",
        ms.time_ns,
        ms.sim_ns,
        np.hstack([force, np.linalg.norm(force, axis=1, keepdims=True)]),
        ["fx (N)", "fy (N)", "fz (N)", "|F| (N)"],
    )
    s.fields("/plots/mstate/position", ms, ["px_m", "py_m", "pz_m"], ["px (m)", "py (m)", "pz (m)"])


def _nonempty(flight: Flight, ptype: PacketType) -> Channel | None:
    """The channel of `ptype` if the flight has packets of it, else None."""
    c = flight.channel(ptype)
    return c if c is not None and len(c) else None


def _log_commands(s: _Sender, flight: Flight, omega_fs_rad_s: float) -> None:
    if (w := _nonempty(flight, PacketType.WRENCH)) is not None:
        s.fields("/plots/wrench/force", w, ["fx_n", "fy_n", "fz_n"], ["fx (N)", "fy (N)", "fz (N)"])
        s.fields(
            "/plots/wrench/torque",
            w,
            ["tau_x_nm", "tau_y_nm", "tau_z_nm"],
            ["tau x (N m)", "tau y (N m)", "tau z (N m)"],
        )
    if (c := _nonempty(flight, PacketType.CINPUTS)) is not None:
        s.fields("/plots/cinputs", c, [f"servo{i}" for i in range(1, 10)])
    if (j := _nonempty(flight, PacketType.JOYSTICK)) is not None:
        s.fields("/plots/joystick/axes", j, ["axis_a", "axis_b", "axis_c", "axis_d"])
        s.fields("/plots/joystick/buttons", j, ["buttons"])
    if (o := _nonempty(flight, PacketType.OMEGA)) is not None:
        rate = (_stack(o.records, ["vx", "vy", "vz"]) - 512.0) * omega_fs_rad_s / 512.0
        s.scalars(
            "/plots/omega", o.time_ns, o.sim_ns, rate, ["p (rad/s)", "q (rad/s)", "r (rad/s)"]
        )
    if (m := _nonempty(flight, PacketType.MINPUTS)) is not None:
        s.fields("/plots/minputs", m, ["tau1_nm", "tau2_nm", "tau3_nm", "tau4_nm"])
    if (e := _nonempty(flight, PacketType.EEFORCE)) is not None:
        s.fields("/plots/eeforce", e, ["fx_n", "fy_n", "fz_n", "tau_z_nm"])


def _timed(s: _Sender, entity: str, time_ns: IntArray, columns: Callable[[Any], Any]) -> None:
    """Plan samples at their sim times, those outside the flight left out (a plan may run
    on after a flight cut short); `columns(mask)` builds the columns of the kept rows."""
    keep = s.clock.inside(time_ns)
    if keep.any():
        s.columns(entity, s.clock.log_of(time_ns[keep]), columns(keep), time_ns[keep])


def _log_plan(
    s: _Sender, flight: Flight, plan: Plan, errors: bool = True, setpoint: bool = True
) -> None:
    """The plan: its attitude, path, waypoints and setpoint, and with `errors` the position
    errors of the flight's POSE samples; a streamed replay sends both window by window
    (`_TimedPlan`), so `setpoint` false leaves out the setpoint's rows (not its style)."""
    rec = s.rec
    if plan.attitude_time_ns is not None and plan.attitude_rad is not None:
        keep = s.clock.inside(plan.attitude_time_ns)
        s.scalars(
            "/plots/pose/attitude_planned",
            s.clock.log_of(plan.attitude_time_ns[keep]),
            plan.attitude_time_ns[keep],
            plan.attitude_rad[keep],
            ["roll sp (rad)", "pitch sp (rad)", "yaw sp (rad)"],
        )
    if not plan.has_path:
        return
    rec.log(
        "/world/plan/path",
        rr.LineStrips3D([ned_to_zup(plan.pos_ned_m)], colors=[[255, 140, 0]], radii=[0.008]),
        static=True,
    )
    if len(plan.waypoints_ned_m):
        rec.log(
            "/world/plan/waypoints",
            rr.Points3D(
                ned_to_zup(plan.waypoints_ned_m),
                labels=list(plan.waypoint_labels),
                radii=[0.04],
                colors=[[255, 60, 60]],
            ),
            static=True,
        )
    # the moving setpoint: the plan's own times, else the ground station's reference
    if plan.time_ns is not None:
        times, points = plan.time_ns, plan.pos_ned_m
    elif plan.reference_time_ns is not None and plan.reference_ned_m is not None:
        times, points = plan.reference_time_ns, plan.reference_ned_m
    else:
        times, points = None, None
    if times is not None and points is not None:
        if setpoint:
            pts = ned_to_zup(points)
            _timed(s, SETPOINT, times, lambda k: rr.Points3D.columns(positions=pts[k]))
        rec.log(
            "/world/plan/setpoint",
            rr.Points3D.from_fields(radii=[0.03], colors=[[255, 140, 0]]),
            static=True,
        )
    if errors:
        _log_errors(s, flight, plan)


def _log_errors(
    s: _Sender,
    flight: Flight,
    plan: Plan,
    clock: _Clock | None = None,
    timed: _TimedPlan | None = None,
) -> None:
    """The position errors of `flight`'s POSE samples (the whole flight, or a streamed
    replay's window), each sample's own; `clock` (default `s`'s) is the whole flight's,
    which keeps the plan's times inside the flight; `timed` narrows the plan's timed
    series to the window's stretch (the same numbers, `_TimedPlan.around`)."""
    if not plan.has_path:
        return
    clock = clock or s.clock
    pose = flight.channel(PacketType.POSE)
    if timed is not None and pose is not None and len(pose):
        plan = timed.around(plan, int(pose.sim_ns.min()), int(pose.sim_ns.max()))
    # block by block: a long flight's errors never sit in memory whole
    for series in error_series(flight, plan):
        s.scalars(
            "/plots/error/cross_track",
            series.log_ns,
            series.time_ns,
            series.cross_track_m,
            ["cross-track (m)"],
            [PALETTE[1]],
        )
        if len(series.timed_time_ns):
            keep = clock.inside(series.timed_time_ns)
            s.scalars(
                "/plots/error/time_aligned",
                clock.log_of(series.timed_time_ns[keep]),
                series.timed_time_ns[keep],
                series.timed_error_m[keep],
                ["time-aligned (m)"],
                [PALETTE[5]],
            )


class _TimedPlan:
    """The plan's timed series (its own times, else the ground station's reference), in
    sim-time order, as a streamed replay uses it window by window: the setpoint's rows up
    to each window's last POSE (`send`), and each window's time-aligned errors against
    the stretch of the reference around its POSE samples (`around`), where they took
    the whole flight's (a sort and copies of it each block of errors: 10 MB for a
    30-minute REFERENCE at 100 Hz). The same rows and numbers as the whole flight's."""

    def __init__(self, time_ns: IntArray, pos_ned_m: FloatArray, reference: bool) -> None:
        if len(time_ns) > 1 and not bool(np.all(time_ns[1:] >= time_ns[:-1])):
            order = np.argsort(time_ns, kind="stable")  # interpolate_positions' own order
            time_ns, pos_ned_m = time_ns[order], pos_ned_m[order]
        self.time_ns, self.pos_ned_m = time_ns, pos_ned_m
        self._reference = reference  # errors taken against the reference: an untimed plan
        self._sent = 0  # setpoint rows sent

    @classmethod
    def of(cls, plan: Plan | None) -> _TimedPlan | None:
        """The timed series `_log_plan` draws as the setpoint and `sample_errors` holds
        the flight against; None without one."""
        if plan is None or not plan.has_path:
            return None
        if plan.time_ns is not None:
            return cls(plan.time_ns, plan.pos_ned_m, reference=False)
        if plan.reference_time_ns is not None and plan.reference_ned_m is not None:
            return cls(plan.reference_time_ns, plan.reference_ned_m, reference=True)
        return None

    def around(self, plan: Plan, lo_ns: int, hi_ns: int) -> Plan:
        """`plan` with its reference cut to what interpolating it at sim times in
        [`lo_ns`, `hi_ns`] reads: the samples within, the last before and the first
        after (with every sample of equal time), and the first and last of all, which
        set the span and the interpolation's origin: np.interp gives every time in that
        range the same bracket, so the same value. A plan with its own times keeps
        them whole (they are its cross-track path too)."""
        t, p = self.time_ns, self.pos_ned_m
        n = len(t)
        if not self._reference or n < 3:
            return plan
        a = max(int(np.searchsorted(t, lo_ns, "left")) - 1, 0)
        b = min(int(np.searchsorted(t, hi_ns, "right")) + 1, n)
        k = np.arange(a, b)
        if a > 0:
            k = np.r_[0, k]
        if b < n:
            k = np.r_[k, n - 1]
        return replace(plan, reference_time_ns=t[k], reference_ned_m=p[k])

    def send(self, s: _Sender, upto_ns: int | None = None) -> None:
        """The setpoint rows up to sim time `upto_ns` (None: all) not sent yet, on `s`'s
        clock (the whole flight's, which leaves out those outside the flight)."""
        end = len(self.time_ns)
        if upto_ns is not None:
            end = int(np.searchsorted(self.time_ns, upto_ns, "right"))
        if end <= self._sent:
            return
        sl = slice(self._sent, end)
        self._sent = end
        pts = ned_to_zup(self.pos_ned_m[sl])
        _timed(s, SETPOINT, self.time_ns[sl], lambda k: rr.Points3D.columns(positions=pts[k]))


def _phase_changes_only(flight: Flight) -> Flight:
    """`flight` with its REFERENCE samples cut to those where the phase changes: all that
    `phases` reads of them, once the plan holds the reference (48 B a period less)."""
    channels = dict(flight.channels)
    for key, ch in flight.channels.items():
        if key[0] == PacketType.REFERENCE and len(ch):
            codes = ch.records["phase"]
            k = np.flatnonzero(np.r_[True, codes[1:] != codes[:-1]])
            channels[key] = Channel(ch.ptype, ch.time_ns[k], ch.sim_ns[k], ch.records[k])
    return replace(flight, channels=channels)


def _log_force_review(
    s: _Sender, flight: Flight, plan: Plan | None, measured: bool = True, target: bool = True
) -> None:
    """Measured tool force (MSTATE |F|) against the commanded one (EEFORCE |F|) and the
    mission's target over its contact phases, in one plot. A streamed replay sends the
    `measured` and commanded series window by window and the `target` once, from the
    whole flight's MSTATE and phase events."""
    ms = _nonempty(flight, PacketType.MSTATE)
    if ms is None:
        return
    if measured:
        _log_force_series(s, flight, ms)
    if target:
        _log_force_target(s, ms, plan, *phases(flight))


def _log_force_series(s: _Sender, flight: Flight, ms: Channel) -> None:
    r = ms.records
    measured = np.sqrt(r["fx_n"] ** 2 + r["fy_n"] ** 2 + r["fz_n"] ** 2).astype(np.float64)
    s.scalars(
        "/plots/force/measured", ms.time_ns, ms.sim_ns, measured, ["measured |F| (N)"], [MEASURED]
    )
    if (e := _nonempty(flight, PacketType.EEFORCE)) is not None:
        c = e.records
        commanded = np.sqrt(c["fx_n"] ** 2 + c["fy_n"] ** 2 + c["fz_n"] ** 2).astype(np.float64)
        s.scalars(
            "/plots/force/commanded",
            e.time_ns,
            e.sim_ns,
            commanded,
            ["commanded |F| (N)"],
            [COMMANDED],
        )


def _log_force_target(
    s: _Sender, ms: Channel, plan: Plan | None, times: IntArray, names: list[str]
) -> None:
    """The mission's target force at the MSTATE samples of `ms` in its contact phases
    (`times`, `names`: the whole flight's phase changes)."""
    if plan is None or not plan.contact_force_n or not len(times):
        return
    # which phases are contact phases, then each sample's phase, block by block
    contact = np.isin(np.array([*names, ""], dtype=object), CONTACT_PHASES)
    for sl in _batches(len(ms), ERROR_BLOCK):
        k = np.searchsorted(times, ms.sim_ns[sl], side="right") - 1
        touching = contact[np.where(k >= 0, k, len(names))]
        target = np.where(touching, plan.contact_force_n[0], np.nan)
        s.scalars(
            "/plots/force/target", ms.time_ns[sl], ms.sim_ns[sl], target, ["target (N)"], [TARGET]
        )


def _batches(n: int, size: int) -> Iterator[slice]:
    for start in range(0, n, size):
        yield slice(start, min(n, start + size))


def _blobs(data: Sequence[bytes | memoryview]) -> pa.Array:
    """Byte strings as one Arrow list<uint8> array: a single copy, no per-frame conversion."""
    values = pa.array(np.frombuffer(b"".join(data), dtype=np.uint8))
    offsets = np.zeros(len(data) + 1, dtype=np.int32)
    np.cumsum([len(d) for d in data], out=offsets[1:])
    return pa.ListArray.from_arrays(pa.array(offsets), values, type=_BLOB_TYPE)


class _FrameBatch:
    """One camera's frames on their way to Rerun, copied as they arrive into a staging
    buffer, so that a chunk's decompressed records are free once read. Rerun keeps that
    buffer (zero copy) until its writer has taken the batch, so each batch takes one from
    `pool` that nothing views any more, else a new one: a new bytearray is zeroed first
    (with glibc keeping freed blocks, `reuse_freed_memory`, a memset of 20 MB a batch,
    22 GB an hour of stereo), a reused one is written once, by the frames."""

    def __init__(self, pool: RecordBuffers) -> None:
        self._pool = pool
        self._buf = bytearray()
        self._size = 0
        self.times: list[int] = []
        self.sims: list[int] = []
        self._ends: list[int] = []

    def __len__(self) -> int:
        return len(self.times)

    def add(self, time_ns: int, sim_ns: int, data: bytes | memoryview) -> None:
        """Copy one frame in."""
        if not self.times:
            self._buf = self._pool.take(max(len(self._buf), IMAGE_BATCH * len(data)))
        start = self._size
        end = start + len(data)
        if end <= len(self._buf):
            self._buf[start:end] = data
        else:  # frames larger than before (PNG, JPEG)
            del self._buf[start:]
            self._buf += data
        self._size = end
        self.times.append(time_ns)
        self.sims.append(sim_ns)
        self._ends.append(end)

    def blobs(self) -> pa.Array:
        """The frames as one Arrow list<uint8> array over the staging buffer (no copy)."""
        values = pa.Array.from_buffers(pa.uint8(), self._size, [None, pa.py_buffer(self._buf)])
        offsets = np.zeros(len(self._ends) + 1, dtype=np.int32)
        offsets[1:] = self._ends
        return pa.ListArray.from_arrays(pa.array(offsets), values, type=_BLOB_TYPE)

    def clear(self) -> None:
        """Empty it for the next batch; its buffer goes back to the pool."""
        self._pool.give(self._buf)
        self.times, self.sims, self._ends = [], [], []
        self._size = 0


def _send_images(
    s: _Sender,
    camera: str,
    encoding: str,
    size: tuple[int, int],
    times: IntArray,
    sims: IntArray,
    data: Sequence[bytes | memoryview] | pa.Array,
    first: bool,
) -> None:
    """One batch of a camera's frames (byte strings, or a list<uint8> array of them);
    `first` also logs the camera's static format."""
    blobs = data if isinstance(data, pa.Array) else _blobs(data)
    entity = f"/camera/{camera}"
    if encoding == "rgba8":
        if first:
            fmt = rr.components.ImageFormat(
                width=size[0], height=size[1], color_model="RGBA", channel_datatype="U8"
            )
            s.rec.log(entity, rr.Image.from_fields(format=fmt), static=True)
        s.columns(entity, times, rr.Image.columns(buffer=blobs), sims)
    else:
        if first:
            media = "image/png" if encoding == "png" else "image/jpeg"
            s.rec.log(entity, rr.EncodedImage.from_fields(media_type=media), static=True)
        s.columns(entity, times, rr.EncodedImage.columns(blob=blobs), sims)


def _log_images(s: _Sender, images: Images) -> None:
    for k, sl in enumerate(_batches(len(images), IMAGE_BATCH)):
        _send_images(
            s,
            images.camera,
            images.encoding,
            (images.width, images.height),
            images.time_ns[sl],
            images.sim_ns[sl],
            images.data[sl],
            k == 0,
        )


class _ImageStream:
    """Takes frames as the log is read and sends them IMAGE_BATCH at a time, each copied
    out of its chunk at once (`_FrameBatch`)."""

    def __init__(self, s: _Sender) -> None:
        self.s = s
        self._batches: dict[str, _FrameBatch] = {}
        # staging buffers: as many as Rerun may hold (two drains' batches) and one a camera
        self._staging = RecordBuffers(keep=2 * BATCHES_IN_FLIGHT + 2)
        self._formats: dict[str, tuple[str, int, int]] = {}
        self._started: set[str] = set()
        self._sent = 0
        self._flushing: threading.Thread | None = None
        self._flush_error: Exception | None = None

    def __call__(self, frame: LoggedImage) -> None:
        batch = self._batches.get(frame.camera)
        if batch is None:
            batch = self._batches[frame.camera] = _FrameBatch(self._staging)
        if not len(batch):
            self._formats[frame.camera] = (frame.encoding, frame.width, frame.height)
        batch.add(frame.time_ns, frame.sim_ns, frame.data)
        if len(batch) >= IMAGE_BATCH:
            self._send(frame.camera)

    def _send(self, camera: str) -> None:
        batch = self._batches.get(camera)
        if batch is None or not len(batch):
            return
        encoding, width, height = self._formats[camera]
        _send_images(
            self.s,
            camera,
            encoding,
            (width, height),
            np.array(batch.times, dtype=np.int64),
            np.array(batch.sims, dtype=np.int64),
            batch.blobs(),
            camera not in self._started,
        )
        batch.clear()
        self._started.add(camera)
        self._sent += 1
        if self._sent % BATCHES_IN_FLIGHT == 0:
            self.drain()

    def drain(self) -> None:
        """Wait for the writer to take what was sent before the last drain (frames and
        all else), and let it take the rest on a thread meanwhile: the writer never
        idles while frames are read, and at most 2 * BATCHES_IN_FLIGHT batches (or two
        windows of a streamed replay) wait for it."""
        self._join()
        self._flushing = threading.Thread(target=self._flush_writer, daemon=True)
        self._flushing.start()

    def _flush_writer(self) -> None:
        try:
            flush_writer(self.s.rec)
        except Exception as err:  # raised again on the reading thread, at the next join
            self._flush_error = err

    def _join(self) -> None:
        if self._flushing is not None:
            self._flushing.join()
            self._flushing = None
        if self._flush_error is not None:
            err, self._flush_error = self._flush_error, None
            raise err

    def flush(self) -> None:
        """Send what is left."""
        for camera in list(self._batches):
            self._send(camera)
        self._join()


def _log_events(
    s: _Sender, flight: Flight, found: tuple[IntArray, list[str]] | None = None
) -> None:
    """The events as a text log; a mission phase at the sim time the ground station gave it,
    in seconds from the first POSE, and as a marker on the plots; `found`: the flight's
    phase changes (`phases`), when already known."""
    times, names = phases(flight) if found is None else found
    log_ns = np.array([e.time_ns for e in flight.events], dtype=np.int64)
    sim_ns = s.clock.sim_of(log_ns)
    origin = flight.first_pose_sim_ns
    text, levels = [], []
    for i, e in enumerate(flight.events):
        m = PHASE_EVENT.match(e.message) if e.name == "phase" else None
        if m is not None:
            sim_ns[i] = int(m.group(2))
        t_s = (int(sim_ns[i]) - origin) / 1e9
        text.append(
            f"phase {m.group(1)} from {t_s:.2f} s" if m is not None else f"[{e.name}] {e.message}"
        )
        levels.append(_LEVELS.get(e.level, "INFO"))
    if not any(e.name == "phase" for e in flight.events) and len(times):
        # phases from the station's REFERENCE packets (a two-process log): shown alike
        log_ns = np.r_[log_ns, s.clock.log_of(times)]
        sim_ns = np.r_[sim_ns, times]
        rel_s = (times - origin) / 1e9
        text += [f"phase {n} from {t:.2f} s" for t, n in zip(rel_s, names, strict=True)]
        levels += ["INFO"] * len(times)
    if not len(log_ns):
        return
    s.columns("/events", log_ns, rr.TextLog.columns(text=text, level=levels), sim_ns)
    keep = s.clock.inside(times)
    if keep.any():
        s.rec.log(
            PHASE_MARKERS,
            rr.SeriesPoints(
                names=["phase change"], colors=[[0, 0, 0]], markers=["diamond"], marker_sizes=[5.0]
            ),
            static=True,
        )
        s.columns(
            PHASE_MARKERS,
            s.clock.log_of(times[keep]),
            rr.Scalars.columns(scalars=np.zeros(int(keep.sum()))),
            times[keep],
        )


def blueprint(cameras: list[str]) -> rrb.Blueprint:
    """The default layout: 3D view and cameras on the left, plots and events on the right."""
    cams = [rrb.Spatial2DView(origin=f"/camera/{name}", name=name) for name in sorted(cameras)]
    left: list[Any] = [rrb.Spatial3DView(origin="/world", name="3D")]
    if cams:
        left.append(rrb.Horizontal(*cams))
    plots = [
        rrb.TimeSeriesView(origin="/plots/error", name="position error"),
        rrb.TimeSeriesView(origin="/plots/pose", name="pose"),
        rrb.TimeSeriesView(origin="/plots/mstate", name="MSTATE"),
        rrb.TimeSeriesView(origin="/plots/wrench", name="WRENCH"),
        rrb.TimeSeriesView(origin="/plots/cinputs", name="CINPUTS"),
        rrb.TimeSeriesView(origin="/plots/joystick", name="JOYSTICK"),
        rrb.TimeSeriesView(origin="/plots/omega", name="OMEGA"),
        rrb.TimeSeriesView(origin="/plots/minputs", name="MINPUTS"),
        rrb.TimeSeriesView(origin="/plots/haptic", name="HAPTIC"),
        rrb.TimeSeriesView(origin="/plots/hapticdev", name="HAPTICDEV"),
    ]
    right = rrb.Vertical(
        rrb.Tabs(*plots[:3]),
        rrb.Tabs(*plots[3:]),
        rrb.TextLogView(origin="/events", name="events"),
        row_shares=[2, 2, 1],
    )
    root = rrb.Horizontal(
        rrb.Vertical(*left, row_shares=[3, 1][: len(left)]),
        right,
        column_shares=[3, 2],
    )
    return rrb.Blueprint(root, rrb.TimePanel(timeline="sim_time"), collapse_panels=True)


CONTACT_POSES_KEPT = 1 << 14  # contact samples behind the close-up's median, at most


class _Look:
    """What the review's 3D views are framed on, gathered window by window in bounded
    memory: the flown path's extent (z-up world, m) and the POSE at each MSTATE sample in
    contact (force over 0.1 N), the first POSE at or after it. Past CONTACT_POSES_KEPT
    contact samples, every other one kept is dropped (and the stride doubles), so the
    close-up's medians come from an even subset of a long contact instead of all of it."""

    def __init__(self) -> None:
        self.lo: FloatArray | None = None
        self.hi: FloatArray | None = None
        self.first_pose: Channel | None = None  # the first POSE sample, all of its fields
        self._pending: list[IntArray] = []  # contact sim times past the POSE samples so far
        self._last: np.ndarray | None = None  # the latest POSE record
        self._kept: list[np.ndarray] = []  # (x, y, z, yaw) of the POSE at contact samples
        self._index: list[IntArray] = []  # their places among the contact samples
        self._seen = 0  # contact samples so far
        self._stride = 1
        self._n = 0

    @classmethod
    def of(cls, flight: Flight) -> _Look:
        """The look of a loaded flight (one window: the whole)."""
        look = cls()
        look.add(flight)
        look.finish()
        return look

    def add(self, part: Flight) -> None:
        """The next window of the flight (log-time order)."""
        pose, ms = _nonempty(part, PacketType.POSE), _nonempty(part, PacketType.MSTATE)
        if pose is not None:
            r = pose.records
            p = ned_to_zup(np.stack([r["x_m"], r["y_m"], r["z_m"]], axis=-1))
            lo, hi = p.min(axis=0), p.max(axis=0)
            self.lo = lo if self.lo is None else np.minimum(self.lo, lo)
            self.hi = hi if self.hi is None else np.maximum(self.hi, hi)
            if self.first_pose is None:
                self.first_pose = Channel(pose.ptype, pose.time_ns[:1], pose.sim_ns[:1], r[:1])
        if ms is not None:
            f = ms.records
            force = np.sqrt(f["fx_n"] ** 2 + f["fy_n"] ** 2 + f["fz_n"] ** 2)
            touching = ms.sim_ns[force > 0.1]
            if len(touching):
                self._pending.append(touching)
        if pose is None or not self._pending:
            if pose is not None:
                self._last = pose.records[-1:]
            return
        waiting = np.concatenate(self._pending)
        k = np.searchsorted(pose.sim_ns, waiting)
        found = k < len(pose)
        self._take(pose.records[k[found]])
        self._pending = [waiting[~found]] if not found.all() else []
        self._last = pose.records[-1:]

    def finish(self) -> None:
        """Contact samples after the last POSE: at the last POSE (as a clipped search)."""
        waiting = sum(len(w) for w in self._pending)
        if waiting and self._last is not None:
            self._take(np.repeat(self._last, waiting))
        self._pending = []

    def _take(self, p: np.ndarray) -> None:
        if not len(p):
            return
        index = np.arange(self._seen, self._seen + len(p), dtype=np.int64)
        self._seen += len(p)
        keep = index % self._stride == 0
        rows = np.stack([p["x_m"], p["y_m"], p["z_m"], p["yaw_rad"]], axis=-1)[keep]
        self._kept.append(rows.astype(np.float64))
        self._index.append(index[keep])
        self._n += len(rows)
        while self._n > CONTACT_POSES_KEPT:
            self._stride *= 2
            rows, index = np.concatenate(self._kept), np.concatenate(self._index)
            keep = index % self._stride == 0
            self._kept, self._index = [rows[keep]], [index[keep]]
            self._n = int(keep.sum())

    def framing(self, plan: Plan | None) -> tuple[FloatArray, float] | None:
        """Centre (z-up world, m) and size (m) of what the mission covers: the flown path,
        the planned path and its waypoints; None without any."""
        parts = [p for p in (self.lo, self.hi) if p is not None]
        if plan is not None and plan.has_path:
            parts += [ned_to_zup(plan.pos_ned_m), ned_to_zup(plan.waypoints_ned_m)]
        pts = np.vstack([p.reshape(-1, 3) for p in parts if len(p)]) if parts else None
        if pts is None or not len(pts):
            return None
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        return (lo + hi) / 2, float(np.max(hi - lo))

    def tool_at_contact(self, vehicle: VehicleParams) -> tuple[FloatArray, FloatArray] | None:
        """Where the tool tip is (z-up world, m) while it touches, and the vehicle's forward
        direction then (unit, z-up): the median over the contact samples; None without."""
        if not self._n:
            return None
        p = np.concatenate(self._kept)
        yaw = float(np.median(p[:, 3]))
        centre = ned_to_zup(np.median(p[:, :3], axis=0))[0]
        forward = np.array([np.cos(yaw), -np.sin(yaw), 0.0])  # NED yaw about z down
        m = vehicle.manipulator
        reach = m.mount_frd_m[0] + m.home_base_m[0] + m.ee_radius_m
        return centre + reach * forward, forward


def _eye(target: FloatArray, from_dir: npt.ArrayLike, distance_m: float) -> rrb.EyeControls3D:
    d = np.asarray(from_dir, dtype=np.float64)
    d = d / np.linalg.norm(d)
    return rrb.EyeControls3D(
        kind=rrb.Eye3DKind.Orbital,
        position=(target + distance_m * d).tolist(),
        look_target=target.tolist(),
        eye_up=[0.0, 0.0, 1.0],
    )


def review_blueprint(
    flight: Flight, plan: Plan | None, cameras: list[str] | None = None, look: _Look | None = None
) -> rrb.Blueprint:
    """The layout for a post-flight review, with views only for the channels the log has.

    Tab "review": the 3D view framed on the mission (from the south-east, above), a close-up
    of the tool at the wall during contact, the measured against commanded and target
    force, the position error, position, torque, the events; tab "cameras": the camera
    images, large (`cameras`, else those `flight` holds frames of); tab "telemetry": every
    other channel's plot. Phase changes are markers on every plot. `look`: the flight's
    framing gathered as it was read (else from `flight`'s POSE and MSTATE)."""
    has = {p for p in PacketType if _nonempty(flight, p) is not None}
    # a streamed replay's flight holds only some channels: the summary counts the rest
    for topic, count in flight.topic_counts.items():
        raw = layout.parse_raw_topic(topic)
        if count and raw is not None and raw[1] in PacketType.__members__:
            ptype = PacketType[raw[1]]
            if raw[0] == layout.NOMINAL_DIRECTION[ptype]:
                has.add(ptype)
    # phase markers where the log has phases (events or the station's REFERENCE packets)
    markers = [PHASE_MARKERS] if len(phases(flight)[0]) else []

    def plot(name: str, *origins: str) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(
            origin="/plots", contents=[f"{o}/**" for o in origins] + markers, name=name
        )

    look = look or _Look.of(flight)
    framing = look.framing(plan)
    main_eye = None
    if framing is not None:
        centre, size = framing
        main_eye = _eye(centre, (-0.55, -0.65, 0.5), 1.1 * size + 1.5)
    world = "/world/**"
    views3d: list[Any] = [
        rrb.Spatial3DView(
            origin="/world",
            contents=[world, "- /world/scene/floor"],
            name="mission",
            eye_controls=main_eye,
            line_grid=rrb.LineGrid3D(visible=False),
        )
    ]
    contact = look.tool_at_contact(flight.vehicle())
    if contact is not None:
        tip, forward = contact
        side = np.cross([0.0, 0.0, 1.0], forward)
        views3d.append(
            rrb.Spatial3DView(
                origin="/world",
                contents=[world, "- /world/scene/floor", "- /world/scene/arena"],
                name="tool at the wall",
                # from the side and above: the vehicle, the tool and the wall in profile
                eye_controls=_eye(tip, -0.35 * forward + 1.0 * side + [0.0, 0.0, 0.55], 1.4),
                line_grid=rrb.LineGrid3D(visible=False),
            )
        )
    left = (
        rrb.Vertical(views3d[0], rrb.Horizontal(*views3d[1:]), row_shares=[3, 2])
        if len(views3d) > 1
        else views3d[0]
    )
    plots: list[Any] = []
    if PacketType.MSTATE in has:
        plots.append(plot("tool force: measured, commanded, target (N)", "/plots/force"))
    if plan is not None and plan.has_path and PacketType.POSE in has:
        plots.append(plot("position error (m)", "/plots/error"))
    if PacketType.POSE in has:
        plots.append(plot("position NED (m)", "/plots/pose/position"))
    if PacketType.WRENCH in has:
        plots.append(plot("torque command (N m)", "/plots/wrench/torque"))
    right = rrb.Vertical(
        *plots,
        rrb.TextLogView(origin="/events", name="events"),
        row_shares=[2] * len(plots) + [max(2, len(plots) - 1)],
    )
    review = rrb.Horizontal(left, right, column_shares=[3, 2], name="review")
    telemetry: list[Any] = []
    if PacketType.POSE in has:
        telemetry.append(plot("attitude (rad)", "/plots/pose/attitude"))
    if PacketType.MSTATE in has:
        telemetry.append(plot("MSTATE force (N)", "/plots/mstate/force"))
        telemetry.append(plot("MSTATE tool position (m)", "/plots/mstate/position"))
    if PacketType.WRENCH in has:
        telemetry.append(plot("WRENCH force (N)", "/plots/wrench/force"))
    for ptype, name, origin in (
        (PacketType.EEFORCE, "EEFORCE (N, N m)", "/plots/eeforce"),
        (PacketType.CINPUTS, "CINPUTS (counts)", "/plots/cinputs"),
        (PacketType.MINPUTS, "MINPUTS (N m)", "/plots/minputs"),
        (PacketType.OMEGA, "OMEGA (rad/s)", "/plots/omega"),
        (PacketType.JOYSTICK, "JOYSTICK (counts)", "/plots/joystick"),
    ):
        if ptype in has:
            telemetry.append(plot(name, origin))
    tabs: list[Any] = [review]
    if cameras is None:
        cameras = [n for n, im in flight.images.items() if len(im)]
    cams = [rrb.Spatial2DView(origin=f"/camera/{name}", name=name) for name in sorted(cameras)]
    if cams:
        tabs.append(rrb.Grid(*cams, name="cameras"))
    if telemetry:
        tabs.append(rrb.Grid(*telemetry, name="telemetry"))
    root = rrb.Tabs(*tabs, active_tab=0) if len(tabs) > 1 else review
    return rrb.Blueprint(root, rrb.TimePanel(timeline="sim_time"), collapse_panels=True)


def log_flight(
    rec: rr.RecordingStream, flight: Flight, plan: Plan | None, stats: ReplayStats | None = None
) -> ReplayStats:
    """Send a whole flight into `rec` (a recording already connected to its sink); images
    kept in `flight` too (a streamed flight has sent them already)."""
    stats = stats or ReplayStats()
    s = _Sender(rec, _Clock.of(flight), stats)
    vehicle = flight.vehicle()
    _log_scene(rec, scene_of(flight))
    base_flu = _log_body(rec, vehicle)
    if (pose := _nonempty(flight, PacketType.POSE)) is not None:
        _log_pose(s, pose)
    if (ms := _nonempty(flight, PacketType.MSTATE)) is not None:
        _log_mstate(s, ms, base_flu)
    _log_commands(s, flight, vehicle.gyro.omega_fs_rad_s)
    log_haptic(s, flight, base_flu)  # HAPTIC and HAPTICDEV, when the log has them
    if plan is not None:
        _log_plan(s, flight, plan)
    _log_force_review(s, flight, plan)
    for images in flight.images.values():
        if images.data:
            _log_images(s, images)
    _log_events(s, flight)
    return stats


class _Unordered(Exception):
    """POSE's log or sim times step back: its clock is kept whole."""


class _PoseClock:
    """POSE's clock (log and sim times, ns) as the windows go past, kept only at the samples
    where sim minus log time changes (on both sides of the change) and at each window's
    last: while both times go on (else _Unordered), the latest sample at or before any
    log or sim time has the offset the whole clock gives (`timebase.Anchor`), and the
    first and last sim times are kept. A simulated flight's clock is a few samples, a
    real flight's (its offsets jitter) nearly all of them."""

    def __init__(self) -> None:
        self._ticks = TickClock(PACKET_FACTS[PacketType.POSE].width)  # unwrapped over the whole
        self._log: list[IntArray] = []
        self._sim: list[IntArray] = []
        self._records: list[np.ndarray] = []
        self._prev: tuple[int, int] | None = None  # the last sample's log and sim times

    def add(self, pose: Channel) -> None:
        """The next POSE samples (a window's, log-time order)."""
        log, ticks = pose.time_ns, pose.records["timestamp"]
        sim = self._ticks.ns(ticks)
        if not len(log):
            return
        head = self._prev or (int(log[0]), int(sim[0]))
        if bool(np.any(np.diff(log, prepend=head[0]) < 0)) or bool(
            np.any(np.diff(sim, prepend=head[1]) < 0)
        ):
            raise _Unordered
        off = sim - log
        keep = (off != np.r_[head[1] - head[0], off[:-1]]) | (off != np.r_[off[1:], off[-1]])
        keep[-1] = True
        if self._prev is None:
            keep[0] = True
        records = np.empty(int(keep.sum()), dtype=[("timestamp", ticks.dtype)])
        records["timestamp"] = ticks[keep]
        self._log.append(log[keep])
        self._sim.append(sim[keep])
        self._records.append(records)
        self._prev = (int(log[-1]), int(sim[-1]))

    def channel(self) -> Channel | None:
        """The kept samples as a POSE channel of timestamps alone; None without any."""
        if not self._log:
            return None
        return Channel(
            PacketType.POSE,
            np.concatenate(self._log),
            np.concatenate(self._sim),
            np.concatenate(self._records),
        )


class _WindowEdges:
    """The log times at which a streamed replay's windows end early, WINDOW_POSES POSE
    samples after the last edge (found as the first pass goes past): a few a flight."""

    def __init__(self) -> None:
        self.edges_ns: list[int] = []
        self._seen = 0  # POSE samples since the last edge

    def add(self, pose: Channel) -> None:
        """The next POSE samples (log-time order)."""
        t = pose.time_ns
        k = WINDOW_POSES - self._seen  # the first sample of the next window
        while k < len(t):
            self.edges_ns.append(int(t[k]))
            k += WINDOW_POSES
        self._seen = (self._seen + len(t)) % WINDOW_POSES

    def end(self, t0_ns: int, t1_ns: int) -> int:
        """Where the window from `t0_ns` ends: `t1_ns`, or the first edge past `t0_ns`."""
        k = bisect.bisect_right(self.edges_ns, t0_ns)
        return min(t1_ns, self.edges_ns[k]) if k < len(self.edges_ns) else t1_ns


def _first_pass(
    whole: FlightLog, start_s: float | None, end_s: float | None
) -> tuple[Flight, _Look, _WindowEdges]:
    """The overview a streamed replay needs before its windows (the framing, the plan, the
    clock, the phases), the framing and the windows' edges: POSE as its clock
    (`_PoseClock`; whole, as timestamps alone, when they step back or when the log has
    REFERENCE packets, which are anchored to it), the REFERENCE channel, events and
    waypoint lists."""
    pose_key = (PacketType.POSE, layout.NOMINAL_DIRECTION[PacketType.POSE])
    has_reference = any(
        (raw := layout.parse_raw_topic(topic)) is not None
        and raw[1] == PacketType.REFERENCE.name
        and info.message_count
        for topic, info in whole.channels.items()
    )
    for runs in (False,) if has_reference else (True, False):
        look = _Look()
        clock = _PoseClock() if runs else None
        edges = _WindowEdges()

        def each(
            part: Flight,
            look: _Look = look,
            clock: _PoseClock | None = clock,
            edges: _WindowEdges = edges,
        ) -> None:
            look.add(part)
            if (pose := part.channels.get(pose_key)) is not None:
                edges.add(pose)
                if clock is not None:
                    clock.add(pose)

        fields: dict[PacketType, tuple[str, ...] | None] = {PacketType.REFERENCE: None}
        if not runs:
            fields[PacketType.POSE] = ()  # its timestamps (its clock) alone
        try:
            overview = load_overview(
                whole,
                start_s,
                end_s,
                FIRST_PASS_WINDOW_S,
                check_crc=False,  # the second pass checks every chunk's CRC: the first need not
                fields=fields,
                on_window=each,
            )
        except _Unordered:
            continue
        look.finish()
        if clock is not None and (pose := clock.channel()) is not None:
            overview = replace(overview, channels={**overview.channels, pose_key: pose})
        return overview, look, edges
    raise AssertionError("unreachable: the whole clock is always kept")


def stream_log(
    rec: rr.RecordingStream,
    log: FlightSpec,
    planned: str | os.PathLike[str] | None = None,
    start_s: float | None = None,
    end_s: float | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[Flight, Plan | None, ReplayStats]:
    """Read a log into `rec` (connected to its sink) in bounded memory, whatever the flight's
    length: a first pass (`_first_pass`) gathers the overview (POSE's clock, REFERENCE,
    the events and waypoint lists) and the framing (`_Look`), for the plan and the layout,
    sent first; then every time series goes out window by window (WINDOW_S of log time),
    the plan's errors and the force target with them, images streamed as they are read;
    the flown path (12 B a POSE sample), the plan and the events last. The log is opened
    once (its summary parsed once, not once a window). Returns the overview (its POSE
    channel is the clock alone, `_PoseClock`; with the streamed images' times), the plan
    and the rows sent."""
    from airobots.viewers.plan import load_plan

    stats = ReplayStats()
    pose_key = (PacketType.POSE, layout.NOMINAL_DIRECTION[PacketType.POSE])
    with open_log(log) as whole:  # its one warning line, for a file without summary
        # the first pass keeps POSE's clock and the plan's REFERENCE; the framing is
        # gathered as it reads (_Look), the rest waits for the windows
        overview, look, edges = _first_pass(whole, start_s, end_s)
        # the plan needs the first POSE's position (home)
        first = look.first_pose
        if first is not None and (clock_pose := overview.channels.get(pose_key)) is not None:
            first = replace(first, sim_ns=clock_pose.sim_ns[:1])
        with_home = {**overview.channels, **({pose_key: first} if first is not None else {})}
        plan = load_plan(replace(overview, channels=with_home), planned)
        del with_home  # it holds the first pass's REFERENCE, whole
        # the layout first: a viewer reading a long .rrd (or a stream) lays it out as it
        # comes, not with its own default until the last byte
        rec.send_blueprint(review_blueprint(overview, plan, camera_names(whole), look))
        del look
        vehicle = overview.vehicle()
        _log_scene(rec, scene_of(overview))
        base_flu = _log_body(rec, vehicle)
        clock = _Clock.of(overview)  # the whole flight's: plan times kept inside it
        phase_ns, phase_names = phases(overview)
        # the reference lives on in the plan: the overview keeps its phase changes alone
        overview = _phase_changes_only(overview)
        timed = _TimedPlan.of(plan)  # the setpoint and the errors, window by window
        flight_s = _Sender(rec, clock, stats)  # on the whole flight's clock
        poses = whole.channels.get(layout.raw_topic(pose_key[1], PacketType.POSE.name))
        flown = _FlownPath(poses.message_count if poses is not None else 0)
        # images carry their own sim times, so they need no clock from the whole flight
        stream = _ImageStream(_Sender(rec, _Clock.empty(), stats))
        frames: dict[str, list[Images]] = {}
        # the windows span the whole log (its first to its last message of any channel);
        # load_flight's --start and --end count from the log's own start
        origin_ns, last_ns = whole.start_ns, whole.end_ns
        limit_ns = origin_ns + round(end_s * 1e9) if end_s is not None else last_ns + 1
        window_ns = round(WINDOW_S * 1e9)
        t0 = overview.start_ns
        while t0 < limit_ns:
            t1 = edges.end(t0, min(t0 + window_ns, limit_ns))
            start, end = (t0 - origin_ns) / 1e9, (t1 - origin_ns) / 1e9
            part = load_flight(whole, start, end, progress, stream, warn_incomplete=False)
            s = _Sender(rec, _Clock.of(part), stats)
            if (pose := _nonempty(part, PacketType.POSE)) is not None:
                _log_pose(s, pose, flown_path=False)
                flown.add(pose)
                if plan is not None:
                    _log_errors(s, part, plan, clock, timed)
                if timed is not None:
                    timed.send(flight_s, int(pose.sim_ns.max()))
            if (ms := _nonempty(part, PacketType.MSTATE)) is not None:
                _log_mstate(s, ms, base_flu)
            _log_commands(s, part, vehicle.gyro.omega_fs_rad_s)
            log_haptic(s, part, base_flu)  # HAPTIC and HAPTICDEV, when the log has them
            if ms is not None:
                _log_force_series(s, part, ms)
                _log_force_target(s, ms, plan, phase_ns, phase_names)
            for name, images in part.images.items():
                frames.setdefault(name, []).append(images)
            del part
            # the writer takes this window while the next is read, and has taken the one
            # before: Rerun queues what it has not written without bound (24 MB of a
            # 30-minute two-process flight's rows when its writer fell behind)
            stream.drain()
            t0 = t1
    stream.flush()
    if timed is not None:
        timed.send(flight_s)  # those past the last POSE (left out: outside the flight)
    if flown.n:
        flown.log(rec)
    if plan is not None:
        _log_plan(flight_s, overview, plan, errors=False, setpoint=False)
    _log_events(flight_s, overview, (phase_ns, phase_names))
    flush_writer(rec)
    return replace(overview, images=_joined(frames)), plan, stats


def _joined(frames: dict[str, list[Images]]) -> dict[str, Images]:
    """The windows' image times of each camera as one Images (no pixels: they were sent)."""
    out = {}
    for name, parts in frames.items():
        f0 = parts[0]
        out[name] = Images(
            name,
            np.concatenate([p.time_ns for p in parts]),
            np.concatenate([p.sim_ns for p in parts]),
            f0.width,
            f0.height,
            f0.encoding,
            [],
        )
    return out


def replay_file(
    log: FlightSpec,
    out: str | os.PathLike[str],
    planned: str | os.PathLike[str] | None = None,
    start_s: float | None = None,
    end_s: float | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[Flight, Plan | None, ReplayStats]:
    """A flight log into an .rrd file with the review blueprint (`review_blueprint`), sent
    ahead of the data (from the first pass: the channels, the framing, the cameras)."""
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=flight_path(log).stem)
    camera_names(log)  # reads the log first: its errors are about the log, not the .rrd
    reuse_freed_memory()
    try:
        rec.save(os.fspath(out))
    except Exception as err:  # the bindings raise plain exceptions for I/O failures
        raise ViewerError(f"cannot write {out}: {err}") from err
    try:
        result = stream_log(rec, log, planned, start_s, end_s, progress)
    except WriterStopped as err:  # named as the user gave it, not as its side file
        name = written_name(out) or out
        raise ViewerError(
            f"cannot write {name}: {err}; is the disk full or the file too large?"
        ) from err
    rec.disconnect()
    if not Path(out).is_file():
        raise ViewerError(f"Rerun did not write {out}")
    return result


def replay_live(
    log: FlightSpec,
    mode: str,
    port: int = 9876,
    planned: str | os.PathLike[str] | None = None,
    start_s: float | None = None,
    end_s: float | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[rr.RecordingStream, tuple[Flight, Plan | None, ReplayStats], str]:
    """Send a flight log to a spawned viewer (`spawn`) or serve it on 127.0.0.1:`port`
    (`serve`, loopback only). Returns the stream (keep it alive while serving), what
    `stream_log` returns, and where it went."""
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=flight_path(log).stem)
    bp = blueprint(camera_names(log))
    if mode == "spawn":
        rec.spawn(default_blueprint=bp)
        where = "a new Rerun viewer"
    elif mode == "serve":
        sink = rr.GrpcServerSink(bind_ip="127.0.0.1", port=port)
        rec.set_sinks(sink, default_blueprint=bp)
        where = sink.uri
    else:
        raise ViewerError(f"replay mode must be spawn or serve, got {mode!r}")
    result = stream_log(rec, log, planned, start_s, end_s, progress)
    return rec, result, where

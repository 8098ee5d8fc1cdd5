"""`airobots check --open-loop`: how far the model drifts from a measured flight.

For a log whose POSE is measured (a real vehicle under motion capture), every
`every_s` the measured state is put into a fresh simulator: position and
attitude from POSE, velocity and body rates by central differences of the
poses around that instant. The recorded commands (WRENCH or CINPUTS, EEFORCE
or MINPUTS) then play for the longest horizon, stepping with the recorded
poses as in `refly`; at each horizon (0.1, 0.5, 1 s) the simulated pose is
compared with the measured one. The manipulator starts at rest at home:
its state is not measured. The log streams past once: only the datagrams from one
pose before the oldest window still to run are held (a horizon and a window), so
memory does not grow with the flight.
"""

from __future__ import annotations

import math
import os
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from airobots.codecs import Packet, PacketType, Pose, TimestampUnwrapper, decode
from airobots.errors import LogError, PacketError
from airobots.flows.flightfiles import flight_files
from airobots.flows.refly import COMMAND_TYPES, MANIPULATOR_TYPES
from airobots.log import pieces
from airobots.log.reader import open_log
from airobots.models.frames import euler_zyx_to_matrix, wrap_angle
from airobots.sim.buttons import SimButtons
from airobots.sim.simulator import Simulator

HORIZONS_S = (0.1, 0.5, 1.0)
_INPUT_TYPES = (*COMMAND_TYPES, *MANIPULATOR_TYPES)


@dataclass(frozen=True)
class HorizonStats:
    """Divergence after one horizon, over all windows: median, p95 and max."""

    horizon_s: float
    windows: int
    pos_median_m: float
    pos_p95_m: float
    pos_max_m: float
    att_median_rad: float
    att_p95_rad: float
    att_max_rad: float


@dataclass(frozen=True)
class OpenLoopReport:
    """Model against measurement for one log."""

    path: str
    every_s: float
    horizons: tuple[HorizonStats, ...]
    vehicle_source: str
    warnings: tuple[str, ...]

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        from dataclasses import asdict

        return asdict(self)

    def lines(self) -> list[str]:
        """The human summary."""
        out = [
            f"{Path(self.path).name}: open loop, a window every {self.every_s:g} s, "
            f"vehicle from {self.vehicle_source}"
        ]
        out.extend(f"  warning: {w}" for w in self.warnings)
        for h in self.horizons:
            out.append(
                f"  {h.horizon_s:g} s ({h.windows} windows): position median "
                f"{h.pos_median_m:.4f} p95 {h.pos_p95_m:.4f} max {h.pos_max_m:.4f} m; "
                f"attitude median {h.att_median_rad:.4f} p95 {h.att_p95_rad:.4f} "
                f"max {h.att_max_rad:.4f} rad"
            )
        return out


@dataclass(frozen=True)
class _Measured:
    """Measured poses: sim-clock times (ns) and arrays (NED, rad), plus their log times."""

    t_ns: np.ndarray
    log_ns: np.ndarray
    pos: np.ndarray  # (N, 3)
    att: np.ndarray  # (N, 3) roll, pitch, yaw


def _vee(m: np.ndarray) -> np.ndarray:
    return np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]]) / 2.0


def measured_state(
    meas: _Measured, k: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(position m, attitude rad, velocity m/s NED, body rate rad/s FRD) at pose k.

    Velocity and rate by central differences of the neighbouring poses.
    """
    dt = (meas.t_ns[k + 1] - meas.t_ns[k - 1]) / 1e9
    vel = (meas.pos[k + 1] - meas.pos[k - 1]) / dt
    r = euler_zyx_to_matrix(*meas.att[k])
    r_prev = euler_zyx_to_matrix(*meas.att[k - 1])
    r_next = euler_zyx_to_matrix(*meas.att[k + 1])
    # R_dot = R [w]x, so [w]x ~ R^T (R_next - R_prev) / dt; its skew part is the rate
    rate = _vee(r.T @ (r_next - r_prev) / dt)
    return meas.pos[k], meas.att[k], vel, rate


@dataclass(frozen=True, slots=True, eq=False)  # compared by identity: the stream's own
class _Entry:
    """One valid datagram of the stream: a command (decoded) or a measured POSE."""

    receive_ns: int
    packet: Packet | None  # a vehicle or manipulator command; None for a POSE
    pose: tuple[int, tuple[float, ...]] | None = None  # (sim ns, x y z roll pitch yaw)


def _entries(path: list[Path]) -> Iterator[_Entry]:
    """The commands and the measured poses, in arrival order, one at a time."""
    unwrap = TimestampUnwrapper(32)
    with open_log(path, warn=None) as log:  # opened (and warned about) once already
        for d in log.datagrams([t.name for t in (*_INPUT_TYPES, PacketType.POSE)]):
            if not d.valid:
                continue
            if d.packet_type == "POSE":
                p = decode(d.data)
                assert isinstance(p, Pose)
                row = (p.x_m, p.y_m, p.z_m, p.roll_rad, p.pitch_rad, p.yaw_rad)
                yield _Entry(d.receive_time_ns, None, (unwrap.unwrap_ns(p.timestamp), row))
            elif d.direction == "in":
                try:
                    yield _Entry(d.receive_time_ns, decode(d.data))
                except PacketError:
                    continue


def _survey(logs: list[Path], path: Path) -> None:
    """LogError unless the log (its files `logs`, named `path`) holds a flight's poses and
    commands to play against them."""
    poses = commands = 0
    with open_log(logs, warn=None) as log:
        for d in log.datagrams([t.name for t in (*_INPUT_TYPES, PacketType.POSE)]):
            if d.valid:
                poses += d.packet_type == "POSE"
                commands += d.direction == "in" and PacketType[d.packet_type] in COMMAND_TYPES
    if poses < 3:
        raise LogError(f"{path.name} holds {poses} POSE packets; open loop needs a flight")
    if not commands:
        raise LogError(
            f"{path.name} holds no AIRobots vehicle commands (WRENCH or CINPUTS) to play "
            f"against its poses (a PX4 ULog import carries none)"
        )


def _hold(held: dict[str, Packet], packet: Packet) -> None:
    held["vehicle" if packet.TYPE in COMMAND_TYPES else "manipulator"] = packet


class _Stream:
    """The datagrams from one pose before the oldest window still to run to the newest:
    a window runs once a pose a horizon past its start has arrived, and what no window
    can need any more leaves the front (its commands folded into what was held)."""

    def __init__(self) -> None:
        self.buf: deque[_Entry] = deque()
        self.held: dict[str, Packet] = {}  # the last commands of what left the front

    def trim(self, keep_from: _Entry) -> None:
        while self.buf and self.buf[0] is not keep_from:
            gone = self.buf.popleft()
            if gone.packet is not None:
                _hold(self.held, gone.packet)

    def held_until(self, log_ns: int) -> list[Packet]:
        """The last vehicle and manipulator commands received by `log_ns`: what was held."""
        held = dict(self.held)
        for e in self.buf:
            if e.receive_ns > log_ns:
                break
            if e.packet is not None:
                _hold(held, e.packet)
        return [held[k] for k in ("manipulator", "vehicle") if k in held]


def open_loop_check(
    path: pieces.FlightSpec,
    vehicle: str | os.PathLike[str] | None = None,
    every_s: float = 1.0,
    horizons_s: tuple[float, ...] = HORIZONS_S,
) -> OpenLoopReport:
    """Re-simulate windows of a measured flight from its measured states; see the module doc.

    Raises LogError when the log has no poses or no commands to play, or when `every_s`
    is not finite or shorter than one control period (windows would start at the same
    pose over and over; below 0.5 ns the next start never moves).
    """
    logs = pieces.flight_files(path)  # a file, or the pieces of one split flight
    p = pieces.series_path(logs)
    if not math.isfinite(every_s) or every_s <= 0:
        raise LogError(f"--every must be a finite time > 0 s, got {every_s}")
    with open_log(logs) as log:
        files = flight_files(log, None if vehicle is None else Path(vehicle), station=False)
    period_ns = files.sim_options.period_ns
    if every_s * 1e9 < period_ns:
        raise LogError(
            f"--every must be at least one control period ({period_ns / 1e6:g} ms), "
            f"got {every_s:g} s"
        )
    _survey(logs, p)
    longest_ns = round(max(horizons_s) * 1e9)
    every_ns = round(every_s * 1e9)
    errors: dict[float, list[tuple[float, float]]] = {h: [] for h in horizons_s}
    stream = _Stream()
    poses: deque[_Entry] = deque()  # the stream's poses, oldest first
    starts: deque[_Entry] = deque()  # poses that start a window still to run
    t0: int | None = None
    ran = 0
    sim = Simulator(files.vehicle, files.scene, files.sim_options)
    with sim:
        for entry in _entries(logs):
            stream.buf.append(entry)
            if entry.pose is None:
                continue
            poses.append(entry)
            t = entry.pose[0]
            if t0 is None and len(poses) == 2:
                t0 = t  # the first window starts at the second pose
            while t0 is not None and t >= t0:  # this pose is the first at or after t0
                starts.append(entry)
                t0 += every_ns
            # a window whose horizon this pose reaches (and one pose past its start) runs
            while starts and starts[0].pose is not None and starts[0].pose[0] + longest_ns <= t:
                k = poses.index(starts[0])
                if k + 1 >= len(poses):
                    break
                _window(sim, stream, list(poses)[k - 1 : k + 2], horizons_s, errors)
                ran += 1
                starts.popleft()
            oldest = starts[0] if starts else poses[-1]
            keep = poses[max(poses.index(oldest) - 1, 0)]  # and the pose before it
            while poses[0] is not keep:
                poses.popleft()
            stream.trim(poses[0])
    if not ran:
        raise LogError(f"{p.name} is shorter than one {max(horizons_s):g} s window")
    stats = []
    for h in horizons_s:
        e = np.asarray(errors[h]) if errors[h] else np.zeros((0, 2))
        if len(e) == 0:
            continue
        stats.append(
            HorizonStats(
                h,
                len(e),
                float(np.median(e[:, 0])),
                float(np.percentile(e[:, 0], 95)),
                float(e[:, 0].max()),
                float(np.median(e[:, 1])),
                float(np.percentile(e[:, 1], 95)),
                float(e[:, 1].max()),
            )
        )
    return OpenLoopReport(
        str(p), every_s, tuple(stats), files.sources.get("vehicle", "default"), files.warnings
    )


def _window(
    sim: Simulator,
    stream: _Stream,
    around: list[_Entry],
    horizons_s: tuple[float, ...],
    errors: dict[float, list[tuple[float, float]]],
) -> None:
    """One window from the middle pose of `around` (the poses before, at and after its
    start): set the measured state, play the commands, sample the errors."""
    sim.reset()
    start = around[1]
    assert start.pose is not None
    start_log = start.receive_ns
    buttons = SimButtons(sim)  # recorded WRENCH buttons act as they did in flight
    for packet in stream.held_until(start_log):
        buttons.apply(packet)
    rows = [e.pose for e in around if e.pose is not None]
    meas = _Measured(
        np.asarray([r[0] for r in rows], dtype=np.int64),
        np.asarray([e.receive_ns for e in around], dtype=np.int64),
        np.asarray([r[1][:3] for r in rows], dtype=np.float64),
        np.asarray([r[1][3:] for r in rows], dtype=np.float64),
    )
    pos, att, vel, rate = measured_state(meas, 1)
    sim.set_state(
        (float(pos[0]), float(pos[1]), float(pos[2])),
        float(att[0]),
        float(att[1]),
        float(att[2]),
        (float(vel[0]), float(vel[1]), float(vel[2])),
        (float(rate[0]), float(rate[1]), float(rate[2])),
    )
    t_start = start.pose[0]
    origin_ns = sim.time_ns - t_start  # sim clock minus the log's at the window start
    targets = {round(h * 1e9) + t_start: h for h in horizons_s}
    end_ns = max(targets)
    pending: list[Packet] = []
    for e in stream.buf:
        if e.receive_ns <= start_log:  # the datagrams after the start pose
            continue
        if e.packet is not None:
            pending.append(e.packet)
            continue
        assert e.pose is not None
        t, row = e.pose
        # manipulator packets first, as the lockstep server drains them before stepping
        for packet in sorted(pending, key=lambda q: q.TYPE not in MANIPULATOR_TYPES):
            buttons.apply(packet)
        pending.clear()
        while sim.time_ns - origin_ns < t:
            sim.step()
        if t in targets:
            v = sim.vehicle_state()
            pos_err = math.dist(v.position_ned_m, row[:3])
            att_err = float(
                np.abs(
                    wrap_angle(np.array([v.roll_rad, v.pitch_rad, v.yaw_rad]) - np.array(row[3:]))
                ).max()
            )
            errors[targets[t]].append((pos_err, att_err))
        if t >= end_ns:
            return

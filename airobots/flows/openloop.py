"""`airobots check --open-loop`: how far the model drifts from a measured flight.

For a log whose POSE is measured (a real vehicle under motion capture), every
`every_s` the measured state is put into a fresh simulator: position and
attitude from POSE, velocity and body rates by central differences of the
poses around that instant. The recorded commands (WRENCH or CINPUTS, EEFORCE
or MINPUTS) then play for the longest horizon, stepping with the recorded
poses as in `refly`; at each horizon (0.1, 0.5, 1 s) the simulated pose is
compared with the measured one. The manipulator starts at rest at home:
its state is not measured.
"""

from __future__ import annotations

import bisect
import itertools
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from airobots.codecs import Packet, PacketType, Pose, TimestampUnwrapper, decode
from airobots.errors import LogError, PacketError
from airobots.flows.flightfiles import flight_files
from airobots.flows.refly import COMMAND_TYPES, MANIPULATOR_TYPES
from airobots.log.reader import Datagram, open_log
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


def _read(path: Path) -> tuple[list[Datagram], _Measured]:
    with open_log(path, warn=None) as log:  # opened (and warned about) once already
        dgs = [
            d for d in log.datagrams([t.name for t in (*_INPUT_TYPES, PacketType.POSE)]) if d.valid
        ]
    poses = [d for d in dgs if d.packet_type == "POSE"]
    if len(poses) < 3:
        raise LogError(f"{path.name} holds {len(poses)} POSE packets; open loop needs a flight")
    if not any(d.direction == "in" and PacketType[d.packet_type] in COMMAND_TYPES for d in dgs):
        raise LogError(
            f"{path.name} holds no AIRobots vehicle commands (WRENCH or CINPUTS) to play "
            f"against its poses (a PX4 ULog import carries none)"
        )
    unwrap = TimestampUnwrapper(32)
    t, log_t, rows = [], [], []
    for d in poses:
        p = decode(d.data)
        assert isinstance(p, Pose)
        t.append(unwrap.unwrap_ns(p.timestamp))
        log_t.append(d.receive_time_ns)
        rows.append((p.x_m, p.y_m, p.z_m, p.roll_rad, p.pitch_rad, p.yaw_rad))
    arr = np.asarray(rows, dtype=np.float64)
    meas = _Measured(
        np.asarray(t, dtype=np.int64), np.asarray(log_t, dtype=np.int64), arr[:, :3], arr[:, 3:]
    )
    return dgs, meas


def _held_before(dgs: list[Datagram], stop: int) -> list[Packet]:
    """The last vehicle and manipulator commands among `dgs[:stop]`: what was held."""
    last: dict[str, Packet] = {}
    for d in reversed(dgs[:stop]):
        ptype = PacketType[d.packet_type]
        if d.direction != "in" or ptype not in _INPUT_TYPES:
            continue
        key = "vehicle" if ptype in COMMAND_TYPES else "manipulator"
        if key in last:
            continue
        try:
            last[key] = decode(d.data)
        except PacketError:
            continue
        if len(last) == 2:
            break
    return [last[k] for k in ("manipulator", "vehicle") if k in last]


def open_loop_check(
    path: str | os.PathLike[str],
    vehicle: str | os.PathLike[str] | None = None,
    every_s: float = 1.0,
    horizons_s: tuple[float, ...] = HORIZONS_S,
) -> OpenLoopReport:
    """Re-simulate windows of a measured flight from its measured states; see the module doc.

    Raises LogError when the log has no poses or no commands to play, or when `every_s`
    is not finite or shorter than one control period (windows would start at the same
    pose over and over; below 0.5 ns the next start never moves).
    """
    p = Path(path)
    if not math.isfinite(every_s) or every_s <= 0:
        raise LogError(f"--every must be a finite time > 0 s, got {every_s}")
    with open_log(p) as log:
        files = flight_files(log, None if vehicle is None else Path(vehicle), station=False)
    period_ns = files.sim_options.period_ns
    if every_s * 1e9 < period_ns:
        raise LogError(
            f"--every must be at least one control period ({period_ns / 1e6:g} ms), "
            f"got {every_s:g} s"
        )
    dgs, meas = _read(p)
    longest_ns = round(max(horizons_s) * 1e9)
    errors: dict[float, list[tuple[float, float]]] = {h: [] for h in horizons_s}
    t0 = int(meas.t_ns[1])
    starts: list[int] = []
    while True:
        k = int(np.searchsorted(meas.t_ns, t0))
        if k < 1 or k + 1 >= len(meas.t_ns) or meas.t_ns[k] + longest_ns > meas.t_ns[-1]:
            break
        starts.append(k)
        t0 += round(every_s * 1e9)
    if not starts:
        raise LogError(f"{p.name} is shorter than one {max(horizons_s):g} s window")
    sim = Simulator(files.vehicle, files.scene, files.sim_options)
    with sim:
        receive_ns = [d.receive_time_ns for d in dgs]
        for k in starts:
            _window(sim, dgs, receive_ns, meas, k, horizons_s, errors)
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
    dgs: list[Datagram],
    receive_ns: list[int],
    meas: _Measured,
    k: int,
    horizons_s: tuple[float, ...],
    errors: dict[float, list[tuple[float, float]]],
) -> None:
    """One window from pose k: set the measured state, play the commands, sample the errors."""
    sim.reset()
    buttons = SimButtons(sim)  # recorded WRENCH buttons act as they did in flight
    start_log = int(meas.log_ns[k])
    first = bisect.bisect_right(receive_ns, start_log)  # the datagrams after pose k
    for packet in _held_before(dgs, first):
        buttons.apply(packet)
    pos, att, vel, rate = measured_state(meas, k)
    sim.set_state(
        (float(pos[0]), float(pos[1]), float(pos[2])),
        float(att[0]),
        float(att[1]),
        float(att[2]),
        (float(vel[0]), float(vel[1]), float(vel[2])),
        (float(rate[0]), float(rate[1]), float(rate[2])),
    )
    origin_ns = sim.time_ns - int(meas.t_ns[k])  # sim clock minus the log's at the window start
    targets = {round(h * 1e9) + int(meas.t_ns[k]): h for h in horizons_s}
    end_ns = max(targets)
    pending: list[Packet] = []
    j = k
    for d in itertools.islice(dgs, first, None):
        ptype = PacketType[d.packet_type]
        if d.direction == "in" and ptype in _INPUT_TYPES:
            try:
                pending.append(decode(d.data))
            except PacketError:
                continue
            continue
        if ptype != PacketType.POSE:
            continue
        j += 1
        t = int(meas.t_ns[j])
        # manipulator packets first, as the lockstep server drains them before stepping
        for packet in sorted(pending, key=lambda q: q.TYPE not in MANIPULATOR_TYPES):
            buttons.apply(packet)
        pending.clear()
        while sim.time_ns - origin_ns < t:
            sim.step()
        if t in targets:
            v = sim.vehicle_state()
            pos_err = math.dist(v.position_ned_m, meas.pos[j])
            att_err = float(
                np.abs(
                    wrap_angle(np.array([v.roll_rad, v.pitch_rad, v.yaw_rad]) - meas.att[j])
                ).max()
            )
            errors[targets[t]].append((pos_err, att_err))
        if t >= end_ns:
            return

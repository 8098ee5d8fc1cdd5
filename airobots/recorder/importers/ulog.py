"""PX4 ULog flights (.ulg, through pyulog) -> flight MCAP files.

What becomes what:
- `vehicle_local_position` (x, y, z NED, m) with `vehicle_attitude` (quaternion
  w, x, y, z, FRD body to NED) at the nearest attitude sample -> one POSE
  datagram per local-position sample: the flown trajectory.
- `vehicle_local_position_setpoint` or `trajectory_setpoint` (x, y, z, yaw)
  -> the `planned_path.csv` attachment (timed plan); `vehicle_attitude_setpoint`
  (roll_body, pitch_body, yaw_body) -> `planned_attitude.csv`.
- `position_setpoint_triplet.current` (lat, lon, alt, projected to the local
  frame about the local position's reference) -> WAYPOINTS datagrams.
- PX4's logged text messages -> /events; two more events mark the ULog's first
  and last timestamps, so the log spans exactly the ULog's duration.

Log times are the ULog's microseconds since boot, in ns.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from airobots.codecs import Waypoint, Waypoints
from airobots.codecs.timestamps import ticks_from_ns
from airobots.errors import LogError, PacketError
from airobots.models.trajectory import ATTITUDE_PLAN_ATTACHMENT, PLAN_ATTACHMENT, plan_csv
from airobots.recorder.events import DEBUG, ERROR, INFO, WARNING
from airobots.recorder.flight_recorder import FlightRecorder
from airobots.recorder.importers import ImportReport, record_pose

FloatArray = npt.NDArray[np.float64]
EARTH_RADIUS_M = 6_371_000.0  # PX4's map projection radius
POSITION_SETPOINT_TOPICS = ("vehicle_local_position_setpoint", "trajectory_setpoint")
FATAL = 5


def euler_zyx_from_quat_wxyz(q: npt.ArrayLike) -> FloatArray:
    """(N, 4) Hamilton quaternions (w, x, y, z) -> (N, 3) ZYX Euler (roll, pitch, yaw) in rad."""
    a = np.asarray(q, dtype=np.float64).reshape(-1, 4)
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    w, x, y, z = a[:, 0], a[:, 1], a[:, 2], a[:, 3]
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


def project_to_local(
    lat_deg: npt.ArrayLike, lon_deg: npt.ArrayLike, ref_lat_deg: float, ref_lon_deg: float
) -> tuple[FloatArray, FloatArray]:
    """Latitude and longitude (deg) -> north, east (m) about a reference point, with the
    azimuthal equidistant projection PX4 uses for its local frame."""
    lat = np.radians(np.asarray(lat_deg, dtype=np.float64))
    lon = np.radians(np.asarray(lon_deg, dtype=np.float64))
    lat0, lon0 = math.radians(ref_lat_deg), math.radians(ref_lon_deg)
    cos_c = np.sin(lat0) * np.sin(lat) + np.cos(lat0) * np.cos(lat) * np.cos(lon - lon0)
    c = np.arccos(np.clip(cos_c, -1.0, 1.0))
    k = np.where(np.abs(c) > 0, c / np.where(np.sin(c) == 0, 1.0, np.sin(c)), 1.0)
    north = k * (np.cos(lat0) * np.sin(lat) - np.sin(lat0) * np.cos(lat) * np.cos(lon - lon0))
    east = k * np.cos(lat) * np.sin(lon - lon0)
    return north * EARTH_RADIUS_M, east * EARTH_RADIUS_M


def _topic(ulog: Any, name: str) -> Any | None:
    """The multi_id 0 instance of a logged topic, or None."""
    found = [d for d in ulog.data_list if d.name == name]
    if not found:
        return None
    return min(found, key=lambda d: d.multi_id)


def _field(data: dict[str, np.ndarray], *names: str) -> np.ndarray | None:
    for n in names:
        if n in data:
            return np.asarray(data[n], dtype=np.float64)
    return None


def _level(px4_level: int) -> int:
    """syslog level of a PX4 message (0 emergency .. 7 debug) -> foxglove.Log level."""
    if px4_level <= 2:
        return FATAL
    if px4_level == 3:
        return ERROR
    if px4_level == 4:
        return WARNING
    if px4_level <= 6:
        return INFO
    return DEBUG


def import_ulog(path: Path, recorder: FlightRecorder) -> ImportReport:
    """Read a PX4 ULog file into `recorder`; raises LogError if it cannot be read."""
    from pyulog import ULog

    report = ImportReport(source=str(path), format="ulog")
    try:
        ulog = ULog(str(path))
    except Exception as err:  # pyulog raises bare Exceptions and struct errors on bad files
        raise LogError(f"{path.name} is not a readable ULog file: {err}") from err
    lp = _topic(ulog, "vehicle_local_position")
    if lp is None:
        raise LogError(f"{path.name} has no vehicle_local_position: no trajectory to import")
    start_ns = int(ulog.start_timestamp) * 1000
    last_ns = int(ulog.last_timestamp) * 1000
    recorder.log_event(start_ns, INFO, "ulog", f"ULog start: {path.name}")

    t_ns = np.asarray(lp.data["timestamp"], dtype=np.int64) * 1000
    pos = np.stack([np.asarray(lp.data[k], dtype=np.float64) for k in ("x", "y", "z")], axis=-1)
    rpy = _attitude_at(ulog, t_ns, lp.data)
    report.frames_read = len(t_ns)
    for k in range(len(t_ns)):
        if not (np.isfinite(pos[k]).all() and np.isfinite(rpy[k]).all()):
            report.skip("invalid_position")
            continue
        x, y, z = (float(v) for v in pos[k])
        roll, pitch, yaw = (float(v) for v in rpy[k])
        record_pose(recorder, report, int(t_ns[k]), (x, y, z), (roll, pitch, yaw))

    report.datagrams += _waypoints(ulog, lp, recorder, report)
    for msg in sorted(ulog.logged_messages, key=lambda m: m.timestamp):
        recorder.log_event(
            int(msg.timestamp) * 1000, _level(int(msg.log_level)), "px4", msg.message
        )
    recorder.log_event(last_ns, INFO, "ulog", f"ULog end: {path.name}")
    _plans(ulog, recorder, int(t_ns[0]) if len(t_ns) else start_ns)
    return report


def _attitude_at(ulog: Any, t_ns: np.ndarray, lp_data: dict[str, np.ndarray]) -> FloatArray:
    """(N, 3) roll, pitch, yaw (rad) at the nearest vehicle_attitude sample to each time."""
    att = _topic(ulog, "vehicle_attitude")
    if att is None or not len(att.data["timestamp"]):
        yaw = _field(lp_data, "heading", "yaw")
        out = np.zeros((len(t_ns), 3))
        if yaw is not None:
            out[:, 2] = yaw
        return out
    at = np.asarray(att.data["timestamp"], dtype=np.int64) * 1000
    q = np.stack([np.asarray(att.data[f"q[{i}]"], dtype=np.float64) for i in range(4)], axis=-1)
    euler = euler_zyx_from_quat_wxyz(q)
    idx = (
        np.clip(np.searchsorted(at, t_ns), 1, len(at) - 1)
        if len(at) > 1
        else np.zeros(len(t_ns), dtype=np.int64)
    )
    if len(at) > 1:
        earlier = np.abs(t_ns - at[idx - 1]) <= np.abs(at[idx] - t_ns)
        idx = np.where(earlier, idx - 1, idx)
    return np.asarray(euler[idx])


def _waypoints(ulog: Any, lp: Any, recorder: FlightRecorder, report: ImportReport) -> int:
    """The current position setpoints of the mission, projected to local NED, as WAYPOINTS."""
    trip = _topic(ulog, "position_setpoint_triplet")
    if trip is None or not len(trip.data["timestamp"]):
        return 0
    d = trip.data
    valid = np.asarray(d.get("current.valid", np.ones(len(d["timestamp"]))), dtype=bool)
    ref_lat = _field(lp.data, "ref_lat")
    ref_lon = _field(lp.data, "ref_lon")
    ref_alt = _field(lp.data, "ref_alt")
    if ref_lat is None or ref_lon is None or ref_alt is None or "current.lat" not in d:
        report.skip("waypoint_no_reference", int(valid.sum()))
        return 0
    north, east = project_to_local(d["current.lat"], d["current.lon"], ref_lat[-1], ref_lon[-1])
    down = ref_alt[-1] - np.asarray(d["current.alt"], dtype=np.float64)
    yaw = np.asarray(d.get("current.yaw", np.zeros(len(north))), dtype=np.float64)
    sent = 0
    listed: list[Waypoint] = []
    for k, t_us in enumerate(np.asarray(d["timestamp"], dtype=np.int64)):
        point = (float(north[k]), float(east[k]), float(down[k]))
        if not valid[k] or not all(math.isfinite(v) for v in point):
            report.skip("waypoint_invalid")
            continue
        if any((w.x_m, w.y_m, w.z_m) == point for w in listed) or len(listed) >= 255:
            continue
        heading = float(yaw[k]) if math.isfinite(float(yaw[k])) else 0.0
        listed.append(Waypoint(len(listed), *point, yaw_rad=heading, hold_s=0.0))
        t = int(t_us) * 1000
        try:
            data = Waypoints(tuple(listed), ticks_from_ns(t, 32)).pack()
        except PacketError:
            listed.pop()
            report.skip("waypoint_out_of_range")
            continue
        recorder.record("out", data, time_ns=t)
        sent += 1
    return sent


def _plans(ulog: Any, recorder: FlightRecorder, origin_ns: int) -> None:
    """Position and attitude setpoints as CSV attachments, t in s from the first pose."""
    for name in POSITION_SETPOINT_TOPICS:
        sp = _topic(ulog, name)
        if sp is None or not len(sp.data["timestamp"]):
            continue
        d = sp.data
        cols = [_field(d, k, f"position[{i}]") for i, k in enumerate(("x", "y", "z"))]
        if any(c is None for c in cols):
            continue
        xyz = [c for c in cols if c is not None]
        t = (np.asarray(d["timestamp"], dtype=np.int64) * 1000 - origin_ns) / 1e9
        yaw = _field(d, "yaw")
        ok = np.isfinite(np.stack(xyz, axis=-1)).all(axis=1)
        columns = [t[ok], *(c[ok] for c in xyz)]
        header = "t,x,y,z"
        if yaw is not None and np.isfinite(yaw[ok]).all():
            columns.append(yaw[ok])
            header += ",yaw"
        if ok.any():
            recorder.attach(PLAN_ATTACHMENT, "text/csv", plan_csv(header, columns), origin_ns)
        break
    att = _topic(ulog, "vehicle_attitude_setpoint")
    if att is not None and len(att.data["timestamp"]):
        d = att.data
        found = [_field(d, k) for k in ("roll_body", "pitch_body", "yaw_body")]
        angles = [a for a in found if a is not None]
        if len(angles) == 3:
            at = (np.asarray(d["timestamp"], dtype=np.int64) * 1000 - origin_ns) / 1e9
            att_cols = [at, *angles]
            ok = np.isfinite(np.stack(att_cols, axis=-1)).all(axis=1)
            recorder.attach(
                ATTITUDE_PLAN_ATTACHMENT,
                "text/csv",
                plan_csv("t,roll,pitch,yaw", [c[ok] for c in att_cols]),
                origin_ns,
            )

"""OptiTrack Motive CSV exports (format 1.2x) -> flight MCAP files: one rigid body as POSE.

The export's layout: a row of `key,value` pairs (Format Version, Export Frame
Rate, Capture Start Time, Rotation Type, Length Units, ...), a blank row, then
the header rows `Type`, `Name`, `ID` (label in the first or second column),
one naming each column's quantity (Rotation, Position, Mean Marker Error),
and `Frame,Time (Seconds),X,Y,Z,...`; then one row per frame. Untracked
frames leave the rigid body's cells empty and are skipped.

Axes: Motive is right-handed and y-up by default; with north along Motive +x,
NED = (x, z, -y). For a z-up export (`up_axis="z"`, x north, y west),
NED = (x, -y, -z). The rigid body's own axes are taken to match Motive's at
zero rotation, so the body attitude goes through the same change of axes:
R_ned_frd = C R C^T. Lengths are converted to m from the export's units.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import numpy.typing as npt

from airobots.errors import LogError
from airobots.models.frames import matrix_to_euler_zyx, quat_xyzw_to_matrix
from airobots.recorder.events import INFO
from airobots.recorder.flight_recorder import FlightRecorder
from airobots.recorder.importers import ImportReport, log_time_ok, record_pose

FloatArray = npt.NDArray[np.float64]
# a frame time past this (s) is no take: 2^64 ns, the whole range of a log
MAX_TAKE_S = 1.8e10
UNITS_M = {"meters": 1.0, "centimeters": 0.01, "millimeters": 0.001}
# Motive axes -> NED, per up axis
AXES_TO_NED = {
    "y": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]),
    "z": np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]),
}
EULER_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")


@dataclass(frozen=True)
class RigidBodyTake:
    """One rigid body of a take, in Motive's axes and the export's units."""

    name: str
    info: dict[str, str]  # the first row's key/value pairs
    time_s: FloatArray  # (N,) from the take's start
    position: FloatArray  # (N, 3), nan where untracked
    rotation: FloatArray  # (N, 4) quaternion x, y, z, w or (N, 3) Euler degrees
    rotation_type: str  # 'Quaternion' or an Euler order such as 'XYZ'
    unit_m: float  # metres per export length unit


def _label(row: list[str]) -> str:
    for cell in row[:2]:
        if cell.strip():
            return cell.strip()
    return ""


def _number(cell: str) -> float:
    cell = cell.strip()
    if not cell:
        return math.nan
    try:
        return float(cell)
    except ValueError:
        return math.nan


def read_take(path: Path, rigid_body: str | None = None) -> RigidBodyTake:
    """Parse a Motive CSV export and pick one rigid body (the only one, or `rigid_body`)."""
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError) as err:
        raise LogError(f"cannot read {path}: {err}") from err
    if not rows or not rows[0] or rows[0][0].strip() != "Format Version":
        raise LogError(f"{path.name} is not a Motive CSV export: no 'Format Version' first row")
    first = rows[0]
    info = {first[i].strip(): first[i + 1].strip() for i in range(0, len(first) - 1, 2)}
    version = info.get("Format Version", "")
    if not version.startswith("1.2"):
        raise LogError(f"{path.name}: Motive CSV format {version} is not supported (1.2x is)")
    header_at = next((i for i, r in enumerate(rows) if r and r[0].strip() == "Frame"), None)
    if header_at is None or header_at < 2:
        raise LogError(f"{path.name}: no 'Frame,Time (Seconds),...' header row")
    labelled = {_label(r): r for r in rows[1:header_at] if _label(r) in ("Type", "Name", "ID")}
    if "Type" not in labelled or "Name" not in labelled:
        raise LogError(f"{path.name}: missing the 'Type' and 'Name' header rows")
    types, names = labelled["Type"], labelled["Name"]
    quantity, axes = rows[header_at - 1], rows[header_at]
    ncol = len(axes)

    def cell(row: list[str], j: int) -> str:
        return row[j].strip() if j < len(row) else ""

    bodies = sorted(
        {cell(names, j) for j in range(2, ncol) if cell(types, j) == "Rigid Body"} - {""}
    )
    if not bodies:
        raise LogError(f"{path.name} has no rigid body columns")
    if rigid_body is None:
        if len(bodies) > 1:
            raise LogError(
                f"{path.name} has {len(bodies)} rigid bodies ({', '.join(bodies)}); choose one"
            )
        rigid_body = bodies[0]
    elif rigid_body not in bodies:
        raise LogError(f"{path.name} has no rigid body {rigid_body!r}; it has {', '.join(bodies)}")
    cols: dict[tuple[str, str], int] = {}
    for j in range(2, ncol):
        if cell(types, j) == "Rigid Body" and cell(names, j) == rigid_body:
            cols.setdefault((cell(quantity, j), cell(axes, j)), j)
    rot_type = info.get("Rotation Type", "Quaternion")
    rot_axes = ("X", "Y", "Z", "W") if rot_type == "Quaternion" else ("X", "Y", "Z")
    if rot_type != "Quaternion" and rot_type not in EULER_ORDERS:
        raise LogError(f"{path.name}: unknown Rotation Type {rot_type!r}")
    needed = [("Position", a) for a in "XYZ"] + [("Rotation", a) for a in rot_axes]
    missing = [f"{q} {a}" for q, a in needed if (q, a) not in cols]
    if missing:
        raise LogError(f"{path.name}: rigid body {rigid_body!r} lacks {', '.join(missing)}")
    units = info.get("Length Units", "Meters").lower()
    if units not in UNITS_M:
        raise LogError(f"{path.name}: unknown Length Units {info.get('Length Units')!r}")
    data = [r for r in rows[header_at + 1 :] if r and r[0].strip()]
    table = np.array(
        [[_number(cell(r, j)) for j in [1, *(cols[k] for k in needed)]] for r in data],
        dtype=np.float64,
    ).reshape(-1, 1 + len(needed))
    return RigidBodyTake(
        rigid_body,
        info,
        table[:, 0],
        table[:, 1:4],
        table[:, 4:],
        rot_type,
        UNITS_M[units],
    )


def _axis_matrix(axis: str, angle_rad: float) -> FloatArray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    if axis == "X":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "Y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def rotation_matrix(rotation: npt.ArrayLike, rotation_type: str) -> FloatArray:
    """Motive rotation -> 3x3 matrix in Motive axes. Quaternion (x, y, z, w); Euler angles in
    degrees about X, Y, Z, composed in the named order (XYZ: R = Rx Ry Rz)."""
    r = np.asarray(rotation, dtype=np.float64)
    if rotation_type == "Quaternion":
        return quat_xyzw_to_matrix(r / np.linalg.norm(r))
    angles = dict(zip("XYZ", np.radians(r), strict=True))
    m = np.eye(3)
    for axis in rotation_type:
        m = m @ _axis_matrix(axis, float(angles[axis]))
    return m


def capture_start_ns(info: dict[str, str]) -> int:
    """The take's Capture Start Time (read as UTC) in ns since the epoch; 0 if absent."""
    text = info.get("Capture Start Time", "")
    for fmt in ("%Y-%m-%d %I.%M.%S.%f %p", "%Y-%m-%d %H.%M.%S.%f", "%Y-%m-%d %I.%M.%S %p"):
        try:
            dt = datetime.strptime(text, fmt).replace(tzinfo=timezone.utc)  # noqa: UP017
        except ValueError:
            continue
        return int(dt.timestamp()) * 1_000_000_000 + dt.microsecond * 1000
    return 0


def import_optitrack(
    path: Path, recorder: FlightRecorder, rigid_body: str | None = None, up_axis: str = "y"
) -> ImportReport:
    """Read one rigid body of a Motive CSV export into `recorder` as POSE datagrams (NED)."""
    if up_axis not in AXES_TO_NED:
        raise LogError(f"up axis must be y or z, got {up_axis!r}")
    take = read_take(path, rigid_body)
    c = AXES_TO_NED[up_axis]
    report = ImportReport(source=str(path), format="optitrack")
    start_ns = capture_start_ns(take.info)
    if not log_time_ok(start_ns):
        raise LogError(
            f"{path.name}: 'Capture Start Time' {take.info.get('Capture Start Time')!r} "
            "is past what a log can hold (uint64 ns since 1970, up to the year 2554)"
        )
    recorder.log_event(
        start_ns, INFO, "optitrack", f"Motive take {path.name}, rigid body {take.name!r}"
    )
    report.frames_read = len(take.time_s)
    for k in range(len(take.time_s)):
        p, r, t_s = take.position[k], take.rotation[k], take.time_s[k]
        if not (np.isfinite(p).all() and np.isfinite(r).all() and math.isfinite(t_s)):
            report.skip("untracked")
            continue
        pos_ned = c @ (p * take.unit_m)
        rot_ned = c @ rotation_matrix(r, take.rotation_type) @ c.T
        roll, pitch, yaw = matrix_to_euler_zyx(rot_ned)
        if abs(t_s) > MAX_TAKE_S:
            report.skip("time_out_of_range")
            continue
        t = start_ns + round(t_s * 1e9)
        x, y, z = (float(v) for v in pos_ned)
        record_pose(recorder, report, t, (x, y, z), (roll, pitch, yaw))
    return report

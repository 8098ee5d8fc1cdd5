"""The planned trajectory of a flight: from the log itself, a mission, a CSV or another log.

A plan is a polyline (world NED, m), with times when it has them (then the
error is taken at equal times) and the waypoints it passes, with labels.
Plan times are on the flight's sim clock (each POSE's own Timestamp); CSV and
other-log plans count from the first POSE sample, so a simulated flight can
serve as the plan of a real one.

CSV format: rows `t,x,y,z[,yaw]` (s, m NED, rad), an optional header row
naming the columns, `t` left empty for an untimed path.
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
import os
import tomllib
from dataclasses import dataclass, replace
from importlib.resources import files
from pathlib import Path

import numpy as np
import numpy.typing as npt

from airobots.codecs import PacketType
from airobots.codecs.facts import IN, OUT
from airobots.errors import AirobotsError, ConfigError, ViewerError
from airobots.log.flight import Flight, load_flight
from airobots.log.pieces import flight_path
from airobots.models.mission import Mission, WaypointStep, mission_from_dict
from airobots.models.scene import Scene, load_scene
from airobots.models.tomlconfig import toml_loads
from airobots.models.trajectory import (
    ATTITUDE_PLAN_ATTACHMENT,
    PLAN_ATTACHMENT,
    REFERENCE_ATTACHMENT,
)

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
DEFAULT_APPROACH_GAP_M = 0.025  # when no gains file can be read
# what a plan and its errors need of a log: the flown path, the tool's force, the reference
PLAN_TYPES = (PacketType.POSE, PacketType.MSTATE, PacketType.REFERENCE)


@dataclass(frozen=True)
class Plan:
    """A planned path; `time_ns` (the flight's sim clock) is None for an untimed one."""

    source: str
    pos_ned_m: FloatArray  # (M, 3)
    time_ns: IntArray | None
    yaw_rad: FloatArray | None
    waypoints_ned_m: FloatArray  # (K, 3)
    waypoint_labels: tuple[str, ...]
    attitude_time_ns: IntArray | None = None  # planned attitude (roll, pitch, yaw), if known
    attitude_rad: FloatArray | None = None  # (L, 3)
    # the ground station's own timed reference (sim clock ns, NED m), when the log has it
    reference_time_ns: IntArray | None = None
    reference_ned_m: FloatArray | None = None  # (R, 3)
    contact_force_n: tuple[float, ...] = ()  # the mission's target force of each contact, N

    @property
    def has_path(self) -> bool:
        """True when the plan has positions (an attitude-only plan has none)."""
        return len(self.pos_ned_m) > 0

    @property
    def timed(self) -> bool:
        """True when every plan point has a time."""
        return self.time_ns is not None


def _to_float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


def parse_plan_csv(text: str, origin_ns: int, source: str) -> Plan:
    """Rows t,x,y,z[,yaw] (s from `origin_ns`, NED m, rad) -> Plan; raises ViewerError."""
    rows = [r for r in csv.reader(io.StringIO(text)) if r and any(c.strip() for c in r)]
    if rows and rows[0] and rows[0][0].strip().lstrip("#").strip().lower() in ("t", "time", "t_s"):
        names = [c.strip().lstrip("#").strip().lower() for c in rows[0]]
        rows = rows[1:]
    else:
        names = ["t", "x", "y", "z", "yaw"][: len(rows[0]) if rows else 4]
    col = {n: i for i, n in enumerate(names)}
    for key in ("x", "y", "z"):
        if key not in col:
            raise ViewerError(f"{source}: plan CSV needs columns t,x,y,z[,yaw], got {names}")
    if not rows:
        raise ViewerError(f"{source}: plan CSV has no rows")
    values = np.full((len(rows), 5), np.nan)
    for i, row in enumerate(rows):
        for k, key in enumerate(("t", "x", "y", "z", "yaw")):
            j = col.get(key)
            if j is not None and j < len(row) and row[j].strip():
                values[i, k] = _to_float(row[j].strip())
    pos = values[:, 1:4]
    if not np.isfinite(pos).all():
        bad = int(np.flatnonzero(~np.isfinite(pos).all(axis=1))[0])
        raise ViewerError(f"{source}: row {bad + 1} has no valid x, y, z: {rows[bad]}")
    t = values[:, 0]
    times: IntArray | None = None
    if np.isfinite(t).all():
        times = origin_ns + np.round(t * 1e9).astype(np.int64)
    yaw = values[:, 4] if np.isfinite(values[:, 4]).all() else None
    return Plan(source, pos, times, yaw, np.empty((0, 3)), ())


def parse_attitude_csv(text: str, origin_ns: int) -> tuple[IntArray, FloatArray]:
    """Rows t,roll,pitch,yaw (s from `origin_ns`, rad) -> (times ns, (L, 3) angles)."""
    data = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1, ndmin=2)
    return origin_ns + np.round(data[:, 0] * 1e9).astype(np.int64), data[:, 1:4]


def mission_path(
    mission: Mission, home_ned_m: npt.ArrayLike, tool_tip_frd_m: npt.ArrayLike, gap_m: float
) -> tuple[FloatArray, FloatArray]:
    """(CoM polyline (M, 3), waypoints (K, 3)) of a mission flown from `home_ned_m` (NED, m):
    take-off, every waypoint; for a contact, the stand-off that puts the tool tip
    (`tool_tip_frd_m` from the CoM, level) `gap_m` off the wall point facing it, the slide,
    the retreat; then the landing below the last point. The ground station plans the same."""
    home = np.asarray(home_ned_m, dtype=np.float64)
    tip = np.asarray(tool_tip_frd_m, dtype=np.float64)
    here = home - np.array([0.0, 0.0, mission.takeoff_altitude_m])
    points = [home, here]
    waypoints = []
    for step in mission.steps:
        if isinstance(step, WaypointStep):
            here = np.asarray(step.pos_ned_m, dtype=np.float64)
            points.append(here)
            waypoints.append(here)
            continue
        c, s = math.cos(step.facing_yaw_rad), math.sin(step.facing_yaw_rad)
        tip_ned = np.array([c * tip[0] - s * tip[1], s * tip[0] + c * tip[1], tip[2]])
        normal = np.asarray(step.normal_ned, dtype=np.float64)
        stand = np.asarray(step.wall_point_ned_m, dtype=np.float64) + gap_m * normal - tip_ned
        end = stand + np.asarray(step.slide_ned_m, dtype=np.float64)
        here = end + step.retract_m * normal
        points += [stand, end, here]
        waypoints.append(stand)
    if mission.land:
        points.append(np.array([here[0], here[1], home[2]]))
    return np.array(points), np.array(waypoints, dtype=np.float64).reshape(-1, 3)


def _approach_gap_m(flight: Flight) -> float:
    """The tool's clearance to the wall at the stand-off (m): the attached gains file's, else
    the shipped default gains file's."""
    table = flight.attached_table("gains")
    if table is not None:
        with contextlib.suppress(KeyError, TypeError, ValueError):
            return float(table["manipulator"]["approach_gap_m"])
    try:
        text = (files("airobots") / "data" / "gains" / "default.toml").read_text("utf-8")
        return float(tomllib.loads(text)["manipulator"]["approach_gap_m"])
    except (OSError, KeyError, TypeError, ValueError, RecursionError, tomllib.TOMLDecodeError):
        return DEFAULT_APPROACH_GAP_M


def _mission_plan(text: str, source: str, flight: Flight) -> Plan:
    try:
        mission = mission_from_dict(toml_loads(text), source)
    except tomllib.TOMLDecodeError as err:
        raise ViewerError(f"{source} is not valid TOML: {err}") from err
    except RecursionError as err:  # tomllib recurses into nested arrays
        raise ViewerError(f"{source} is not a mission: values nested too deep") from err
    except ConfigError as err:
        raise ViewerError(str(err)) from err
    m = flight.vehicle().manipulator
    # the tool tip at home, from the CoM: mount + rest position + the tip sphere's radius
    tip = np.asarray(m.mount_frd_m) + np.asarray(m.home_base_m) + np.array([m.ee_radius_m, 0, 0])
    path, wps = mission_path(mission, _home(flight), tip, _approach_gap_m(flight))
    labels, n_wp, n_contact, forces = [], 0, 0, []
    for step in mission.steps:
        if isinstance(step, WaypointStep):
            n_wp += 1
            labels.append(f"wp {n_wp}")
        else:
            n_contact += 1
            labels.append(f"contact {n_contact}")
            forces.append(step.force_n)
    return Plan(
        f"mission {source}", path, None, None, wps, tuple(labels), contact_force_n=tuple(forces)
    )


def scene_of(flight: Flight) -> Scene:
    """The scene file attached to the log (a *.toml with scene tables), else the default."""
    table = flight.attached_table("scene")  # the one rule of airobots.log.attachments
    if table is not None:
        try:
            return load_scene(None, table)
        except AirobotsError:
            pass
    return load_scene(None)


def _home(flight: Flight) -> FloatArray:
    pose = flight.channel(PacketType.POSE)
    if pose is None or not len(pose):
        return np.asarray(flight.vehicle().start_position_ned_m, dtype=np.float64)
    r = pose.records[0]
    return np.array([r["x_m"], r["y_m"], r["z_m"]], dtype=np.float64)


def _log_plan(other: Flight, flight: Flight, source: str) -> Plan:
    pose = other.channel(PacketType.POSE)
    if pose is None or not len(pose):
        raise ViewerError(f"{source} has no POSE samples to use as a plan")
    r = pose.records
    times = pose.sim_ns - pose.sim_ns[0] + flight.first_pose_sim_ns
    pos = np.stack([r["x_m"], r["y_m"], r["z_m"]], axis=-1).astype(np.float64, copy=False)
    own = log_plan(other)
    wps = own.waypoints_ned_m if own is not None else np.empty((0, 3))
    labels = own.waypoint_labels if own is not None else ()
    return Plan(f"log {source}", pos, times, np.asarray(r["yaw_rad"], np.float64), wps, labels)


def _station_plan(flight: Flight) -> Plan | None:
    """The ground station's last published plan (its WAYPOINTS, control.publish): the
    path through every vertex, the vertices that end a mission step as its waypoints."""
    for wl in reversed(flight.waypoint_lists):
        if wl.direction == IN and len(wl.ids):
            step = np.asarray(wl.ids) > 0
            labels = tuple(f"wp {i}" for i in np.asarray(wl.ids)[step])
            source = "ground station plan (WAYPOINTS)"
            return Plan(source, wl.pos_ned_m, None, wl.yaw_rad, wl.pos_ned_m[step], labels)
    return None


def _released(flight: Flight) -> Plan | None:
    """The last non-empty list of released waypoints, flown to from the first pose."""
    for wl in reversed(flight.waypoint_lists):
        if wl.direction == OUT and len(wl.ids):
            labels = tuple(f"wp {i}" for i in wl.ids)
            path = np.vstack([_home(flight)[None, :], wl.pos_ned_m])
            return Plan("released waypoints", path, None, None, wl.pos_ned_m, labels)
    return None


def _attached_mission(flight: Flight) -> Plan | None:
    att = flight.attachment_of("mission")
    return None if att is None else _mission_plan(att.data.decode("utf-8"), att.name, flight)


def log_plan(flight: Flight) -> Plan | None:
    """The plan a log carries: its planned_path.csv attachment (with the waypoints of
    the attached mission, the station's plan or the released list), else the ground
    station's published plan, else its released waypoints from the first pose, else an
    attached mission; None if it has none."""
    released = _station_plan(flight) or _released(flight)
    mission = _attached_mission(flight)
    plan: Plan | None = released or mission
    data = flight.attachments.get(PLAN_ATTACHMENT)
    if data is not None:
        plan = parse_plan_csv(data.decode("utf-8"), flight.first_pose_sim_ns, PLAN_ATTACHMENT)
        marks = mission or released  # the mission's labels name the contacts too
        if marks is not None:
            plan = replace(
                plan,
                waypoints_ned_m=marks.waypoints_ned_m,
                waypoint_labels=marks.waypoint_labels,
                contact_force_n=marks.contact_force_n,
            )
    att = flight.attachments.get(ATTITUDE_PLAN_ATTACHMENT)
    if att is not None:
        t, rpy = parse_attitude_csv(att.decode("utf-8"), flight.first_pose_sim_ns)
        if plan is None:  # attitude setpoints only: no path to hold the flight against
            plan = Plan(
                ATTITUDE_PLAN_ATTACHMENT, np.empty((0, 3)), None, None, np.empty((0, 3)), ()
            )
        plan = replace(plan, attitude_time_ns=t, attitude_rad=rpy)
    return with_reference(flight, plan)


def with_reference(flight: Flight, plan: Plan | None) -> Plan | None:
    """`plan` with the ground station's timed reference the log carries (the
    REFERENCE_ATTACHMENT, else its REFERENCE packets, on the sim clock); the reference is
    the plan when there is none."""
    data = flight.attachments.get(REFERENCE_ATTACHMENT)
    ref = _reference_packets(flight) if data is None else None
    if data is not None:
        try:
            ref = parse_plan_csv(data.decode("utf-8"), 0, REFERENCE_ATTACHMENT)
        except (UnicodeDecodeError, ViewerError):
            return plan  # a damaged attachment: the plan without it
    if ref is None or ref.time_ns is None:
        return plan
    if plan is None:
        named = ref.source if data is None else REFERENCE_ATTACHMENT
        return replace(ref, source=f"{named} (ground station reference)")
    return replace(plan, reference_time_ns=ref.time_ns, reference_ned_m=ref.pos_ned_m)


def _reference_packets(flight: Flight) -> Plan | None:
    """The REFERENCE packets the ground station published (control.publish) as a timed
    path on the flight's clock; None when the log has none."""
    ch = flight.channel(PacketType.REFERENCE)
    if ch is None or not len(ch):
        return None
    r = ch.records
    pos = np.stack([r["x_m"], r["y_m"], r["z_m"]], axis=-1).astype(np.float64, copy=False)
    yaw = np.asarray(r["yaw_rad"], np.float64)
    return Plan("REFERENCE packets", pos, ch.sim_ns, yaw, np.empty((0, 3)), ())


def load_plan(flight: Flight, planned: str | os.PathLike[str] | None = None) -> Plan | None:
    """The plan to hold `flight` against: `planned` (mission .toml, .csv, or a log .mcap)
    when given, else the log's own (None if it has none)."""
    if planned is None:
        return log_plan(flight)
    p = Path(planned)
    ext = p.suffix.lower()
    if ext == ".mcap" or not p.is_file():  # a flown path: a log, or a split set named any way
        other = load_flight(planned, images=False, types=(PacketType.POSE,))
        return _log_plan(other, flight, flight_path(planned).name)
    if ext not in (".toml", ".csv", ".txt"):
        raise ViewerError(f"plan {p.name}: expected a mission .toml, a .csv or a .mcap log")
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as err:
        raise ViewerError(f"cannot read plan {p}: {err.strerror or err}") from err
    except UnicodeDecodeError as err:
        raise ViewerError(
            f"plan {p} is not UTF-8 text (byte {err.start}: {err.reason}); "
            "expected a mission .toml or a .csv"
        ) from err
    if ext == ".toml":
        return with_reference(flight, _mission_plan(text, str(p), flight))
    return with_reference(flight, parse_plan_csv(text, flight.first_pose_sim_ns, str(p)))

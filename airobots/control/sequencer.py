"""Mission -> references: the automatic mode's segments, flown one after the other.

A mission's steps expand into segments (`expand_mission`): straight moves at
a trapezoidal speed profile (cruise speed, `ACCEL_M_S2`), holds, and for a
contact step: approach the stand-off point in front of the wall facing it,
touch (the tool extends until it feels the wall), press still, slide along the
wall while pressing, press still, take the tool home, back off. Each segment
starts where the previous one's reference ended, so the references are
continuous; `resume` restarts the current segment from where the vehicle was
handed over (automatic mode released and pressed again).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from airobots.control.ee_controller import ToolGoal
from airobots.control.flight_controller import FloatArray, Reference
from airobots.frozen import fast_init
from airobots.models import vec3
from airobots.models.frames import wrap_angle_float
from airobots.models.mission import ContactStep, Mission, WaypointStep
from airobots.models.vec3 import Vec3

ACCEL_M_S2 = 0.5  # acceleration of the reference at the ends of a move
APPROACH_SETTLE_S = 1.0  # still in front of the wall before touching
TOUCH_TIMEOUT_S = 6.0  # give up touching after this long
TOUCH_SETTLED_S = 0.3  # force within TOUCH_TOLERANCE of its goal this long = touched
TOUCH_TOLERANCE = 0.1
RETRACT_S = 0.5  # tool back home before the vehicle backs off


@fast_init
@dataclass(frozen=True, slots=True)
class Setpoint:
    """What the mission asks for at one instant."""

    reference: Reference
    tool_goal: ToolGoal
    force_goal_n: float
    phase: str


@fast_init
@dataclass(frozen=True, slots=True)
class ToolStatus:
    """What the sequencer needs to know of the tool."""

    in_contact: bool
    force_n: float


def trapezoid(
    distance_m: float, speed_mps: float, accel_m_s2: float, t_s: float
) -> tuple[float, float, float]:
    """(s, v, a) along a straight move of `distance_m` at time `t_s` of a trapezoidal profile."""
    if distance_m <= 0.0:
        return 0.0, 0.0, 0.0
    t_acc = speed_mps / accel_m_s2
    if accel_m_s2 * t_acc**2 > distance_m:  # never reaches cruise: triangle
        t_acc = math.sqrt(distance_m / accel_m_s2)
        speed_mps = accel_m_s2 * t_acc
    d_acc = 0.5 * accel_m_s2 * t_acc**2
    t_cruise = (distance_m - 2.0 * d_acc) / speed_mps
    total = 2.0 * t_acc + t_cruise
    if t_s <= 0.0:
        return 0.0, 0.0, 0.0
    if t_s < t_acc:
        return 0.5 * accel_m_s2 * t_s**2, accel_m_s2 * t_s, accel_m_s2
    if t_s < t_acc + t_cruise:
        return d_acc + speed_mps * (t_s - t_acc), speed_mps, 0.0
    if t_s < total:
        left = total - t_s
        return distance_m - 0.5 * accel_m_s2 * left**2, accel_m_s2 * left, -accel_m_s2
    return distance_m, 0.0, 0.0


def trapezoid_duration(distance_m: float, speed_mps: float, accel_m_s2: float) -> float:
    """Duration (s) of a trapezoidal move."""
    if distance_m <= 0.0:
        return 0.0
    t_acc = speed_mps / accel_m_s2
    if accel_m_s2 * t_acc**2 > distance_m:
        return 2.0 * math.sqrt(distance_m / accel_m_s2)
    return 2.0 * t_acc + (distance_m - accel_m_s2 * t_acc**2) / speed_mps


@dataclass(frozen=True, slots=True)
class Move:
    """Fly in a straight line to `target` (NED, m), turning to `yaw_rad` on the way."""

    target_ned_m: tuple[float, float, float]
    yaw_rad: float
    speed_mps: float
    phase: str
    tool_goal: ToolGoal = ToolGoal.HOME
    force_goal_n: float = 0.0
    relative: bool = False  # target is an offset from the segment's start


@dataclass(frozen=True, slots=True)
class Hold:
    """Stay at the last reference for `duration_s`."""

    duration_s: float
    phase: str
    tool_goal: ToolGoal = ToolGoal.HOME
    force_goal_n: float = 0.0


@dataclass(frozen=True, slots=True)
class Touch:
    """Stay put while the tool extends until it presses with the goal force (or times out)."""

    force_goal_n: float
    phase: str = "touch"
    timeout_s: float = TOUCH_TIMEOUT_S


Segment = Move | Hold | Touch


def standoff_point(
    step: ContactStep, tool_tip_frd_m: Vec3 | FloatArray, gap_m: float
) -> tuple[float, float, float]:
    """CoM position (NED, m) that puts the tool tip `gap_m` off the wall point, facing it level."""
    yaw = step.facing_yaw_rad
    c, s = math.cos(yaw), math.sin(yaw)
    tip = vec3.vec(tool_tip_frd_m)
    tip_ned = (c * tip[0] - s * tip[1], s * tip[0] + c * tip[1], tip[2])
    wall, normal = vec3.vec(step.wall_point_ned_m), vec3.vec(step.normal_ned)
    return vec3.sub(vec3.add(wall, vec3.scale(normal, gap_m)), tip_ned)


def expand_mission(
    mission: Mission, tool_tip_frd_m: Vec3 | FloatArray, gap_m: float
) -> list[Segment]:
    """The mission's steps as segments. `tool_tip_frd_m`: the tool tip at home, from the CoM."""
    segments: list[Segment] = []
    for index, step in enumerate(mission.steps, start=1):
        if isinstance(step, WaypointStep):
            name = f"waypoint {index}"
            segments.append(Move(step.pos_ned_m, step.yaw_rad, mission.cruise_speed_mps, name))
            segments.append(Hold(step.hold_s, name))
        else:
            yaw = step.facing_yaw_rad
            f = step.force_n
            stand = standoff_point(step, tool_tip_frd_m, gap_m)
            back = tuple(step.retract_m * n for n in step.normal_ned)
            segments += [
                Move(stand, yaw, mission.cruise_speed_mps, "approach"),
                Hold(APPROACH_SETTLE_S, "approach"),
                Touch(f),
                Hold(step.dwell_s, "press", ToolGoal.PRESS, f),
                Move(step.slide_ned_m, yaw, step.slide_speed_mps, "slide", ToolGoal.PRESS, f, True),
                Hold(step.dwell_s, "press", ToolGoal.PRESS, f),
                Hold(RETRACT_S, "retract"),
                Move(
                    (back[0], back[1], back[2]),
                    yaw,
                    mission.cruise_speed_mps,
                    "retract",
                    relative=True,
                ),
            ]
    return segments


class _MoveGeometry(NamedTuple):
    target: Vec3
    distance_m: float
    unit: Vec3
    turn_rad: float
    duration_s: float


class Sequencer:
    """Runs the segments; `update` once per control period while in automatic mode."""

    def __init__(self, segments: list[Segment]) -> None:
        self.segments = segments
        self.restart(vec3.ZERO, 0.0)

    def restart(self, pos_ned_m: Vec3 | FloatArray, yaw_rad: float) -> None:
        """From the first segment, starting at `pos_ned_m` and `yaw_rad`."""
        self.index = 0
        self.resume(pos_ned_m, yaw_rad)

    def resume(self, pos_ned_m: Vec3 | FloatArray, yaw_rad: float) -> None:
        """Restart the current segment from `pos_ned_m` and `yaw_rad`."""
        self._origin: Vec3 = vec3.vec(pos_ned_m)
        self._origin_yaw = yaw_rad
        self._elapsed_s = 0.0
        self._settled_s = 0.0
        self._move: _MoveGeometry | None = None  # the current Move's, made on its first period

    @property
    def done(self) -> bool:
        """True once every segment has been flown."""
        return self.index >= len(self.segments)

    @property
    def phase(self) -> str:
        """The current segment's phase name ('done' at the end)."""
        return self.segments[self.index].phase if not self.done else "done"

    def _target(self, seg: Move) -> Vec3:
        target = vec3.vec(seg.target_ned_m)
        return vec3.add(self._origin, target) if seg.relative else target

    def _move_geometry(self, seg: Move) -> _MoveGeometry:
        target = self._target(seg)
        delta = vec3.sub(target, self._origin)
        distance = vec3.norm(delta)
        duration = trapezoid_duration(distance, seg.speed_mps, ACCEL_M_S2)
        unit = vec3.ZERO
        if distance > 0:
            unit = (delta[0] / distance, delta[1] / distance, delta[2] / distance)
        turn = wrap_angle_float(seg.yaw_rad - self._origin_yaw)
        # a pure turn still takes time: at most 0.5 rad/s
        duration = max(duration, abs(turn) / 0.5)
        return _MoveGeometry(target, distance, unit, turn, duration)

    def _advance(self, pos: Vec3, yaw: float) -> None:
        self.index += 1
        self.resume(pos, yaw)

    def update(self, dt_s: float, tool: ToolStatus) -> Setpoint:
        """The setpoint for this period; moves on to the next segment when one ends."""
        while not self.done:
            seg = self.segments[self.index]
            self._elapsed_s += dt_s
            if isinstance(seg, Move):
                move = self._move
                if move is None:  # what stays the same through the segment
                    move = self._move = self._move_geometry(seg)
                target, distance, unit, turn, duration = move
                s, v, a = trapezoid(distance, seg.speed_mps, ACCEL_M_S2, self._elapsed_s)
                progress = s / distance if distance > 0 else 1.0
                yaw = self._origin_yaw + turn * progress
                if distance == 0.0 and duration > 0:
                    yaw = self._origin_yaw + turn * min(self._elapsed_s / duration, 1.0)
                if self._elapsed_s >= duration:
                    self._advance(target, seg.yaw_rad)
                    continue
                ref = Reference(
                    vec3.add(self._origin, vec3.scale(unit, s)),
                    vec3.scale(unit, v),
                    vec3.scale(unit, a),
                    yaw,
                )
                return Setpoint(ref, seg.tool_goal, seg.force_goal_n, seg.phase)
            ref = Reference(self._origin, yaw_rad=self._origin_yaw)
            if isinstance(seg, Hold):
                if self._elapsed_s > seg.duration_s:
                    self._advance(self._origin, self._origin_yaw)
                    continue
                return Setpoint(ref, seg.tool_goal, seg.force_goal_n, seg.phase)
            # Touch
            near = abs(tool.force_n - seg.force_goal_n) <= TOUCH_TOLERANCE * seg.force_goal_n
            self._settled_s = self._settled_s + dt_s if tool.in_contact and near else 0.0
            if self._settled_s >= TOUCH_SETTLED_S or self._elapsed_s > seg.timeout_s:
                self._advance(self._origin, self._origin_yaw)
                continue
            return Setpoint(ref, ToolGoal.PRESS, seg.force_goal_n, seg.phase)
        return Setpoint(
            Reference(self._origin, yaw_rad=self._origin_yaw), ToolGoal.HOME, 0.0, "done"
        )


def planned_path(
    segments: list[Segment], home_ned_m: Vec3 | FloatArray, takeoff_altitude_m: float, land: bool
) -> FloatArray:
    """The planned CoM path (N, 3), NED, m: take-off, every move's end, landing."""
    top = np.asarray(home_ned_m, dtype=np.float64) - np.array([0.0, 0.0, takeoff_altitude_m])
    points = [np.asarray(home_ned_m, dtype=np.float64), top]
    here = top
    for seg in segments:
        if isinstance(seg, Move):
            target = np.asarray(seg.target_ned_m, dtype=np.float64)
            here = here + target if seg.relative else target
            points.append(here)
    if land:
        points.append(np.array([here[0], here[1], home_ned_m[2]]))
    return np.array(points)

"""The manipulator's end-effector controller: hold a position, or touch and press.

Commands are forces on the end-effector in the manipulator base frame (axes
parallel to FRD, the tool reaching along +x), as EEFORCE carries them; MINPUTS
are the same force mapped to joint torques, tau = J^T F (`airobots.models.delta`).

- HOME: a PD on the end-effector position (from MSTATE) holds it at the
  rest position, with its weight compensated.
- PRESS: first the tool moves forward at `extend_speed_mps` under the same PD
  until the measured normal force passes `contact_threshold_n`; then a force
  PI holds the measured normal force (MSTATE fx, the force the tool exerts on
  the wall) at the goal, reached along a ramp:
  F_x = F_goal + kp (F_goal - F_m) + ki integral(F_goal - F_m).
  Statically the measured force equals the commanded one, so the PI only
  trims dynamic and weight errors. The lateral axes stay under the PD, so the
  tool slides with the vehicle. Losing contact falls back to extending.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from airobots.control.gains import ManipulatorGains
from airobots.frozen import fast_init
from airobots.models import vec3
from airobots.models.vec3 import Vec3
from airobots.models.vehicle import ManipulatorParams


class ToolGoal(enum.Enum):
    """What the mission wants of the tool."""

    HOME = "home"
    PRESS = "press"


@fast_init
@dataclass(frozen=True, slots=True)
class ToolReading:
    """One MSTATE in physical units (manipulator base frame)."""

    pos_base_m: Vec3
    force_base_n: Vec3
    yaw_rad: float


@fast_init
@dataclass(frozen=True, slots=True)
class ToolCommand:
    """The force (N) and tool-axis torque (N m) to put on the end-effector, base frame."""

    force_base_n: Vec3
    tau_tool_nm: float
    in_contact: bool


class ToolController:
    """End-effector PD / force PI with its contact and integrator state."""

    def __init__(self, gains: ManipulatorGains, params: ManipulatorParams) -> None:
        self.gains = gains
        self.params = params
        self.home_base_m: Vec3 = vec3.vec(params.home_base_m)
        self.reset()

    def reset(self) -> None:
        """Back to HOME with no contact, no integral and no velocity estimate."""
        self.in_contact = False
        self.force_integral_n = 0.0
        self._target_x_m: float | None = None
        self._last_pos: Vec3 | None = None
        self._last_yaw = 0.0
        self._ramp_n = 0.0

    def _clamp_x(self, x_m: float) -> float:
        return min(max(x_m, self.params.workspace_x_min_m), self.params.workspace_x_max_m)

    def update(
        self,
        reading: ToolReading,
        goal: ToolGoal,
        force_goal_n: float,
        gravity_base_m_s2: Vec3,
        dt_s: float,
    ) -> ToolCommand:
        """One control period: the end-effector force for `goal`.

        `gravity_base_m_s2` is gravity in the base frame (R^T g e_z), so the
        tool's weight is compensated at any attitude.
        """
        g = self.gains
        pos = vec3.vec(reading.pos_base_m)
        last = self._last_pos
        vel = vec3.ZERO
        if last is not None:
            vel = ((pos[0] - last[0]) / dt_s, (pos[1] - last[1]) / dt_s, (pos[2] - last[2]) / dt_s)
        yaw_rate = 0.0 if last is None else (reading.yaw_rad - self._last_yaw) / dt_s
        self._last_pos, self._last_yaw = pos, reading.yaw_rad
        mass = self.params.ee_mass_kg
        kp = mass * g.position_wn_rad_s**2
        kd = mass * 2.0 * g.position_zeta * g.position_wn_rad_s
        tx, ty, tz = self.home_base_m
        gx, gy, gz = vec3.vec(gravity_base_m_s2)
        measured = float(reading.force_base_n[0])
        if goal is ToolGoal.PRESS:
            if self.in_contact and measured < 0.5 * g.contact_threshold_n:
                self.in_contact = False  # lost it: approach again from here
                self._target_x_m = pos[0]
            elif not self.in_contact and measured >= g.contact_threshold_n:
                self.in_contact = True
                self.force_integral_n = 0.0
                self._ramp_n = measured
        else:
            self.in_contact = False
            self.force_integral_n = 0.0
            self._target_x_m = None
        if goal is ToolGoal.PRESS and not self.in_contact:
            start = pos[0] if self._target_x_m is None else self._target_x_m
            self._target_x_m = self._clamp_x(start + g.extend_speed_mps * dt_s)
            tx = self._target_x_m
        # weight compensation plus the spring-damper to the target
        fx = -mass * gx + (kp * (tx - pos[0]) - kd * vel[0])
        fy = -mass * gy + (kp * (ty - pos[1]) - kd * vel[1])
        fz = -mass * gz + (kp * (tz - pos[2]) - kd * vel[2])
        if self.in_contact:
            # ramp the push up, so the vehicle has time to lean into it
            self._ramp_n = min(force_goal_n, self._ramp_n + g.force_ramp_n_s * dt_s)
            force_goal_n = self._ramp_n
            error = force_goal_n - measured
            # the integral only trims: bounded to a fraction of the goal
            bound = 0.5 * force_goal_n
            self.force_integral_n = min(
                max(self.force_integral_n + g.force_integral_per_s * error * dt_s, -bound), bound
            )
            fx = -mass * gx + force_goal_n + g.force_proportional * error + self.force_integral_n
            self._target_x_m = pos[0]
        elif goal is ToolGoal.PRESS:
            # extending: feed the approach speed forward so the tool does not lag
            fx += kd * g.extend_speed_mps
        lim = g.max_force_n  # vec3.clip, inlined (100 Hz path)
        force = (min(max(fx, -lim), lim), min(max(fy, -lim), lim), min(max(fz, -lim), lim))
        # hold the tool's own rotation still; its axis carries no task here
        tau_max = self.params.tool_torque_max_nm
        tau = min(max(-0.02 * reading.yaw_rad - 0.002 * yaw_rate, -tau_max), tau_max)
        return ToolCommand(force, tau, self.in_contact)

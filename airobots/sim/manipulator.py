"""The manipulator's commands and its force sensor, in the manipulator base frame (FRD axes).

EEFORCE gives the end-effector force directly; MINPUTS gives the three base
joint torques and the wrist torque, which are turned into a force once, when
the packet arrives, with the seed's equation (4) `F = (J^T)^-1 tau` at the
end-effector's position of that moment (as the seed's middleware did). Either
command is held until the next manipulator packet.

The force sensor is the seed's pair of parallel discs joined by a stiff
spring-damper along the tool axis (+x of the base frame): the measured force
is `-(k d + c d')` along the tool axis, d the discs' relative displacement
(negative when pressed together). It is the force the end-effector exerts on
what it touches, so against a wall it settles to the commanded push.
"""

from __future__ import annotations

from dataclasses import dataclass

from airobots.frozen import fast_init
from airobots.models import delta
from airobots.models.vehicle import ManipulatorParams

Vec3 = tuple[float, float, float]


@fast_init
@dataclass(frozen=True, slots=True)
class EeCommand:
    """Held manipulator command: end-effector force (N, base frame) and wrist torque (N m)."""

    force_base_n: Vec3 = (0.0, 0.0, 0.0)
    tau_tool_nm: float = 0.0


ZERO_EE_COMMAND = EeCommand()


class ManipulatorModel:
    """Turns manipulator packets into held end-effector commands; reads the force sensor."""

    def __init__(self, params: ManipulatorParams) -> None:
        self.params = params
        self.geometry = delta.DeltaGeometry.from_params(params)

    def from_ee_force(self, force_base_n: Vec3, tau_tool_nm: float) -> EeCommand:
        """Command of an EEFORCE packet; the wrist torque is limited to `tool_torque_max_nm`."""
        return EeCommand(
            (float(force_base_n[0]), float(force_base_n[1]), float(force_base_n[2])),
            self._limit_tool(tau_tool_nm),
        )

    def from_joint_torques(
        self, tau_nm: tuple[float, float, float, float], position_base_m: Vec3
    ) -> EeCommand:
        """Command of a MINPUTS packet: `F = (J^T)^-1 tau` (N) at the end-effector position (m)."""
        p = delta.clamp_to_workspace_float(position_base_m, self.geometry)
        f = delta.force_at_position(p, tau_nm[:3], self.geometry)
        return EeCommand(f, self._limit_tool(tau_nm[3]))

    def sensor_force_n(self, deflection_m: float, deflection_rate_m_s: float) -> float:
        """Measured force along the tool axis (N) from the discs' relative displacement (m, m/s)."""
        p = self.params
        return -(
            p.sensor_stiffness_n_m * deflection_m + p.sensor_damping_n_s_m * deflection_rate_m_s
        )

    def _limit_tool(self, tau_nm: float) -> float:
        lim = self.params.tool_torque_max_nm
        return float(min(lim, max(-lim, tau_nm)))

"""Haptic feedback and telemanipulation, pure: no sockets, no devices (those are haptic_io.py).

- `ForceFeedback`: one MSTATE in, one HAPTIC out. The operator feels the
  reaction of what the tool touches, `-gain * MSTATE force` (manipulator base
  axes), its magnitude saturated at the device's `max_force_n`. Contact turns
  1 once |force| passes `contact_threshold_n` and back to 0 below
  `release_threshold_n` (hysteresis, so a force hovering at the threshold does
  not chatter); with Contact 0 the force is exactly zero, so the sensor's
  noise and the tool's own weight never buzz in the operator's hand.
- `Telemanipulation`: HAPTICDEV in, the tool's position reference out. The
  handle's position (from its rest centre), times `scale`, is the
  end-effector's offset from its home; while the clutch button is held the
  tool holds still and the handle can be re-centred. The tool follows its
  reference with the manipulator's position gains plus an integral, and the
  push along the tool axis never exceeds the mission's force (or
  `[haptic] force_limit_n`): the station's force control keeps limiting the
  push however far the handle reaches into the wall.

Gains: the `[haptic]` table of the gains file (`HapticGains`).
"""

from __future__ import annotations

import math

import numpy as np

from airobots.codecs.packets import Haptic, HapticDev, MState
from airobots.control.ee_controller import ToolCommand, ToolReading
from airobots.control.flight_controller import FloatArray
from airobots.control.gains import HapticGains, ManipulatorGains
from airobots.models.mission import Mission
from airobots.models.vec3 import Vec3
from airobots.models.vehicle import ManipulatorParams


class ForceFeedback:
    """MSTATE -> HAPTIC with saturation and contact hysteresis."""

    def __init__(self, gains: HapticGains) -> None:
        self.gains = gains
        self.contact = False

    def update(self, mstate: MState | None, timestamp: int | None = None) -> Haptic:
        """The HAPTIC for one period's MSTATE (None: no MSTATE came, render nothing).

        `timestamp` (1e-4 s ticks, 32-bit) defaults to the MSTATE's own.
        """
        g = self.gains
        ts = timestamp if timestamp is not None else (mstate.timestamp if mstate else 0)
        if mstate is None:
            self.contact = False
            return Haptic(0.0, 0.0, 0.0, 0, ts)
        fx, fy, fz = mstate.fx_n, mstate.fy_n, mstate.fz_n
        measured_n = math.sqrt(fx * fx + fy * fy + fz * fz)
        if self.contact and measured_n < g.release_threshold_n:
            self.contact = False
        elif not self.contact and measured_n > g.contact_threshold_n:
            self.contact = True
        if not self.contact:
            return Haptic(0.0, 0.0, 0.0, 0, ts)
        rendered_n = g.gain * measured_n
        k = -g.gain
        if rendered_n > g.max_force_n:
            k *= g.max_force_n / rendered_n
        return Haptic(k * fx, k * fy, k * fz, 1, ts)


def force_limit_n(mission: Mission | None, gains: HapticGains) -> float:
    """The push limit of telemanipulation: the mission's contact force, else the gains file's."""
    if mission is not None and mission.contacts:
        return min(c.force_n for c in mission.contacts)
    return gains.force_limit_n


class Telemanipulation:
    """HAPTICDEV handle -> end-effector reference, with the clutch and the push limit."""

    def __init__(
        self,
        gains: HapticGains,
        manipulator: ManipulatorGains,
        params: ManipulatorParams,
        limit_n: float,
    ) -> None:
        self.gains = gains
        self.manipulator = manipulator
        self.params = params
        self.limit_n = limit_n
        self.home_base_m = np.asarray(params.home_base_m, dtype=np.float64)
        self.clutch_mask = int(gains.clutch_button)
        self.active = False  # no HAPTICDEV yet: the station's own tool goals hold
        self.clutched = False
        self.offset_base_m: FloatArray = np.zeros(3)  # tool reference - home
        self._anchor_offset_m: FloatArray = np.zeros(3)
        self._anchor_handle_m: FloatArray = np.zeros(3)  # the handle's rest centre
        self._integral_n: FloatArray = np.zeros(3)
        self._last_pos: FloatArray | None = None

    def take(self, dev: HapticDev) -> None:
        """One HAPTICDEV: move the reference with the handle, or hold it while clutched."""
        handle = np.array([dev.px_m, dev.py_m, dev.pz_m])
        self.active = True
        self.clutched = bool(self.clutch_mask and dev.buttons & self.clutch_mask)
        if self.clutched:
            # the tool stays; on release the handle's place then is the new centre
            self._anchor_offset_m = self.offset_base_m
            self._anchor_handle_m = handle
            return
        wanted = self._anchor_offset_m + self.gains.scale * (handle - self._anchor_handle_m)
        self.offset_base_m = self._clamp(self.home_base_m + wanted) - self.home_base_m

    def _clamp(self, target: FloatArray) -> FloatArray:
        """Into the manipulator's workspace cylinder (x along the tool axis)."""
        p = self.params
        out = target.copy()
        out[0] = min(max(out[0], p.workspace_x_min_m), p.workspace_x_max_m)
        radial = math.hypot(out[1], out[2])
        if radial > p.workspace_radius_m:
            out[1:] *= p.workspace_radius_m / radial
        return out

    @property
    def target_base_m(self) -> FloatArray:
        """The end-effector's reference, manipulator base frame, m."""
        return self.home_base_m + self.offset_base_m

    def reset(self) -> None:
        """Forget the controller's state (integral, velocity); the mapping stays."""
        self._integral_n = np.zeros(3)
        self._last_pos = None

    def command(
        self,
        reading: ToolReading,
        tool: ToolCommand,
        gravity_base_m_s2: Vec3,
        dt_s: float,
    ) -> ToolCommand:
        """The tool force that follows the handle; `tool` (the station's own) lends its torque.

        Position PD (the manipulator gains) + integral, weight compensated; the
        push along +x (into what the tool touches) is capped at `limit_n`, and
        the integral stops growing while it is capped.
        """
        m = self.manipulator
        mass = self.params.ee_mass_kg
        kp = mass * m.position_wn_rad_s**2
        kd = mass * 2.0 * m.position_zeta * m.position_wn_rad_s
        # a few elementwise numpy operations a period, in manual mode only
        pos = np.array(reading.pos_base_m, dtype=np.float64)
        vel = np.zeros(3) if self._last_pos is None else (pos - self._last_pos) / dt_s
        self._last_pos = pos.copy()
        error = self.target_base_m - pos
        weight = -mass * np.array(gravity_base_m_s2, dtype=np.float64)
        force = weight + kp * error - kd * vel + self._integral_n
        capped = force[0] >= self.limit_n
        grow = self.gains.position_integral_n_m_s * error * dt_s
        if capped and grow[0] > 0:
            grow[0] = 0.0
        self._integral_n = np.clip(self._integral_n + grow, -self.limit_n, self.limit_n)
        force[0] = min(force[0], self.limit_n)
        force = np.clip(force, -m.max_force_n, m.max_force_n)
        touching = float(reading.force_base_n[0]) >= m.contact_threshold_n
        force_n = (float(force[0]), float(force[1]), float(force[2]))
        return ToolCommand(force_n, tool.tau_tool_nm, touching)

"""A plain rigid-body vehicle for controller tests, independent of the simulator.

Newton-Euler in world NED / body FRD, 1 kHz semi-implicit Euler with the
exponential map for the attitude, gravity +z, an optional flat floor (a hard
stop at `floor_z_ned_m`), and optionally the DFMAV vane model: a CINPUTS-like
(thrust, vanes) command turned into the body wrench by the seed's equations
through `airobots.models.aero.body_wrench`. Telemetry leaves it through the
real packet codecs, so quantisation is the wire's.
"""

from __future__ import annotations

import math

import numpy as np

from airobots.codecs.packets import CInputs, MState, Omega, Pose, Wrench
from airobots.codecs.timestamps import ticks_from_ns
from airobots.control.station import ReceivedTelemetry
from airobots.models import aero
from airobots.models.frames import matrix_to_euler_zyx
from airobots.models.vehicle import VehicleParams

G = 9.81


def expm_so3(w: np.ndarray) -> np.ndarray:
    """Rotation matrix of the rotation vector w (rad)."""
    angle = float(np.linalg.norm(w))
    k = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    if angle < 1e-12:
        return np.eye(3) + k
    k = k / angle
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


class RigidBody:
    """The vehicle as one rigid body; `step` advances one 10 ms control period."""

    def __init__(
        self,
        vehicle: VehicleParams,
        pos_ned_m: tuple[float, float, float],
        floor_z_ned_m: float | None = None,
        substeps: int = 10,
    ) -> None:
        self.vehicle = vehicle
        self.mass = vehicle.body.mass_kg + vehicle.manipulator.ee_mass_kg
        self.inertia = np.asarray(vehicle.body.inertia_kg_m2)
        self.pos = np.asarray(pos_ned_m, dtype=float)
        self.vel = np.zeros(3)
        self.rot = np.eye(3)
        self.omega = np.zeros(3)
        self.floor = floor_z_ned_m
        self.substeps = substeps
        self.time_ns = 0
        self.external_force_ned_n = np.zeros(3)

    def wrench_of(self, packet: Wrench | CInputs) -> tuple[np.ndarray, np.ndarray]:
        """Body force and torque (FRD) a command packet asks for."""
        if isinstance(packet, Wrench):
            return (
                np.array([packet.fx_n, packet.fy_n, packet.fz_n]),
                np.array([packet.tau_x_nm, packet.tau_y_nm, packet.tau_z_nm]),
            )
        return aero.cinputs_wrench(packet.servos, self.vehicle)

    def step(self, packet: Wrench | CInputs) -> None:
        """Hold the packet's wrench for one 10 ms period."""
        force_frd, torque_frd = self.wrench_of(packet)
        dt = 0.01 / self.substeps
        for _ in range(self.substeps):
            acc = (self.rot @ force_frd + self.external_force_ned_n) / self.mass + np.array(
                [0, 0, G]
            )
            self.vel = self.vel + acc * dt
            self.pos = self.pos + self.vel * dt
            if self.floor is not None and self.pos[2] >= self.floor:
                self.pos[2] = self.floor
                self.vel = np.zeros(3)
                self.omega = np.zeros(3)
            j_w = self.inertia * self.omega
            alpha = (torque_frd - np.cross(self.omega, j_w)) / self.inertia
            self.omega = self.omega + alpha * dt
            if self.floor is not None and self.pos[2] >= self.floor:
                self.omega = np.zeros(3)
            self.rot = self.rot @ expm_so3(self.omega * dt)
        self.time_ns += 10_000_000

    def telemetry(self) -> ReceivedTelemetry:
        """POSE, OMEGA and a free-air MSTATE, through the wire codecs."""
        roll, pitch, yaw = matrix_to_euler_zyx(self.rot)
        ticks = ticks_from_ns(self.time_ns, 32)
        pose = Pose.unpack(
            Pose(self.pos[0], self.pos[1], self.pos[2], roll, pitch, yaw, ticks).pack()
        )
        fs = self.vehicle.gyro.omega_fs_rad_s
        counts = [min(1024, max(0, round(512 + w * 512 / fs))) for w in self.omega]
        omega = Omega(counts[0], counts[1], counts[2], ticks & 0xFFFF)
        home = self.vehicle.manipulator.home_base_m
        mstate = MState(home[0], home[1], home[2], 0.0, 0.0, 0.0, 0.0, ticks)
        return ReceivedTelemetry(pose, omega, mstate)

"""The vehicle and its manipulator as one PyBullet multibody, built from the vehicle file.

Root link: the vehicle at its centre of mass (mass, principal inertia), body
axes FLU, with the two octagonal collision hulls of the seed at the top and
the bottom of the legs. Then a chain carries the end-effector in task space,
the way the seed modelled the delta robot:

    vehicle -> x carriage -> y carriage -> z carriage   (prismatic, manipulator base axes)
            -> platform (revolute about the tool axis, the base's +x)
            -> sensor disc (prismatic along the tool axis: the force sensor's spring)

The three prismatic joints move along the manipulator base axes (parallel to
FRD), so a joint value is the end-effector's displacement from its home
position along that FRD axis, and their limits are a box inside the
workspace cylinder of `[manipulator]`. The lateral (y, z) and tool-yaw
limits are soft end stops (`JointStops`: one-sided spring-dampers the
simulator adds to the joint forces at every tick), not Bullet's joint-limit
constraints: an engaged Bullet limit is a constraint row in every solver
iteration, and an idle arm rests on its z stop under gravity (on y too when
the vehicle rolls), which made three engaged limits cost 40 % of the whole
step (8300 -> 5000 steps/s in free flight). The approach axis (x) and the
sensor travel keep Bullet's limits: they take the vehicle's whole mass when
it flies into a wall, which a stop tuned for the 0.05 kg end-effector cannot
stop without bouncing (damping ratio 0.1 on 1.8 kg); Bullet's limit
constraint is inelastic. A force on such a joint acts on the
end-effector and, equal and opposite, on the vehicle: internal forces, so
pushing on a wall pushes the vehicle back and momentum is conserved.

The carriages carry a token mass (the Featherstone solver needs one); the
platform and the sensor disc share the rest of `ee_mass_kg`, so the moving
mass along the base x axis is exactly `ee_mass_kg`.

The URDF and the hull mesh are written to a temporary directory at run time:
the joint limits come from the vehicle file, and `createMultiBody` cannot
declare joint limits.
"""

from __future__ import annotations

import math
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as pb
from numpy.typing import NDArray
from pybullet_utils.bullet_client import BulletClient

from airobots.models.frames import frd_to_flu
from airobots.models.vehicle import VehicleParams

CARRIAGE_MASS_FRACTION = 0.002  # token mass of each carriage link, a share of ee_mass_kg
CARRIAGE_INERTIA_KG_M2 = 1e-9
# the sensor's two discs share ee_mass_kg: the largest reduced mass (0.0125 kg) for its spring,
# omega = sqrt(k / m) = 490 rad/s, so the 2 ms tick is half the explicit limit 2 / omega
DISC_MASS_FRACTION = 0.5
DISC_THICKNESS_M = 0.004  # each of the two sensor discs
SENSOR_TRAVEL_M = 0.01  # mechanical stop of the sensor spring, each way
TOOL_YAW_LIMIT_RAD = math.pi  # the tool turns half a turn either way about its axis
# Soft end stops. Their springs are explicit at the tick h (2 ms), stable for
# k h^2 / m < 4 with the moving mass m; their dampers, like the sensor's, are
# Bullet velocity motors, stable at any step (see simulator.step).
# Carriages y, z (0.05 kg): 0.8; the end-effector's 0.5 N weight rests 0.05 mm into the z stop.
STOP_STIFFNESS_N_M = 10_000.0
STOP_DAMPING_N_S_M = 30.0  # damping ratio 0.7 on the end-effector
# tool yaw, platform + discs ~8e-6 kg m^2 about the tool axis: 1.0 (0.5 N m -> 0.25 rad)
YAW_STOP_STIFFNESS_NM_RAD = 2.0
YAW_STOP_DAMPING_NM_S_RAD = 0.004
# a smooth (PTFE-like) tool tip; Bullet multiplies it with the surface's friction:
# 0.06 on the mockup panel's 0.3, PTFE on a smooth panel. At 0.5 (0.15 on the panel)
# the tip's stick-slip on the wall rocked the vehicle +-5 cm while it pressed, and the
# CINPUTS mission lost contact at 1 kHz physics (docs/performance.md)
TIP_FRICTION = 0.2


@dataclass(frozen=True, slots=True)
class BodyIndices:
    """Joint (= link) indices of the multibody; -1 is the vehicle itself."""

    vehicle: int = -1
    carriage_x: int = 0
    carriage_y: int = 1
    carriage_z: int = 2
    platform: int = 3  # revolute joint about the tool axis
    sensor: int = 4  # the front disc on the sensor spring


LINKS = BodyIndices()
ALL_JOINTS = (LINKS.carriage_x, LINKS.carriage_y, LINKS.carriage_z, LINKS.platform, LINKS.sensor)


@dataclass(frozen=True, slots=True)
class JointStops:
    """Soft end stops of the joints in `ALL_JOINTS` order (joint coordinates, m or rad).

    Past a stop, a spring pushes back (N or N m) and a damper (N s/m or
    N m s/rad) brakes the joint. A joint with a Bullet limit instead has
    infinite bounds here.
    """

    lower: tuple[float, ...]
    upper: tuple[float, ...]
    stiffness: tuple[float, ...]  # N/m or N m/rad
    damping: tuple[float, ...]  # N s/m or N m s/rad

    def spring(self, joint: int, position: float) -> float:
        """The stop's spring alone (N or N m) at a position (m, rad) past it; 0 inside."""
        lo = self.lower[joint]
        if position < lo:
            return self.stiffness[joint] * (lo - position)
        hi = self.upper[joint]
        if position > hi:
            return self.stiffness[joint] * (hi - position)
        return 0.0


@dataclass(frozen=True, slots=True)
class EeGeometry:
    """Where the end-effector chain sits and how far it moves, manipulator base frame (FRD axes)."""

    home_base_m: tuple[float, float, float]
    lower_base_m: tuple[float, float, float]  # box limits of the platform position
    upper_base_m: tuple[float, float, float]
    disc_offset_m: float  # platform centre to the front disc centre along the tool axis
    platform_mass_kg: float
    disc_mass_kg: float
    carriage_mass_kg: float
    ee_mass_kg: float

    @staticmethod
    def from_params(params: VehicleParams) -> EeGeometry:
        """Chain geometry from `[manipulator]`; limits: the largest square box in the workspace."""
        m = params.manipulator
        half = m.workspace_radius_m / math.sqrt(2.0)
        disc_mass = DISC_MASS_FRACTION * m.ee_mass_kg
        carriage_mass = CARRIAGE_MASS_FRACTION * m.ee_mass_kg
        platform_mass = m.ee_mass_kg - disc_mass - 3 * carriage_mass
        return EeGeometry(
            home_base_m=m.home_base_m,
            lower_base_m=(m.workspace_x_min_m, -half, -half),
            upper_base_m=(m.workspace_x_max_m, half, half),
            disc_offset_m=DISC_THICKNESS_M * 2.5,
            platform_mass_kg=platform_mass,
            disc_mass_kg=disc_mass,
            carriage_mass_kg=carriage_mass,
            ee_mass_kg=m.ee_mass_kg,
        )

    def joint_stops(self) -> JointStops:
        """Soft stops: the platform box in y and z (displacements from home), tool yaw."""
        lo, hi, home = self.lower_base_m, self.upper_base_m, self.home_base_m
        k, c, inf = STOP_STIFFNESS_N_M, STOP_DAMPING_N_S_M, math.inf
        return JointStops(
            lower=(-inf, lo[1] - home[1], lo[2] - home[2], -TOOL_YAW_LIMIT_RAD, -inf),
            upper=(inf, hi[1] - home[1], hi[2] - home[2], TOOL_YAW_LIMIT_RAD, inf),
            stiffness=(0.0, k, k, YAW_STOP_STIFFNESS_NM_RAD, 0.0),
            damping=(0.0, c, c, YAW_STOP_DAMPING_NM_S_RAD, 0.0),
        )


def _octagon_obj(radius_m: float, thickness_m: float) -> str:
    """Wavefront OBJ of an octagonal prism about z, centred, with flat faces facing +-x and +-y."""
    verts = []
    for z in (-thickness_m / 2.0, thickness_m / 2.0):
        for k in range(8):
            a = math.pi / 8.0 + k * math.pi / 4.0
            verts.append(f"v {radius_m * math.cos(a):.9f} {radius_m * math.sin(a):.9f} {z:.9f}")
    faces = [
        "f " + " ".join(str(8 - k) for k in range(8)),
        "f " + " ".join(str(9 + k) for k in range(8)),
    ]
    for k in range(8):
        a, b = k + 1, (k + 1) % 8 + 1
        faces.append(f"f {a} {b} {b + 8} {a + 8}")
    return "\n".join(verts + faces) + "\n"


def _xyz(v: Sequence[float] | NDArray[np.float64]) -> str:
    return " ".join(f"{float(c):.9g}" for c in v)


def _inertial(mass_kg: float, inertia: Sequence[float]) -> str:
    ixx, iyy, izz = inertia
    return (
        f'<inertial><origin xyz="0 0 0"/><mass value="{mass_kg:.9g}"/>'
        f'<inertia ixx="{ixx:.9g}" iyy="{iyy:.9g}" izz="{izz:.9g}" '
        'ixy="0" ixz="0" iyz="0"/></inertial>'
    )


def _shape(kind: str, geometry: str, xyz: str = "0 0 0", rpy: str = "0 0 0", rgba: str = "") -> str:
    material = f'<material name="c{rgba.replace(" ", "_")}"><color rgba="{rgba}"/></material>'
    return (
        f'<{kind}><origin xyz="{xyz}" rpy="{rpy}"/><geometry>{geometry}</geometry>'
        f"{material if rgba else ''}</{kind}>"
    )


def _joint(
    kind: str,
    name: str,
    parent: str,
    child: str,
    axis: str,
    xyz: str,
    limits: tuple[float, float] = (1.0, -1.0),
) -> str:
    # the default lower > upper: PyBullet creates no joint-limit constraint (see JointStops)
    lo, hi = limits
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{xyz}"/><axis xyz="{axis}"/>'
        f'<limit lower="{lo:.9g}" upper="{hi:.9g}" effort="1000" velocity="100"/></joint>'
    )


def _disc_inertia(mass_kg: float, radius_m: float) -> tuple[float, float, float]:
    """A thin disc whose axis is x."""
    return (0.5 * mass_kg * radius_m**2, 0.25 * mass_kg * radius_m**2, 0.25 * mass_kg * radius_m**2)


def _manipulator_urdf(params: VehicleParams, geom: EeGeometry) -> str:
    m = params.manipulator
    chain_origin_flu = frd_to_flu(m.mount_frd_m) + frd_to_flu(geom.home_base_m)
    origin = _xyz(chain_origin_flu)
    c_inertia = (CARRIAGE_INERTIA_KG_M2,) * 3
    r_p = max(m.platform_radius_m, m.ee_radius_m)
    platform_i = _disc_inertia(geom.platform_mass_kg, r_p)
    disc_i = _disc_inertia(geom.disc_mass_kg, m.ee_radius_m)
    disc = f'<cylinder radius="{m.ee_radius_m:.9g}" length="{DISC_THICKNESS_M:.9g}"/>'
    disc_visual = _shape("visual", disc, rpy=f"0 {math.pi / 2:.9f} 0", rgba="0.9 0.5 0.1 1")
    tip = f'<sphere radius="{m.ee_radius_m:.9g}"/>'
    tip_xyz = f"{DISC_THICKNESS_M / 2 + m.ee_radius_m:.9g} 0 0"
    links = "".join(
        f'<link name="carriage_{n}">{_inertial(geom.carriage_mass_kg, c_inertia)}</link>'
        for n in "xyz"
    )
    links += (
        f'<link name="platform">{_inertial(geom.platform_mass_kg, platform_i)}'
        f"{disc_visual}</link>"
        f'<link name="sensor_disc">{_inertial(geom.disc_mass_kg, disc_i)}'
        f"{disc_visual}{_shape('collision', tip, tip_xyz)}"
        f"{_shape('visual', tip, tip_xyz, rgba='0.9 0.9 0.9 1')}</link>"
    )
    # the prismatic axes in FLU follow the FRD axes of the manipulator base, so a
    # joint value is a displacement along FRD x, y, z from the home position
    lo, hi, home = geom.lower_base_m, geom.upper_base_m, geom.home_base_m
    x_limits = (lo[0] - home[0], hi[0] - home[0])
    sensor_xyz = f"{geom.disc_offset_m:.9g} 0 0"
    sensor_limits = (-SENSOR_TRAVEL_M, SENSOR_TRAVEL_M)
    joints = (
        _joint("prismatic", "ee_x", "vehicle", "carriage_x", "1 0 0", origin, x_limits)
        + _joint("prismatic", "ee_y", "carriage_x", "carriage_y", "0 -1 0", "0 0 0")
        + _joint("prismatic", "ee_z", "carriage_y", "carriage_z", "0 0 -1", "0 0 0")
        + _joint("revolute", "ee_yaw", "carriage_z", "platform", "1 0 0", "0 0 0")
        + _joint(
            "prismatic", "sensor", "platform", "sensor_disc", "1 0 0", sensor_xyz, sensor_limits
        )
    )
    return links + joints


def vehicle_urdf(
    params: VehicleParams, geom: EeGeometry, hull_mesh: str, with_manipulator: bool = True
) -> str:
    """The URDF text of the vehicle (+ manipulator) multibody, body frame FLU at the CoM."""
    b = params.body
    m = params.manipulator
    top = _xyz(frd_to_flu([0.0, 0.0, b.hull_top_z_frd_m]))
    bottom = _xyz(frd_to_flu([0.0, 0.0, b.hull_bottom_z_frd_m]))
    column_len = b.hull_bottom_z_frd_m - b.hull_top_z_frd_m
    column_mid = _xyz(frd_to_flu([0.0, 0.0, 0.5 * (b.hull_top_z_frd_m + b.hull_bottom_z_frd_m)]))
    hull = f'<mesh filename="{hull_mesh}"/>'
    column = f'<cylinder radius="{0.35 * b.hull_radius_m:.9g}" length="{column_len:.9g}"/>'
    mount = f'<box size="0.02 {2 * m.base_radius_m:.9g} {2 * m.base_radius_m:.9g}"/>'
    vehicle = (
        f'<link name="vehicle">{_inertial(b.mass_kg, b.inertia_kg_m2)}'
        + _shape("collision", hull, top)
        + _shape("collision", hull, bottom)
        + _shape("visual", hull, top, rgba="0.2 0.3 0.8 1")
        + _shape("visual", hull, bottom, rgba="0.2 0.2 0.2 1")
        + _shape("visual", column, column_mid, rgba="0.7 0.7 0.7 1")
        + (
            _shape("visual", mount, _xyz(frd_to_flu(m.mount_frd_m)), rgba="0.5 0.5 0.5 1")
            if with_manipulator
            else ""
        )
        + "</link>"
    )
    chain = _manipulator_urdf(params, geom) if with_manipulator else ""
    return f'<?xml version="1.0"?>\n<robot name="dfmav">{vehicle}{chain}</robot>\n'


class BodyFiles:
    """The generated URDF and mesh in a private temporary directory; `close()` removes it."""

    def __init__(
        self, params: VehicleParams, geom: EeGeometry, with_manipulator: bool = True
    ) -> None:
        self.directory = Path(tempfile.mkdtemp(prefix="airobots-body-"))
        hull = self.directory / "hull.obj"
        hull.write_text(_octagon_obj(params.body.hull_radius_m, params.body.hull_thickness_m))
        self.urdf_path = self.directory / "dfmav.urdf"
        self.urdf_path.write_text(vehicle_urdf(params, geom, hull.name, with_manipulator))

    def close(self) -> None:
        """Delete the directory."""
        shutil.rmtree(self.directory, ignore_errors=True)


def load_body(
    client: BulletClient,
    files: BodyFiles,
    params: VehicleParams,
    position_nwu_m: tuple[float, float, float],
    quat_xyzw: tuple[float, float, float, float],
    fixed_base: bool,
) -> int:
    """Load the multibody, set its contact and damping properties; returns its body id.

    Joint motors are switched off (the chain moves only under the forces the
    simulator applies), and PyBullet's default velocity damping is removed, so
    that free flight follows Newton exactly.
    """
    body_id = int(
        client.loadURDF(
            str(files.urdf_path),
            basePosition=position_nwu_m,
            baseOrientation=quat_xyzw,
            useFixedBase=fixed_base,
            flags=pb.URDF_USE_INERTIA_FROM_FILE,
        )
    )
    c = params.contact
    contact: dict[str, float] = {
        "lateralFriction": c.lateral_friction,
        "restitution": c.restitution,
    }
    if c.stiffness_n_m > 0.0:
        contact["contactStiffness"] = c.stiffness_n_m
        contact["contactDamping"] = c.damping_n_s_m
    client.changeDynamics(body_id, LINKS.vehicle, linearDamping=0.0, angularDamping=0.0, **contact)
    for j in range(client.getNumJoints(body_id)):
        client.changeDynamics(body_id, j, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0)
        client.setJointMotorControl2(body_id, j, pb.VELOCITY_CONTROL, targetVelocity=0.0, force=0.0)
    if client.getNumJoints(body_id):
        client.changeDynamics(body_id, LINKS.sensor, lateralFriction=TIP_FRICTION, restitution=0.0)
    return body_id

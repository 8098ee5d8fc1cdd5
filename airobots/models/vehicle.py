"""Vehicle parameters: typed, frozen, loaded from TOML.

The default file `airobots/data/vehicle/dfmav.toml` ships in the package and
documents every value with its unit and origin. A user file may give only
some keys; the rest come from the default. Unknown keys or tables, wrong
types or shapes, and out-of-range values are a `ConfigError` naming the key:
`unknown key 'body.mas_kg' in my.toml`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from airobots.errors import ConfigError
from airobots.models.delta import DeltaGeometry
from airobots.models.tomlconfig import (
    Invalid,
    build,
    deep_merge,
    given_keys,
    layer,
    read_toml,
    spec,
    to_toml,
)

Vec3 = tuple[float, float, float]

VANE_COUNT = 8
CAMERA_RATES_HZ = (10, 20)  # a whole fraction of the 100 Hz control rate
VIEW_MODES = ("front", "ambient", "chase")


@dataclass(frozen=True, slots=True)
class BodyParams:
    """Rigid body and the two octagonal collision hulls (top and bottom of the legs)."""

    mass_kg: float = spec("kg", gt=0.0)
    inertia_kg_m2: tuple[float, float, float] = spec(
        "kg m^2, principal [Ixx, Iyy, Izz] about the CoM, FRD", n=3, gt=0.0
    )
    hull_radius_m: float = spec("m, circumradius of both octagonal hulls", gt=0.0)
    hull_top_z_frd_m: float = spec("m, centre of the top hull along z FRD (negative = above CoM)")
    hull_bottom_z_frd_m: float = spec("m, centre of the bottom hull (leg feet) along z FRD")
    hull_thickness_m: float = spec("m, thickness of each hull slab", gt=0.0)

    def __post_init__(self) -> None:
        if not self.hull_top_z_frd_m < self.hull_bottom_z_frd_m:
            raise Invalid(
                "hull_top_z_frd_m",
                "must be above (smaller than) hull_bottom_z_frd_m",
                ("hull_bottom_z_frd_m",),
            )
        if self.landed_com_height_m <= 0.0:
            raise Invalid(
                "hull_bottom_z_frd_m", "must put the feet below the CoM", ("hull_thickness_m",)
            )
        ixx, iyy, izz = self.inertia_kg_m2
        if ixx + iyy < izz or iyy + izz < ixx or izz + ixx < iyy:
            raise Invalid("inertia_kg_m2", "violates the triangle inequality of a rigid body")

    @property
    def landed_com_height_m(self) -> float:
        """Height of the CoM above the floor when resting on the feet, m."""
        return self.hull_bottom_z_frd_m + 0.5 * self.hull_thickness_m


@dataclass(frozen=True, slots=True)
class StartParams:
    """Initial state; `landed = true` puts the feet on the floor (z = 0 NED)."""

    position_ned_m: tuple[float, float, float] = spec(
        "m, CoM position NED; z ignored when landed = true", n=3, wire=True
    )
    yaw_rad: float = spec("rad, initial heading (ZYX yaw, NED)")
    landed: bool = spec(
        "true: z is computed so the feet rest on the floor at z = 0; a user file that "
        "gives position_ned_m with z != 0 and no landed key starts there (landed = false)"
    )


@dataclass(frozen=True, slots=True)
class AeroParams:
    """Fan and control-vane model of the seed's equations (2)-(3); see `airobots.models.aero`."""

    thrust_max_n: float = spec("N, fan thrust at Servo9 = 4096", gt=0.0)
    vane_lift_slope_per_rad: float = spec("1/rad, k_L: vane lift = k_L * T * alpha", ge=0.0)
    vane_drag_coeff_per_rad2: float = spec("1/rad^2, k_D: vane drag = k_D * T * alpha^2", ge=0.0)
    vane_radius_m: float = spec("m, R_v: radius of the vanes' centre of pressure", gt=0.0)
    vane_z_frd_m: float = spec("m, h_v: vanes' height along z FRD (> 0 = below CoM)")
    vane_azimuth_deg: tuple[float, ...] = spec(
        "deg, psi_i of vanes 1..8 from +x FRD toward +y", n=8
    )
    fan_torque_per_thrust_m: float = spec("m, fan reaction torque about +z FRD per N of thrust")

    def __post_init__(self) -> None:
        if self.vane_z_frd_m <= 0.0:
            raise Invalid(
                "vane_z_frd_m", "must be > 0: the vanes sit at the duct exit, below the CoM"
            )

    @property
    def vane_positions_frd_m(self) -> NDArray[np.float64]:
        """r_i: (8, 3) vane centres of pressure in FRD, m."""
        # math, not numpy: numpy's float64 sin/cos kernels depend on the CPU (SVML on
        # AVX-512), and these feed the wire through the aerodynamic model
        r, z = self.vane_radius_m, self.vane_z_frd_m
        psi = [math.radians(float(a)) for a in self.vane_azimuth_deg]
        return np.array([[r * math.cos(p), r * math.sin(p), z] for p in psi], dtype=np.float64)

    @property
    def vane_lift_dirs_frd(self) -> NDArray[np.float64]:
        """t_i: (8, 3) unit tangential lift directions in FRD (positive alpha)."""
        psi = [math.radians(float(a)) for a in self.vane_azimuth_deg]
        return np.array([[-math.sin(p), math.cos(p), 0.0] for p in psi], dtype=np.float64)


@dataclass(frozen=True, slots=True)
class ServoParams:
    """CINPUTS counts <-> physical inputs (PROTOCOL.md)."""

    alpha_max_rad: float = spec("rad, vane deflection at count 0 / full", gt=0.0, le=math.pi / 2)
    count_centre: int = spec("counts, vane neutral", ge=0)
    count_full: int = spec("counts, full scale (vane +alpha_max, fan T_max)", gt=0, le=65535)

    def __post_init__(self) -> None:
        if 2 * self.count_centre != self.count_full:
            raise Invalid("count_centre", "must be half of count_full", ("count_full",))


@dataclass(frozen=True, slots=True)
class GyroParams:
    """Rate gyro feeding OMEGA; noise as in Kalibr's imu.yaml (continuous-time densities)."""

    omega_fs_rad_s: float = spec("rad/s, full scale of OMEGA (count 1024)", gt=0.0)
    noise_density_rad_s_sqrt_hz: float = spec("rad/s/sqrt(Hz), white noise; 0 = off", ge=0.0)
    bias_random_walk_rad_s2_sqrt_hz: float = spec("rad/s^2/sqrt(Hz), bias walk; 0 = off", ge=0.0)
    seed: int = spec("random seed of the noise", ge=0)


@dataclass(frozen=True, slots=True)
class ContactParams:
    """Contact of the hulls with the world (PyBullet dynamics); 0 stiffness = engine default."""

    lateral_friction: float = spec("Coulomb friction coefficient", ge=0.0)
    restitution: float = spec("coefficient of restitution", ge=0.0, le=1.0)
    stiffness_n_m: float = spec("N/m, contact stiffness; 0 = rigid (engine default)", ge=0.0)
    damping_n_s_m: float = spec("N s/m, contact damping", ge=0.0)


@dataclass(frozen=True, slots=True)
class ManipulatorParams:
    """Delta manipulator (three arms, Clavel) and its end-effector force sensor.

    Base frame: origin at the base centre, axes parallel to FRD; the robot
    extends along +x. See `airobots.models.delta`.
    """

    mount_frd_m: tuple[float, float, float] = spec(
        "m, manipulator base centre relative to the CoM, FRD", n=3
    )
    base_radius_m: float = spec("m, base centre to shoulder joint", gt=0.0)
    platform_radius_m: float = spec("m, platform centre to lower-arm joint", ge=0.0)
    upper_arm_m: float = spec("m, shoulder to elbow", gt=0.0)
    lower_arm_m: float = spec("m, elbow to platform (parallelogram length)", gt=0.0)
    joint_min_rad: float = spec("rad, lower limit of joints 1..3 (0 = arm in the base plane)")
    joint_max_rad: float = spec("rad, upper limit of joints 1..3 (> 0 = toward +x)")
    workspace_x_min_m: float = spec("m, workspace cylinder start along +x, base frame", gt=0.0)
    workspace_x_max_m: float = spec("m, workspace cylinder end along +x, base frame", gt=0.0)
    workspace_radius_m: float = spec("m, workspace cylinder radius about the x axis", ge=0.0)
    home_base_m: tuple[float, float, float] = spec(
        "m, rest position of the end-effector, base frame", n=3
    )
    ee_mass_kg: float = spec("kg, end-effector (platform + tool) mass", gt=0.0)
    ee_radius_m: float = spec("m, radius of the end-effector's contact sphere", gt=0.0)
    sensor_stiffness_n_m: float = spec("N/m, spring of the end-effector force sensor", gt=0.0)
    sensor_damping_n_s_m: float = spec("N s/m, damper of the end-effector force sensor", ge=0.0)
    tool_torque_max_nm: float = spec("N m, limit of Joint4 (torque about the tool axis)", ge=0.0)

    def __post_init__(self) -> None:
        if not self.joint_min_rad < self.joint_max_rad:
            raise Invalid("joint_min_rad", "must be < joint_max_rad", ("joint_max_rad",))
        if not self.workspace_x_min_m < self.workspace_x_max_m:
            raise Invalid(
                "workspace_x_min_m", "must be < workspace_x_max_m", ("workspace_x_max_m",)
            )


@dataclass(frozen=True, slots=True)
class StereoCameraParams:
    """Stereo pair looking along +x FRD (optical axis before the rpy rotation)."""

    baseline_m: float = spec("m, distance between the two optical centres (along y FRD)", gt=0.0)
    mount_frd_m: tuple[float, float, float] = spec(
        "m, midpoint of the pair relative to the CoM, FRD", n=3
    )
    rpy_rad: tuple[float, float, float] = spec(
        "rad, [roll, pitch, yaw] of the pair relative to FRD (ZYX)", n=3
    )
    width_px: int = spec("px", gt=0)
    height_px: int = spec("px", gt=0)
    fov_deg: float = spec("deg, vertical field of view", gt=0.0, le=179.0)
    near_m: float = spec("m, near clip plane", gt=0.0)
    far_m: float = spec("m, far clip plane", gt=0.0)
    rate_hz: int = spec("Hz, 10 or 20 (a fraction of the 100 Hz loop)", choices=CAMERA_RATES_HZ)

    def __post_init__(self) -> None:
        if not self.near_m < self.far_m:
            raise Invalid("near_m", "must be < far_m", ("far_m",))

    @property
    def focal_px(self) -> float:
        """Pinhole focal length in px from the vertical field of view."""
        return 0.5 * self.height_px / math.tan(math.radians(self.fov_deg) / 2.0)


@dataclass(frozen=True, slots=True)
class OperatorViewParams:
    """The operator's view (IMAGE camera 2): front, ambient or chase."""

    mode: str = spec("front | ambient | chase", choices=VIEW_MODES)
    width_px: int = spec("px", gt=0)
    height_px: int = spec("px", gt=0)
    fov_deg: float = spec("deg, vertical field of view", gt=0.0, le=179.0)
    near_m: float = spec("m, near clip plane", gt=0.0)
    far_m: float = spec("m, far clip plane", gt=0.0)
    rate_hz: int = spec("Hz, 10 or 20", choices=CAMERA_RATES_HZ)
    chase_offset_frd_m: tuple[float, float, float] = spec(
        "m, chase camera position relative to the CoM, FRD", n=3
    )
    ambient_position_ned_m: tuple[float, float, float] = spec(
        "m, fixed ambient camera position, NED world", n=3, wire=True
    )

    def __post_init__(self) -> None:
        if not self.near_m < self.far_m:
            raise Invalid("near_m", "must be < far_m", ("far_m",))


@dataclass(frozen=True, slots=True)
class CameraParams:
    """The stereo pair and the operator view."""

    stereo: StereoCameraParams
    operator: OperatorViewParams


@dataclass(frozen=True, slots=True)
class VehicleParams:
    """Every parameter of the DFMAV, one table each."""

    body: BodyParams
    start: StartParams
    aero: AeroParams
    servo: ServoParams
    gyro: GyroParams
    contact: ContactParams
    manipulator: ManipulatorParams
    cameras: CameraParams

    @property
    def hover_thrust_n(self) -> float:
        """Thrust that balances gravity at 9.81 m/s^2, N."""
        return self.body.mass_kg * 9.81

    @property
    def lateral_force_max_n(self) -> float:
        """Largest horizontal force (N) the vanes give in their weakest direction while
        the fan holds the hover thrust: each vane at most k_L * T_hover * alpha_max."""
        per_vane = self.aero.vane_lift_slope_per_rad * self.hover_thrust_n
        per_vane *= self.servo.alpha_max_rad
        dirs = self.aero.vane_lift_dirs_frd[:, :2]
        angles = np.radians(np.arange(0.0, 180.0, 1.0))
        probe = np.column_stack([np.cos(angles), np.sin(angles)])
        return float(per_vane * np.abs(probe @ dirs.T).sum(axis=1).min())

    @property
    def start_position_ned_m(self) -> Vec3:
        """Initial CoM position NED in m, with z resolved when `start.landed`."""
        x, y, z = self.start.position_ned_m
        if self.start.landed:
            z = -self.body.landed_com_height_m
        return (x, y, z)


DEFAULT_VEHICLE_FILE = "dfmav.toml"


def _default_data() -> dict[str, Any]:
    res = resources.files("airobots") / "data" / "vehicle" / DEFAULT_VEHICLE_FILE
    with resources.as_file(res) as path:
        return read_toml(Path(path))


def load_vehicle(
    path: Path | str | None = None, overrides: Mapping[str, Any] | None = None
) -> VehicleParams:
    """Load vehicle parameters: the shipped default, then `path`, then `overrides`.

    `overrides` maps dotted keys (`{"body.mass_kg": 2.0}`) or nested tables to
    values, as a user file would. Raises ConfigError naming the bad key.
    """
    user, source = layer({}, "the default vehicle file", path, overrides)
    data = deep_merge(_default_data(), _explicit_start(user))
    given = given_keys(user)
    params = build(VehicleParams, data, source, given=given)
    _check_vehicle(params, source, given)
    return params


def _explicit_start(user: dict[str, Any]) -> dict[str, Any]:
    """An explicit start altitude is where the vehicle starts: the default file's
    `landed = true` applies only when the user's file gives no altitude (z = 0 or
    no position_ned_m) or says `landed` itself."""
    start = user.get("start")
    if not isinstance(start, Mapping) or "landed" in start:
        return user
    pos = start.get("position_ned_m")
    if not isinstance(pos, list) or len(pos) != 3:
        return user  # missing or malformed: build() reports the latter
    z = pos[2]
    if isinstance(z, bool) or not isinstance(z, int | float) or z == 0:
        return user
    return {**user, "start": {**start, "landed": False}}


def _check_vehicle(params: VehicleParams, source: str, given: frozenset[str]) -> None:
    """The checks between tables, blamed on the key the file gives."""
    z = params.start.position_ned_m[2]
    feet_z = -params.body.landed_com_height_m
    if not params.start.landed and z > feet_z + 1e-9:
        raise ConfigError(
            f"'start.position_ned_m' in {source} puts the feet below the floor: z must be "
            f"<= {feet_z:.3f} m NED (the landed CoM height), got {z}; or set landed = true"
        )
    mass, thrust_max, hover = params.body.mass_kg, params.aero.thrust_max_n, params.hover_thrust_n
    if thrust_max <= hover:
        # a mass whose weight is no number (inf) is wrong whatever the fan gives
        if not math.isfinite(hover) or (
            "aero.thrust_max_n" not in given and "body.mass_kg" in given
        ):
            raise ConfigError(
                f"'body.mass_kg' in {source} is out of range, got {mass!r}: its hover thrust "
                f"{hover:.2f} N must stay below aero.thrust_max_n = {thrust_max!r} N"
            )
        raise ConfigError(
            f"'aero.thrust_max_n' in {source} must exceed the hover thrust "
            f"{hover:.2f} N (body.mass_kg = {mass!r}), got {thrust_max!r}"
        )
    # the delta's workspace must be reachable
    DeltaGeometry.from_params(params.manipulator, source=source)


def vehicle_to_toml(params: VehicleParams) -> str:
    """The effective vehicle file of `params`; `load_vehicle` reads it back equal."""
    return to_toml(
        params,
        header="airobots vehicle file (effective parameters)\n"
        "units in the comments; see airobots/data/vehicle/dfmav.toml for the origins",
    )

"""Controller gains from TOML (default: airobots/data/gains/default.toml).

Every table is a frozen dataclass of floats; a user file may give only some
keys, the rest come from the default file; an unknown key is a ConfigError
that names it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, TypeVar

from airobots.errors import ConfigError
from airobots.models.tomlconfig import read_toml

DEFAULT_GAINS_PATH = Path(__file__).resolve().parent.parent / "data" / "gains" / "default.toml"
_MISSING = "gains file not found"  # read_toml's message for a missing file


@dataclass(frozen=True, slots=True)
class PositionGains:
    """Position loop (NED), as natural frequencies (rad/s) and damping ratios."""

    horizontal_wn_rad_s: float
    horizontal_zeta: float
    vertical_wn_rad_s: float
    vertical_zeta: float
    integral_per_s: float
    integral_limit_m_s2: float
    integral_band_m: float
    max_accel_m_s2: float
    max_tilt_rad: float


@dataclass(frozen=True, slots=True)
class AttitudeGains:
    """Attitude loop (body FRD); torques are these shapes times the inertia."""

    roll_pitch_wn_rad_s: float
    roll_pitch_zeta: float
    yaw_wn_rad_s: float
    yaw_zeta: float


@dataclass(frozen=True, slots=True)
class GroundGains:
    """Idle thrust on the ground, touchdown and take-off detection."""

    idle_thrust_fraction: float
    touchdown_height_m: float
    touchdown_speed_mps: float
    touchdown_time_s: float
    takeoff_tolerance_m: float


@dataclass(frozen=True, slots=True)
class ManipulatorGains:
    """End-effector position loop, force PI and contact approach."""

    position_wn_rad_s: float
    position_zeta: float
    force_integral_per_s: float
    force_proportional: float
    force_ramp_n_s: float
    contact_threshold_n: float
    approach_gap_m: float
    extend_speed_mps: float
    max_force_n: float
    centring_stiffness_n_m: float
    centring_integral_n_m_s: float
    centring_limit_n: float
    centring_unwind_n_s: float


@dataclass(frozen=True, slots=True)
class StickGains:
    """Joystick axes to reference rates in free flight (full deflection = max)."""

    deadband_counts: float
    max_yaw_rate_rad_s: float
    max_climb_mps: float
    max_lateral_mps: float
    max_forward_mps: float


@dataclass(frozen=True, slots=True)
class HapticGains:
    """Force feedback to the operator's hand and the handle-to-tool mapping (control/haptic.py)."""

    gain: float  # k in HAPTIC = -k * MSTATE force
    max_force_n: float  # the device's limit: |HAPTIC force| saturates here
    contact_threshold_n: float  # Contact turns 1 once |MSTATE force| passes this ...
    release_threshold_n: float  # ... and back to 0 (force 0) once it falls below this
    scale: float  # tool metres per handle metre (telemanipulation)
    clutch_button: float  # HAPTICDEV Buttons bit(s) of the clutch (1 = button 1)
    force_limit_n: float  # push limit in telemanipulation when the mission names none
    position_integral_n_m_s: float  # teleoperated tool: integral on its position error


@dataclass(frozen=True, slots=True)
class ExpectedResponse:
    """What the closed-loop tests hold the gains to."""

    altitude_step_m: float
    altitude_settle_s: float
    altitude_settle_band_m: float


@dataclass(frozen=True, slots=True)
class Gains:
    """All the ground station's gains."""

    position: PositionGains
    attitude: AttitudeGains
    ground: GroundGains
    manipulator: ManipulatorGains
    sticks: StickGains
    expect: ExpectedResponse
    haptic: HapticGains


T = TypeVar("T")


def _table(cls: type[T], name: str, data: dict[str, Any], where: str) -> T:
    names = [f.name for f in fields(cls)]  # type: ignore[arg-type]
    for key in data:
        if key not in names:
            raise ConfigError(f"unknown key '{name}.{key}' in {where}")
    values = {}
    for key in names:
        if key not in data:
            raise ConfigError(f"missing key '{name}.{key}' in {where}")
        value = data[key]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"'{name}.{key}' in {where} must be a number, got {value!r}")
        if not math.isfinite(value) or value < 0:
            raise ConfigError(f"'{name}.{key}' in {where} must be >= 0, got {value}")
        values[key] = float(value)
    return cls(**values)


def load_gains(path: Path | str | None = None) -> Gains:
    """Gains from the default file, overridden by `path`'s keys if given."""
    merged = read_toml(DEFAULT_GAINS_PATH, _MISSING)
    where = str(DEFAULT_GAINS_PATH)
    if path is not None:
        where = str(path)
        for table, values in read_toml(Path(path), _MISSING).items():
            if table not in merged:
                raise ConfigError(f"unknown table '{table}' in {where}")
            if not isinstance(values, dict):
                raise ConfigError(f"'{table}' in {where} must be a table")
            merged[table] = {**merged[table], **values}
    tables = {f.name: f.type for f in fields(Gains)}
    classes = {
        "position": PositionGains,
        "attitude": AttitudeGains,
        "ground": GroundGains,
        "manipulator": ManipulatorGains,
        "sticks": StickGains,
        "expect": ExpectedResponse,
        "haptic": HapticGains,
    }
    assert set(classes) == set(tables)
    return Gains(
        **{name: _table(cls, name, merged.get(name, {}), where) for name, cls in classes.items()}
    )

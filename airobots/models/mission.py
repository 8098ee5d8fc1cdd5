"""Mission files (TOML): waypoints with hold times, contact segments, cruise speed.

A mission is flown by the ground station's automatic mode: take off to
`takeoff_altitude_m` above the start, fly the steps in order at
`cruise_speed_mps`, and land where it started if `land` is true.

Steps are `[[step]]` tables with `kind = "waypoint"` or `kind = "contact"`:

- waypoint: `pos_ned_m = [x, y, z]` (world NED, m), `yaw_rad`, `hold_s`.
- contact: `wall_point_ned_m` (the point of the wall face the tool touches),
  `normal_ned` (the face's outward normal, pointing back at the vehicle),
  `force_n` (normal force to press with), `slide_ned_m` (the slide, a vector
  along the face), `slide_speed_mps`, `dwell_s` (pressing still before and
  after the slide), `retract_m` (how far the vehicle backs off afterwards).

The default mission is `airobots/data/mission/inspection.toml`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from airobots.errors import ConfigError
from airobots.models.tomlconfig import WIRE_POSITION_MAX_M, read_toml

DEFAULT_MISSION_PATH = (
    Path(__file__).resolve().parent.parent / "data" / "mission" / "inspection.toml"
)

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class WaypointStep:
    """Fly to a point (world NED, m) facing `yaw_rad`, then hold it for `hold_s`."""

    pos_ned_m: Vec3
    yaw_rad: float
    hold_s: float


@dataclass(frozen=True, slots=True)
class ContactStep:
    """Touch a wall at a point, press with `force_n`, slide along it, retract."""

    wall_point_ned_m: Vec3
    normal_ned: Vec3  # unit, out of the wall towards the vehicle
    force_n: float
    slide_ned_m: Vec3
    slide_speed_mps: float
    dwell_s: float
    retract_m: float

    @property
    def facing_yaw_rad(self) -> float:
        """Yaw (rad) that points the body's forward axis (and the tool) into the wall."""
        return math.atan2(-self.normal_ned[1], -self.normal_ned[0])


Step = WaypointStep | ContactStep


@dataclass(frozen=True, slots=True)
class Mission:
    """A whole mission: take-off, steps, landing."""

    name: str
    cruise_speed_mps: float
    climb_speed_mps: float
    descent_speed_mps: float
    takeoff_altitude_m: float
    land: bool
    steps: tuple[Step, ...]

    @property
    def waypoints(self) -> tuple[WaypointStep, ...]:
        """The waypoint steps, in order."""
        return tuple(s for s in self.steps if isinstance(s, WaypointStep))

    @property
    def contacts(self) -> tuple[ContactStep, ...]:
        """The contact steps, in order."""
        return tuple(s for s in self.steps if isinstance(s, ContactStep))


_TOP_KEYS = {
    "name",
    "cruise_speed_mps",
    "climb_speed_mps",
    "descent_speed_mps",
    "takeoff_altitude_m",
    "land",
    "step",
}
_WAYPOINT_KEYS = {"kind", "pos_ned_m", "yaw_rad", "hold_s"}
_CONTACT_KEYS = {
    "kind",
    "wall_point_ned_m",
    "normal_ned",
    "force_n",
    "slide_ned_m",
    "slide_speed_mps",
    "dwell_s",
    "retract_m",
}


class _Reader:
    """Typed access to one TOML table with errors that name the file and key."""

    def __init__(self, table: dict[str, Any], where: str, prefix: str, allowed: set[str]) -> None:
        for key in table:
            if key not in allowed:
                raise ConfigError(f"unknown key '{prefix}{key}' in {where}")
        self._table, self._where, self._prefix = table, where, prefix

    def _get(self, key: str, default: Any) -> Any:
        if key in self._table:
            return self._table[key]
        if default is None:
            raise ConfigError(f"missing key '{self._prefix}{key}' in {self._where}")
        return default

    def number(self, key: str, default: float | None = None, positive: bool = False) -> float:
        value = self._get(key, default)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(
                f"'{self._prefix}{key}' in {self._where} must be a number, got {value!r}"
            )
        if not math.isfinite(value) or value < 0 or (positive and value == 0):
            bound = "> 0" if positive else ">= 0"
            raise ConfigError(
                f"'{self._prefix}{key}' in {self._where} must be {bound}, got {value}"
            )
        return float(value)

    def angle(self, key: str, default: float) -> float:
        value = self._get(key, default)
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
        ):
            raise ConfigError(
                f"'{self._prefix}{key}' in {self._where} must be a number, got {value!r}"
            )
        return float(value)

    def vec3(self, key: str) -> Vec3:
        value = self._get(key, None)
        if (
            not isinstance(value, list)
            or len(value) != 3
            or any(isinstance(v, bool) or not isinstance(v, int | float) for v in value)
        ):
            raise ConfigError(
                f"'{self._prefix}{key}' in {self._where} must be 3 numbers [x, y, z], got {value!r}"
            )
        for i, v in enumerate(value):
            if not math.isfinite(v):
                raise ConfigError(
                    f"'{self._prefix}{key}[{i}]' in {self._where} must be finite, got {v!r}"
                )
            if key.endswith("_m") and abs(v) > WIRE_POSITION_MAX_M:
                raise ConfigError(
                    f"'{self._prefix}{key}[{i}]' in {self._where} must be within "
                    f"+-{WIRE_POSITION_MAX_M:.6f} m (int32 at 1e-6 m on the wire), got {v!r}"
                )
        return (float(value[0]), float(value[1]), float(value[2]))


def _contact(reader: _Reader, label: str, where: str) -> ContactStep:
    given = reader.vec3("normal_ned")
    norm = math.sqrt(sum(c * c for c in given))
    if not 1e-9 <= norm < math.inf:  # zero, or so large its length is no number
        what = "must not be zero" if norm < 1e-9 else "is out of range"
        raise ConfigError(f"'{label}normal_ned' in {where} {what}, got {list(given)}")
    normal = (given[0] / norm, given[1] / norm, given[2] / norm)
    slide = reader.vec3("slide_ned_m")
    along_normal = sum(s * n for s, n in zip(slide, normal, strict=True))
    if abs(along_normal) > 1e-6:
        raise ConfigError(
            f"'{label}slide_ned_m' in {where} must lie along the wall (perpendicular to "
            f"normal_ned = {list(given)}), got {list(slide)}: {along_normal:.3f} m along "
            "the normal"
        )
    return ContactStep(
        wall_point_ned_m=reader.vec3("wall_point_ned_m"),
        normal_ned=normal,
        force_n=reader.number("force_n", positive=True),
        slide_ned_m=slide,
        slide_speed_mps=reader.number("slide_speed_mps", positive=True),
        dwell_s=reader.number("dwell_s", 1.0),
        retract_m=reader.number("retract_m", 0.3, positive=True),
    )


def mission_from_dict(data: dict[str, Any], where: str = "mission") -> Mission:
    """Build a Mission from parsed TOML; raises ConfigError naming the bad key."""
    top = _Reader(data, where, "", _TOP_KEYS)
    raw_steps = data.get("step", [])
    if not isinstance(raw_steps, list) or not all(isinstance(s, dict) for s in raw_steps):
        raise ConfigError(f"'step' in {where} must be an array of tables ([[step]])")
    steps: list[Step] = []
    for index, raw in enumerate(raw_steps):
        label = f"step[{index}]."
        kind = raw.get("kind")
        if kind == "waypoint":
            reader = _Reader(raw, where, label, _WAYPOINT_KEYS)
            steps.append(
                WaypointStep(
                    pos_ned_m=reader.vec3("pos_ned_m"),
                    yaw_rad=reader.angle("yaw_rad", 0.0),
                    hold_s=reader.number("hold_s", 0.0),
                )
            )
        elif kind == "contact":
            steps.append(_contact(_Reader(raw, where, label, _CONTACT_KEYS), label, where))
        else:
            raise ConfigError(
                f'\'{label}kind\' in {where} must be "waypoint" or "contact", got {kind!r}'
            )
    land = data.get("land", True)
    if not isinstance(land, bool):
        raise ConfigError(f"'land' in {where} must be true or false, got {land!r}")
    name = data.get("name", Path(where).stem)
    if not isinstance(name, str):
        raise ConfigError(f"'name' in {where} must be a string, got {name!r}")
    return Mission(
        name=name,
        cruise_speed_mps=top.number("cruise_speed_mps", 0.5, positive=True),
        climb_speed_mps=top.number("climb_speed_mps", 0.3, positive=True),
        descent_speed_mps=top.number("descent_speed_mps", 0.3, positive=True),
        takeoff_altitude_m=top.number("takeoff_altitude_m", 1.0, positive=True),
        land=land,
        steps=tuple(steps),
    )


def check_mission_limits(
    mission: Mission, source: str, *, vehicle_force_max_n: float, tool_force_max_n: float
) -> None:
    """ConfigError when a contact asks for more force than the vehicle can push
    sideways (`vehicle_force_max_n`, N) or the tool may command (`tool_force_max_n`, N),
    or the take-off altitude leaves the wire's range: such a mission cannot finish."""
    if mission.takeoff_altitude_m > WIRE_POSITION_MAX_M:
        raise ConfigError(
            f"'takeoff_altitude_m' in {source} must be within {WIRE_POSITION_MAX_M:.6f} m "
            f"(int32 at 1e-6 m on the wire), got {mission.takeoff_altitude_m}"
        )
    limit = min(vehicle_force_max_n, tool_force_max_n)
    who = "the vehicle's lateral" if vehicle_force_max_n <= tool_force_max_n else "the tool's"
    for i, step in enumerate(mission.steps):
        if isinstance(step, ContactStep) and step.force_n > limit:
            raise ConfigError(
                f"'step[{i}].force_n' in {source} must be <= {limit:.2f} N "
                f"({who} force limit), got {step.force_n}"
            )


def load_mission(path: Path | str | None = None) -> Mission:
    """Read a mission TOML file (None: the default inspection mission)."""
    file = Path(path) if path is not None else DEFAULT_MISSION_PATH
    return mission_from_dict(read_toml(file, "mission file not found"), str(file))

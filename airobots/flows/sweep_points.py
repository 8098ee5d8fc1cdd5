"""The points of a parameter sweep: `--set KEY=V1,V2,...` axes, grid or zip, checked up front.

A key is a dotted vehicle key (`body.mass_kg`, `manipulator.ee_mass_kg`) or
gains key (`position.horizontal_wn_rad_s`); a `vehicle.` or `gains.` prefix
says which when a name could be both (both files have a `manipulator`
table: the vehicle's keys are looked up first, as `flows.flightfiles` does).
Every point's vehicle and gains are built (and so range-checked) before
anything flies, and travel to the workers as the effective TOML text.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import tempfile
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from airobots.control.gains import Gains, load_gains
from airobots.errors import ConfigError
from airobots.models.tomlconfig import to_toml
from airobots.models.vehicle import VehicleParams, load_vehicle, vehicle_to_toml

ROLES = ("vehicle", "gains")
MAX_POINTS = 10_000  # a typo in a range (1:2:1e6) is refused, not queued
Number = int | float


@dataclass(frozen=True)
class Axis:
    """One swept key: its file (`vehicle` or `gains`), its dotted key there, its values."""

    role: str
    key: str
    values: tuple[Number, ...]

    @property
    def name(self) -> str:
        """The key as the user gave it, and as results.csv's column names it."""
        return self.key if self.role == "vehicle" else f"gains.{self.key}"


@dataclass(frozen=True)
class SweepPoint:
    """One point: its index (the row order) and the swept values, by axis name."""

    index: int
    params: tuple[tuple[str, Number], ...]

    def overrides(self, axes: Sequence[Axis], role: str) -> dict[str, Number]:
        """This point's dotted overrides of the `role` file."""
        values = dict(self.params)
        return {a.key: values[a.name] for a in axes if a.role == role}


def _field_type(cls: type, parts: Sequence[str]) -> Any | None:
    """The type of the dotted field `parts` inside dataclass `cls`, or None if it has none."""
    tp: Any = cls
    for part in parts:
        if not (dataclasses.is_dataclass(tp) and isinstance(tp, type)):
            return None
        hints = typing.get_type_hints(tp)
        if part not in hints:
            return None
        tp = hints[part]
    return tp


def resolve_key(key: str) -> tuple[str, str]:
    """(role, dotted key in that file) of a sweep key; ConfigError naming an unknown key."""
    parts = key.split(".")
    roles: Sequence[str] = ROLES
    if parts[0] in ROLES and len(parts) > 1:
        roles, parts = (parts[0],), parts[1:]
    for role in roles:
        tp = _field_type(VehicleParams if role == "vehicle" else Gains, parts)
        if tp is None:
            continue
        if tp not in (int, float):
            raise ConfigError(f"sweep key {key!r} is not a number (a table or a vector)")
        return role, ".".join(parts)
    raise ConfigError(f"unknown sweep key {key!r}: not a vehicle or gains key")


def _number(text: str, key: str) -> Number:
    try:
        value: Number = int(text)
    except ValueError:
        try:
            value = float(text)
        except ValueError:
            raise ConfigError(f"--set {key}: {text!r} is not a number") from None
    if not math.isfinite(value):
        raise ConfigError(f"--set {key}: {text!r} is not a finite number")
    return value


def parse_set(text: str) -> Axis:
    """`KEY=V1,V2,...` or `KEY=START:STOP:COUNT` (COUNT evenly spaced values, ends included)."""
    key, sep, spec_ = text.partition("=")
    key = key.strip()
    if not sep or not key or not spec_.strip():
        raise ConfigError(f"--set expects KEY=V1,V2,... or KEY=START:STOP:COUNT, got {text!r}")
    role, dotted = resolve_key(key)
    spec_ = spec_.strip()
    if ":" in spec_:
        bits = spec_.split(":")
        if len(bits) != 3:
            raise ConfigError(f"--set {key}: a range is START:STOP:COUNT, got {spec_!r}")
        start, stop = float(_number(bits[0], key)), float(_number(bits[1], key))
        count = _number(bits[2], key)
        if not isinstance(count, int) or not 1 <= count <= MAX_POINTS:
            raise ConfigError(
                f"--set {key}: COUNT must be an integer 1..{MAX_POINTS}, got {bits[2]}"
            )
        step = (stop - start) / (count - 1) if count > 1 else 0.0
        values: tuple[Number, ...] = tuple(start + i * step for i in range(count))
    else:
        values = tuple(_number(v.strip(), key) for v in spec_.split(","))
    return Axis(role, dotted, values)


def sweep_points(axes: Sequence[Axis], zip_axes: bool = False) -> list[SweepPoint]:
    """Every point of the sweep: the grid (every combination, the last axis fastest) or, with
    `zip_axes`, the i-th value of every axis together (all axes the same length)."""
    if not axes:
        raise ConfigError("nothing to sweep: give at least one --set KEY=V1,V2,...")
    names = [a.name for a in axes]
    if len(set(names)) != len(names):
        raise ConfigError(f"a key is swept twice: {', '.join(names)}")
    if zip_axes:
        lengths = {len(a.values) for a in axes}
        if len(lengths) != 1:
            counts = ", ".join(f"{a.name}: {len(a.values)}" for a in axes)
            raise ConfigError(f"--zip needs the same number of values on every key ({counts})")
        combos: list[tuple[Number, ...]] = list(zip(*(a.values for a in axes), strict=True))
    else:
        total = math.prod(len(a.values) for a in axes)
        if total > MAX_POINTS:
            raise ConfigError(f"the grid has {total} points, more than {MAX_POINTS}")
        combos = list(itertools.product(*(a.values for a in axes)))
    return [SweepPoint(i, tuple(zip(names, combo, strict=True))) for i, combo in enumerate(combos)]


def _gains_with(base: Gains, overrides: Mapping[str, Number]) -> Gains:
    tables = {f.name: getattr(base, f.name) for f in dataclasses.fields(base)}
    for key, value in overrides.items():
        table, leaf = key.split(".", 1)
        tables[table] = dataclasses.replace(tables[table], **{leaf: value})
    return Gains(**tables)


def _check_gains(text: str) -> None:
    """Range-check gains TOML text with the gains loader (which reads files); errors name
    'the sweep overrides' rather than a temporary file."""
    with tempfile.TemporaryDirectory(prefix="airobots-sweep-") as tmp:
        path = Path(tmp) / "gains.toml"
        path.write_text(text, encoding="utf-8")
        try:
            load_gains(path)
        except ConfigError as err:
            raise ConfigError(str(err).replace(str(path), "the sweep overrides")) from err


@dataclass(frozen=True)
class PointFiles:
    """The effective vehicle and gains files of one point, as TOML text."""

    vehicle_toml: str
    gains_toml: str


def point_files(
    point: SweepPoint,
    axes: Sequence[Axis],
    vehicle: str | Path | None = None,
    gains: str | Path | None = None,
) -> PointFiles:
    """Build and check the point's vehicle (`vehicle` file + overrides) and gains; a value
    out of range is a ConfigError naming the point and the key."""
    where = ", ".join(f"{k}={v:g}" for k, v in point.params)
    try:
        params = load_vehicle(vehicle, point.overrides(axes, "vehicle"))
        gains_text = to_toml(_gains_with(load_gains(gains), point.overrides(axes, "gains")))
        _check_gains(gains_text)
    except ConfigError as err:
        raise ConfigError(f"sweep point {point.index} ({where}): {err}") from err
    return PointFiles(vehicle_to_toml(params), gains_text)

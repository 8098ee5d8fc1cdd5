"""Scene files: the world the simulator builds, as pure data.

Default: `airobots/data/scene/arena.toml`, an indoor arena with a mockup
wall ahead of the start. A user file is merged over it key by key (tables
merge; an array of tables such as `[[box]]` replaces the default's whole
list), with the same rules as the vehicle file: an unknown key names itself
(`unknown key 'box[0].colour' in my_scene.toml`).

Conventions: positions in the world frame NED (floor at z = 0, so a box
standing on the floor has `center z = -height/2`); sizes are full edge
lengths; mesh, URDF and PNG texture paths are relative to the scene file
and resolved to absolute paths on loading. A texture is either "" (plain
`rgba`), a name (a texture the camera layer generates, e.g. "checker"), or a
`.png` path. Contact stiffness 0 means rigid (the engine's default).
`box = []` in a user file removes the default's boxes (the mockup wall).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from airobots.errors import ConfigError
from airobots.models.tomlconfig import Invalid, build, layer, read_toml, spec, to_toml

DEFAULT_SCENE_FILE = "arena.toml"
MESH_SUFFIXES = (".obj", ".stl")


@dataclass(frozen=True, slots=True)
class FloorParams:
    """The floor: an infinite plane at z = 0 NED."""

    friction: float = spec("Coulomb coefficient", ge=0.0, default=0.9)
    restitution: float = spec("coefficient of restitution", ge=0.0, le=1.0, default=0.0)
    stiffness_n_m: float = spec("N/m, contact stiffness; 0 = rigid", ge=0.0, default=0.0)
    damping_n_s_m: float = spec("N s/m, contact damping", ge=0.0, default=0.0)
    texture: str = spec("texture name or .png path", default="checker")
    rgba: tuple[float, float, float, float] = spec(
        "colour [r, g, b, a], 0..1", ge=0.0, le=1.0, default=(0.6, 0.6, 0.6, 1.0)
    )


@dataclass(frozen=True, slots=True)
class ArenaParams:
    """An indoor arena: a rectangle of walls standing on the floor."""

    walls: bool = spec("true: build the four walls", default=True)
    size_m: tuple[float, float, float] = spec(
        "m, inner [north, east, height]", gt=0.0, default=(10.0, 8.0, 4.0)
    )
    center_ne_m: tuple[float, float] = spec(
        "m, centre of the floor area [north, east]", wire=True, default=(0.0, 0.0)
    )
    wall_thickness_m: float = spec("m", gt=0.0, default=0.2)
    friction: float = spec("Coulomb coefficient of the walls", ge=0.0, default=0.6)
    restitution: float = spec("coefficient of restitution", ge=0.0, le=1.0, default=0.0)
    stiffness_n_m: float = spec("N/m, contact stiffness; 0 = rigid", ge=0.0, default=0.0)
    damping_n_s_m: float = spec("N s/m, contact damping", ge=0.0, default=0.0)
    texture: str = spec("texture name or .png path", default="wall")
    rgba: tuple[float, float, float, float] = spec(
        "colour [r, g, b, a], 0..1", ge=0.0, le=1.0, default=(0.85, 0.85, 0.8, 1.0)
    )


@dataclass(frozen=True, slots=True)
class BoxSpec:
    """A static box."""

    size_m: tuple[float, float, float] = spec("m, full edge lengths [x, y, z] before yaw", gt=0.0)
    center_ned_m: tuple[float, float, float] = spec("m, centre, NED world", wire=True)
    name: str = spec("unique name; default box<i>", default="")
    yaw_rad: float = spec("rad, rotation about the world z axis (NED)", default=0.0)
    friction: float = spec("Coulomb coefficient", ge=0.0, default=0.6)
    restitution: float = spec("coefficient of restitution", ge=0.0, le=1.0, default=0.0)
    stiffness_n_m: float = spec("N/m, contact stiffness; 0 = rigid", ge=0.0, default=0.0)
    damping_n_s_m: float = spec("N s/m, contact damping", ge=0.0, default=0.0)
    texture: str = spec("texture name or .png path", default="")
    rgba: tuple[float, float, float, float] = spec(
        "colour [r, g, b, a], 0..1", ge=0.0, le=1.0, default=(0.7, 0.7, 0.7, 1.0)
    )

    @property
    def half_extents_m(self) -> tuple[float, float, float]:
        """Half edge lengths, m (PyBullet's box convention)."""
        x, y, z = self.size_m
        return (x / 2.0, y / 2.0, z / 2.0)


@dataclass(frozen=True, slots=True)
class MeshSpec:
    """A static OBJ or STL mesh."""

    path: str = spec("OBJ/STL file, relative to the scene file")
    position_ned_m: tuple[float, float, float] = spec("m, mesh origin, NED world", wire=True)
    name: str = spec("unique name; default mesh<i>", default="")
    rpy_rad: tuple[float, float, float] = spec(
        "rad, [roll, pitch, yaw] ZYX in NED", default=(0.0, 0.0, 0.0)
    )
    scale: tuple[float, float, float] = spec(
        "mesh units to m per axis", gt=0.0, default=(1.0, 1.0, 1.0)
    )
    friction: float = spec("Coulomb coefficient", ge=0.0, default=0.6)
    restitution: float = spec("coefficient of restitution", ge=0.0, le=1.0, default=0.0)
    stiffness_n_m: float = spec("N/m, contact stiffness; 0 = rigid", ge=0.0, default=0.0)
    damping_n_s_m: float = spec("N s/m, contact damping", ge=0.0, default=0.0)
    texture: str = spec("texture name or .png path", default="")
    rgba: tuple[float, float, float, float] = spec(
        "colour [r, g, b, a], 0..1", ge=0.0, le=1.0, default=(0.7, 0.7, 0.7, 1.0)
    )

    def __post_init__(self) -> None:
        if Path(self.path).suffix.lower() not in MESH_SUFFIXES:
            raise Invalid("path", "must be an .obj or .stl file")


@dataclass(frozen=True, slots=True)
class UrdfSpec:
    """A URDF model (static when `fixed_base`)."""

    path: str = spec("URDF file, relative to the scene file")
    position_ned_m: tuple[float, float, float] = spec("m, base origin, NED world")
    name: str = spec("unique name; default urdf<i>", default="")
    rpy_rad: tuple[float, float, float] = spec(
        "rad, [roll, pitch, yaw] ZYX in NED", default=(0.0, 0.0, 0.0)
    )
    scale: float = spec("global scaling", gt=0.0, default=1.0)
    fixed_base: bool = spec("true: the base does not move", default=True)
    restitution: float = spec("coefficient of restitution", ge=0.0, le=1.0, default=0.0)
    stiffness_n_m: float = spec("N/m, contact stiffness; 0 = the URDF's own", ge=0.0, default=0.0)
    damping_n_s_m: float = spec("N s/m, contact damping", ge=0.0, default=0.0)

    def __post_init__(self) -> None:
        if Path(self.path).suffix.lower() != ".urdf":
            raise Invalid("path", "must be a .urdf file")


@dataclass(frozen=True, slots=True)
class Scene:
    """Everything the simulator builds around the vehicle."""

    floor: FloorParams
    arena: ArenaParams
    gravity_m_s2: float = spec("m/s^2, along +z NED", ge=0.0, default=9.81)
    box: tuple[BoxSpec, ...] = spec("static boxes", default=())
    mesh: tuple[MeshSpec, ...] = spec("static meshes", default=())
    urdf: tuple[UrdfSpec, ...] = spec("URDF models", default=())

    def find(self, name: str) -> BoxSpec | MeshSpec | UrdfSpec:
        """The object called `name`; ConfigError if there is none."""
        objects: tuple[BoxSpec | MeshSpec | UrdfSpec, ...] = (*self.box, *self.mesh, *self.urdf)
        for obj in objects:
            if obj.name == name:
                return obj
        raise ConfigError(f"scene has no object named {name!r}")


def arena_wall_boxes(arena: ArenaParams) -> tuple[BoxSpec, ...]:
    """The arena's four walls as boxes (none if `walls` is false), named
    `arena_north`, `arena_south`, `arena_east`, `arena_west`; the north and
    south walls span the corners."""
    if not arena.walls:
        return ()
    lx, ly, h = arena.size_m
    cx, cy = arena.center_ne_m
    t = arena.wall_thickness_m
    common: dict[str, Any] = {
        "yaw_rad": 0.0,
        "friction": arena.friction,
        "restitution": arena.restitution,
        "stiffness_n_m": arena.stiffness_n_m,
        "damping_n_s_m": arena.damping_n_s_m,
        "texture": arena.texture,
        "rgba": arena.rgba,
    }
    walls = (
        ("arena_north", (t, ly + 2 * t, h), (cx + (lx + t) / 2, cy, -h / 2)),
        ("arena_south", (t, ly + 2 * t, h), (cx - (lx + t) / 2, cy, -h / 2)),
        ("arena_east", (lx, t, h), (cx, cy + (ly + t) / 2, -h / 2)),
        ("arena_west", (lx, t, h), (cx, cy - (ly + t) / 2, -h / 2)),
    )
    return tuple(
        BoxSpec(size_m=size, center_ned_m=centre, name=name, **common)
        for name, size, centre in walls
    )


def _is_png(texture: str) -> bool:
    return texture.lower().endswith(".png")


def _resolve(path: str, base: Path, key: str, source: str) -> str:
    full = (base / path).resolve()
    if not full.is_file():
        raise ConfigError(f"'{key}' in {source}: no such file {full}")
    return str(full)


def _finish(scene: Scene, base: Path, source: str) -> Scene:
    """Default names, unique names, paths resolved against the scene file's folder."""
    names: set[str] = set()

    def fix(obj: Any, kind: str, i: int) -> Any:
        changes: dict[str, Any] = {}
        name = obj.name or f"{kind}{i}"
        if name in names:
            raise ConfigError(f"'{kind}[{i}].name' in {source}: duplicate name {name!r}")
        names.add(name)
        changes["name"] = name
        if hasattr(obj, "path"):
            changes["path"] = _resolve(obj.path, base, f"{kind}[{i}].path", source)
        if getattr(obj, "texture", "") and _is_png(obj.texture):
            changes["texture"] = _resolve(obj.texture, base, f"{kind}[{i}].texture", source)
        return dataclasses.replace(obj, **changes)

    boxes = tuple(fix(b, "box", i) for i, b in enumerate(scene.box))
    meshes = tuple(fix(m, "mesh", i) for i, m in enumerate(scene.mesh))
    urdfs = tuple(fix(u, "urdf", i) for i, u in enumerate(scene.urdf))
    floor, arena = scene.floor, scene.arena
    if _is_png(floor.texture):
        floor = dataclasses.replace(
            floor, texture=_resolve(floor.texture, base, "floor.texture", source)
        )
    if _is_png(arena.texture):
        arena = dataclasses.replace(
            arena, texture=_resolve(arena.texture, base, "arena.texture", source)
        )
    return dataclasses.replace(scene, box=boxes, mesh=meshes, urdf=urdfs, floor=floor, arena=arena)


def default_scene_path() -> Path:
    """Path of the shipped default scene file."""
    res = resources.files("airobots") / "data" / "scene" / DEFAULT_SCENE_FILE
    return Path(str(res))


def load_scene(path: Path | str | None = None, overrides: Mapping[str, Any] | None = None) -> Scene:
    """Load a scene: the shipped default, then `path` over it, then `overrides`
    (dotted keys or nested tables). Raises ConfigError naming the bad key."""
    default_path = default_scene_path()
    data, source = layer(read_toml(default_path), "the default scene file", path, overrides)
    # user paths are relative to the user's file; the default lists no files
    base = Path(path).resolve().parent if path is not None else default_path.parent
    return _finish(build(Scene, data, source), base, source)


def scene_to_toml(scene: Scene) -> str:
    """The effective scene file (absolute paths); `load_scene` reads it back equal."""
    return to_toml(scene, header="airobots scene file (effective)")

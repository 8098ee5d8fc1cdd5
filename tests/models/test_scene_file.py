"""Scene files: the default arena, user files, paths, and errors naming the key."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from airobots.errors import ConfigError
from airobots.models.scene import (
    BoxSpec,
    arena_wall_boxes,
    default_scene_path,
    load_scene,
    scene_to_toml,
)


def _write(tmp_path: Path, text: str, name: str = "my_scene.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_default_arena_and_mockup_wall() -> None:
    scene = load_scene()
    assert default_scene_path().is_file()
    assert scene.gravity_m_s2 == 9.81
    assert scene.arena.size_m == (10.0, 8.0, 4.0)
    wall = scene.find("mockup_wall")
    assert isinstance(wall, BoxSpec)
    assert wall.size_m == (0.1, 2.0, 2.5)
    # the south face is ~3 m north of the start, and the wall stands on the floor
    south_face_x = wall.center_ned_m[0] - wall.half_extents_m[0]
    assert math.isclose(south_face_x, 3.0)
    assert math.isclose(wall.center_ned_m[2] + wall.half_extents_m[2], 0.0)
    with pytest.raises(ConfigError, match="no object named 'nope'"):
        scene.find("nope")


def test_arena_walls_enclose_the_floor() -> None:
    arena = load_scene().arena
    walls = {b.name: b for b in arena_wall_boxes(arena)}
    assert set(walls) == {"arena_north", "arena_south", "arena_east", "arena_west"}
    lx, ly, h = arena.size_m
    north = walls["arena_north"]
    assert math.isclose(north.center_ned_m[0] - north.half_extents_m[0], lx / 2)
    east = walls["arena_east"]
    assert math.isclose(east.center_ned_m[1] - east.half_extents_m[1], ly / 2)
    west = walls["arena_west"]
    assert math.isclose(west.center_ned_m[1] + west.half_extents_m[1], -ly / 2)
    assert all(math.isclose(b.center_ned_m[2], -h / 2) for b in walls.values())
    no_walls = load_scene(overrides={"arena.walls": False}).arena
    assert arena_wall_boxes(no_walls) == ()


def test_user_file_with_boxes_meshes_urdf_and_textures(tmp_path: Path) -> None:
    (tmp_path / "assets").mkdir()
    (tmp_path / "assets" / "pipe.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    (tmp_path / "assets" / "rig.urdf").write_text("<robot name='rig'><link name='b'/></robot>")
    (tmp_path / "tex.png").write_bytes(b"\x89PNG\r\n\x1a\n")
    path = _write(
        tmp_path,
        """
gravity_m_s2 = 3.71
[floor]
texture = "tex.png"
[[box]]
size_m = [1, 1, 1]
center_ned_m = [2, 0, -0.5]
[[box]]
name = "ramp"
size_m = [2, 1, 0.2]
center_ned_m = [0, 2, -0.1]
yaw_rad = 0.5
friction = 0.2
[[mesh]]
path = "assets/pipe.obj"
position_ned_m = [1, 1, -1]
scale = [0.01, 0.01, 0.01]
[[urdf]]
path = "assets/rig.urdf"
position_ned_m = [0, -2, 0]
fixed_base = false
""",
    )
    scene = load_scene(path)
    assert scene.gravity_m_s2 == 3.71
    assert [b.name for b in scene.box] == ["box0", "ramp"]  # replaces the default list
    assert scene.box[1].yaw_rad == 0.5 and scene.box[1].friction == 0.2
    assert scene.box[0].friction == 0.6  # a field default
    assert scene.mesh[0].path == str((tmp_path / "assets" / "pipe.obj").resolve())
    assert scene.mesh[0].name == "mesh0"
    assert scene.urdf[0].path == str((tmp_path / "assets" / "rig.urdf").resolve())
    assert scene.urdf[0].fixed_base is False
    assert scene.floor.texture == str((tmp_path / "tex.png").resolve())
    assert scene.arena == load_scene().arena  # untouched tables come from the default
    again = load_scene(_write(tmp_path, scene_to_toml(scene), "effective.toml"))
    assert again == scene


def test_empty_box_list_removes_the_mockup_wall(tmp_path: Path) -> None:
    assert load_scene(_write(tmp_path, "box = []\n")).box == ()


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("gravity = 9.81\n", r"unknown key 'gravity' in .*my_scene\.toml"),
        ("[floors]\nfriction = 1\n", r"unknown table 'floors'"),
        (
            "[[box]]\nsize_m = [1, 1, 1]\ncenter_ned_m = [0, 0, 0]\ncolour = 'red'\n",
            r"unknown key 'box\[0\]\.colour'",
        ),
        (
            "[[box]]\nsize_m = [1, 1]\ncenter_ned_m = [0, 0, 0]\n",
            r"'box\[0\]\.size_m' .* 3 elements",
        ),
        ("[[box]]\nsize_m = [1, -1, 1]\ncenter_ned_m = [0, 0, 0]\n", r"'box\[0\]\.size_m\[1\]'"),
        ("[[box]]\nsize_m = [1, 1, 1]\n", r"missing key 'box\[0\]\.center_ned_m'"),
        (
            "[[box]]\nname='a'\nsize_m=[1,1,1]\ncenter_ned_m=[0,0,0]\n"
            "[[box]]\nname='a'\nsize_m=[1,1,1]\ncenter_ned_m=[0,0,0]\n",
            r"duplicate name 'a'",
        ),
        ("[floor]\nfriction = -0.1\n", r"'floor\.friction' .* >= 0"),
        ("[floor]\ntexture = 'missing.png'\n", r"'floor\.texture' .* no such file"),
        ("[[mesh]]\npath = 'a.ply'\nposition_ned_m = [0, 0, 0]\n", r"'mesh\[0\]\.path' .* \.obj"),
        ("[[mesh]]\npath = 'a.obj'\nposition_ned_m = [0, 0, 0]\n", r"'mesh\[0\]\.path' .* no such"),
        ("[[urdf]]\npath = 'a.sdf'\nposition_ned_m = [0, 0, 0]\n", r"'urdf\[0\]\.path' .* \.urdf"),
        ("[arena]\nsize_m = [10, 8]\n", r"'arena\.size_m' .* 3 elements"),
        ("box = 3\n", r"'box' .* must be an array"),
        ("gravity_m_s2 = 'low'\n", r"'gravity_m_s2' .* must be a number"),
    ],
)
def test_bad_scene_files_name_the_key(tmp_path: Path, text: str, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        load_scene(_write(tmp_path, text))


def test_missing_scene_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no such file"):
        load_scene(tmp_path / "nope.toml")

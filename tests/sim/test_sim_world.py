"""Scenes in PyBullet: arena walls, boxes, meshes and URDFs where the scene file puts them."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from sim_helpers import make_sim

from airobots.models import frames


def _pose_ned(sim, body: int) -> tuple[tuple[float, float, float], float]:  # type: ignore[no-untyped-def]
    pos, quat = sim.client.getBasePositionAndOrientation(body)
    return frames.nwu_to_ned(pos).tolist(), frames.attitude_ned_from_nwu_quat(quat)[2]


def test_default_arena_has_walls_and_the_mockup_wall() -> None:
    sim = make_sim()
    try:
        ids = sim.scene_body_ids
        assert {
            "floor",
            "wall_north",
            "wall_south",
            "wall_east",
            "wall_west",
            "mockup_wall",
        } <= set(ids)
        north, _ = _pose_ned(sim, ids["wall_north"])
        assert north == pytest.approx([5.1, 0.0, -2.0])  # inner 10 m, 0.2 m thick, 4 m tall
        mockup, _ = _pose_ned(sim, ids["mockup_wall"])
        assert mockup == pytest.approx([3.05, 0.0, -1.25])
        lo, _ = sim.client.getAABB(ids["mockup_wall"])
        assert frames.nwu_to_ned(lo)[0] == pytest.approx(3.0, abs=1e-6)  # south face 3 m north
    finally:
        sim.close()


def test_box_yaw_mesh_and_urdf_are_placed_in_ned(tmp_path: Path) -> None:
    (tmp_path / "cube.obj").write_text(
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n"
        "f 1 2 3 4\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n"
    )
    (tmp_path / "post.urdf").write_text(
        '<robot name="post"><link name="base"><inertial><mass value="0"/>'
        '<inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/></inertial>'
        '<collision><geometry><box size="0.2 0.2 1"/></geometry></collision></link></robot>'
    )
    scene = {
        "arena.walls": False,
        "box": [
            {
                "name": "turned",
                "size_m": [2.0, 0.2, 1.0],
                "center_ned_m": [1.0, 2.0, -0.5],
                "yaw_rad": math.pi / 2,
            }
        ],
        "mesh": [
            {
                "name": "cube",
                "path": str(tmp_path / "cube.obj"),
                "position_ned_m": [-2.0, 0.0, -1.0],
                "scale": [0.5, 0.5, 0.5],
            }
        ],
        "urdf": [
            {
                "name": "post",
                "path": str(tmp_path / "post.urdf"),
                "position_ned_m": [0.0, -3.0, -0.5],
            }
        ],
    }
    sim = make_sim(scene=scene)
    try:
        ids = sim.scene_body_ids
        assert "wall_north" not in ids
        pos, yaw = _pose_ned(sim, ids["turned"])
        assert pos == pytest.approx([1.0, 2.0, -0.5]) and yaw == pytest.approx(math.pi / 2)
        lo, hi = sim.client.getAABB(ids["turned"])
        # turned 90 deg: its 2 m length now runs east-west
        assert hi[1] - lo[1] == pytest.approx(2.0, abs=0.01)
        assert hi[0] - lo[0] == pytest.approx(0.2, abs=0.01)
        lo, hi = sim.client.getAABB(ids["cube"])
        assert frames.nwu_to_ned(lo)[0] == pytest.approx(-2.0, abs=0.01)
        assert hi[2] - lo[2] == pytest.approx(0.5, abs=0.01)
        pos, _ = _pose_ned(sim, ids["post"])
        assert pos == pytest.approx([0.0, -3.0, -0.5])
    finally:
        sim.close()

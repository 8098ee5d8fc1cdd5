"""The static world of a scene file in PyBullet: floor, arena walls, boxes, meshes, URDFs.

Scene coordinates are NED (floor at z = 0, z down); PyBullet's world is NWU,
so every position goes through `airobots.models.frames`. Orientations are
ZYX roll/pitch/yaw in NED, turned into the NWU quaternion of the object's
own frame; mesh and URDF files are read in their own z-up axes, as PyBullet
reads them. Paths were resolved by `load_scene`.

`build_scene` returns name -> body id: `floor`, `wall_north`, `wall_south`,
`wall_east`, `wall_west` and every named box, mesh and URDF (the camera
layer textures them by name).
"""

from __future__ import annotations

from typing import Protocol

import pybullet as pb
from pybullet_utils.bullet_client import BulletClient

from airobots.errors import SimError
from airobots.models import frames
from airobots.models.scene import ArenaParams, Scene
from airobots.sim.textures import apply_texture, box_visual_shape

Vec3 = tuple[float, float, float]
Rgba = tuple[float, float, float, float]
FLOOR_HALF_SIZE_M = 50.0  # visual extent of the (infinite) floor plane
# Static objects as Bullet rigid bodies, not zero-link multibodies: a multibody, even
# a fixed one, is stepped through the articulated-body pipeline every physics step,
# which cost the default arena 1.2 us a physics step: 6 us of the ~90 us an in-process
# hover period took.
STATIC = {"useMaximalCoordinates": True}


class _Contact(Protocol):
    @property
    def restitution(self) -> float: ...
    @property
    def stiffness_n_m(self) -> float: ...
    @property
    def damping_n_s_m(self) -> float: ...


def _nwu(v: Vec3) -> Vec3:
    p = frames.ned_to_nwu(v)
    return (float(p[0]), float(p[1]), float(p[2]))


def _set_contact(client: BulletClient, body: int, obj: _Contact, friction: float | None) -> None:
    """Friction, restitution and, when a stiffness is given, compliant contact."""
    kw: dict[str, float] = {"restitution": obj.restitution}
    if friction is not None:
        kw["lateralFriction"] = friction
    if obj.stiffness_n_m > 0.0:
        kw["contactStiffness"] = obj.stiffness_n_m
        kw["contactDamping"] = obj.damping_n_s_m
    client.changeDynamics(body, -1, **kw)


def add_box(
    client: BulletClient,
    size_m: Vec3,
    center_ned_m: Vec3,
    yaw_rad: float = 0.0,
    rgba: Rgba = (0.7, 0.7, 0.7, 1.0),
    texture: str = "",
) -> int:
    """A static box (full edge lengths, m) centred at a NED point, turned by a NED yaw; body id.
    `texture`: "" (plain rgba), a generated texture name or a .png path (airobots.sim.textures)."""
    half = [0.5 * float(s) for s in size_m]
    col = client.createCollisionShape(pb.GEOM_BOX, halfExtents=half)
    vis = box_visual_shape(client, half, rgba, texture)
    body = int(
        client.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=col,
            baseVisualShapeIndex=vis,
            basePosition=_nwu(center_ned_m),
            baseOrientation=frames.nwu_quat_from_attitude_ned(0.0, 0.0, yaw_rad),
            **STATIC,
        )
    )
    apply_texture(client, body, texture, rgba)
    return body


def arena_walls(arena: ArenaParams) -> dict[str, tuple[Vec3, Vec3]]:
    """Wall name -> (size_m, center_ned_m) of the four arena walls around the inner rectangle."""
    n, e, h = arena.size_m
    cn, ce = arena.center_ne_m
    t = arena.wall_thickness_m
    z = -h / 2.0
    return {
        "wall_north": ((t, e + 2 * t, h), (cn + n / 2 + t / 2, ce, z)),
        "wall_south": ((t, e + 2 * t, h), (cn - n / 2 - t / 2, ce, z)),
        "wall_east": ((n, t, h), (cn, ce + e / 2 + t / 2, z)),
        "wall_west": ((n, t, h), (cn, ce - e / 2 - t / 2, z)),
    }


def build_scene(client: BulletClient, scene: Scene) -> dict[str, int]:
    """Create every static object of `scene`; returns name -> body id."""
    ids: dict[str, int] = {}
    plane = client.createCollisionShape(pb.GEOM_PLANE)
    plane_vis = box_visual_shape(
        client,
        [FLOOR_HALF_SIZE_M, FLOOR_HALF_SIZE_M, 0.001],
        scene.floor.rgba,
        scene.floor.texture,
        frame_position_m=[0.0, 0.0, -0.001],
    )
    ids["floor"] = int(client.createMultiBody(0.0, plane, plane_vis, [0.0, 0.0, 0.0], **STATIC))
    apply_texture(client, ids["floor"], scene.floor.texture, scene.floor.rgba)
    _set_contact(client, ids["floor"], scene.floor, scene.floor.friction)
    arena = scene.arena
    if arena.walls:
        for name, (size, center) in arena_walls(arena).items():
            ids[name] = add_box(client, size, center, 0.0, arena.rgba, arena.texture)
            _set_contact(client, ids[name], arena, arena.friction)
    for box in scene.box:
        body = add_box(client, box.size_m, box.center_ned_m, box.yaw_rad, box.rgba, box.texture)
        _set_contact(client, body, box, box.friction)
        ids[box.name] = body
    for mesh in scene.mesh:
        col = client.createCollisionShape(
            pb.GEOM_MESH,
            fileName=mesh.path,
            meshScale=list(mesh.scale),
            flags=pb.GEOM_FORCE_CONCAVE_TRIMESH,
        )
        vis = client.createVisualShape(
            pb.GEOM_MESH, fileName=mesh.path, meshScale=list(mesh.scale), rgbaColor=list(mesh.rgba)
        )
        if col < 0:
            raise SimError(f"PyBullet cannot load the mesh {mesh.path}")
        body = int(
            client.createMultiBody(
                0.0,
                col,
                vis,
                _nwu(mesh.position_ned_m),
                frames.nwu_quat_from_attitude_ned(*mesh.rpy_rad),
                **STATIC,
            )
        )
        _set_contact(client, body, mesh, mesh.friction)
        apply_texture(client, body, mesh.texture)
        ids[mesh.name] = body
    for urdf in scene.urdf:
        try:
            body = int(
                client.loadURDF(
                    urdf.path,
                    basePosition=_nwu(urdf.position_ned_m),
                    baseOrientation=frames.nwu_quat_from_attitude_ned(*urdf.rpy_rad),
                    useFixedBase=urdf.fixed_base,
                    globalScaling=urdf.scale,
                )
            )
        except pb.error as err:
            raise SimError(f"PyBullet cannot load the URDF {urdf.path}: {err}") from err
        _set_contact(client, body, urdf, None)
        ids[urdf.name] = body
    return ids

"""Cameras: intrinsics, mounting poses, stereo disparity, rates, renderers, textured scene."""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import pybullet as pb
import pytest
from numpy.typing import NDArray
from pybullet_utils.bullet_client import BulletClient

from airobots.codecs import Button
from airobots.errors import SimError
from airobots.models import frames
from airobots.models.scene import load_scene
from airobots.models.vehicle import load_vehicle
from airobots.sim import Simulator
from airobots.sim.cameras import (
    CameraId,
    CameraRig,
    Intrinsics,
    operator_pose,
    render_view,
    stereo_poses,
)
from airobots.sim.render_backend import probe_egl, select_backend

VEHICLE = load_vehicle()
CAMS = VEHICLE.cameras
RED = (0.9, 0.05, 0.05, 1.0)


def red_mask(rgba: NDArray[np.uint8]) -> NDArray[np.bool_]:
    r, g, b = (rgba[..., k].astype(int) for k in range(3))
    return (r > 100) & (g < 60) & (b < 60)


def centroid(mask: NDArray[np.bool_]) -> tuple[float, float]:
    """Centre of a mask in pixel coordinates (pixel (i, j) covers [i, i+1), centre at +0.5)."""
    rows, cols = np.nonzero(mask)
    assert rows.size > 0, "the target is not in the image"
    return float(cols.mean()) + 0.5, float(rows.mean()) + 0.5


@pytest.fixture
def empty_world() -> BulletClient:
    client = BulletClient(connection_mode=pb.DIRECT)
    yield client
    client.disconnect()


def vehicle_stand_in(
    client: BulletClient, pos_nwu: tuple[float, float, float], quat: tuple[float, ...]
) -> int:
    """An invisible body whose base pose the rig reads as the vehicle's."""
    return int(client.createMultiBody(0.0, -1, -1, pos_nwu, quat))


def red_square(
    client: BulletClient, centre_nwu: np.ndarray, quat: tuple[float, ...], side_m: float
) -> None:
    """A thin red square facing along its local x axis."""
    vis = client.createVisualShape(
        pb.GEOM_BOX, halfExtents=[0.0005, side_m / 2, side_m / 2], rgbaColor=list(RED)
    )
    client.createMultiBody(0.0, -1, vis, [float(c) for c in centre_nwu], quat)


# -- intrinsics -------------------------------------------------------------------------------


def test_intrinsics_match_the_vehicle_file() -> None:
    rig = CameraRig(CAMS)
    s = CAMS.stereo
    k = rig.intrinsics[CameraId.LEFT]
    assert (k.width_px, k.height_px) == (s.width_px, s.height_px)
    assert k.focal_px == pytest.approx(s.focal_px)
    assert k.focal_px == pytest.approx(0.5 * s.height_px / math.tan(math.radians(s.fov_deg / 2)))
    assert (k.cx_px, k.cy_px) == (s.width_px / 2, s.height_px / 2)
    assert rig.intrinsics[CameraId.RIGHT] == k
    op = rig.intrinsics[CameraId.OPERATOR]
    assert (op.width_px, op.height_px) == (CAMS.operator.width_px, CAMS.operator.height_px)


def test_projection_matrix_is_pybullets_for_a_centred_principal_point() -> None:
    k = Intrinsics.from_vertical_fov(320, 240, 60.0, 0.05, 30.0)
    expected = pb.computeProjectionMatrixFOV(60.0, 320 / 240, 0.05, 30.0)
    assert k.projection_matrix() == pytest.approx(expected, rel=1e-6, abs=1e-9)


def test_an_off_centre_principal_point_moves_the_image() -> None:
    # the matrix maps a point on the optical axis to (cx, cy), wherever that is
    k = Intrinsics(320, 240, 200.0, 150.0, 100.0, 0.1, 10.0)
    p = np.array(k.projection_matrix()).reshape(4, 4).T  # column-major -> row-major
    clip = p @ np.array([0.0, 0.0, -2.0, 1.0])  # eye coordinates look along -z
    ndc = clip[:3] / clip[3]
    u, v = (ndc[0] + 1) / 2 * 320, (1 - ndc[1]) / 2 * 240
    assert (u, v) == pytest.approx((150.0, 100.0))


# -- mounting poses (closed forms) -----------------------------------------------------------


def test_stereo_pair_mounting_at_rest_and_yawed() -> None:
    s = CAMS.stereo
    mx, my, mz = s.mount_frd_m
    b = s.baseline_m
    left, right = stereo_poses(CAMS, (1.0, 2.0, 3.0), (0.0, 0.0, 0.0, 1.0))
    # FRD (x, y, z) on a level vehicle facing north is NWU (x, -y, -z)
    assert left.eye_nwu_m == pytest.approx((1.0 + mx, 2.0 - (my - b / 2), 3.0 - mz))
    assert right.eye_nwu_m == pytest.approx((1.0 + mx, 2.0 - (my + b / 2), 3.0 - mz))
    assert left.forward_nwu == pytest.approx((1.0, 0.0, 0.0))
    assert left.down_nwu == pytest.approx((0.0, 0.0, -1.0))
    # yaw +90 deg NED: facing east (NWU -y); the left camera is then to the north
    quat = frames.nwu_quat_from_attitude_ned(0.0, 0.0, math.pi / 2)
    left, right = stereo_poses(CAMS, (0.0, 0.0, 0.0), quat)
    assert left.forward_nwu == pytest.approx((0.0, -1.0, 0.0), abs=1e-12)
    assert left.eye_nwu_m[0] - right.eye_nwu_m[0] == pytest.approx(b)


def test_operator_modes() -> None:
    front = operator_pose(CAMS, "front", (0.0, 0.0, 0.25), (0.0, 0.0, 0.0, 1.0))
    left, right = stereo_poses(CAMS, (0.0, 0.0, 0.25), (0.0, 0.0, 0.0, 1.0))
    assert front.eye_nwu_m == pytest.approx(
        tuple((a + c) / 2 for a, c in zip(left.eye_nwu_m, right.eye_nwu_m, strict=True))
    )
    amb = operator_pose(CAMS, "ambient", (1.0, 1.0, 0.25), (0.0, 0.0, 0.0, 1.0))
    assert amb.eye_nwu_m == pytest.approx(
        tuple(frames.ned_to_nwu(CAMS.operator.ambient_position_ned_m))
    )
    # the ambient camera keeps the vehicle on its optical axis
    cam = amb.to_camera((1.0, 1.0, 0.25))
    assert cam[:2] == pytest.approx((0.0, 0.0), abs=1e-9) and cam[2] > 0
    # chase: behind and above, along the heading only; looking at the vehicle
    quat = frames.nwu_quat_from_attitude_ned(0.3, 0.0, math.pi / 2)  # rolled and facing east
    chase = operator_pose(CAMS, "chase", (0.0, 0.0, 1.0), quat)
    bx, _, bz = CAMS.operator.chase_offset_frd_m
    assert chase.eye_nwu_m == pytest.approx((0.0, bx * -1.0, 1.0 - bz), abs=1e-9)
    assert chase.to_camera((0.0, 0.0, 1.0))[:2] == pytest.approx((0.0, 0.0), abs=1e-9)
    with pytest.raises(SimError, match="front, ambient, chase"):
        operator_pose(CAMS, "top", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))


def test_rates_are_fractions_of_the_control_loop() -> None:
    rig = CameraRig(CAMS)
    counts = {cam: sum(cam in rig.due(k) for k in range(1, 101)) for cam in CameraId}
    assert counts[CameraId.LEFT] == counts[CameraId.RIGHT] == CAMS.stereo.rate_hz
    assert counts[CameraId.OPERATOR] == CAMS.operator.rate_hz
    assert rig.due(5) == ((CameraId.LEFT, CameraId.RIGHT) if CAMS.stereo.rate_hz == 20 else ())


def test_buttons_switch_the_operator_view() -> None:
    rig = CameraRig(
        dataclasses.replace(CAMS, operator=dataclasses.replace(CAMS.operator, mode="chase"))
    )
    assert rig.operator_mode == "chase"
    assert rig.on_button(Button.AMBIENT_CAMERA) == "operator camera: ambient view"
    assert rig.on_button(Button.AMBIENT_CAMERA) is None  # already there
    assert rig.on_button(Button.DROP_WAYPOINT) is None
    assert rig.on_button(Button.FRONT_CAMERA) == "operator camera: front view"
    assert rig.operator_mode == "front"


# -- stereo geometry, rendered -----------------------------------------------------------------


@pytest.mark.parametrize(
    ("depth_m", "roll", "pitch", "yaw"),
    [(1.0, 0.0, 0.0, 0.0), (2.5, 0.0, 0.0, 0.0), (4.0, 0.0, 0.0, 0.0), (2.0, 0.2, -0.1, 0.8)],
)
def test_disparity_is_f_b_over_z(
    empty_world: BulletClient, depth_m: float, roll: float, pitch: float, yaw: float
) -> None:
    quat = frames.nwu_quat_from_attitude_ned(roll, pitch, yaw)
    base = (0.3, -0.2, 1.0)
    body = vehicle_stand_in(empty_world, base, quat)
    left, right = stereo_poses(CAMS, base, quat)
    mid = (np.asarray(left.eye_nwu_m) + np.asarray(right.eye_nwu_m)) / 2
    target = mid + depth_m * np.asarray(left.forward_nwu)
    side = 0.1 * depth_m  # keeps the square a few dozen pixels wide at every depth
    red_square(empty_world, target, quat, side)
    rig = CameraRig(CAMS)
    shots = {
        f.camera: f.rgba
        for f in rig.render(empty_world._client, body, 0, [CameraId.LEFT, CameraId.RIGHT])
    }
    k = rig.intrinsics[CameraId.LEFT]
    (ul, vl), (ur, vr) = (
        centroid(red_mask(shots[CameraId.LEFT])),
        centroid(red_mask(shots[CameraId.RIGHT])),
    )
    f_b_over_z = k.focal_px * CAMS.stereo.baseline_m / depth_m
    assert ul - ur == pytest.approx(f_b_over_z, abs=1.0)
    assert vl == pytest.approx(vr, abs=0.5)
    # each image shows the square where the pinhole model puts it, at its size
    for pose, (u, v), img in (
        (left, (ul, vl), shots[CameraId.LEFT]),
        (right, (ur, vr), shots[CameraId.RIGHT]),
    ):
        assert (u, v) == pytest.approx(k.project(pose.to_camera(target)), abs=1.0)
        cols = np.nonzero(red_mask(img).any(axis=0))[0]
        assert cols.size == pytest.approx(k.focal_px * side / depth_m, abs=1.5)


# -- renderers --------------------------------------------------------------------------------


def test_tiny_renderer_and_auto_choice_draw_the_scene() -> None:
    choices = ["tiny", "auto"] + (["egl"] if probe_egl() is not None else [])
    for choice in choices:
        client = BulletClient(connection_mode=pb.DIRECT)
        try:
            backend = select_backend(client._client, choice)
            assert backend.name in ("tiny", "egl") and backend.detail
            if choice == "auto" and backend.name == "tiny" and probe_egl() is not None:
                assert "software" in backend.detail
            red_square(client, np.array([2.0, 0.0, 0.0]), (0.0, 0.0, 0.0, 1.0), 0.4)
            k = Intrinsics.from_vertical_fov(160, 120, 60.0, 0.05, 30.0)
            from airobots.sim.cameras import CameraPose

            img = render_view(
                client._client,
                CameraPose((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, -1.0)),
                k,
                backend.flag,
            )
            # the principal point is the image centre, to a quarter pixel, in every renderer
            assert centroid(red_mask(img)) == pytest.approx((80.0, 60.0), abs=0.25), choice
        finally:
            client.disconnect()
    with pytest.raises(SimError, match="renderer must be one of"):
        select_backend(0, "vulkan")


# -- the default scene, textured ----------------------------------------------------------------


def wall_rectangle_px(sim: Simulator, k: Intrinsics) -> tuple[float, float, float, float]:
    """(u_min, u_max, v_min, v_max) of the mockup wall's south face in the left image."""
    wall = sim.scene.find("mockup_wall")
    sx, sy, sz = wall.size_m  # type: ignore[union-attr]
    cx, cy, cz = wall.center_ned_m  # type: ignore[union-attr]
    pos, quat = sim.client.getBasePositionAndOrientation(sim.body_id)
    left, _ = stereo_poses(sim.vehicle.cameras, pos, quat)
    pixels = []
    for dy in (-0.5, 0.5):
        for dz in (-0.5, 0.5):
            corner_ned = (cx - sx / 2, cy + dy * sy, cz + dz * sz)
            pixels.append(k.project(left.to_camera(frames.ned_to_nwu(corner_ned))))
    us, vs = zip(*pixels, strict=True)
    return min(us), max(us), min(vs), max(vs)


def test_the_textured_mockup_wall_is_where_the_geometry_says() -> None:
    rig = CameraRig(CAMS)
    k = rig.intrinsics[CameraId.LEFT]
    shots = []
    for scene in (load_scene(), load_scene(overrides={"box": []})):
        with Simulator(VEHICLE, scene) as sim:
            shots.append(rig.render(sim.client._client, sim.body_id, 0, [CameraId.LEFT])[0].rgba)
            if scene.box:
                u0, u1, v0, v1 = wall_rectangle_px(sim, k)
    with_wall, without = shots
    differs = np.any(with_wall[..., :3] != without[..., :3], axis=2)
    h, w = differs.shape
    uu, vv = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    margin = 1.5
    inside = (
        (uu > u0 + margin) & (uu < u1 - margin) & (vv > max(v0, 0) + margin) & (vv < v1 - margin)
    )
    outside = (uu < u0 - margin) | (uu > u1 + margin) | (vv > v1 + margin)
    assert inside.sum() > 0.25 * h * w  # the wall fills a good part of the view
    assert differs[inside].mean() > 0.97
    assert differs[outside].mean() < 0.01
    # the wall carries features a tracker can lock on
    grey = cv2.cvtColor(np.ascontiguousarray(with_wall[..., :3]), cv2.COLOR_RGB2GRAY)
    corners = cv2.goodFeaturesToTrack(grey, 200, 0.05, 5, mask=inside.astype(np.uint8))
    assert corners is not None and len(corners) >= 20

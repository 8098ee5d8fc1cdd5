"""The vehicle's cameras: pinhole intrinsics, mounting poses and rendering with PyBullet.

A self-contained component: given a PyBullet client id, the vehicle's body id
in that client, the `[cameras]` table of the vehicle file and the simulation
time, `CameraRig.render` returns RGBA8 frames (rows top to bottom). It reads
only the body's base pose, so it renders the same in the simulator's own
client (lockstep) and in a mirror client of a worker process (real time).

Cameras (IMAGE camera ids, PROTOCOL.md): 0 left and 1 right of the stereo
pair, 2 the operator view. The pair looks along +x FRD (then turned by
`rpy_rad`), image right = +y FRD, image down = +z FRD; the left camera sits
at `-baseline/2` along the pair's y axis, the right one at `+baseline/2`. The
operator view is `front` (from the pair's midpoint, along its axis),
`ambient` (a fixed camera at `ambient_position_ned_m` that keeps the vehicle
in the centre of the picture) or `chase` (at `chase_offset_frd_m` turned by
the vehicle's heading only, looking at the vehicle); buttons 65 and 68
switch it to front and ambient.

Pixel coordinates: u to the right, v down, pixel (i, j) covering [i, i+1) x
[j, j+1); the principal point sits at the image centre (w/2, h/2), and
`focal_px` comes from the vertical field of view, the same for both axes
(square pixels). The projection matrix is built from these intrinsics, so a
point at depth Z shows a disparity of focal_px * baseline / Z between the
left and the right image.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
import pybullet as pb
from numpy.typing import ArrayLike, NDArray

from airobots.codecs import Button
from airobots.errors import SimError
from airobots.models import frames
from airobots.models.vehicle import VIEW_MODES, CameraParams

Vec3 = tuple[float, float, float]
FloatArray = NDArray[np.float64]
CONTROL_RATE_HZ = 100  # PROTOCOL.md: cameras run at a whole fraction of it
# TinyRenderer puts pixel centres on whole coordinates (and flips rows with h - 1 - y), half
# a pixel off OpenGL's and this module's convention; measured in tests/sim/test_cameras.py
TINY_SHIFT_PX = (-0.5, 0.5)


class CameraId(IntEnum):
    """IMAGE camera ids (PROTOCOL.md)."""

    LEFT = 0
    RIGHT = 1
    OPERATOR = 2


STEREO = (CameraId.LEFT, CameraId.RIGHT)


@dataclass(frozen=True, slots=True)
class Intrinsics:
    """Pinhole camera: size in px, focal length and principal point in px, clip planes in m."""

    width_px: int
    height_px: int
    focal_px: float
    cx_px: float
    cy_px: float
    near_m: float
    far_m: float

    @classmethod
    def from_vertical_fov(
        cls, width_px: int, height_px: int, fov_deg: float, near_m: float, far_m: float
    ) -> Intrinsics:
        """Square pixels, principal point at the centre; focal from the vertical FOV in deg."""
        focal = 0.5 * height_px / math.tan(math.radians(fov_deg) / 2.0)
        return cls(width_px, height_px, focal, width_px / 2.0, height_px / 2.0, near_m, far_m)

    @property
    def matrix(self) -> FloatArray:
        """The 3x3 camera matrix K (px)."""
        f = self.focal_px
        return np.array([[f, 0.0, self.cx_px], [0.0, f, self.cy_px], [0.0, 0.0, 1.0]])

    def projection_matrix(self, shift_px: tuple[float, float] = (0.0, 0.0)) -> tuple[float, ...]:
        """OpenGL projection matrix (16 floats, column-major, as PyBullet takes it).

        Eye coordinates look along -z with y up; the image is w x h px with v
        down, so u = cx + f X / Z and v = cy + f Y / Z for a point X right,
        Y down, Z ahead of the camera. `shift_px` moves the principal point
        given to the rasteriser, to undo a renderer's own pixel-centre offset.
        """
        w, h, f = float(self.width_px), float(self.height_px), self.focal_px
        n, fa = self.near_m, self.far_m
        cx, cy = self.cx_px + shift_px[0], self.cy_px + shift_px[1]
        rows = (
            (2.0 * f / w, 0.0, 1.0 - 2.0 * cx / w, 0.0),
            (0.0, 2.0 * f / h, 2.0 * cy / h - 1.0, 0.0),
            (0.0, 0.0, -(fa + n) / (fa - n), -2.0 * fa * n / (fa - n)),
            (0.0, 0.0, -1.0, 0.0),
        )
        return tuple(rows[r][c] for c in range(4) for r in range(4))

    def project(self, point_cam_m: ArrayLike) -> tuple[float, float]:
        """Pixel (u, v) of a point in the camera frame (x right, y down, z ahead), m."""
        x, y, z = (float(c) for c in np.asarray(point_cam_m, dtype=np.float64))
        if z <= 0.0:
            raise SimError(f"a point behind the camera (z = {z} m) has no pixel")
        return self.cx_px + self.focal_px * x / z, self.cy_px + self.focal_px * y / z


@dataclass(frozen=True, slots=True)
class CameraPose:
    """Where a camera is and how it is turned, in PyBullet's NWU world (m, unit vectors)."""

    eye_nwu_m: Vec3
    forward_nwu: Vec3  # optical axis
    down_nwu: Vec3  # image down

    def view_matrix(self) -> tuple[float, ...]:
        """OpenGL view matrix (16 floats, column-major) for `getCameraImage`."""
        e = self.eye_nwu_m
        f = self.forward_nwu
        target = (e[0] + f[0], e[1] + f[1], e[2] + f[2])
        up = (-self.down_nwu[0], -self.down_nwu[1], -self.down_nwu[2])
        return tuple(pb.computeViewMatrix(e, target, up))

    def to_camera(self, point_nwu_m: ArrayLike) -> FloatArray:
        """A world point (NWU, m) in this camera's frame: x right, y down, z ahead."""
        f = np.asarray(self.forward_nwu)
        d = np.asarray(self.down_nwu)
        r = np.cross(d, f)  # right = down x forward
        rel = np.asarray(point_nwu_m, dtype=np.float64) - np.asarray(self.eye_nwu_m)
        return np.array([rel @ r, rel @ d, rel @ f])


def _vec(a: FloatArray) -> Vec3:
    return (float(a[0]), float(a[1]), float(a[2]))


def _look_at(eye: FloatArray, target: FloatArray) -> CameraPose:
    """A camera at `eye` looking at `target` (NWU), image up as close to world up as can be."""
    forward = target - eye
    norm = float(np.linalg.norm(forward))
    if norm < 1e-9:
        raise SimError("a camera cannot look at its own position")
    forward = forward / norm
    world_up = np.array([0.0, 0.0, 1.0]) if abs(forward[2]) < 0.999 else np.array([1.0, 0.0, 0.0])
    right = np.cross(forward, world_up)
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    return CameraPose(_vec(eye), _vec(forward), _vec(down))


def stereo_poses(
    cameras: CameraParams, base_pos_nwu_m: Sequence[float], base_quat_xyzw: Sequence[float]
) -> tuple[CameraPose, CameraPose]:
    """Left and right camera poses for a vehicle pose (NWU position, FLU-in-NWU quaternion)."""
    s = cameras.stereo
    r_nwu_flu = frames.quat_xyzw_to_matrix(base_quat_xyzw)
    r_frd_cam = frames.euler_zyx_to_matrix(*s.rpy_rad)  # pair axes (fwd, right, down) in FRD
    pos = np.asarray(base_pos_nwu_m, dtype=np.float64)

    def to_world(v_frd: FloatArray) -> FloatArray:
        return np.asarray(r_nwu_flu @ frames.frd_to_flu(v_frd))

    forward = to_world(r_frd_cam[:, 0])
    down = to_world(r_frd_cam[:, 2])
    mount = np.asarray(s.mount_frd_m, dtype=np.float64)
    poses = []
    for side in (-0.5, 0.5):
        eye_frd = mount + side * s.baseline_m * r_frd_cam[:, 1]
        poses.append(CameraPose(_vec(pos + to_world(eye_frd)), _vec(forward), _vec(down)))
    return poses[0], poses[1]


def operator_pose(
    cameras: CameraParams,
    mode: str,
    base_pos_nwu_m: Sequence[float],
    base_quat_xyzw: Sequence[float],
) -> CameraPose:
    """The operator view's pose in `mode` (front, ambient, chase) for a vehicle pose (NWU)."""
    pos = np.asarray(base_pos_nwu_m, dtype=np.float64)
    if mode == "front":
        left, right = stereo_poses(cameras, base_pos_nwu_m, base_quat_xyzw)
        eye = 0.5 * (np.asarray(left.eye_nwu_m) + np.asarray(right.eye_nwu_m))
        return CameraPose(_vec(eye), left.forward_nwu, left.down_nwu)
    op = cameras.operator
    if mode == "ambient":
        return _look_at(frames.ned_to_nwu(op.ambient_position_ned_m), pos)
    if mode == "chase":
        _, _, yaw_ned = frames.attitude_ned_from_nwu_quat(base_quat_xyzw)
        heading = frames.r_nwu_flu_from_r_ned_frd(frames.euler_zyx_to_matrix(0.0, 0.0, yaw_ned))
        eye = pos + heading @ frames.frd_to_flu(op.chase_offset_frd_m)
        return _look_at(eye, pos)
    raise SimError(f"operator view mode must be one of {', '.join(VIEW_MODES)}, got {mode!r}")


@dataclass(frozen=True, slots=True)
class CameraFrame:
    """One rendered frame: RGBA8 rows top to bottom (h x w x 4 uint8), stamped with sim time."""

    camera: CameraId
    time_ns: int
    rgba: NDArray[np.uint8]
    render_ns: int  # wall time the render took
    render_cpu_ns: int = 0  # CPU time of the rendering thread: the cost on an idle core

    @property
    def width_px(self) -> int:
        """Image width, px."""
        return int(self.rgba.shape[1])

    @property
    def height_px(self) -> int:
        """Image height, px."""
        return int(self.rgba.shape[0])


def render_view(
    client_id: int, pose: CameraPose, intrinsics: Intrinsics, renderer: int
) -> NDArray[np.uint8]:
    """Render one view in a PyBullet client: h x w x 4 uint8 RGBA, rows top to bottom."""
    w, h = intrinsics.width_px, intrinsics.height_px
    try:
        out = pb.getCameraImage(
            w,
            h,
            viewMatrix=pose.view_matrix(),
            projectionMatrix=intrinsics.projection_matrix(
                TINY_SHIFT_PX if renderer == pb.ER_TINY_RENDERER else (0.0, 0.0)
            ),
            renderer=renderer,
            shadow=0,
            flags=pb.ER_NO_SEGMENTATION_MASK,
            physicsClientId=client_id,
        )
    except pb.error as err:
        raise SimError(f"PyBullet cannot render a {w}x{h} image: {err}") from err
    rgba = np.asarray(out[2], dtype=np.uint8)
    return rgba.reshape(h, w, 4)


class CameraRig:
    """The stereo pair and the operator view of one vehicle, with their rates and view mode."""

    def __init__(
        self,
        cameras: CameraParams,
        renderer: int = pb.ER_TINY_RENDERER,
        period_ns: int = 1_000_000_000 // CONTROL_RATE_HZ,
    ) -> None:
        self.cameras = cameras
        self.renderer = renderer
        s, op = cameras.stereo, cameras.operator
        self.intrinsics = {
            CameraId.LEFT: Intrinsics.from_vertical_fov(
                s.width_px, s.height_px, s.fov_deg, s.near_m, s.far_m
            ),
            CameraId.OPERATOR: Intrinsics.from_vertical_fov(
                op.width_px, op.height_px, op.fov_deg, op.near_m, op.far_m
            ),
        }
        self.intrinsics[CameraId.RIGHT] = self.intrinsics[CameraId.LEFT]
        self.every_steps = {
            CameraId.LEFT: self._every(s.rate_hz, period_ns),
            CameraId.RIGHT: self._every(s.rate_hz, period_ns),
            CameraId.OPERATOR: self._every(op.rate_hz, period_ns),
        }
        self.operator_mode = op.mode

    @staticmethod
    def _every(rate_hz: int, period_ns: int) -> int:
        frame_ns = 1_000_000_000 // rate_hz
        if frame_ns % period_ns:
            raise SimError(
                f"a {rate_hz} Hz camera is no whole multiple of the {period_ns} ns period"
            )
        return frame_ns // period_ns

    def due(self, step: int) -> tuple[CameraId, ...]:
        """The cameras whose frame falls on control step `step` (1 = after the first period)."""
        return tuple(cam for cam, every in self.every_steps.items() if step % every == 0)

    def set_operator_mode(self, mode: str) -> None:
        """Switch the operator view: front, ambient or chase."""
        if mode not in VIEW_MODES:
            raise SimError(
                f"operator view mode must be one of {', '.join(VIEW_MODES)}, got {mode!r}"
            )
        self.operator_mode = mode

    def on_button(self, action: Button) -> str | None:
        """Buttons 65 (front) and 68 (ambient) switch the operator view; returns an event line."""
        mode = {Button.FRONT_CAMERA: "front", Button.AMBIENT_CAMERA: "ambient"}.get(action)
        if mode is None or mode == self.operator_mode:
            return None
        self.operator_mode = mode
        return f"operator camera: {mode} view"

    def poses(
        self,
        base_pos_nwu_m: Sequence[float],
        base_quat_xyzw: Sequence[float],
        cameras: Sequence[CameraId] = (CameraId.LEFT, CameraId.RIGHT, CameraId.OPERATOR),
    ) -> dict[CameraId, CameraPose]:
        """Poses of `cameras` for a vehicle pose (NWU position, FLU-in-NWU quaternion)."""
        out: dict[CameraId, CameraPose] = {}
        if CameraId.LEFT in cameras or CameraId.RIGHT in cameras:
            left, right = stereo_poses(self.cameras, base_pos_nwu_m, base_quat_xyzw)
            out[CameraId.LEFT], out[CameraId.RIGHT] = left, right
        if CameraId.OPERATOR in cameras:
            out[CameraId.OPERATOR] = operator_pose(
                self.cameras, self.operator_mode, base_pos_nwu_m, base_quat_xyzw
            )
        return {cam: out[cam] for cam in cameras}

    def render(
        self, client_id: int, body_id: int, time_ns: int, cameras: Sequence[CameraId]
    ) -> list[CameraFrame]:
        """Render `cameras` from the current pose of `body_id` in client `client_id`."""
        pos, quat = pb.getBasePositionAndOrientation(body_id, physicsClientId=client_id)
        frames_out = []
        for cam, pose in self.poses(pos, quat, cameras).items():
            t0, c0 = time.perf_counter_ns(), time.thread_time_ns()
            rgba = render_view(client_id, pose, self.intrinsics[cam], self.renderer)
            wall, cpu = time.perf_counter_ns() - t0, time.thread_time_ns() - c0
            frames_out.append(CameraFrame(cam, time_ns, rgba, wall, cpu))
        return frames_out

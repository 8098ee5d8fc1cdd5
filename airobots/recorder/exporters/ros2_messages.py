"""Decoded AIRobots packets -> ROS 2 messages (rosbags dataclasses), frames per REP-103/105.

World `map` is ENU, the vehicle `base_link` FLU at the centre of mass;
`manipulator_base` is FLU axes at the delta's mount, `end_effector` the tool
tip (turned about the base's z axis with the tool's yaw), `camera_<name>` FLU
at each camera and `camera_<name>_optical` the optical frame (x right, y
down, z forward) that images and camera_info name. Every conversion goes
through `airobots.models.frames`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from airobots.codecs import Packet, Waypoints
from airobots.errors import ConfigError
from airobots.models import frames
from airobots.models.delta import DeltaGeometry, inverse_kinematics
from airobots.models.vehicle import VehicleParams

WORLD = "map"
BODY = "base_link"
MANIPULATOR_BASE = "manipulator_base"
END_EFFECTOR = "end_effector"
JOY_BUTTONS = 14  # the Buttons bitmap's 0..16383: joypad buttons 1..12 and two spare bits
DELTA_JOINTS = ("delta_joint1", "delta_joint2", "delta_joint3")
TOOL_JOINTS = (*DELTA_JOINTS, "tool_yaw")
# camera (FLU axes) -> optical (x right, y down, z forward): columns are the optical axes
_R_CAM_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def camera_frame(name: str, optical: bool = False) -> str:
    """TF frame of camera `name` (left, right, operator)."""
    return f"camera_{name}_optical" if optical else f"camera_{name}"


class MessageFactory:
    """Builds the rosbags message objects of one export from a typestore."""

    def __init__(self, typestore: Any, vehicle: VehicleParams) -> None:
        t = typestore.types
        self.types = t
        self.vehicle = vehicle
        self._time = t["builtin_interfaces/msg/Time"]
        self._header = t["std_msgs/msg/Header"]
        self._vec = t["geometry_msgs/msg/Vector3"]
        self._point = t["geometry_msgs/msg/Point"]
        self._quat = t["geometry_msgs/msg/Quaternion"]
        self._pose = t["geometry_msgs/msg/Pose"]
        self._pose_stamped = t["geometry_msgs/msg/PoseStamped"]
        self._tf = t["geometry_msgs/msg/TransformStamped"]
        self._transform = t["geometry_msgs/msg/Transform"]
        self._wrench = t["geometry_msgs/msg/Wrench"]
        self._wrench_stamped = t["geometry_msgs/msg/WrenchStamped"]
        self._mount_flu = frames.frd_to_flu(vehicle.manipulator.mount_frd_m)
        try:
            self._delta: DeltaGeometry | None = DeltaGeometry.from_params(vehicle.manipulator)
        except ConfigError:
            self._delta = None
        self._omega_scale = vehicle.gyro.omega_fs_rad_s / 512.0

    # -- building blocks -------------------------------------------------------------

    def header(self, time_ns: int, frame_id: str = "") -> Any:
        """std_msgs/Header stamped `time_ns` (ns)."""
        sec, nsec = divmod(int(time_ns), 1_000_000_000)
        return self._header(stamp=self._time(sec=sec, nanosec=nsec), frame_id=frame_id)

    def stamp(self, time_ns: int) -> Any:
        """builtin_interfaces/Time of `time_ns` (ns)."""
        sec, nsec = divmod(int(time_ns), 1_000_000_000)
        return self._time(sec=sec, nanosec=nsec)

    def _q(self, q_xyzw: Any) -> Any:
        x, y, z, w = (float(v) for v in q_xyzw)
        return self._quat(x=x, y=y, z=z, w=w)

    def _v(self, v: Any) -> Any:
        x, y, z = (float(c) for c in v)
        return self._vec(x=x, y=y, z=z)

    def pose(self, pos: Any, q_xyzw: Any) -> Any:
        """geometry_msgs/Pose of a position (m) and quaternion xyzw."""
        x, y, z = (float(c) for c in pos)
        return self._pose(position=self._point(x=x, y=y, z=z), orientation=self._q(q_xyzw))

    def transform(self, time_ns: int, parent: str, child: str, pos: Any, q_xyzw: Any) -> Any:
        """geometry_msgs/TransformStamped parent -> child."""
        return self._tf(
            header=self.header(time_ns, parent),
            child_frame_id=child,
            transform=self._transform(translation=self._v(pos), rotation=self._q(q_xyzw)),
        )

    def tf_message(self, transforms: list[Any]) -> Any:
        """tf2_msgs/TFMessage."""
        return self.types["tf2_msgs/msg/TFMessage"](transforms=transforms)

    def wrench(self, time_ns: int, frame_id: str, force: Any, torque: Any) -> Any:
        """geometry_msgs/WrenchStamped (N, N m) in `frame_id`."""
        return self._wrench_stamped(
            header=self.header(time_ns, frame_id),
            wrench=self._wrench(force=self._v(force), torque=self._v(torque)),
        )

    # -- per packet ------------------------------------------------------------------

    def vehicle_pose(self, p: Any) -> tuple[Any, Any]:
        """POSE -> (position ENU in m, FLU-in-ENU quaternion xyzw)."""
        pos = frames.ned_to_enu((p.x_m, p.y_m, p.z_m))
        return pos, frames.quat_enu_flu_from_euler_ned(p.roll_rad, p.pitch_rad, p.yaw_rad)

    def pose_stamped(self, time_ns: int, frame_id: str, pos: Any, q_xyzw: Any) -> Any:
        """geometry_msgs/PoseStamped."""
        return self._pose_stamped(
            header=self.header(time_ns, frame_id), pose=self.pose(pos, q_xyzw)
        )

    def end_effector(self, m: Any) -> tuple[Any, Any]:
        """MSTATE -> (position in manipulator_base FLU in m, quaternion xyzw of its yaw);
        the wire's yaw is about the base's z (down), so about FLU z it is negated."""
        pos = frames.frd_to_flu((m.px_m, m.py_m, m.pz_m))
        return pos, frames.quats_xyzw_from_euler_zyx(0.0, 0.0, -m.yaw_rad)

    def joint_state(self, time_ns: int, names: tuple[str, ...], position: Any, effort: Any) -> Any:
        """sensor_msgs/JointState (rad, N m); empty arrays are 'not given'."""
        return self.types["sensor_msgs/msg/JointState"](
            header=self.header(time_ns, MANIPULATOR_BASE),
            name=list(names),
            position=np.asarray(position, dtype=np.float64),
            velocity=np.empty(0, dtype=np.float64),
            effort=np.asarray(effort, dtype=np.float64),
        )

    def delta_angles(self, m: Any) -> Any:
        """The delta's three joint angles (rad) for MSTATE's end-effector position; NaN where
        it is out of reach (or the vehicle file has no valid delta)."""
        if self._delta is None:
            return np.full(3, math.nan)
        try:
            return inverse_kinematics((m.px_m, m.py_m, m.pz_m), self._delta)
        except ConfigError:
            return np.full(3, math.nan)

    def gyro(self, time_ns: int, o: Any) -> Any:
        """OMEGA counts -> geometry_msgs/Vector3Stamped body rate (rad/s) in base_link FLU."""
        s = self._omega_scale
        rate_frd = ((o.vx - 512) * s, (o.vy - 512) * s, (o.vz - 512) * s)
        return self.types["geometry_msgs/msg/Vector3Stamped"](
            header=self.header(time_ns, BODY), vector=self._v(frames.frd_to_flu(rate_frd))
        )

    def joy(self, time_ns: int, j: Any) -> Any:
        """JOYSTICK -> sensor_msgs/Joy: axes A..D as -1..1 (512 = 0), buttons from the bitmap."""
        axes = np.array([j.axis_a, j.axis_b, j.axis_c, j.axis_d], dtype=np.float32)
        buttons = np.array([(j.buttons >> k) & 1 for k in range(JOY_BUTTONS)], dtype=np.int32)
        return self.types["sensor_msgs/msg/Joy"](
            header=self.header(time_ns, ""), axes=(axes - 512.0) / 512.0, buttons=buttons
        )

    def paths(
        self, time_ns: int, w: Waypoints, last_pos_ned: tuple[float, float, float] | None
    ) -> tuple[Any, Any]:
        """WAYPOINTS -> (nav_msgs/Path of the waypoints, nav_msgs/Path from the vehicle's last
        position through them), both in map (ENU)."""
        path_cls = self.types["nav_msgs/msg/Path"]
        poses = []
        for wp in w.waypoints:
            pos = frames.ned_to_enu((wp.x_m, wp.y_m, wp.z_m))
            q = frames.quat_enu_flu_from_euler_ned(0.0, 0.0, wp.yaw_rad)
            poses.append(self.pose_stamped(time_ns, WORLD, pos, q))
        planned = list(poses)
        if last_pos_ned is not None:
            q = poses[0].pose.orientation if poses else self._quat(x=0.0, y=0.0, z=0.0, w=1.0)
            start = frames.ned_to_enu(last_pos_ned)
            x, y, z = (float(c) for c in start)
            start_pose = self._pose(position=self._point(x=x, y=y, z=z), orientation=q)
            planned.insert(
                0, self._pose_stamped(header=self.header(time_ns, WORLD), pose=start_pose)
            )
        header = self.header(time_ns, WORLD)
        return path_cls(header=header, poses=poses), path_cls(header=header, poses=planned)

    def image(self, time_ns: int, name: str, width: int, height: int, rgba: bytes) -> Any:
        """sensor_msgs/Image, rgba8, rows top to bottom, in the camera's optical frame."""
        return self.types["sensor_msgs/msg/Image"](
            header=self.header(time_ns, camera_frame(name, optical=True)),
            height=height,
            width=width,
            encoding="rgba8",
            is_bigendian=0,
            step=width * 4,
            data=np.frombuffer(rgba, dtype=np.uint8),
        )

    def camera_info(self, time_ns: int, name: str, width: int, height: int) -> Any:
        """sensor_msgs/CameraInfo of a pinhole camera with the vehicle file's vertical FOV."""
        cams = self.vehicle.cameras
        fov_deg = cams.operator.fov_deg if name == "operator" else cams.stereo.fov_deg
        focal = 0.5 * height / math.tan(math.radians(fov_deg) / 2.0)  # square pixels
        cx, cy = width / 2.0, height / 2.0
        roi = self.types["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        return self.types["sensor_msgs/msg/CameraInfo"](
            header=self.header(time_ns, camera_frame(name, optical=True)),
            height=height,
            width=width,
            distortion_model="plumb_bob",
            d=np.zeros(5),
            k=np.array([focal, 0, cx, 0, focal, cy, 0, 0, 1], dtype=np.float64),
            r=np.eye(3).ravel(),
            p=np.array([focal, 0, cx, 0, 0, focal, cy, 0, 0, 0, 1, 0], dtype=np.float64),
            binning_x=0,
            binning_y=0,
            roi=roi,
        )

    def static_transforms(self, time_ns: int) -> list[Any]:
        """The fixed frames: manipulator base and cameras on base_link, optical frames."""
        ident = (0.0, 0.0, 0.0, 1.0)
        out = [self.transform(time_ns, BODY, MANIPULATOR_BASE, self._mount_flu, ident)]
        s = self.vehicle.cameras.stereo
        r_frd_cam = frames.euler_zyx_to_matrix(*s.rpy_rad)  # camera axes (fwd, right, down)
        q_cam = frames.matrix_to_quat_xyzw(frames.ROT_MATRIX @ r_frd_cam @ frames.ROT_MATRIX)
        q_optical = frames.matrix_to_quat_xyzw(_R_CAM_OPTICAL)
        mount = np.asarray(s.mount_frd_m, dtype=np.float64)
        eyes = {
            "left": mount - 0.5 * s.baseline_m * r_frd_cam[:, 1],
            "right": mount + 0.5 * s.baseline_m * r_frd_cam[:, 1],
        }
        if self.vehicle.cameras.operator.mode == "front":  # between the pair; others move
            eyes["operator"] = mount
        for name, eye_frd in eyes.items():
            out.append(
                self.transform(time_ns, BODY, camera_frame(name), frames.frd_to_flu(eye_frd), q_cam)
            )
        for name in ("left", "right", "operator"):
            out.append(
                self.transform(
                    time_ns, camera_frame(name), camera_frame(name, True), (0, 0, 0), q_optical
                )
            )
        return out


class DecodedFactory:
    """A decoded packet -> its `airobots_msgs/msg/*` message, fields as the codec names them."""

    def __init__(self, typestore: Any, factory: MessageFactory) -> None:
        self._types = typestore.types
        self._factory = factory
        self._fields: dict[type, list[str]] = {}

    def message(self, msgtype: str, time_ns: int, packet: Packet) -> Any:
        """The message of `packet` received at `time_ns` (ns)."""
        cls = type(packet)
        names = self._fields.get(cls)
        if names is None:
            names = [f.name for f in dataclasses.fields(cls) if f.name != "payload"]  # type: ignore[arg-type]
            self._fields[cls] = names
        values: dict[str, Any] = {n: getattr(packet, n) for n in names}
        if isinstance(packet, Waypoints):
            wp_cls = self._types["airobots_msgs/msg/Waypoint"]
            values["waypoints"] = [
                wp_cls(**{f.name: getattr(wp, f.name) for f in dataclasses.fields(wp)})
                for wp in packet.waypoints
            ]
        return self._types[msgtype](header=self._factory.header(time_ns), **values)

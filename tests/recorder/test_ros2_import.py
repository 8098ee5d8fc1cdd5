"""`airobots import` of ROS 2 bags: known numbers written with rosbags come back as POSE (NED)."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from airobots.log.reader import open_log
from airobots.recorder.exporters.ros2 import export_ros2
from airobots.recorder.importers import import_file
from airobots.recorder.ros2_types import typestore as airobots_typestore
from airobots_cli.main import cli
from tests.recorder.ros2_helpers import GOLDEN, M_FLU_FRD, P_ENU_NED, r_zyx

WIRE_RESOLUTION = 1e-6  # m and rad
STORE = get_typestore(Stores.ROS2_HUMBLE)
T0_NS = 1_700_000_000_000_000_000
N = 300  # 3 s at 100 Hz


def q_zyx(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    )


def circle(k: int) -> tuple[int, np.ndarray, tuple[float, float, float]]:
    """(time ns, ENU position m, ENU/FLU roll, pitch, yaw rad) of sample k: a 2 m circle at
    1.5 m, heading along it, rocking a little."""
    t = k * 0.01
    w = 2 * math.pi / 3.0
    pos = np.array([2.0 * math.cos(w * t), 2.0 * math.sin(w * t), 1.5])
    rpy = (
        0.1 * math.sin(w * t),
        0.05 * math.cos(w * t),
        math.remainder(w * t + math.pi / 2, 2 * math.pi),
    )
    return T0_NS + k * 10_000_000, pos, rpy


def _header(t_ns: int, frame: str) -> Any:
    T = STORE.types
    sec, nsec = divmod(t_ns, 1_000_000_000)
    return T["std_msgs/msg/Header"](
        stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame
    )


def _pose(pos: np.ndarray, rpy: tuple[float, float, float]) -> Any:
    T = STORE.types
    x, y, z, w = q_zyx(*rpy)
    return T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=float(pos[0]), y=float(pos[1]), z=float(pos[2])),
        orientation=T["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
    )


def write_bag(
    path: Path,
    topics: dict[str, tuple[str, Callable[[int], Any]]],
    storage: StoragePlugin = StoragePlugin.MCAP,
    store: Any = STORE,
    n: int = N,
) -> Path:
    """A bag with, on each topic, `n` messages `make(k)` at the circle's times."""
    with Writer(path, version=9, storage_plugin=storage) as writer:
        conns = {
            topic: writer.add_connection(topic, msgtype, typestore=store)
            for topic, (msgtype, _) in topics.items()
        }
        for k in range(n):
            t_ns = circle(k)[0]
            for topic, (msgtype, make) in topics.items():
                writer.write(conns[topic], t_ns, store.serialize_cdr(make(k), msgtype))
    return path


def mocap_pose(k: int) -> Any:
    t_ns, pos, rpy = circle(k)
    return STORE.types["geometry_msgs/msg/PoseStamped"](
        header=_header(t_ns, "map"), pose=_pose(pos, rpy)
    )


def odometry(k: int) -> Any:
    T = STORE.types
    t_ns, pos, rpy = circle(k)
    twist = T["geometry_msgs/msg/TwistWithCovariance"](
        twist=T["geometry_msgs/msg/Twist"](
            linear=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
            angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
        ),
        covariance=np.zeros(36),
    )
    return T["nav_msgs/msg/Odometry"](
        header=_header(t_ns, "odom"),
        child_frame_id="base_link",
        pose=T["geometry_msgs/msg/PoseWithCovariance"](
            pose=_pose(pos, rpy), covariance=np.zeros(36)
        ),
        twist=twist,
    )


def tf(k: int) -> Any:
    T = STORE.types
    t_ns, pos, rpy = circle(k)
    p = _pose(pos, rpy)

    def stamped(parent: str, child: str, v: Any, q: Any) -> Any:
        return T["geometry_msgs/msg/TransformStamped"](
            header=_header(t_ns, parent),
            child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=v.x, y=v.y, z=v.z), rotation=q
            ),
        )

    cam = T["geometry_msgs/msg/Point"](x=0.1, y=0.0, z=0.0)
    ident = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)
    return T["tf2_msgs/msg/TFMessage"](
        transforms=[
            stamped("map", "base_link", p.position, p.orientation),
            stamped("base_link", "camera", cam, ident),
        ]
    )


def vehicle_odometry(k: int) -> Any:
    """PX4's odometry of the same circle, NED and FRD (q is w, x, y, z)."""
    _, pos, rpy = circle(k)
    r_ned_frd = P_ENU_NED.T @ r_zyx(*rpy) @ M_FLU_FRD
    roll = math.atan2(r_ned_frd[2, 1], r_ned_frd[2, 2])
    pitch = -math.asin(r_ned_frd[2, 0])
    yaw = math.atan2(r_ned_frd[1, 0], r_ned_frd[0, 0])
    x, y, z, w = q_zyx(roll, pitch, yaw)
    f3 = np.zeros(3, dtype=np.float32)
    return airobots_typestore().types["px4_msgs/msg/VehicleOdometry"](
        timestamp=k * 10_000,
        timestamp_sample=k * 10_000,
        pose_frame=1,
        position=np.array([pos[1], pos[0], -pos[2]], dtype=np.float32),
        q=np.array([w, x, y, z], dtype=np.float32),
        velocity_frame=1,
        velocity=f3,
        angular_velocity=f3,
        position_variance=f3,
        orientation_variance=f3,
        velocity_variance=f3,
        reset_counter=0,
        quality=0,
    )


def assert_circle_in_ned(log_path: Path, tol: float = WIRE_RESOLUTION, times: bool = True) -> None:
    with open_log(log_path) as log:
        pose = log.packets("POSE")
    assert len(pose) == N
    for k, (t_log, rec) in enumerate(zip(pose.time_ns, pose.records, strict=True)):
        t_ns, pos_enu, rpy = circle(k)
        if times:
            assert t_log == t_ns
        pos_ned = np.array([rec["x_m"], rec["y_m"], rec["z_m"]])
        assert np.abs(pos_ned - P_ENU_NED.T @ pos_enu).max() <= tol
        r_ned_frd = P_ENU_NED.T @ r_zyx(*rpy) @ M_FLU_FRD
        got = r_zyx(rec["roll_rad"], rec["pitch_rad"], rec["yaw_rad"])
        assert np.abs(got - r_ned_frd).max() <= 2 * tol


@pytest.mark.parametrize("storage", [StoragePlugin.MCAP, StoragePlugin.SQLITE3])
def test_a_circle_in_enu_on_mocap_pose_imports_as_pose_in_ned(
    tmp_path: Path, storage: StoragePlugin
) -> None:
    bag = write_bag(
        tmp_path / "mocap", {"/mocap/pose": ("geometry_msgs/msg/PoseStamped", mocap_pose)}, storage
    )
    report, _ = import_file(bag, tmp_path / "flight.mcap")
    assert report.format == "ros2" and report.datagrams == N and not report.skipped
    assert_circle_in_ned(tmp_path / "flight.mcap")
    with open_log(tmp_path / "flight.mcap") as log:
        assert log.metadata["airobots"]["source_format"] == "ros2"
        assert "pose from /mocap/pose" in log.events()[0].message


def test_a_bare_ros2_mcap_file_imports(tmp_path: Path) -> None:
    bag = write_bag(
        tmp_path / "mocap", {"/mocap/pose": ("geometry_msgs/msg/PoseStamped", mocap_pose)}
    )
    import_file(bag / "mocap.mcap", tmp_path / "flight.mcap")
    assert_circle_in_ned(tmp_path / "flight.mcap")


@pytest.fixture
def multi(tmp_path: Path) -> Path:
    store = airobots_typestore()
    return write_bag(
        tmp_path / "multi",
        {
            "/odom": ("nav_msgs/msg/Odometry", odometry),
            "/tf": ("tf2_msgs/msg/TFMessage", tf),
            "/fmu/out/vehicle_odometry": ("px4_msgs/msg/VehicleOdometry", vehicle_odometry),
        },
        StoragePlugin.SQLITE3,
        store,
    )


def test_odometry_tf_and_px4_odometry_each_import_as_the_same_pose(
    multi: Path, tmp_path: Path
) -> None:
    runner = CliRunner()
    res = runner.invoke(cli, ["import", str(multi), "-o", str(tmp_path / "a.mcap")])
    assert res.exit_code == 1 and res.output.count("\n") == 1
    assert "/fmu/out/vehicle_odometry (VehicleOdometry), /odom (Odometry)" in res.output
    assert not (tmp_path / "a.mcap").exists()
    for name, args in {
        "odom": ["--pose-topic", "/odom"],
        "tf": ["--frame", "base_link"],
        "px4": ["--pose-topic", "/fmu/out/vehicle_odometry"],
    }.items():
        out = tmp_path / f"{name}.mcap"
        res = runner.invoke(cli, ["import", str(multi), "-o", str(out), *args])
        assert res.exit_code == 0, res.output
        # PX4's floats hold 1e-7 relative: 2 m to 0.24 um, angles to 0.1 urad
        assert_circle_in_ned(out, WIRE_RESOLUTION if name != "px4" else 1e-6 + 5e-7)
    res = runner.invoke(
        cli, ["import", str(multi), "-o", str(tmp_path / "b.mcap"), "--pose-topic", "/tf"]
    )
    assert res.exit_code == 1 and "--frame (base_link, camera)" in res.output
    res = runner.invoke(
        cli, ["import", str(multi), "-o", str(tmp_path / "tf.mcap"), "--frame", "base_link"]
    )
    assert res.exit_code == 1 and "exists; give --force" in res.output


def test_images_become_camera_frames(tmp_path: Path) -> None:
    T = STORE.types

    def image(k: int) -> Any:
        t_ns = circle(k)[0]
        rgb = np.zeros((4, 5, 3), dtype=np.uint8)
        rgb[..., 0], rgb[..., 1], rgb[..., 2] = k % 256, 7, np.arange(5)[None, :]
        return T["sensor_msgs/msg/Image"](
            header=_header(t_ns, "cam"),
            height=4,
            width=5,
            encoding="rgb8",
            is_bigendian=0,
            step=15,
            data=rgb.ravel(),
        )

    bag = write_bag(
        tmp_path / "cams",
        {
            "/mocap/pose": ("geometry_msgs/msg/PoseStamped", mocap_pose),
            "/stereo/right/image": ("sensor_msgs/msg/Image", image),
        },
        n=20,
    )
    import_file(bag, tmp_path / "flight.mcap")
    with open_log(tmp_path / "flight.mcap") as log:
        frames = list(log.frames())
        assert len(log.packets("POSE")) == 20
    assert len(frames) == 20
    t, frame = frames[3]
    assert frame.camera == 1 and (frame.width, frame.height) == (5, 4) and t == circle(3)[0]
    px = np.frombuffer(frame.data, dtype=np.uint8).reshape(4, 5, 4)
    assert (
        (px[..., 0] == 3).all() and (px[..., 1] == 7).all() and (px[0, :, 2] == np.arange(5)).all()
    )
    assert (px[..., 3] == 255).all()


def test_a_bag_with_no_usable_topic_is_one_line(tmp_path: Path) -> None:
    def chatter(k: int) -> Any:
        return STORE.types["std_msgs/msg/String"](data=f"hello {k}")

    bag = write_bag(tmp_path / "talk", {"/chatter": ("std_msgs/msg/String", chatter)}, n=3)
    res = CliRunner().invoke(cli, ["import", str(bag), "-o", str(tmp_path / "f.mcap")])
    assert res.exit_code == 1 and res.output.count("\n") == 1
    assert "no usable topic" in res.output and "/chatter (std_msgs/msg/String)" in res.output
    assert not (tmp_path / "f.mcap").exists()
    empty = tmp_path / "empty"
    empty.mkdir()
    res = CliRunner().invoke(cli, ["import", str(empty), "-o", str(tmp_path / "f.mcap")])
    assert res.exit_code == 1 and "no metadata.yaml" in res.output


def test_round_trip_airobots_to_ros2_and_back_keeps_the_pose(tmp_path: Path) -> None:
    src = GOLDEN / "hover.mcap"
    export_ros2(src, tmp_path / "bag")
    import_file(tmp_path / "bag", tmp_path / "back.mcap")  # picks /airobots/pose: in map
    with open_log(src) as a, open_log(tmp_path / "back.mcap") as b:
        pa, pb = a.packets("POSE"), b.packets("POSE")
    assert len(pa) == len(pb) > 100
    assert (pa.time_ns == pb.time_ns).all()
    for f in ("x_m", "y_m", "z_m", "roll_rad", "pitch_rad", "yaw_rad"):
        assert np.abs(pa.records[f] - pb.records[f]).max() <= WIRE_RESOLUTION, f

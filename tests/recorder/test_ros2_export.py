"""`airobots export --format ros2`: rosbags reads both storages back, Rerun reads the mcap."""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from rosbags.interfaces import QosDurability

from airobots.codecs import CAMERA_NAMES, PacketType
from airobots.errors import LogError, OutputError
from airobots.log.reader import open_log
from airobots.recorder.exporters.ros2 import export_ros2
from airobots_cli.main import cli
from tests.recorder.ros2_helpers import M_FLU_FRD, P_ENU_NED, demo_flight, r_quat, r_zyx, read_bag

RERUN = Path(sys.executable).with_name("rerun")
WIRE_RESOLUTION = 1e-6  # m and rad


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return demo_flight(tmp_path_factory.mktemp("ros2") / "demo.mcap")


@pytest.fixture(scope="module", params=["mcap", "sqlite3"])
def exported(
    request: pytest.FixtureRequest, flight: Path, tmp_path_factory: pytest.TempPathFactory
) -> tuple[str, Path]:
    out = tmp_path_factory.mktemp(f"bag_{request.param}") / "flight_bag"
    export_ros2(flight, out, request.param)
    return request.param, out


def _log_counts(flight: Path) -> dict[str, int]:
    with open_log(flight) as log:
        return {t: c.message_count for t, c in log.channels.items()}


def test_both_storages_hold_the_types_and_counts_of_the_log(
    flight: Path, exported: tuple[str, Path]
) -> None:
    storage, bag_dir = exported
    assert (bag_dir / "metadata.yaml").is_file()
    assert (bag_dir / f"{bag_dir.name}.{'mcap' if storage == 'mcap' else 'db3'}").is_file()
    bag = read_bag(bag_dir, set())
    log = _log_counts(flight)
    types = {t: v[0] for t, v in bag.topics.items()}
    counts = {t: v[1] for t, v in bag.topics.items()}
    expected_types = {
        "/tf": "tf2_msgs/msg/TFMessage",
        "/tf_static": "tf2_msgs/msg/TFMessage",
        "/airobots/pose": "geometry_msgs/msg/PoseStamped",
        "/airobots/end_effector/pose": "geometry_msgs/msg/PoseStamped",
        "/airobots/end_effector/wrench": "geometry_msgs/msg/WrenchStamped",
        "/airobots/end_effector/wrench_command": "geometry_msgs/msg/WrenchStamped",
        "/airobots/wrench": "geometry_msgs/msg/WrenchStamped",
        "/joy": "sensor_msgs/msg/Joy",
        "/airobots/gyro": "geometry_msgs/msg/Vector3Stamped",
        "/airobots/delta/joint_states": "sensor_msgs/msg/JointState",
        "/airobots/delta/joint_commands": "sensor_msgs/msg/JointState",
        "/airobots/planned_path": "nav_msgs/msg/Path",
        "/airobots/waypoints": "nav_msgs/msg/Path",
        "/camera/left/image_raw": "sensor_msgs/msg/Image",
        "/camera/left/camera_info": "sensor_msgs/msg/CameraInfo",
        "/camera/operator/image_raw": "sensor_msgs/msg/Image",
        "/camera/operator/camera_info": "sensor_msgs/msg/CameraInfo",
        "/airobots/packets/WAYPOINTS": "airobots_msgs/msg/WaypointList",
        "/airobots/packets/IMAGE": "airobots_msgs/msg/ImageFragmentHeader",
        "/airobots/packets/CINPUTS": "airobots_msgs/msg/CInputs",
        "/airobots/packets/SIMCTL": "airobots_msgs/msg/SimCtl",
    }
    assert {t: types.get(t) for t in expected_types} == expected_types
    # the standard topics: one message per log message they come from
    same = {
        "/tf": "/tf",
        "/airobots/pose": "/vehicle/pose",
        "/airobots/end_effector/pose": "/end_effector/pose",
        "/airobots/end_effector/wrench": "/airobots/MSTATE",
        "/airobots/end_effector/wrench_command": "/airobots/EEFORCE",
        "/airobots/wrench": "/airobots/WRENCH",
        "/joy": "/airobots/JOYSTICK",
        "/airobots/gyro": "/airobots/OMEGA",
        "/airobots/delta/joint_states": "/airobots/MSTATE",
        "/airobots/delta/joint_commands": "/airobots/MINPUTS",
        "/airobots/waypoints": "/waypoints",
        "/airobots/planned_path": "/planned_path",
        "/camera/left/image_raw": "/camera/left/image",
        "/camera/left/camera_info": "/camera/left/image",
        "/camera/operator/image_raw": "/camera/operator/image",
    }
    assert {t: counts.get(t) for t in same} == {t: log[s] for t, s in same.items()}
    # every raw channel and every decoded one, message for message
    for ptype in PacketType:
        for direction in ("in", "out"):
            raw = f"/raw/{direction}/{ptype.name}"
            if raw in log:
                assert counts[f"/airobots/raw/{direction}/{ptype.name}"] == log[raw], raw
                assert types[f"/airobots/raw/{direction}/{ptype.name}"] == (
                    "airobots_msgs/msg/RawDatagram"
                )
        if f"/airobots/{ptype.name}" in log:
            assert counts[f"/airobots/packets/{ptype.name}"] == log[f"/airobots/{ptype.name}"]
    assert counts["/tf_static"] == 1


def test_tf_static_is_transient_local_and_holds_the_fixed_frames(
    exported: tuple[str, Path],
) -> None:
    _, bag_dir = exported
    bag = read_bag(bag_dir, {"/tf_static"})
    qos = bag.topics["/tf_static"][2]
    assert [q.durability for q in qos] == [QosDurability.TRANSIENT_LOCAL]
    assert bag.topics["/tf"][2][0].durability == QosDurability.VOLATILE
    ((_, msg),) = bag.messages["/tf_static"]
    pairs = {(tr.header.frame_id, tr.child_frame_id) for tr in msg.transforms}
    assert ("base_link", "manipulator_base") in pairs
    for name in CAMERA_NAMES.values():
        assert (f"camera_{name}", f"camera_{name}_optical") in pairs
    base = next(tr for tr in msg.transforms if tr.child_frame_id == "manipulator_base")
    # the vehicle file's mount is 0.20 m forward (FRD), so x = 0.20 in FLU too
    t = base.transform.translation
    assert (t.x, t.y, t.z) == pytest.approx((0.20, 0.0, 0.0))


def test_pose_stamped_is_the_logs_pose_in_enu(flight: Path, exported: tuple[str, Path]) -> None:
    _, bag_dir = exported
    bag = read_bag(bag_dir, {"/airobots/pose", "/tf"})
    with open_log(flight) as log:
        pose = log.packets("POSE")
    msgs = bag.messages["/airobots/pose"]
    assert len(msgs) == len(pose) > 100
    for (t_bag, msg), t_log, rec in zip(msgs, pose.time_ns, pose.records, strict=True):
        assert t_bag == t_log
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        assert stamp == t_log and msg.header.frame_id == "map"
        p = msg.pose.position
        expected = P_ENU_NED @ np.array([rec["x_m"], rec["y_m"], rec["z_m"]])
        assert np.abs(np.array([p.x, p.y, p.z]) - expected).max() <= WIRE_RESOLUTION
        q = msg.pose.orientation
        r_enu_flu = P_ENU_NED @ r_zyx(rec["roll_rad"], rec["pitch_rad"], rec["yaw_rad"]) @ M_FLU_FRD
        assert np.abs(r_quat(q.x, q.y, q.z, q.w) - r_enu_flu).max() <= WIRE_RESOLUTION
    body = [m for _, m in bag.messages["/tf"] if m.transforms[0].child_frame_id == "base_link"]
    assert len(body) == len(pose)
    assert body[0].transforms[0].header.frame_id == "map"


def test_images_joy_and_paths_carry_the_logs_values(
    flight: Path, exported: tuple[str, Path]
) -> None:
    _, bag_dir = exported
    topics = {"/camera/left/image_raw", "/camera/left/camera_info", "/joy", "/airobots/waypoints"}
    bag = read_bag(bag_dir, topics)
    with open_log(flight) as log:
        frames = [f for _, f in log.frames(camera=0)]
        joy = log.packets("JOYSTICK")
        wps = log.packets("WAYPOINTS")
    images = [m for _, m in bag.messages["/camera/left/image_raw"]]
    assert [bytes(m.data) for m in images] == [f.data for f in frames]
    assert images[0].encoding == "rgba8" and images[0].step == images[0].width * 4
    assert images[0].header.frame_id == "camera_left_optical"
    _, info = bag.messages["/camera/left/camera_info"][0]
    # 60 deg vertical field of view (the vehicle file's stereo pair), 6 px high
    assert info.k[4] == pytest.approx(3.0 / math.tan(math.radians(30.0)))
    assert (info.width, info.height) == (frames[0].width, frames[0].height)
    _, first_joy = bag.messages["/joy"][0]
    rec = joy.records[0]
    assert first_joy.axes[0] == pytest.approx((rec["axis_a"] - 512) / 512)
    assert sum(int(b) << k for k, b in enumerate(first_joy.buttons)) == rec["buttons"]
    _, last = bag.messages["/airobots/waypoints"][-1]
    n_last = int(wps.records["count"][-1])
    last_wps = wps.records[-n_last:]
    got = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z] for p in last.poses])
    want = np.stack([last_wps["y_m"], last_wps["x_m"], -last_wps["z_m"]], axis=-1)
    assert np.abs(got - want).max() <= WIRE_RESOLUTION


def test_decoded_and_raw_packets_keep_every_field(flight: Path, exported: tuple[str, Path]) -> None:
    _, bag_dir = exported
    bag = read_bag(bag_dir, {"/airobots/packets/MSTATE", "/airobots/raw/out/OMEGA"})
    with open_log(flight) as log:
        mstate = log.packets("MSTATE")
        omega_raw = list(log.datagrams(["OMEGA"], "out"))
    for (_, msg), rec in zip(bag.messages["/airobots/packets/MSTATE"], mstate.records, strict=True):
        assert [getattr(msg, f) for f in rec.dtype.names] == list(rec.tolist())
    raws = [m for _, m in bag.messages["/airobots/raw/out/OMEGA"]]
    assert [bytes(m.data) for m in raws] == [dg.data for dg in omega_raw]
    bad = [m for m in raws if not m.valid]
    assert len(bad) == 1 and bad[0].reject_reason == "bad_crc"


def test_rerun_reads_the_mcap_storage_with_transforms_and_images(
    flight: Path, tmp_path: Path
) -> None:
    bag_dir = tmp_path / "flight_bag"
    export_ros2(flight, bag_dir, "mcap")
    rrd = tmp_path / "bag.rrd"
    subprocess.run(
        [str(RERUN), "mcap", "convert", str(bag_dir / f"{bag_dir.name}.mcap"), "-o", str(rrd)],
        check=True,
        capture_output=True,
        timeout=300,
    )
    out = subprocess.run(
        [str(RERUN), "rrd", "print", str(rrd)], check=True, capture_output=True, text=True
    ).stdout
    chunks = [line for line in out.splitlines() if "Chunk(" in line]

    def columns(entity: str) -> str:
        return " ".join(line for line in chunks if f" - {entity} - " in line)

    assert "Transform3D:translation" in columns("/tf")
    assert "Transform3D:child_frame" in columns("/tf_static")
    assert "Image:buffer" in columns("/camera/left/image_raw")
    assert "Pinhole:image_from_camera" in columns("/camera/left/camera_info")


def test_export_never_overwrites_without_force_nor_the_input(flight: Path, tmp_path: Path) -> None:
    out = tmp_path / "bag"
    export_ros2(flight, out)
    first = (out / "metadata.yaml").read_bytes()
    with pytest.raises(OutputError, match="exists; give --force"):
        export_ros2(flight, out)
    export_ros2(flight, out, "sqlite3", force=True)
    assert (out / "bag.db3").is_file() and not (out / "bag.mcap").exists()
    assert (out / "metadata.yaml").read_bytes() != first
    with pytest.raises(OutputError, match="would overwrite the input"):
        export_ros2(flight, flight, force=True)
    inside = tmp_path / "holder"
    inside.mkdir()
    shutil.copy(flight, inside / "f.mcap")
    with pytest.raises(OutputError, match="would overwrite the input"):
        export_ros2(inside / "f.mcap", inside, force=True)
    assert (inside / "f.mcap").is_file()
    with pytest.raises(OutputError, match=r"lies inside .*holder, a folder given as input"):
        export_ros2(inside, inside / "bag", force=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag", "holder"]  # nothing left behind


def test_cli_export_prints_one_line_and_refuses_bad_input(flight: Path, tmp_path: Path) -> None:
    runner = CliRunner()
    res = runner.invoke(cli, ["export", str(flight), "-o", str(tmp_path / "b"), "--clock"])
    assert res.exit_code == 0, res.output
    assert "messages on" in res.output and "(mcap," in res.output
    assert (
        read_bag(tmp_path / "b", set()).topics["/clock"][1] == _log_counts(flight)["/vehicle/pose"]
    )
    res = runner.invoke(cli, ["export", str(flight), "-o", str(tmp_path / "b")])
    assert res.exit_code == 2 and "--force" in res.output and "Traceback" not in res.output
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    res = runner.invoke(cli, ["export", str(junk), "-o", str(tmp_path / "c")])
    assert res.exit_code == 2 and res.output.count("\n") == 1 and "error:" in res.output
    assert not (tmp_path / "c").exists()


def test_time_sim_stamps_with_the_simulators_clock(flight: Path, tmp_path: Path) -> None:
    export_ros2(flight, tmp_path / "bag", time_base="sim", clock=True)
    bag = read_bag(tmp_path / "bag", {"/airobots/pose", "/airobots/raw/in/WRENCH", "/clock"})
    with open_log(flight) as log:
        pose = log.packets("POSE")
        wrench = list(log.datagrams(["WRENCH"], "in"))
    # the golden flight's POSE ticks are the simulator's time, 1e-4 s each, from 0
    sim_ns = pose.records["timestamp"].astype(np.int64) * 100_000
    stamps = [
        m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
        for _, m in bag.messages["/airobots/pose"]
    ]
    assert stamps == sim_ns.tolist()
    assert [t for t, _ in bag.messages["/airobots/pose"]] == sim_ns.tolist()
    assert [m.clock.nanosec + m.clock.sec * 10**9 for _, m in bag.messages["/clock"]] == stamps
    raws = bag.messages["/airobots/raw/in/WRENCH"]
    assert [m.receive_time_ns for _, m in raws] == [dg.receive_time_ns for dg in wrench]
    times = [t for t, _ in raws]
    assert times == sorted(times) and 0 <= times[0] < 10**9
    with pytest.raises(LogError, match="no POSE"):
        empty = tmp_path / "nopose.mcap"
        from airobots.recorder.flight_recorder import FlightRecorder

        FlightRecorder(empty).close()
        export_ros2(empty, tmp_path / "bag2", time_base="sim")


def test_force_replaces_a_bag_only_never_a_folder_of_other_files(
    flight: Path, tmp_path: Path
) -> None:
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me", encoding="utf-8")
    with pytest.raises(OutputError, match="folder with other files"):
        export_ros2(flight, mine, force=True)
    assert (mine / "notes.txt").read_text(encoding="utf-8") == "keep me"
    bag = tmp_path / "bag"
    export_ros2(flight, bag)
    with pytest.raises(OutputError, match="lies inside"):
        export_ros2(flight, bag / "inner", force=True)
    empty = tmp_path / "empty"
    empty.mkdir()
    export_ros2(flight, empty, force=True)  # an empty folder is no one's files
    assert (empty / "metadata.yaml").is_file()
    export_ros2(flight, bag, force=True)  # a bag replaces a bag
    assert (bag / "metadata.yaml").is_file()

"""ROS 2 bags (a rosbag2 folder, sqlite3 or mcap, or one ROS 2 .mcap file) -> POSE and frames.

One pose source becomes POSE datagrams (NED position, ZYX attitude of FRD
in NED), so a flight recorded in ROS 2 replays and compares like ours:

- `geometry_msgs/msg/PoseStamped`, `PoseWithCovarianceStamped` and
  `nav_msgs/msg/Odometry`: world ENU and body FLU (REP-103); a frame id
  ending in `_ned` (PX4's and MAVROS's `map_ned`, `odom_ned`) is taken as
  NED with an FRD body already;
- `tf2_msgs/msg/TFMessage`: the transforms whose child is `--frame` (its
  parent taken as the ENU world);
- `px4_msgs/msg/VehicleOdometry`: NED and FRD already; its `timestamp` is
  the autopilot's boot clock, so the bag's time is used.

`--pose-topic` and `--frame` choose; without them the one pose-like topic
is taken (among several, the one in a world frame: map, odom, world), or
the error names the candidates. Every `sensor_msgs/msg/Image` topic
(rgba8, rgb8, bgra8, bgr8, mono8) becomes a camera of IMAGE fragments:
a topic naming left, right or operator takes that camera, the others the
free ones in topic order. Times: a message's header stamp when it has one
(else the bag's receive time), in ns; a bag `airobots export` wrote keeps the
simulator's clock in `/airobots/packets/POSE`, whose Timestamps the POSE take
(the header stamps, the receive times, stay their log time).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from airobots.codecs import CAMERA_NAMES, fragment_frame, ticks_from_ns
from airobots.errors import LogError, PacketError
from airobots.models import frames
from airobots.recorder.events import INFO
from airobots.recorder.flight_recorder import FlightRecorder
from airobots.recorder.importers import ImportReport, record_pose
from airobots.recorder.ros2_types import VEHICLE_ODOMETRY, our_types, typestore

POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
POSE_COV = "geometry_msgs/msg/PoseWithCovarianceStamped"
ODOMETRY = "nav_msgs/msg/Odometry"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
IMAGE = "sensor_msgs/msg/Image"
POSE_TYPES = (POSE_STAMPED, POSE_COV, ODOMETRY, VEHICLE_ODOMETRY)
# a bag `airobots export` wrote: its pose topic, and beside it every POSE decoded with the
# wire Timestamp (the simulator's clock), which header stamps (receive time) do not keep
EXPORTED_POSE = "/airobots/pose"
EXPORTED_PACKETS = "/airobots/packets/POSE"
AIROBOTS_POSE = "airobots_msgs/msg/Pose"
WORLD_FRAMES = ("map", "odom", "world", "map_ned", "odom_ned", "world_ned", "")
# bytes a pixel and the order of R, G, B (None: grey) of the encodings read
ENCODINGS: dict[str, tuple[int, tuple[int, int, int] | None, int | None]] = {
    "rgba8": (4, (0, 1, 2), 3),
    "rgb8": (3, (0, 1, 2), None),
    "bgra8": (4, (2, 1, 0), 3),
    "bgr8": (3, (2, 1, 0), None),
    "mono8": (1, None, None),
}


@dataclass(frozen=True)
class PoseSource:
    """The chosen pose: a topic, and for TFMessage the child frame."""

    topic: str
    msgtype: str
    frame: str | None = None

    def describe(self) -> str:
        """'topic (type)' or 'topic child frame F'."""
        if self.frame is not None:
            return f"{self.topic} child frame {self.frame!r}"
        return f"{self.topic} ({self.msgtype})"


def open_bag(path: Path) -> Any:
    """An open rosbags AnyReader of `path` with our types (VehicleOdometry, airobots_msgs)
    added where the bag lacks them; LogError if it is not a ROS 2 bag."""
    from rosbags.highlevel import AnyReader, AnyReaderError

    try:
        reader = AnyReader([path], default_typestore=typestore())
        reader.open()
    except (AnyReaderError, OSError, KeyError, ValueError) as err:
        raise LogError(f"{path} is not a readable ROS 2 bag: {err}") from err
    missing = {k: v for k, v in our_types().items() if k not in reader.typestore.fielddefs}
    needed = {c.msgtype for c in reader.connections}
    if needed & set(missing):
        reader.typestore.register(missing)
    return reader


def _messages(reader: Any, conns: list[Any]) -> Iterator[tuple[Any, int, Any]]:
    """(connection, bag time ns, message) of `conns` (none: no messages, not all of them)."""
    from rosbags.highlevel import AnyReaderError

    if not conns:
        return

    try:
        for conn, t, raw in reader.messages(connections=conns):
            yield conn, t, reader.deserialize(raw, conn.msgtype)
    except (AnyReaderError, KeyError, ValueError) as err:
        raise LogError(f"cannot read the bag's messages: {err}") from err


def _stamp_ns(msg: Any, bag_ns: int) -> int:
    header = getattr(msg, "header", None)
    if header is None:
        return bag_ns
    t = int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
    return t if t > 0 else bag_ns


def _tf_children(reader: Any, conns: list[Any]) -> list[str]:
    children: set[str] = set()
    for _, _, msg in _messages(reader, conns):
        children.update(tr.child_frame_id for tr in msg.transforms)
    return sorted(children)


def _first_frame_id(reader: Any, conn: Any) -> str | None:
    for _, _, msg in _messages(reader, [conn]):
        header = getattr(msg, "header", None)
        return None if header is None else str(header.frame_id)
    return None


def choose_pose(
    reader: Any, path: Path, pose_topic: str | None, frame: str | None
) -> PoseSource | None:
    """The pose source named by `pose_topic`/`frame`, else the one the bag offers; None if
    it has none (images only); LogError naming the candidates when it cannot choose."""
    by_topic: dict[str, list[Any]] = {}
    for conn in reader.connections:
        by_topic.setdefault(conn.topic, []).append(conn)
    types = {t: cs[0].msgtype for t, cs in by_topic.items()}
    tf_topics = sorted(t for t, m in types.items() if m == TF_MESSAGE)
    if pose_topic is not None:
        if pose_topic not in types:
            raise LogError(
                f"{path.name} has no topic {pose_topic}; it has {', '.join(sorted(types))}"
            )
        msgtype = types[pose_topic]
        if msgtype == TF_MESSAGE:
            if frame is None:
                children = _tf_children(reader, by_topic[pose_topic])
                raise LogError(
                    f"{pose_topic} is a TFMessage: choose its child frame with --frame "
                    f"({', '.join(children) or 'it has no transforms'})"
                )
            return PoseSource(pose_topic, msgtype, frame)
        if msgtype not in POSE_TYPES:
            raise LogError(
                f"{pose_topic} is {msgtype}, not a pose (PoseStamped, PoseWithCovarianceStamped, "
                "Odometry, TFMessage, px4_msgs VehicleOdometry)"
            )
        return PoseSource(pose_topic, msgtype)
    if frame is not None:
        if not tf_topics:
            raise LogError(f"--frame {frame}: {path.name} has no TFMessage topic")
        return PoseSource(tf_topics[0] if "/tf" not in tf_topics else "/tf", TF_MESSAGE, frame)
    candidates = sorted(t for t, m in types.items() if m in POSE_TYPES)
    if len(candidates) > 1:  # a vehicle pose is given in a world frame; an arm's is not
        in_world = [
            t
            for t in candidates
            if types[t] == VEHICLE_ODOMETRY
            or _first_frame_id(reader, by_topic[t][0]) in WORLD_FRAMES
        ]
        candidates = in_world if len(in_world) == 1 else candidates
    if len(candidates) == 1:
        return PoseSource(candidates[0], types[candidates[0]])
    if candidates:
        raise LogError(
            f"{path.name} has {len(candidates)} pose topics, choose one with --pose-topic: "
            + ", ".join(f"{t} ({types[t].rsplit('/', 1)[-1]})" for t in candidates)
        )
    if tf_topics:
        children = _tf_children(reader, [c for t in tf_topics for c in by_topic[t]])
        if children:
            raise LogError(
                f"{path.name} has poses only in {', '.join(tf_topics)}: choose a child frame "
                f"with --frame ({', '.join(children)})"
            )
    return None


def exported_ticks(reader: Any, source: PoseSource | None) -> dict[int, list[int]] | None:
    """For a pose read from an exported bag's `/airobots/pose`: per header stamp (ns), the
    POSE Timestamps (ticks) of the `/airobots/packets/POSE` messages stamped alike, last
    first (popped in order); None for any other bag (its header stamps are its clock)."""
    if source is None or source.topic != EXPORTED_POSE or source.msgtype != POSE_STAMPED:
        return None
    conns = [
        c for c in reader.connections if c.topic == EXPORTED_PACKETS and c.msgtype == AIROBOTS_POSE
    ]
    if not conns:
        return None
    out: dict[int, list[int]] = {}
    for _, bag_ns, msg in _messages(reader, conns):
        out.setdefault(_stamp_ns(msg, bag_ns), []).append(int(msg.timestamp))
    for ticks in out.values():
        ticks.reverse()
    return out


@dataclass
class _Poses:
    """The pose source's samples as read: times (ns), positions and quaternions (x, y, z, w)
    in their own frames, and whether each is NED/FRD already (else ENU/FLU)."""

    time_ns: list[int]
    pos: list[tuple[float, float, float]]
    quat: list[tuple[float, float, float, float]]
    ned: list[bool]

    def add(self, t: int, pos: Any, q_xyzw: Any, ned: bool) -> None:
        self.time_ns.append(t)
        self.pos.append((float(pos[0]), float(pos[1]), float(pos[2])))
        self.quat.append((float(q_xyzw[0]), float(q_xyzw[1]), float(q_xyzw[2]), float(q_xyzw[3])))
        self.ned.append(ned)

    def in_ned(self) -> tuple[np.ndarray, np.ndarray]:
        """((N, 3) NED positions in m, (N, 3) wire roll, pitch, yaw in rad), in one go."""
        if not self.time_ns:
            return np.empty((0, 3)), np.empty((0, 3))
        pos, quat = np.array(self.pos), np.array(self.quat)
        ned = np.array(self.ned)[:, None]
        pos_ned = np.where(ned, pos, frames.enu_to_ned(pos))
        with np.errstate(invalid="ignore", divide="ignore"):  # a zero quaternion: skipped
            q_ned = np.where(ned, quat, frames.quat_ned_frd_from_enu_flu(quat))
            euler = np.stack(frames.euler_zyx_from_quats_xyzw(q_ned), axis=-1)
        return pos_ned, euler


def _read_poses(msgtype: str, msg: Any, bag_ns: int, frame: str | None, out: _Poses) -> None:
    """Add every pose one message holds to `out`."""
    if msgtype == VEHICLE_ODOMETRY:  # the autopilot's boot clock: take the bag's time
        w, x, y, z = msg.q
        out.add(bag_ns, msg.position, (x, y, z, w), True)
        return
    if msgtype == TF_MESSAGE:
        for tr in msg.transforms:
            if tr.child_frame_id == frame:
                p, q = tr.transform.translation, tr.transform.rotation
                ned = str(tr.header.frame_id).endswith("_ned")
                out.add(_stamp_ns(tr, bag_ns), (p.x, p.y, p.z), (q.x, q.y, q.z, q.w), ned)
        return
    # Odometry and PoseWithCovarianceStamped hold a PoseWithCovariance
    pose = msg.pose if msgtype == POSE_STAMPED else msg.pose.pose
    p, q = pose.position, pose.orientation
    ned = str(msg.header.frame_id).endswith("_ned")
    out.add(_stamp_ns(msg, bag_ns), (p.x, p.y, p.z), (q.x, q.y, q.z, q.w), ned)


def to_rgba(msg: Any) -> bytes | None:
    """A sensor_msgs/Image as RGBA8 bytes, rows top to bottom; None for other encodings."""
    spec = ENCODINGS.get(str(msg.encoding).lower())
    if spec is None:
        return None
    bpp, rgb, alpha = spec
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.asarray(msg.data, dtype=np.uint8)
    if h <= 0 or w <= 0 or step < w * bpp or data.size < step * h:
        return None
    rows = data[: step * h].reshape(h, step)[:, : w * bpp].reshape(h, w, bpp)
    out = np.empty((h, w, 4), dtype=np.uint8)
    if rgb is None:
        out[..., :3] = rows[..., :1]
    else:
        out[..., :3] = rows[..., list(rgb)]
    out[..., 3] = rows[..., alpha] if alpha is not None else 255
    return out.tobytes()


def _camera_ids(topics: list[str]) -> dict[str, int]:
    """Image topic -> camera id: one naming a camera takes it, the rest the free ids."""
    ids: dict[str, int] = {}
    for topic in topics:
        for cam, name in CAMERA_NAMES.items():
            if name in topic.lower() and cam not in ids.values():
                ids[topic] = cam
                break
    free = [c for c in CAMERA_NAMES if c not in ids.values()]
    for topic in topics:
        if topic not in ids and free:
            ids[topic] = free.pop(0)
    return ids


def _usable(
    reader: Any, path: Path, pose_topic: str | None, frame: str | None
) -> tuple[PoseSource | None, dict[str, int]]:
    """The pose source and the image topic -> camera id map; LogError if there is neither."""
    source = choose_pose(reader, path, pose_topic, frame)
    cameras = _camera_ids(sorted({c.topic for c in reader.connections if c.msgtype == IMAGE}))
    if source is None and not cameras:
        topics = ", ".join(sorted({f"{c.topic} ({c.msgtype})" for c in reader.connections}))
        raise LogError(
            f"{path.name} has no usable topic (PoseStamped, PoseWithCovarianceStamped, "
            f"Odometry, TFMessage, px4_msgs VehicleOdometry, Image); it has {topics or 'none'}"
        )
    return source, cameras


def check_ros2(
    path: Path, pose_topic: str | None = None, frame: str | None = None, **_: Any
) -> None:
    """Raise the LogError `import_ros2` would for this bag and choice, before any output is
    opened: not a bag, no such topic, no usable topic, candidates to choose from."""
    reader = open_bag(path)
    try:
        _usable(reader, path, pose_topic, frame)
    finally:
        reader.close()


def import_ros2(
    path: Path,
    recorder: FlightRecorder,
    pose_topic: str | None = None,
    frame: str | None = None,
    progress: bool = False,
) -> ImportReport:
    """Read the ROS 2 bag `path` into `recorder`: one pose source as POSE, images as IMAGE."""
    report = ImportReport(source=str(path), format="ros2")
    reader = open_bag(path)
    try:
        source, cameras = _usable(reader, path, pose_topic, frame)
        image_topics = sorted({c.topic for c in reader.connections if c.msgtype == IMAGE})
        wanted = [
            c
            for c in reader.connections
            if (source is not None and c.topic == source.topic) or c.topic in cameras
        ]
        start_ns = int(reader.start_time) if reader.connections else 0
        what = source.describe() if source else "no pose"
        recorder.log_event(start_ns, INFO, "ros2", f"ROS 2 bag {path.name}: pose from {what}")
        for topic in image_topics:
            if topic not in cameras:
                report.skip("image_topic_beyond_three_cameras")
        bar: Any = None
        if progress:
            from tqdm import tqdm

            total = sum(c.msgcount for c in wanted)
            bar = tqdm(total=total, unit="msg", desc="import", leave=False)
        # poses first, converted in one numpy pass; then merged in time with the images
        poses = _Poses([], [], [], [])
        pose_conns = [c for c in wanted if source is not None and c.topic == source.topic]
        for conn, bag_ns, msg in _messages(reader, pose_conns):
            report.frames_read += 1
            assert source is not None
            _read_poses(conn.msgtype, msg, bag_ns, source.frame, poses)
            if bar is not None:
                bar.update()
        pos_ned, euler = poses.in_ned()
        # the sim clock of an exported flight: receive times stay the log's time
        wire = exported_ticks(reader, source)
        finite = np.isfinite(pos_ned).all(axis=1) & np.isfinite(euler).all(axis=1)
        next_pose = 0

        def poses_until(t_end: int | None) -> None:
            nonlocal next_pose
            while next_pose < len(poses.time_ns) and (
                t_end is None or poses.time_ns[next_pose] <= t_end
            ):
                k = next_pose
                next_pose += 1
                if not finite[k]:
                    report.skip("not_finite")
                    continue
                x, y, z = pos_ned[k].tolist()
                roll, pitch, yaw = euler[k].tolist()
                t = poses.time_ns[k]
                same = wire.get(t) if wire is not None else None
                ticks = same.pop() if same else None
                record_pose(recorder, report, t, (x, y, z), (roll, pitch, yaw), ticks)

        seq = dict.fromkeys(cameras.values(), 0)
        image_conns = [c for c in wanted if c.topic in cameras]
        for conn, bag_ns, msg in _messages(reader, image_conns):
            report.frames_read += 1
            if bar is not None:
                bar.update()
            cam = cameras[conn.topic]
            rgba = to_rgba(msg)
            if rgba is None:
                report.skip("unsupported_image")
                continue
            t = _stamp_ns(msg, bag_ns)
            poses_until(t)
            try:
                fragments = fragment_frame(
                    cam, seq[cam], int(msg.width), int(msg.height), rgba, ticks_from_ns(t, 32)
                )
            except PacketError:
                report.skip("unsupported_image")
                continue
            seq[cam] = (seq[cam] + 1) & 0xFFFFFFFF
            for fragment in fragments:
                recorder.record("out", fragment.pack(), time_ns=t)
                report.recorded(t)
        poses_until(None)
        if bar is not None:
            bar.close()
    finally:
        reader.close()
    return report


__all__ = ["PoseSource", "check_ros2", "choose_pose", "import_ros2", "open_bag", "to_rgba"]

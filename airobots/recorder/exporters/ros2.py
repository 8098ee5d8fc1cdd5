"""A flight log -> a ROS 2 bag (rosbag2 folder, mcap or sqlite3 storage), written with rosbags.

One pass over the log's datagrams in arrival order. Every datagram goes to
`/airobots/raw/<in|out>/<TYPE>` (`airobots_msgs/msg/RawDatagram`), every
valid one decoded to `/airobots/packets/<TYPE>` (`airobots_msgs/msg/<Name>`),
and the standard messages follow from the decoded packets (see `TOPICS`).
Bag time and header stamps are the log's time of each datagram (ns): the
flight's clock. `/tf_static` (the manipulator base and the cameras on
`base_link`, the optical frames) is written once at the log's start with
transient_local durability, as `robot_state_publisher` offers it, so
RViz and Foxglove show the static frames.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer

from airobots.codecs import CAMERA_NAMES, FrameAssembler, PacketType, TimestampUnwrapper, decode
from airobots.errors import LogError, PacketError
from airobots.log.pieces import FlightSpec, describe, flight_files, guarded_paths
from airobots.outputs import check_output_tree
from airobots.recorder.exporters import ros2_messages as rm
from airobots.recorder.exporters.log_source import attached_vehicle, open_source
from airobots.recorder.ros2_types import RAW_DATAGRAM, decoded_msgtype, msg_definitions, typestore

STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}

TOPIC_TF = "/tf"
TOPIC_TF_STATIC = "/tf_static"
TOPIC_CLOCK = "/clock"
TOPIC_POSE = "/airobots/pose"
TOPIC_EE_POSE = "/airobots/end_effector/pose"
TOPIC_EE_WRENCH = "/airobots/end_effector/wrench"
TOPIC_EE_WRENCH_CMD = "/airobots/end_effector/wrench_command"
TOPIC_WRENCH = "/airobots/wrench"
TOPIC_JOY = "/joy"
TOPIC_GYRO = "/airobots/gyro"
TOPIC_JOINTS = "/airobots/delta/joint_states"
TOPIC_JOINT_CMD = "/airobots/delta/joint_commands"
TOPIC_WAYPOINTS = "/airobots/waypoints"
TOPIC_PLANNED = "/airobots/planned_path"

# topic -> (message type, what it carries) for the standard messages
TOPICS: dict[str, tuple[str, str]] = {
    TOPIC_TF: (
        "tf2_msgs/msg/TFMessage",
        "map -> base_link (POSE), manipulator_base -> end_effector (MSTATE)",
    ),
    TOPIC_TF_STATIC: ("tf2_msgs/msg/TFMessage", "manipulator base, cameras, optical frames"),
    TOPIC_CLOCK: ("rosgraph_msgs/msg/Clock", "the flight's clock at every POSE (--clock)"),
    TOPIC_POSE: ("geometry_msgs/msg/PoseStamped", "vehicle pose in map (ENU), body FLU"),
    TOPIC_EE_POSE: ("geometry_msgs/msg/PoseStamped", "end-effector pose in manipulator_base"),
    TOPIC_EE_WRENCH: ("geometry_msgs/msg/WrenchStamped", "measured end-effector force (MSTATE)"),
    TOPIC_EE_WRENCH_CMD: (
        "geometry_msgs/msg/WrenchStamped",
        "commanded end-effector force (EEFORCE)",
    ),
    TOPIC_WRENCH: (
        "geometry_msgs/msg/WrenchStamped",
        "vehicle wrench command (WRENCH), base_link FLU",
    ),
    TOPIC_JOY: ("sensor_msgs/msg/Joy", "joypad axes -1..1 and buttons (JOYSTICK)"),
    TOPIC_GYRO: (
        "geometry_msgs/msg/Vector3Stamped",
        "gyro body rate in rad/s (OMEGA), base_link FLU",
    ),
    TOPIC_JOINTS: (
        "sensor_msgs/msg/JointState",
        "delta joint angles from MSTATE (inverse kinematics)",
    ),
    TOPIC_JOINT_CMD: ("sensor_msgs/msg/JointState", "delta and tool torques commanded (MINPUTS)"),
    TOPIC_WAYPOINTS: ("nav_msgs/msg/Path", "released waypoints (WAYPOINTS), map"),
    TOPIC_PLANNED: ("nav_msgs/msg/Path", "from the vehicle's last position through the waypoints"),
}

_INFINITE = QosTime(sec=9223372036, nsec=854775807)  # rclcpp's "no deadline/lifespan"


def _qos(durability: QosDurability, depth: int) -> Qos:
    return Qos(
        history=QosHistory.KEEP_LAST,
        depth=depth,
        reliability=QosReliability.RELIABLE,
        durability=durability,
        deadline=_INFINITE,
        lifespan=_INFINITE,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=_INFINITE,
        avoid_ros_namespace_conventions=False,
    )


QOS_LATCHED = _qos(QosDurability.TRANSIENT_LOCAL, 1)
QOS_STREAM = _qos(QosDurability.VOLATILE, 10)


def camera_topics(name: str) -> tuple[str, str]:
    """(image topic, camera_info topic) of camera `name`."""
    return f"/camera/{name}/image_raw", f"/camera/{name}/camera_info"


def raw_topic(direction: str, packet_type: str) -> str:
    """The bag topic of raw datagrams of one direction and packet type name."""
    return f"/airobots/raw/{direction}/{packet_type}"


def decoded_topic(ptype: PacketType) -> str:
    """The bag topic of decoded packets of `ptype`."""
    return f"/airobots/packets/{ptype.name}"


@dataclass
class ExportReport:
    """What an export wrote: messages per topic, what it skipped and why, how long it took."""

    source: str
    output: str
    storage: str
    counts: dict[str, int] = field(default_factory=dict)  # topic -> messages written
    skipped: dict[str, int] = field(default_factory=dict)  # reason -> count
    datagrams: int = 0
    seconds: float = 0.0

    @property
    def messages(self) -> int:
        """Messages written, all topics."""
        return sum(self.counts.values())

    def skip(self, reason: str) -> None:
        """Count something not exported."""
        self.skipped[reason] = self.skipped.get(reason, 0) + 1

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready report."""
        return {
            "source": self.source,
            "output": self.output,
            "storage": self.storage,
            "datagrams": self.datagrams,
            "messages": self.messages,
            "counts": dict(sorted(self.counts.items())),
            "skipped": dict(self.skipped),
            "seconds": self.seconds,
        }


class _BagOut:
    """A rosbags Writer with one connection per topic, added on first use."""

    def __init__(self, writer: Writer, report: ExportReport) -> None:
        self.writer = writer
        self.report = report
        self.store = typestore()
        self._conns: dict[str, tuple[Any, Callable[[Any, str], Any]]] = {}

    def write(
        self, topic: str, msgtype: str, time_ns: int, msg: Any, qos: Qos = QOS_STREAM
    ) -> None:
        """Serialize `msg` (CDR) onto `topic` at bag time `time_ns` (ns)."""
        entry = self._conns.get(topic)
        if entry is None:
            conn = self.writer.add_connection(
                topic, msgtype, typestore=self.store, offered_qos_profiles=[qos]
            )
            entry = (conn, self.store.serialize_cdr)
            self._conns[topic] = entry
            self.report.counts[topic] = 0
        conn, serialize = entry
        self.writer.write(conn, int(time_ns), serialize(msg, msgtype))
        self.report.counts[topic] += 1


class _Exporter:
    """The per-datagram work of one export."""

    def __init__(
        self,
        bag: _BagOut,
        factory: rm.MessageFactory,
        clock: bool,
        time_of: Callable[[int], int],
    ) -> None:
        self.bag = bag
        self.time_of = time_of
        self.f = factory
        self.decoded = rm.DecodedFactory(bag.store, factory)
        self.clock = clock
        self.assembler = FrameAssembler()
        self.last_pos_ned: tuple[float, float, float] | None = None
        self.decodable = set(msg_definitions())
        self.handlers: dict[PacketType, Callable[[int, Any], None]] = {
            PacketType.POSE: self._pose,
            PacketType.MSTATE: self._mstate,
            PacketType.EEFORCE: self._eeforce,
            PacketType.WRENCH: self._wrench,
            PacketType.JOYSTICK: self._joystick,
            PacketType.OMEGA: self._omega,
            PacketType.MINPUTS: self._minputs,
            PacketType.WAYPOINTS: self._waypoints,
        }

    def _w(self, topic: str, t: int, msg: Any) -> None:
        self.bag.write(topic, TOPICS[topic][0], t, msg)

    def datagram(self, dg: Any) -> None:
        """One recorded datagram: raw, decoded, and the standard messages it makes."""
        t = self.time_of(dg.receive_time_ns)
        msg = self.bag.store.types[RAW_DATAGRAM](
            header=self.f.header(t),
            data=self._bytes(dg.data),
            receive_time_ns=int(dg.receive_time_ns),
            src_host=dg.src[0],
            src_port=int(dg.src[1]),
            dst_host=dg.dst[0],
            dst_port=int(dg.dst[1]),
            valid=bool(dg.valid),
            reject_reason=dg.reject_reason,
            direction=dg.direction,
            packet_type=dg.packet_type,
        )
        self.bag.write(raw_topic(dg.direction, dg.packet_type), RAW_DATAGRAM, t, msg)
        if not dg.valid:
            return
        try:
            packet = decode(dg.data)
        except PacketError:  # valid when recorded, not now: a newer codec's range check
            self.bag.report.skip("undecodable")
            return
        ptype = type(packet).TYPE
        msgtype = decoded_msgtype(ptype, type(packet).__name__)
        if msgtype in self.decodable:
            self.bag.write(
                decoded_topic(ptype), msgtype, t, self.decoded.message(msgtype, t, packet)
            )
        else:
            self.bag.report.skip(f"no_msg_definition_{ptype.name}")
        if ptype == PacketType.IMAGE:
            self._image(t, dg.data)
            return
        handler = self.handlers.get(ptype)
        if handler is not None:
            handler(t, packet)

    @staticmethod
    def _bytes(data: bytes) -> Any:
        return np.frombuffer(data, dtype=np.uint8)

    def _pose(self, t: int, p: Any) -> None:
        pos, q = self.f.vehicle_pose(p)
        self._w(TOPIC_POSE, t, self.f.pose_stamped(t, rm.WORLD, pos, q))
        tf = self.f.transform(t, rm.WORLD, rm.BODY, pos, q)
        self._w(TOPIC_TF, t, self.f.tf_message([tf]))
        self.last_pos_ned = (p.x_m, p.y_m, p.z_m)
        if self.clock:
            clock = self.bag.store.types["rosgraph_msgs/msg/Clock"](clock=self.f.stamp(t))
            self._w(TOPIC_CLOCK, t, clock)

    def _mstate(self, t: int, m: Any) -> None:
        pos, q = self.f.end_effector(m)
        self._w(TOPIC_EE_POSE, t, self.f.pose_stamped(t, rm.MANIPULATOR_BASE, pos, q))
        tf = self.f.transform(t, rm.MANIPULATOR_BASE, rm.END_EFFECTOR, pos, q)
        self._w(TOPIC_TF, t, self.f.tf_message([tf]))
        force = rm.frames.frd_to_flu((m.fx_n, m.fy_n, m.fz_n))
        self._w(TOPIC_EE_WRENCH, t, self.f.wrench(t, rm.MANIPULATOR_BASE, force, (0, 0, 0)))
        joints = self.f.joint_state(t, rm.DELTA_JOINTS, self.f.delta_angles(m), [])
        self._w(TOPIC_JOINTS, t, joints)

    def _eeforce(self, t: int, e: Any) -> None:
        force = rm.frames.frd_to_flu((e.fx_n, e.fy_n, e.fz_n))
        torque = rm.frames.frd_to_flu((0.0, 0.0, e.tau_z_nm))
        self._w(TOPIC_EE_WRENCH_CMD, t, self.f.wrench(t, rm.MANIPULATOR_BASE, force, torque))

    def _wrench(self, t: int, w: Any) -> None:
        force = rm.frames.frd_to_flu((w.fx_n, w.fy_n, w.fz_n))
        torque = rm.frames.frd_to_flu((w.tau_x_nm, w.tau_y_nm, w.tau_z_nm))
        self._w(TOPIC_WRENCH, t, self.f.wrench(t, rm.BODY, force, torque))

    def _joystick(self, t: int, j: Any) -> None:
        self._w(TOPIC_JOY, t, self.f.joy(t, j))

    def _omega(self, t: int, o: Any) -> None:
        self._w(TOPIC_GYRO, t, self.f.gyro(t, o))

    def _minputs(self, t: int, m: Any) -> None:
        effort = (m.tau1_nm, m.tau2_nm, m.tau3_nm, m.tau4_nm)
        self._w(TOPIC_JOINT_CMD, t, self.f.joint_state(t, rm.TOOL_JOINTS, [], effort))

    def _waypoints(self, t: int, w: Any) -> None:
        waypoints, planned = self.f.paths(t, w, self.last_pos_ned)
        self._w(TOPIC_WAYPOINTS, t, waypoints)
        self._w(TOPIC_PLANNED, t, planned)

    def _image(self, t: int, data: bytes) -> None:
        frame = self.assembler.feed_datagram(data)
        if frame is None:
            return
        name = CAMERA_NAMES.get(frame.camera, str(frame.camera))
        image_topic, info_topic = camera_topics(name)
        image = self.f.image(t, name, frame.width, frame.height, frame.data)
        self.bag.write(image_topic, "sensor_msgs/msg/Image", t, image)
        info = self.f.camera_info(t, name, frame.width, frame.height)
        self.bag.write(info_topic, "sensor_msgs/msg/CameraInfo", t, info)


TIMES = ("log", "sim")


def sim_clock(log: Any) -> Callable[[int], int]:
    """Log time (ns) -> the simulator's clock (ns), interpolated between POSE packets (their
    32-bit wire ticks, unwrapped), at 1:1 beyond the first and last (never below 0);
    LogError without POSE. Lockstep flights run faster than the recorder's clock, so no
    one offset would do. The POSE packets are read as the times asked for advance (an
    export asks in arrival order), so only the two around the time asked are held."""
    clock = _SimClock(log)
    if clock.first is None:
        raise LogError(f"{log.path} has no POSE to read the simulator's clock from; use --time log")
    return clock


class _SimClock:
    """`sim_clock`'s mapping, streamed: POSE samples whose log time strictly increases and
    whose sim time does not decrease (against the sample before), read on demand."""

    def __init__(self, log: Any) -> None:
        self.log = log
        self._restart()

    def _restart(self) -> None:
        self._points = self._poses()
        self.first: tuple[int, int] | None = next(self._points, None)
        self._a = self.first  # the segment [a, b) that holds the time asked
        self._b = next(self._points, None)

    def _poses(self) -> Iterator[tuple[int, int]]:
        unwrap = TimestampUnwrapper(32)
        prev: tuple[int, int] | None = None
        for batch in self.log.packet_batches("POSE"):
            for log_ns, tick in zip(
                batch.time_ns.tolist(), batch.records["timestamp"].tolist(), strict=True
            ):
                point = (int(log_ns), unwrap.unwrap_ns(int(tick)))
                if prev is None or (point[0] > prev[0] and point[1] >= prev[1]):
                    yield point
                prev = point

    def __call__(self, t_ns: int) -> int:
        first = self.first
        assert first is not None and self._a is not None
        if t_ns <= first[0]:  # a bag's times cannot go below 0
            return max(0, first[1] + (t_ns - first[0]))
        if t_ns < self._a[0]:  # asked for an earlier time: read the poses again
            self._restart()
        while self._b is not None and self._b[0] <= t_ns:
            self._a, self._b = self._b, next(self._points, None)
        a, b = self._a, self._b
        assert a is not None
        if b is None:
            return a[1] + (t_ns - a[0])
        if t_ns == a[0]:
            return a[1]
        # from the first POSE, so that float64 keeps the ns (the log's clock is ~1.8e18 ns)
        xp = [float(a[0] - first[0]), float(b[0] - first[0])]
        return round(float(np.interp(t_ns - first[0], xp, [float(a[1]), float(b[1])])))


def _write(
    bag: _BagOut,
    log: Any,
    factory: rm.MessageFactory,
    clock: bool,
    time_of: Callable[[int], int],
    progress: bool,
) -> None:
    """/tf_static at the start, then every datagram of `log` in arrival order."""
    t0 = time_of(log.start_ns)
    static = factory.tf_message(factory.static_transforms(t0))
    bag.write(TOPIC_TF_STATIC, TOPICS[TOPIC_TF_STATIC][0], t0, static, QOS_LATCHED)
    exporter = _Exporter(bag, factory, clock, time_of)
    datagrams: Any = log.datagrams()
    if progress:
        from tqdm import tqdm

        datagrams = tqdm(datagrams, total=_raw_count(log), unit="dg", desc="export", leave=False)
    for dg in datagrams:
        bag.report.datagrams += 1
        exporter.datagram(dg)


def _raw_count(log: Any) -> int:
    return sum(c.message_count for c in log.channels.values() if c.topic.startswith("/raw/"))


def _replace(staged: Path, out: Path) -> None:
    """Move the finished bag `staged` to `out`, replacing an existing `out` (already allowed)."""
    if out.exists():
        old = staged.parent / f"{out.name}.old"
        os.replace(out, old)
        os.replace(staged, out)
        if old.is_dir() and not old.is_symlink():
            shutil.rmtree(old)
        else:
            old.unlink()
    else:
        os.replace(staged, out)


def export_ros2(
    log_path: FlightSpec,
    out_dir: str | os.PathLike[str],
    storage: str = "mcap",
    *,
    force: bool = False,
    clock: bool = False,
    time_base: str = "log",
    progress: bool = False,
) -> ExportReport:
    """Write the flight log `log_path` (a file or the set of one flight:
    `airobots.log.pieces`) as a rosbag2 folder `out_dir` (`storage` mcap or
    sqlite3). Bag time and header stamps are the log's time (`time_base` "log") or the
    simulator's clock ("sim", from POSE). The bag is written beside `out_dir` and renamed
    into place when complete; an existing `out_dir` is replaced only with `force`, the
    input never."""
    if storage not in STORAGES:
        raise LogError(f"storage must be one of {', '.join(STORAGES)}, got {storage!r}")
    if time_base not in TIMES:
        raise LogError(f"time must be one of {', '.join(TIMES)}, got {time_base!r}")
    # never over, nor inside, any piece of the set or a folder named as the set
    out = check_output_tree(guarded_paths(log_path), out_dir, force, marker="metadata.yaml")
    report = ExportReport(describe(flight_files(log_path)), str(out), storage)
    started = time.perf_counter()
    with open_source(log_path) as log:
        factory = rm.MessageFactory(typestore(), attached_vehicle(log))
        time_of: Callable[[int], int] = sim_clock(log) if time_base == "sim" else int
        parent = out.parent if str(out.parent) else Path(".")
        parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(prefix=f".{out.name}.", dir=parent) as tmp:
            staged = Path(tmp) / out.name  # rosbags names the storage file after the folder
            try:
                with Writer(
                    staged, version=Writer.VERSION_LATEST, storage_plugin=STORAGES[storage]
                ) as writer:
                    _write(_BagOut(writer, report), log, factory, clock, time_of, progress)
            except OSError as err:
                raise LogError(f"cannot write {out}: {err.strerror or err}") from err
            _replace(staged, out)
    report.seconds = time.perf_counter() - started
    return report

"""Topics the recorder derives from the datagrams: the z-up poses and transforms of
the vehicle and the end-effector, the released waypoints and the planned path.

Bodies are hand-encoded protobuf (`airobots.log.wire_pb`) on the hot paths. Events
are `recorder.events`, camera images `recorder.images`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from airobots.codecs import PacketType, Waypoints
from airobots.log import layout, schemas, wire_pb
from airobots.models.frames import ee_pose_flu, pose_zup_from_ned


class Message(NamedTuple):
    """A message to write beside a datagram."""

    topic: str
    schema: str  # schema name
    data: bytes  # serialized body


def vehicle_pose_messages(times: Sequence[int], rec: np.ndarray) -> list[list[Message]]:
    """Per POSE record (NED, ZYX): its /vehicle/pose and /tf messages in the z-up world."""
    pos, quat = pose_zup_from_ned(
        rec["x_m"], rec["y_m"], rec["z_m"], rec["roll_rad"], rec["pitch_rad"], rec["yaw_rad"]
    )
    poses = wire_pb.poses_in_frame(list(times), layout.WORLD_FRAME, pos, quat)
    tfs = wire_pb.frame_transforms(list(times), layout.WORLD_FRAME, layout.BODY_FRAME, pos, quat)
    return [
        [
            Message(layout.TOPIC_VEHICLE_POSE, "foxglove.PoseInFrame", p),
            Message(layout.TOPIC_TF, "foxglove.FrameTransform", tf),
        ]
        for p, tf in zip(poses, tfs, strict=True)
    ]


def ee_pose_messages(
    times: Sequence[int], rec: np.ndarray, base_offset_flu_m: tuple[float, float, float]
) -> list[list[Message]]:
    """Per MSTATE record: the end-effector's pose and /tf in base_link (FLU, m)."""
    pos, quat = ee_pose_flu(
        rec["px_m"], rec["py_m"], rec["pz_m"], rec["yaw_rad"], base_offset_flu_m
    )
    poses = wire_pb.poses_in_frame(list(times), layout.BODY_FRAME, pos, quat)
    tfs = wire_pb.frame_transforms(list(times), layout.BODY_FRAME, layout.EE_FRAME, pos, quat)
    return [
        [
            Message(layout.TOPIC_EE_POSE, "foxglove.PoseInFrame", p),
            Message(layout.TOPIC_TF, "foxglove.FrameTransform", tf),
        ]
        for p, tf in zip(poses, tfs, strict=True)
    ]


def waypoint_poses_message(
    packet: Waypoints, time_ns: int, start_ned: tuple[float, float, float] | None
) -> bytes:
    """foxglove.PosesInFrame through the released waypoints in the z-up world,
    starting from `start_ned` (the vehicle's last position) when given."""
    from foxglove_schemas_protobuf.PosesInFrame_pb2 import PosesInFrame

    msg = PosesInFrame(frame_id=layout.WORLD_FRAME)
    msg.timestamp.FromNanoseconds(time_ns)
    points = [(w.x_m, w.y_m, w.z_m, w.yaw_rad) for w in packet.waypoints]
    if start_ned is not None and points:
        points.insert(0, (*start_ned, points[0][3]))
    if points:
        arr = np.array(points, dtype=np.float64)
        zeros = np.zeros(len(arr))
        pos, quat = pose_zup_from_ned(arr[:, 0], arr[:, 1], arr[:, 2], zeros, zeros, arr[:, 3])
        for p, q in zip(pos.tolist(), quat.tolist(), strict=True):
            pose = msg.poses.add()
            pose.position.x, pose.position.y, pose.position.z = p
            pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = q
    return msg.SerializeToString()


def waypoints_messages(
    packet: Waypoints, time_ns: int, last_pose_ned: tuple[float, float, float] | None
) -> list[Message]:
    """A WAYPOINTS packet decoded, its waypoints as poses, and the planned path through
    them from the vehicle's last position."""
    return [
        Message(
            layout.decoded_topic(PacketType.WAYPOINTS),
            schemas.WAYPOINT_LIST,
            schemas.waypoints_message(packet),
        ),
        Message(
            layout.TOPIC_WAYPOINTS,
            "foxglove.PosesInFrame",
            waypoint_poses_message(packet, time_ns, None),
        ),
        Message(
            layout.TOPIC_PLANNED_PATH,
            "foxglove.PosesInFrame",
            waypoint_poses_message(packet, time_ns, last_pose_ned),
        ),
    ]

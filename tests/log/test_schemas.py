"""Schemas and hand-rolled protobuf encoders, checked by the real protobuf parsers."""

from __future__ import annotations

import numpy as np
import pytest
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

from airobots.codecs import PACKET_CLASSES, PacketType, Pose, Wrench, decode_batch
from airobots.log import schemas, wire_pb


def test_every_packet_type_has_a_schema_with_its_codec_fields():
    for ptype, cls in PACKET_CLASSES.items():
        name = schemas.packet_message_name(ptype)
        desc = schemas.message_class(name).DESCRIPTOR
        if ptype == PacketType.WAYPOINTS:
            assert [f.name for f in desc.fields] == ["waypoints", "timestamp"]
            continue
        assert [f.name for f in desc.fields] == [spec.name for spec in cls.WIRE]


def test_schema_blob_is_a_self_contained_file_descriptor_set():
    blob = schemas.schema_blob("airobots.Wrench")
    fds = descriptor_pb2.FileDescriptorSet.FromString(blob.data)
    pool = descriptor_pool.DescriptorPool()
    for f in fds.file:
        pool.Add(f)
    assert pool.FindMessageTypeByName("airobots.Wrench").fields_by_name["fz_n"].type == 1  # double
    fox = descriptor_pb2.FileDescriptorSet.FromString(
        schemas.schema_blob("foxglove.PoseInFrame").data
    )
    names = [f.name for f in fox.file]
    assert "google/protobuf/timestamp.proto" in names and names[-1] == "foxglove/PoseInFrame.proto"


def test_fixed_layout_parses_back_to_the_physical_values():
    packets = [Wrench(1.5, -2.25, -9.81, 0.125, -0.5, 3.0, 8, 77), Wrench(0, 0, 0, 0, 0, 0, 0, 0)]
    batch = decode_batch(PacketType.WRENCH, [p.pack() for p in packets])
    encoded = schemas.fixed_layout(PacketType.WRENCH).encode(batch.records)
    cls = schemas.message_class("airobots.Wrench")
    for packet, data in zip(packets, encoded, strict=True):
        msg = cls.FromString(data)
        assert msg.fx_n == pytest.approx(packet.fx_n, abs=1e-6)
        assert msg.fz_n == pytest.approx(packet.fz_n, abs=1e-6)
        assert msg.buttons == packet.buttons and msg.timestamp == packet.timestamp


def test_raw_datagram_encoder_matches_protobuf():
    route = wire_pb.raw_route(("10.0.0.1", 5000), ("::1", 9020), "in", "WRENCH")
    for data in (b"", b"x" * 5, bytes(range(256)) * 3):
        for reason in (None, "bad_crc"):
            raw = wire_pb.raw_datagram(
                data, 1_765_000_000_123_456_789, route, wire_pb.raw_validity(reason)
            )
            msg = schemas.message_class(schemas.RAW_DATAGRAM).FromString(raw)
            assert msg.data == data and msg.receive_time_ns == 1_765_000_000_123_456_789
            assert (msg.src_host, msg.src_port, msg.dst_host, msg.dst_port) == (
                "10.0.0.1",
                5000,
                "::1",
                9020,
            )
            assert msg.valid == (reason is None) and msg.reject_reason == (reason or "")
            assert (msg.direction, msg.packet_type) == ("in", "WRENCH")


def test_pose_and_transform_encoders_match_foxglove():
    pos = np.array([[1.0, -2.0, 3.5], [0.0, 0.0, 0.0]])
    quat = np.array([[0.0, 0.0, 0.38268343, 0.92387953], [0.0, 0.0, 0.0, 1.0]])
    times = [1_765_000_000_000_000_001, 5]
    poses = wire_pb.poses_in_frame(times, "world", pos, quat)
    tfs = wire_pb.frame_transforms(times, "world", "base_link", pos, quat)
    for i in range(2):
        p = PoseInFrame.FromString(poses[i])
        assert p.frame_id == "world" and p.timestamp.ToNanoseconds() == times[i]
        assert (p.pose.position.x, p.pose.position.y, p.pose.position.z) == tuple(pos[i])
        assert p.pose.orientation.w == quat[i][3] and p.pose.orientation.z == quat[i][2]
        tf = FrameTransform.FromString(tfs[i])
        assert (tf.parent_frame_id, tf.child_frame_id) == ("world", "base_link")
        assert tf.translation.z == pos[i][2] and tf.rotation.w == quat[i][3]
        assert tf.timestamp.ToNanoseconds() == times[i]


def test_varint_matches_protobuf():
    cls = message_factory.GetMessageClass(schemas.message_class(schemas.RAW_DATAGRAM).DESCRIPTOR)
    for v in (1, 127, 128, 300, 65535, 2**32 - 1):  # proto3 omits 0
        assert cls(src_port=v).SerializeToString() == b"\x20" + wire_pb.varint(v)


def test_pose_fixed_layout_roundtrip():
    batch = decode_batch(PacketType.POSE, [Pose(1.0, 2.0, -3.0, 0.1, -0.2, 3.0, 9).pack()])
    msg = schemas.message_class("airobots.Pose").FromString(
        schemas.fixed_layout(PacketType.POSE).encode(batch.records)[0]
    )
    assert (msg.x_m, msg.z_m, msg.yaw_rad, msg.timestamp) == (1.0, -3.0, 3.0, 9)

"""Hand-rolled protobuf encoders for the recorder's hot path.

At 100k packets a second a protobuf call per message is the bottleneck, so
the messages written for every packet (RawDatagram, foxglove.PoseInFrame,
foxglove.FrameTransform) are encoded here: constant parts precomputed,
doubles laid out by numpy for a whole batch. Tests parse every encoder's
output with the real protobuf classes.
"""

from __future__ import annotations

import numpy as np

from airobots.log.schemas import RAW_FIELDS

NS_PER_S = 1_000_000_000


def varint(value: int) -> bytes:
    """Protobuf base-128 varint of a non-negative integer."""
    # unrolled for the sizes of ports, lengths and nanoseconds: no loop, one bytes()
    if value < 0x80:
        return bytes((value,))
    if value < 0x4000:
        return bytes((value & 0x7F | 0x80, value >> 7))
    if value < 0x200000:
        return bytes((value & 0x7F | 0x80, (value >> 7) & 0x7F | 0x80, value >> 14))
    if value < 0x10000000:
        return bytes(
            (
                value & 0x7F | 0x80,
                (value >> 7) & 0x7F | 0x80,
                (value >> 14) & 0x7F | 0x80,
                value >> 21,
            )
        )
    out = bytearray()
    while value > 0x7F:
        out.append((value & 0x7F) | 0x80)
        value >>= 7
    out.append(value)
    return bytes(out)


def _key(number: int, wire_type: int) -> bytes:
    return varint((number << 3) | wire_type)


def length_delimited(number: int, payload: bytes) -> bytes:
    """Field `number` holding `payload` (bytes, string or sub-message)."""
    return _key(number, 2) + varint(len(payload)) + payload


_SECONDS: dict[int, bytes] = {}


def timestamp_field(number: int, time_ns: int) -> bytes:
    """A google.protobuf.Timestamp field from integer ns (non-negative)."""
    sec, nanos = divmod(time_ns, NS_PER_S)
    seconds = _SECONDS.get(sec)
    if seconds is None:  # one new entry a second of log time
        if len(_SECONDS) > 4096:
            _SECONDS.clear()
        seconds = _SECONDS[sec] = b"\x08" + varint(sec) if sec else b""
    body = seconds + b"\x10" + varint(nanos) if nanos else seconds
    return bytes(((number << 3) | 2, len(body))) + body  # number < 16, body < 128 B


_RAW_NUM = {name: i for i, (name, _) in enumerate(RAW_FIELDS, start=1)}
_TIME_KEY = _key(_RAW_NUM["receive_time_ns"], 1)
_DATA_KEY = _key(_RAW_NUM["data"], 2)


def raw_route(
    src: tuple[str, int], dst: tuple[str, int], direction: str, packet_type: str
) -> bytes:
    """The constant tail of a RawDatagram for one flow (addresses, direction, type)."""
    return (
        length_delimited(_RAW_NUM["src_host"], src[0].encode())
        + _key(_RAW_NUM["src_port"], 0)
        + varint(src[1])
        + length_delimited(_RAW_NUM["dst_host"], dst[0].encode())
        + _key(_RAW_NUM["dst_port"], 0)
        + varint(dst[1])
        + length_delimited(_RAW_NUM["direction"], direction.encode())
        + length_delimited(_RAW_NUM["packet_type"], packet_type.encode())
    )


VALID_TRUE = _key(_RAW_NUM["valid"], 0) + b"\x01"


def raw_validity(reason: str | None) -> bytes:
    """valid=true, or the rejection reason (valid omitted = false)."""
    if reason is None:
        return VALID_TRUE
    return length_delimited(_RAW_NUM["reject_reason"], reason.encode())


def raw_datagram(data: bytes, receive_time_ns: int, route: bytes, validity: bytes) -> bytes:
    """One serialized airobots.RawDatagram."""
    n = len(data)
    head = _DATA_KEY + (bytes((n,)) if n < 0x80 else varint(n))
    return head + data + _TIME_KEY + receive_time_ns.to_bytes(8, "little") + route + validity


class DoubleBlock:
    """A fixed run of protobuf bytes: constants and 64-bit doubles, laid out by numpy.

    `spec` items are bytes (copied as is) or a column name (8-byte double).
    """

    def __init__(self, spec: list[bytes | str]) -> None:
        cols: list[tuple[str, str]] = []
        self._consts: list[tuple[str, bytes]] = []
        self.columns: list[str] = []
        for i, item in enumerate(spec):
            if isinstance(item, bytes):
                cols.append((f"_c{i}", f"V{len(item)}"))
                self._consts.append((f"_c{i}", item))
            else:
                cols.append((item, "<f8"))
                self.columns.append(item)
        self.dtype = np.dtype(cols)
        self.size = self.dtype.itemsize

    def encode(self, values: dict[str, np.ndarray], n: int) -> list[bytes]:
        """n encoded blocks; `values[col]` holds n doubles for each column."""
        out = np.empty(n, dtype=self.dtype)
        for name, const in self._consts:
            out[name] = np.void(const)
        for name in self.columns:
            out[name] = values[name]
        blob = out.tobytes()
        size = self.size
        return [blob[i : i + size] for i in range(0, len(blob), size)]


def _d(number: int) -> bytes:
    return _key(number, 1)


_VEC3: list[bytes | str] = [_d(1), "x", _d(2), "y", _d(3), "z"]
_QUAT: list[bytes | str] = [_d(1), "qx", _d(2), "qy", _d(3), "qz", _d(4), "qw"]
_VEC3_LEN = 27
_QUAT_LEN = 36


def _pose_spec() -> list[bytes | str]:
    pose_len = 2 + _VEC3_LEN + 2 + _QUAT_LEN
    return [
        _key(3, 2) + varint(pose_len),
        _key(1, 2) + varint(_VEC3_LEN),
        *_VEC3,
        _key(2, 2) + varint(_QUAT_LEN),
        *_QUAT,
    ]


_POSE_BLOCK = DoubleBlock(_pose_spec())
_TF_BLOCK = DoubleBlock(
    [_key(4, 2) + varint(_VEC3_LEN), *_VEC3, _key(5, 2) + varint(_QUAT_LEN), *_QUAT]
)


def _columns(pos: np.ndarray, quat_xyzw: np.ndarray) -> dict[str, np.ndarray]:
    return {
        "x": pos[:, 0],
        "y": pos[:, 1],
        "z": pos[:, 2],
        "qx": quat_xyzw[:, 0],
        "qy": quat_xyzw[:, 1],
        "qz": quat_xyzw[:, 2],
        "qw": quat_xyzw[:, 3],
    }


def poses_in_frame(
    times_ns: list[int], frame_id: str, pos_m: np.ndarray, quat_xyzw: np.ndarray
) -> list[bytes]:
    """Serialized foxglove.PoseInFrame messages, one per row of `pos_m` (N, 3)
    and `quat_xyzw` (N, 4)."""
    frame = length_delimited(2, frame_id.encode())
    blocks = _POSE_BLOCK.encode(_columns(pos_m, quat_xyzw), len(times_ns))
    return [timestamp_field(1, t) + frame + b for t, b in zip(times_ns, blocks, strict=True)]


def frame_transforms(
    times_ns: list[int], parent: str, child: str, pos_m: np.ndarray, quat_xyzw: np.ndarray
) -> list[bytes]:
    """Serialized foxglove.FrameTransform messages parent -> child, one per row."""
    names = length_delimited(2, parent.encode()) + length_delimited(3, child.encode())
    blocks = _TF_BLOCK.encode(_columns(pos_m, quat_xyzw), len(times_ns))
    return [timestamp_field(1, t) + names + b for t, b in zip(times_ns, blocks, strict=True)]

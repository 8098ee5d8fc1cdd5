"""Typed AIRobots packets: frozen dataclasses with symmetric pack / unpack.

Framing is written once here (PROTOCOL.md): little-endian, Length = whole
datagram in bytes, Type, fields, CRC-16/CCITT-FALSE over everything before the
CRC. A packet class declares its wire fields as `WireField`s; `_bind` then
precompiles one `struct.Struct` and generates the class's converters, so a
decode is one `unpack_from`, one CRC and one constructor call.

Dataclass fields hold physical units (N, N m, m, rad, s); counts (servo,
axis, gyro, buttons) stay counts; `timestamp` is the wire tick count (1e-4 s),
already wrapped to the packet width.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any, ClassVar, NamedTuple, Self

from airobots.codecs.crc import crc16
from airobots.codecs.facts import PACKET_FACTS
from airobots.codecs.types import PacketType
from airobots.errors import PacketError
from airobots.frozen import fast_init

INT32_MIN = -(1 << 31)
INT32_MAX = (1 << 31) - 1
UINT16_MAX = 0xFFFF
UINT32_MAX = 0xFFFFFFFF
BUTTONS_MAX = 16383  # 12 buttons plus headroom; the seed's tables print 16132


class WireField(NamedTuple):
    """One wire field: raw = quantize(value * per_unit) + offset, raw in [lo, hi].

    `per_unit` 0 marks an integer count carried as is.
    """

    name: str
    per_unit: int
    offset: int
    lo: int
    hi: int
    unit: str


def count(name: str, lo: int, hi: int, unit: str = "count") -> WireField:
    """An integer field carried as is."""
    return WireField(name, 0, 0, lo, hi, unit)


def scaled(name: str, per_unit: int, unit: str, lo: int, hi: int, offset: int = 0) -> WireField:
    """A physical field: wire integer = value * per_unit (+ offset)."""
    return WireField(name, per_unit, offset, lo, hi, unit)


def quantize(value: float, per_unit: int) -> int:
    """value * per_unit truncated toward zero, as the seed's wrench builder does.

    A product within a few ulps of an integer snaps to it, so a value that came
    off the wire packs back to the same integer despite binary floating point.
    """
    product = value * per_unit
    if not math.isfinite(product):
        raise PacketError("out_of_range", f"value {value!r} is not a finite number")
    nearest = round(product)
    if abs(product - nearest) <= 4 * math.ulp(product) + 1e-9:
        return int(nearest)
    return math.trunc(product)


def _check_range(cls_name: str, spec: WireField, raw: int) -> None:
    if not spec.lo <= raw <= spec.hi:
        if spec.per_unit:
            lo = (spec.lo - spec.offset) / spec.per_unit
            hi = (spec.hi - spec.offset) / spec.per_unit
            got = (raw - spec.offset) / spec.per_unit
            raise PacketError(
                "out_of_range",
                f"{cls_name} {spec.name} must be {lo:g}..{hi:g} {spec.unit}, got {got:g}",
            )
        raise PacketError(
            "out_of_range", f"{cls_name} {spec.name} must be {spec.lo}..{spec.hi}, got {raw}"
        )


class Packet:
    """Base of every packet class."""

    __slots__ = ()
    TYPE: ClassVar[PacketType]
    WIDTH: ClassVar[int]  # 16 or 32 bits a field
    SIZE: ClassVar[int]  # bytes; the minimum for variable-size packets
    WIRE: ClassVar[tuple[WireField, ...]]

    def pack(self) -> bytes:
        """The datagram bytes; raises PacketError('out_of_range') for unencodable values."""
        raise NotImplementedError

    @classmethod
    def unpack(cls, data: bytes | bytearray | memoryview) -> Self:
        """Parse one datagram; raises PacketError with a reason."""
        raise NotImplementedError

    def wire(self) -> tuple[bytes, Self]:
        """The datagram bytes and the packet its receiver decodes from them (quantised)."""
        data = self.pack()
        return data, type(self).unpack(data)

    def raw(self) -> tuple[int, ...]:
        """The wire integers between Type and CRC."""
        raise NotImplementedError

    def fields(self) -> dict[str, Any]:
        """Field name -> value in physical units (counts stay counts)."""
        return {name: getattr(self, name) for name in _field_names(type(self))}

    @classmethod
    def units(cls) -> dict[str, str]:
        """Field name -> unit text."""
        return {spec.name: spec.unit for spec in cls.WIRE}


_FIELD_NAMES: dict[type, tuple[str, ...]] = {}


def _field_names(cls: type) -> tuple[str, ...]:
    """A packet class's field names, once: `dataclasses.fields` builds a new tuple per call,
    and a check compares fields() of two packets every period."""
    names = _FIELD_NAMES.get(cls)
    if names is None:
        names = _FIELD_NAMES[cls] = tuple(f.name for f in fields(cls))
    return names


class FixedPacket(Packet):
    """A packet of fixed size whose wire fields map one to one onto dataclass fields."""

    __slots__ = ()
    _STRUCT: ClassVar[struct.Struct]
    _HEAD: ClassVar[struct.Struct]
    _CRC_OFFSET: ClassVar[int]
    _from_wire: ClassVar[Callable[[tuple[int, ...]], Any]]
    _to_wire: ClassVar[Callable[[Any], tuple[int, ...]]]
    _CHECKS: ClassVar[tuple[tuple[int, WireField], ...]]
    _words_ok: ClassVar[Callable[[tuple[int, ...]], bool]]  # every _CHECKS field in range
    _values_ok: ClassVar[Callable[[tuple[int, ...]], bool]]  # the same on _to_wire's tuple

    def raw(self) -> tuple[int, ...]:
        return type(self)._to_wire(self)

    @classmethod
    def from_raw(cls, *values: int) -> Self:
        """Build from the wire integers between Type and CRC (range-checked)."""
        if len(values) != len(cls.WIRE):
            raise PacketError(
                "bad_size", f"{cls.TYPE.name} has {len(cls.WIRE)} fields, got {len(values)}"
            )
        for spec, value in zip(cls.WIRE, values, strict=True):
            _check_range(cls.TYPE.name, spec, value)
        return cls._from_wire((cls.SIZE, int(cls.TYPE), *values, 0))  # type: ignore[no-any-return,unused-ignore]

    def pack(self) -> bytes:
        return self._pack_values(type(self)._to_wire(self))

    def wire(self) -> tuple[bytes, Self]:
        # the receiver's packet straight from the wire integers: the same values that
        # unpack would read back from the bytes, without parsing and checking them again
        cls = type(self)
        values = cls._to_wire(self)
        return self._pack_values(values), cls._from_wire((0, 0, *values))  # type: ignore[no-any-return,unused-ignore]

    def _pack_values(self, values: tuple[int, ...]) -> bytes:
        cls = type(self)
        if not cls._values_ok(values):
            for index, spec in cls._CHECKS:
                _check_range(cls.TYPE.name, spec, values[index - 2])
        try:
            head = cls._HEAD.pack(cls.SIZE, cls.TYPE, *values)
        except struct.error as err:
            # a field past the whole width of its word (the checks above skip those):
            # say which one, in its units
            for spec, value in zip(cls.WIRE, values, strict=True):
                _check_range(cls.TYPE.name, spec, value)
            raise PacketError("out_of_range", f"{cls.TYPE.name}: {err}") from err
        tail = crc16(head).to_bytes(2 if cls.WIDTH == 16 else 4, "little")
        return head + tail

    @classmethod
    def unpack(cls, data: bytes | bytearray | memoryview) -> Self:
        size = len(data)
        if size != cls.SIZE:
            check_frame(data)  # the precise reason for a wrong-size datagram
            raise PacketError("bad_size", f"{cls.TYPE.name} needs {cls.SIZE} bytes, got {size}")
        words = cls._STRUCT.unpack_from(data)
        if words[0] != size:
            raise PacketError(
                "length_mismatch", f"Length field says {words[0]} bytes, datagram has {size}"
            )
        if words[1] != cls.TYPE:
            raise PacketError("bad_size", f"expected {cls.TYPE.name}, got Type {words[1]}")
        expected = crc16(memoryview(data)[: cls._CRC_OFFSET])
        if words[-1] != expected:
            raise PacketError(
                "bad_crc", f"{cls.TYPE.name} CRC should be 0x{expected:04X}, got 0x{words[-1]:04X}"
            )
        if not cls._words_ok(words):
            for index, spec in cls._CHECKS:
                _check_range(cls.TYPE.name, spec, words[index])
        return cls._from_wire(words)  # type: ignore[no-any-return,unused-ignore]


def _bind(width: int, wire: tuple[WireField, ...]) -> Callable[[type], type]:
    """Class decorator: compile the struct and the converters of a FixedPacket."""

    def decorate(cls: type) -> type:
        names = [f.name for f in fields(cls)]
        if names != [spec.name for spec in wire]:
            raise TypeError(f"{cls.__name__}: dataclass fields {names} differ from wire fields")
        # 16-bit packets are all unsigned; 32-bit physical fields are int32
        if width == 32 and any(spec.per_unit and spec.lo >= 0 for spec in wire):
            raise TypeError(f"{cls.__name__}: a 32-bit physical field must be signed (int32)")
        word = "H" if width == 16 else "I"
        field_codes = [word if width == 16 or spec.lo >= 0 else "i" for spec in wire]
        head_fmt = "<" + word * 2 + "".join(field_codes)
        full = struct.Struct(head_fmt + word)
        head = struct.Struct(head_fmt)
        # Generated converters: one tuple index and one multiply per field,
        # much faster than a generic loop over field specs.
        from_parts = []
        to_parts = []
        # _to_wire: `quantize` inlined per field (a call a field was most of a pack);
        # a non-finite value (round raises) goes through `quantize` for its error
        fast = []
        for i, spec in enumerate(wire):
            w = f"w[{i + 2}]"
            if spec.per_unit:
                from_parts.append(
                    f"({w} - {spec.offset}) / {spec.per_unit}"
                    if spec.offset
                    else f"{w} / {spec.per_unit}"
                )
                to_parts.append(f"quantize(p.{spec.name}, {spec.per_unit}) + {spec.offset}")
                fast.append(
                    f"    x = p.{spec.name} * {spec.per_unit}\n    n = round(x)\n"
                    f"    q{i} = int(n) if abs(x - n) <= 4 * ulp(x) + 1e-9 else trunc(x)\n"
                )
            else:
                from_parts.append(w)
                to_parts.append(f"int(p.{spec.name})")
                fast.append(f"    q{i} = int(p.{spec.name})\n")
        fast_parts = [
            f"q{i} + {spec.offset}" if spec.per_unit else f"q{i}" for i, spec in enumerate(wire)
        ]
        namespace: dict[str, Any] = {
            "cls": cls,
            "quantize": quantize,
            "ulp": math.ulp,
            "trunc": math.trunc,
        }
        exec(
            f"def _from_wire(w):\n    return cls({', '.join(from_parts)})\n"
            f"def _to_wire_checked(p):\n    return ({', '.join(to_parts)},)\n"
            "def _to_wire(p):\n    try:\n"
            + "".join("    " + line + "\n" for f in fast for line in f.splitlines())
            + f"    except (OverflowError, ValueError):\n        return _to_wire_checked(p)\n"
            f"    return ({', '.join(fast_parts)},)\n",
            namespace,
        )
        cls.WIDTH = width  # type: ignore[attr-defined]
        cls.WIRE = wire  # type: ignore[attr-defined]
        cls.SIZE = full.size  # type: ignore[attr-defined]
        cls._STRUCT = full  # type: ignore[attr-defined]
        cls._HEAD = head  # type: ignore[attr-defined]
        cls._CRC_OFFSET = head.size  # type: ignore[attr-defined]
        cls._from_wire = staticmethod(namespace["_from_wire"])  # type: ignore[attr-defined]
        cls._to_wire = staticmethod(namespace["_to_wire"])  # type: ignore[attr-defined]
        # 32-bit physical fields use the whole int32 range: nothing to check
        full_range = (INT32_MIN, INT32_MAX) if width == 32 else (0, UINT16_MAX)
        checks = tuple(
            (i + 2, spec)
            for i, spec in enumerate(wire)
            if (spec.lo, spec.hi) != full_range
            and not (width == 32 and (spec.lo, spec.hi) == (0, UINT32_MAX))
        )
        cls._CHECKS = checks  # type: ignore[attr-defined]
        # the same checks as one generated expression on constants, for the common case
        # that every field is in range; the loop over _CHECKS then names the first that is not
        words_ok = " and ".join(f"{spec.lo} <= w[{i}] <= {spec.hi}" for i, spec in checks)
        values_ok = " and ".join(f"{spec.lo} <= v[{i - 2}] <= {spec.hi}" for i, spec in checks)
        exec(
            f"def _words_ok(w):\n    return {words_ok or 'True'}\n"
            f"def _values_ok(v):\n    return {values_ok or 'True'}\n",
            namespace,
        )
        cls._words_ok = staticmethod(namespace["_words_ok"])  # type: ignore[attr-defined]
        cls._values_ok = staticmethod(namespace["_values_ok"])  # type: ignore[attr-defined]
        # built a few times a period, each side (airobots/frozen.py)
        return fast_init(cls)

    return decorate


AXIS = (0, 1024)
MICRO = 1_000_000
TS16 = count("timestamp", 0, UINT16_MAX, "1e-4 s")
TS32 = count("timestamp", 0, UINT32_MAX, "1e-4 s")


def _micro(name: str, unit: str) -> WireField:
    return scaled(name, MICRO, unit, INT32_MIN, INT32_MAX)


@_bind(
    16,
    (
        count("axis_a", *AXIS),
        count("axis_b", *AXIS),
        count("axis_c", *AXIS),
        count("axis_d", *AXIS),
        count("buttons", 0, BUTTONS_MAX, "bitmap"),
        TS16,
    ),
)
@dataclass(frozen=True, slots=True)
class Joystick(FixedPacket):
    """Joypad axes (0..1024, 512 centre) and buttons. A yaw rate, B climb, C lateral, D forward."""

    TYPE: ClassVar[PacketType] = PacketType.JOYSTICK
    axis_a: int
    axis_b: int
    axis_c: int
    axis_d: int
    buttons: int
    timestamp: int


@_bind(
    32,
    (
        _micro("fx_n", "N"),
        _micro("fy_n", "N"),
        _micro("fz_n", "N"),
        _micro("tau_x_nm", "N m"),
        _micro("tau_y_nm", "N m"),
        _micro("tau_z_nm", "N m"),
        count("buttons", 0, BUTTONS_MAX, "bitmap"),
        TS32,
    ),
)
@dataclass(frozen=True, slots=True)
class Wrench(FixedPacket):
    """Resultant force and torque on the vehicle, body FRD (upward thrust is negative fz)."""

    TYPE: ClassVar[PacketType] = PacketType.WRENCH
    fx_n: float
    fy_n: float
    fz_n: float
    tau_x_nm: float
    tau_y_nm: float
    tau_z_nm: float
    buttons: int
    timestamp: int


@_bind(16, (*(count(f"servo{i}", 0, 4096) for i in range(1, 10)), TS16))
@dataclass(frozen=True, slots=True)
class CInputs(FixedPacket):
    """Servo board input: Servo1..8 vanes (2048 neutral), Servo9 fan (0..4096)."""

    TYPE: ClassVar[PacketType] = PacketType.CINPUTS
    servo1: int
    servo2: int
    servo3: int
    servo4: int
    servo5: int
    servo6: int
    servo7: int
    servo8: int
    servo9: int
    timestamp: int

    @property
    def servos(self) -> tuple[int, ...]:
        """The nine servo counts in order."""
        return (
            self.servo1,
            self.servo2,
            self.servo3,
            self.servo4,
            self.servo5,
            self.servo6,
            self.servo7,
            self.servo8,
            self.servo9,
        )

    @classmethod
    def from_servos(cls, servos: tuple[int, ...] | list[int], timestamp: int) -> CInputs:
        """Build from a sequence of nine counts."""
        if len(servos) != 9:
            raise PacketError("bad_size", f"CINPUTS needs 9 servo counts, got {len(servos)}")
        return cls(*(int(s) for s in servos), timestamp)  # type: ignore[call-arg]


@_bind(16, (count("vx", *AXIS), count("vy", *AXIS), count("vz", *AXIS), TS16))
@dataclass(frozen=True, slots=True)
class Omega(FixedPacket):
    """Gyro body rate (FRD) as counts: rate = (v - 512) * omega_fs / 512."""

    TYPE: ClassVar[PacketType] = PacketType.OMEGA
    vx: int
    vy: int
    vz: int
    timestamp: int


def _joint(name: str) -> WireField:
    return scaled(name, 10_000, "N m", 0, UINT16_MAX, offset=32768)


@_bind(16, (_joint("tau1_nm"), _joint("tau2_nm"), _joint("tau3_nm"), _joint("tau4_nm"), TS16))
@dataclass(frozen=True, slots=True)
class MInputs(FixedPacket):
    """Delta manipulator torques: three base joints and about the end-effector axis."""

    TYPE: ClassVar[PacketType] = PacketType.MINPUTS
    tau1_nm: float
    tau2_nm: float
    tau3_nm: float
    tau4_nm: float
    timestamp: int


@_bind(
    32,
    (
        _micro("x_m", "m"),
        _micro("y_m", "m"),
        _micro("z_m", "m"),
        _micro("roll_rad", "rad"),
        _micro("pitch_rad", "rad"),
        _micro("yaw_rad", "rad"),
        TS32,
    ),
)
@dataclass(frozen=True, slots=True)
class Pose(FixedPacket):
    """Centre-of-mass position (NED world) and ZYX Euler attitude."""

    TYPE: ClassVar[PacketType] = PacketType.POSE
    x_m: float
    y_m: float
    z_m: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    timestamp: int


@_bind(
    32,
    (
        _micro("fx_n", "N"),
        _micro("fy_n", "N"),
        _micro("fz_n", "N"),
        _micro("tau_z_nm", "N m"),
        TS32,
    ),
)
@dataclass(frozen=True, slots=True)
class EEForce(FixedPacket):
    """Manipulator command in task space, manipulator base frame (axes parallel to FRD)."""

    TYPE: ClassVar[PacketType] = PacketType.EEFORCE
    fx_n: float
    fy_n: float
    fz_n: float
    tau_z_nm: float
    timestamp: int


@_bind(
    32,
    (
        _micro("px_m", "m"),
        _micro("py_m", "m"),
        _micro("pz_m", "m"),
        _micro("yaw_rad", "rad"),
        _micro("fx_n", "N"),
        _micro("fy_n", "N"),
        _micro("fz_n", "N"),
        TS32,
    ),
)
@dataclass(frozen=True, slots=True)
class MState(FixedPacket):
    """End-effector position and yaw relative to the manipulator base, and its measured force."""

    TYPE: ClassVar[PacketType] = PacketType.MSTATE
    px_m: float
    py_m: float
    pz_m: float
    yaw_rad: float
    fx_n: float
    fy_n: float
    fz_n: float
    timestamp: int


@_bind(
    32,
    (count("command", 1, 5, "SimCommand"), count("arg", 0, UINT32_MAX), TS32),
)
@dataclass(frozen=True, slots=True)
class SimCtl(FixedPacket):
    """Simulator control: 1 pause, 2 resume, 3 reset, 4 step Arg periods, 5 RTF = Arg/1000."""

    TYPE: ClassVar[PacketType] = PacketType.SIMCTL
    command: int
    arg: int
    timestamp: int


@_bind(
    32,
    (
        _micro("fx_n", "N"),
        _micro("fy_n", "N"),
        _micro("fz_n", "N"),
        count("contact", 0, 1, "flag"),
        TS32,
    ),
)
@dataclass(frozen=True, slots=True)
class Haptic(FixedPacket):
    """Force to render on the operator's hand, manipulator base axes; Contact 1 while touching."""

    TYPE: ClassVar[PacketType] = PacketType.HAPTIC
    fx_n: float
    fy_n: float
    fz_n: float
    contact: int
    timestamp: int


@_bind(
    32,
    (
        _micro("px_m", "m"),
        _micro("py_m", "m"),
        _micro("pz_m", "m"),
        count("buttons", 0, BUTTONS_MAX, "bitmap"),
        TS32,
    ),
)
@dataclass(frozen=True, slots=True)
class HapticDev(FixedPacket):
    """Haptic device handle position from its rest centre (manipulator base axes) and buttons."""

    TYPE: ClassVar[PacketType] = PacketType.HAPTICDEV
    px_m: float
    py_m: float
    pz_m: float
    buttons: int
    timestamp: int


@_bind(
    32,
    (
        _micro("x_m", "m"),
        _micro("y_m", "m"),
        _micro("z_m", "m"),
        _micro("yaw_rad", "rad"),
        count("phase", 0, UINT32_MAX, "phase code"),
        TS32,
    ),
)
@dataclass(frozen=True, slots=True)
class Reference(FixedPacket):
    """The ground station's position and yaw reference of one period (NED world) and its
    mission phase (`codecs.phases`); Timestamp = that period's POSE Timestamp."""

    TYPE: ClassVar[PacketType] = PacketType.REFERENCE
    x_m: float
    y_m: float
    z_m: float
    yaw_rad: float
    phase: int
    timestamp: int


def check_frame(data: bytes | bytearray | memoryview) -> tuple[int, int]:
    """Validate the framing of any datagram; returns (width, type id).

    Raises PacketError: short, length_mismatch, unknown_type. Size-for-type,
    CRC and ranges are the packet class's to check.
    """
    size = len(data)
    if size < 4:
        raise PacketError("short", f"a packet needs at least 4 bytes, got {size}")
    first, second = _TWO_U16.unpack_from(data)
    if second == 0:
        if first != size:
            raise PacketError(
                "length_mismatch", f"Length field says {first} bytes, datagram has {size}"
            )
        if size < 8:
            raise PacketError("short", f"a 32-bit packet needs at least 8 bytes, got {size}")
        type_id = _U32.unpack_from(data, 4)[0]
        if type_id not in _WIDTH_OF or _WIDTH_OF[type_id] != 32:
            raise PacketError("unknown_type", f"unknown 32-bit packet Type {type_id}")
        return 32, type_id
    if first != size:
        raise PacketError(
            "length_mismatch", f"Length field says {first} bytes, datagram has {size}"
        )
    if second not in _WIDTH_OF or _WIDTH_OF[second] != 16:
        raise PacketError("unknown_type", f"unknown 16-bit packet Type {second}")
    return 16, second


_TWO_U16 = struct.Struct("<HH")
_U32 = struct.Struct("<I")
_WIDTH_OF: dict[int, int] = {int(t): f.width for t, f in PACKET_FACTS.items()}

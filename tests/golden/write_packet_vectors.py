"""Writes tests/golden/packet_vectors.json from PROTOCOL.md's tables by hand.

Deliberately independent of airobots.codecs: only struct and binascii, the
layouts typed in from PROTOCOL.md, so the vectors can catch the codec.
Run: python tests/golden/write_packet_vectors.py
"""

from __future__ import annotations

import binascii
import json
import struct
from pathlib import Path


def crc(data: bytes) -> int:
    return binascii.crc_hqx(data, 0xFFFF)


def p16(type_id: int, *fields: int) -> bytes:
    size = 2 * (len(fields) + 3)
    head = struct.pack(f"<HH{len(fields)}H", size, type_id, *fields)
    return head + struct.pack("<H", crc(head))


def p32(type_id: int, fmt: str, *fields: int) -> bytes:
    size = 4 * (len(fields) + 3)
    head = struct.pack(f"<II{fmt}", size, type_id, *fields)
    return head + struct.pack("<I", crc(head))


VECTORS = [
    # JOYSTICK: sticks centred, A full right, buttons 8 (start engine), t = 1.2345 s
    (
        "JOYSTICK",
        p16(1, 1024, 512, 512, 0, 8, 12345),
        {
            "axis_a": 1024,
            "axis_b": 512,
            "axis_c": 512,
            "axis_d": 0,
            "buttons": 8,
            "timestamp": 12345,
        },
    ),
    # WRENCH: hover thrust 17.6 N up (FZ negative), a small yaw torque
    (
        "WRENCH",
        p32(565, "6i2I", 100000, -250000, -17600000, 0, 1500, -20000, 160, 4000000000),
        {
            "fx_n": 0.1,
            "fy_n": -0.25,
            "fz_n": -17.6,
            "tau_x_nm": 0.0,
            "tau_y_nm": 0.0015,
            "tau_z_nm": -0.02,
            "buttons": 160,
            "timestamp": 4000000000,
        },
    ),
    # CINPUTS: vanes neutral but one, fan at half
    (
        "CINPUTS",
        p16(3, 2048, 2048, 4096, 2048, 0, 2048, 2048, 2048, 2048, 65535),
        {
            "servo1": 2048,
            "servo2": 2048,
            "servo3": 4096,
            "servo4": 2048,
            "servo5": 0,
            "servo6": 2048,
            "servo7": 2048,
            "servo8": 2048,
            "servo9": 2048,
            "timestamp": 65535,
        },
    ),
    ("OMEGA", p16(45, 512, 0, 1024, 7), {"vx": 512, "vy": 0, "vz": 1024, "timestamp": 7}),
    # MINPUTS: tau = (j - 32768) * 1e-4 N m
    (
        "MINPUTS",
        p16(71, 32768 + 5000, 32768 - 12345, 0, 65535, 100),
        {
            "tau1_nm": 0.5,
            "tau2_nm": -1.2345,
            "tau3_nm": -3.2768,
            "tau4_nm": 3.2767,
            "timestamp": 100,
        },
    ),
    (
        "POSE",
        p32(601, "6iI", 1500000, -2000000, -1000000, 10000, -20000, 3141593, 0),
        {
            "x_m": 1.5,
            "y_m": -2.0,
            "z_m": -1.0,
            "roll_rad": 0.01,
            "pitch_rad": -0.02,
            "yaw_rad": 3.141593,
            "timestamp": 0,
        },
    ),
    (
        "EEFORCE",
        p32(602, "4iI", 2000000, 0, -500000, 1000, 123),
        {"fx_n": 2.0, "fy_n": 0.0, "fz_n": -0.5, "tau_z_nm": 0.001, "timestamp": 123},
    ),
    (
        "MSTATE",
        p32(603, "7iI", 150000, -10000, 5000, 0, 1980000, 12000, -3000, 99999),
        {
            "px_m": 0.15,
            "py_m": -0.01,
            "pz_m": 0.005,
            "yaw_rad": 0.0,
            "fx_n": 1.98,
            "fy_n": 0.012,
            "fz_n": -0.003,
            "timestamp": 99999,
        },
    ),
    ("SIMCTL", p32(605, "3I", 4, 10, 5), {"command": 4, "arg": 10, "timestamp": 5}),
    # HAPTIC: the reaction of a 2 N push along the tool axis, in contact
    (
        "HAPTIC",
        p32(607, "3i2I", -2000000, 15000, -500, 1, 424242),
        {"fx_n": -2.0, "fy_n": 0.015, "fz_n": -0.0005, "contact": 1, "timestamp": 424242},
    ),
    # HAPTICDEV: the handle 3 cm forward, 1 cm left, clutch (button 1) held
    (
        "HAPTICDEV",
        p32(608, "3i2I", 30000, -10000, 2500, 1, 4294967295),
        {"px_m": 0.03, "py_m": -0.01, "pz_m": 0.0025, "buttons": 1, "timestamp": 4294967295},
    ),
    # REFERENCE: the station's reference 2 m north, 1.2 m up, facing east, sliding (11 * 256)
    (
        "REFERENCE",
        p32(609, "4i2I", 2000000, -250000, -1200000, 1570796, 2816, 123456),
        {
            "x_m": 2.0,
            "y_m": -0.25,
            "z_m": -1.2,
            "yaw_rad": 1.570796,
            "phase": 2816,
            "timestamp": 123456,
        },
    ),
]


def waypoints() -> bytes:
    items = [(1, 1000000, 0, -1500000, 0, 20000), (7, 3000000, -500000, -1000000, 1570796, 0)]
    body = struct.pack("<III", 20 + 24 * len(items), 604, len(items))
    for item in items:
        body += struct.pack("<Iiiiii", *item)
    body += struct.pack("<I", 777)
    return body + struct.pack("<I", crc(body))


def image() -> bytes:
    payload = bytes([255, 0, 0, 255, 0, 255, 0, 255])  # a red and a green pixel
    head = struct.pack("<11I", 44 + len(payload) + 4, 606, 1, 42, 2, 1, 1, 0, 1, 0, 31337) + payload
    return head + struct.pack("<I", crc(head))


def main() -> None:
    out = [
        {"type": name, "hex": data.hex(), "size": len(data), "fields": fields}
        for name, data, fields in VECTORS
    ]
    out.append(
        {
            "type": "WAYPOINTS",
            "hex": waypoints().hex(),
            "size": len(waypoints()),
            "fields": {
                "waypoints": [
                    {"id": 1, "x_m": 1.0, "y_m": 0.0, "z_m": -1.5, "yaw_rad": 0.0, "hold_s": 2.0},
                    {
                        "id": 7,
                        "x_m": 3.0,
                        "y_m": -0.5,
                        "z_m": -1.0,
                        "yaw_rad": 1.570796,
                        "hold_s": 0.0,
                    },
                ],
                "timestamp": 777,
            },
        }
    )
    out.append(
        {
            "type": "IMAGE",
            "hex": image().hex(),
            "size": len(image()),
            "fields": {
                "camera": 1,
                "frame_seq": 42,
                "width": 2,
                "height": 1,
                "encoding": 1,
                "frag_index": 0,
                "frag_count": 1,
                "offset": 0,
                "timestamp": 31337,
                "payload_hex": "ff0000ff00ff00ff",
            },
        }
    )
    path = Path(__file__).with_name("packet_vectors.json")
    path.write_text(
        json.dumps({"crc_check": {"ascii": "123456789", "crc": "0x29B1"}, "vectors": out}, indent=1)
        + "\n"
    )
    print(f"wrote {len(out)} vectors to {path}")


if __name__ == "__main__":
    main()

"""Gamepad mapping without a device; the 100 Hz stream over real UDP; SDL listing."""

from __future__ import annotations

import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from airobots.codecs import decode
from airobots.codecs.packets import Joystick
from airobots.control.gamepad import (
    axis_counts,
    joystick_from_device,
    load_mapping,
    stream_joystick,
)
from airobots.errors import ConfigError

MAPPING = load_mapping()


def test_axis_counts_centre_ends_deadzone_and_inversion() -> None:
    assert axis_counts(0.0, False, 0.05) == 512
    assert axis_counts(0.04, False, 0.05) == 512
    assert axis_counts(1.0, False, 0.05) == 1024
    assert axis_counts(-1.0, False, 0.05) == 0
    assert axis_counts(-1.0, True, 0.05) == 1024
    assert axis_counts(float("nan"), False, 0.05) == 512
    assert axis_counts(7.0, False, 0.0) == 1024  # clamped
    # halfway through the live range: 512 + 256
    assert axis_counts(0.05 + 0.475, False, 0.05) == 768


def test_default_mapping_turns_a_device_reading_into_a_joystick_packet() -> None:
    axes = [0.0, -1.0, 0.3, 0.0, -0.5, 1.0]  # left stick up (SDL -1), right stick half up
    buttons = [False] * 12
    buttons[5] = buttons[7] = True  # joypad buttons 6 and 8: take off (160)
    joy = joystick_from_device(axes, buttons, MAPPING, 70000)
    assert joy.axis_a == 512
    assert joy.axis_b == 1024  # inverted: stick up = climb
    assert joy.axis_d == axis_counts(0.5, False, MAPPING.deadzone)
    assert joy.buttons == 160
    assert joy.timestamp == 70000 & 0xFFFF
    # a pad with fewer axes reads centred on the missing ones
    assert joystick_from_device([0.2], [], MAPPING, 0).axis_d == 512


def test_mapping_file_is_configurable_and_checked(tmp_path: Path) -> None:
    f = tmp_path / "pad.toml"
    f.write_text("deadzone = 0.1\n[axes]\na = { index = 2, invert = true }\n[buttons]\n1 = 9\n")
    m = load_mapping(f)
    assert m.axes[0].index == 2 and m.axes[0].invert and m.deadzone == 0.1
    assert m.buttons[0] == 9 and m.buttons[1] is None
    pressed = [False] * 10
    pressed[9] = True
    # axes not given take device axes 0..3 in order: c reads axis 2 as well
    assert joystick_from_device([0, 0, -1.0], pressed, m, 0) == Joystick(1024, 512, 0, 512, 1, 0)
    f.write_text("[axes]\ne = { index = 0 }\n")
    with pytest.raises(ConfigError, match=r"axes\.e"):
        load_mapping(f)
    f.write_text("[buttons]\n13 = 0\n")
    with pytest.raises(ConfigError, match=r"buttons\.13"):
        load_mapping(f)
    with pytest.raises(ConfigError, match="not found"):
        load_mapping(tmp_path / "missing.toml")


@pytest.mark.alone
def test_stream_sends_joystick_packets_at_100_hz_over_udp() -> None:
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(1.0)
    pressed = [False] * 12
    pressed[3] = True  # button 4 -> engine start (8)

    def read() -> tuple[list[float], list[bool]]:
        return [0.0, 0.0, 0.0, 0.0, 1.0], pressed

    start = time.monotonic()
    sent = stream_joystick(read, MAPPING, rx.getsockname(), duration_s=0.1)
    elapsed = time.monotonic() - start
    got = [decode(rx.recv(64)) for _ in range(sent)]
    rx.close()
    assert sent == 10
    assert 0.08 < elapsed < 0.5  # paced, not a burst
    assert all(isinstance(p, Joystick) and p.buttons == 8 and p.axis_d == 0 for p in got)
    assert [p.timestamp for p in got] == sorted(p.timestamp for p in got)


def test_list_works_without_a_device() -> None:
    out = subprocess.run(
        [str(Path(sys.executable).parent / "airobots"), "joystick", "--list"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    assert "no joystick found" in out.stdout or ":" in out.stdout

"""USB gamepad -> JOYSTICK packets at 100 Hz (the seed's joypad parser).

The mapping (device axes and buttons -> JOYSTICK axes and bitmap) is data,
loaded from TOML (default airobots/data/joystick/gamepad.toml), and the pure
function `joystick_from_device` applies it, so it is tested without a device.
pygame (SDL2) is imported only by the functions that touch a device.
"""

from __future__ import annotations

import math
import os
import socket
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from airobots.codecs.packets import Joystick
from airobots.codecs.timestamps import PERIOD_NS, ticks_from_ns
from airobots.errors import ConfigError, ControlError
from airobots.models.tomlconfig import read_toml

DEFAULT_MAPPING_PATH = Path(__file__).resolve().parent.parent / "data" / "joystick" / "gamepad.toml"
JOYPAD_BUTTONS = 12
AXIS_MAX = 1024
SEND_PERIOD_NS = PERIOD_NS  # 100 Hz


@dataclass(frozen=True, slots=True)
class AxisMap:
    """Which device axis feeds one JOYSTICK axis, and whether it is inverted."""

    index: int
    invert: bool = False


@dataclass(frozen=True, slots=True)
class PadMapping:
    """Device -> JOYSTICK mapping: four axes (A..D), twelve buttons, a deadzone."""

    axes: tuple[AxisMap, AxisMap, AxisMap, AxisMap]
    buttons: tuple[int | None, ...]  # joypad button k+1 <- device button index (None: unused)
    deadzone: float = 0.05


@dataclass(frozen=True, slots=True)
class DeviceInfo:
    """One SDL joystick as `airobots joystick --list` shows it."""

    index: int
    name: str
    axes: int
    buttons: int
    guid: str


def mapping_from_dict(data: dict[str, Any], where: str = "mapping") -> PadMapping:
    """Build a PadMapping from parsed TOML; ConfigError names a bad key."""
    for key in data:
        if key not in ("deadzone", "axes", "buttons"):
            raise ConfigError(f"unknown key '{key}' in {where}")
    deadzone = data.get("deadzone", 0.05)
    if isinstance(deadzone, bool) or not isinstance(deadzone, int | float) or not 0 <= deadzone < 1:
        raise ConfigError(f"'deadzone' in {where} must be a number in [0, 1), got {deadzone!r}")
    axes_table = data.get("axes", {})
    axes: list[AxisMap] = []
    for name in ("a", "b", "c", "d"):
        entry = axes_table.get(name, {"index": "abcd".index(name)})
        if not isinstance(entry, dict):
            raise ConfigError(f"'axes.{name}' in {where} must be a table {{ index, invert }}")
        for key in entry:
            if key not in ("index", "invert"):
                raise ConfigError(f"unknown key 'axes.{name}.{key}' in {where}")
        index, invert = entry.get("index"), entry.get("invert", False)
        if isinstance(index, bool) or not isinstance(index, int) or index < 0:
            raise ConfigError(f"'axes.{name}.index' in {where} must be an integer >= 0")
        if not isinstance(invert, bool):
            raise ConfigError(f"'axes.{name}.invert' in {where} must be true or false")
        axes.append(AxisMap(index, invert))
    for key in axes_table:
        if key not in ("a", "b", "c", "d"):
            raise ConfigError(f"unknown key 'axes.{key}' in {where}")
    buttons: list[int | None] = [None] * JOYPAD_BUTTONS
    for key, value in data.get("buttons", {}).items():
        if not key.isdigit() or not 1 <= int(key) <= JOYPAD_BUTTONS:
            raise ConfigError(f"unknown key 'buttons.{key}' in {where}: joypad buttons are 1..12")
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise ConfigError(f"'buttons.{key}' in {where} must be a device button index >= 0")
        buttons[int(key) - 1] = value
    return PadMapping((axes[0], axes[1], axes[2], axes[3]), tuple(buttons), float(deadzone))


def load_mapping(path: Path | str | None = None) -> PadMapping:
    """Read a mapping TOML file (None: the default gamepad mapping)."""
    file = Path(path) if path is not None else DEFAULT_MAPPING_PATH
    return mapping_from_dict(read_toml(file, "joystick mapping not found"), str(file))


def axis_counts(value: float, invert: bool, deadzone: float) -> int:
    """A device axis (-1..1) -> JOYSTICK counts (0..1024, 512 centre)."""
    if not math.isfinite(value):
        value = 0.0
    value = max(-1.0, min(1.0, -value if invert else value))
    if abs(value) <= deadzone:
        return 512
    scaled = math.copysign((abs(value) - deadzone) / (1.0 - deadzone), value)
    return max(0, min(AXIS_MAX, round(512 + 512 * scaled)))


def joystick_from_device(
    axes: Sequence[float], buttons: Sequence[bool], mapping: PadMapping, timestamp: int
) -> Joystick:
    """The JOYSTICK packet for one reading of the device; missing axes read centred."""
    counts = [
        axis_counts(axes[m.index] if m.index < len(axes) else 0.0, m.invert, mapping.deadzone)
        for m in mapping.axes
    ]
    bitmap = 0
    for bit, device_index in enumerate(mapping.buttons):
        if device_index is not None and device_index < len(buttons) and buttons[device_index]:
            bitmap |= 1 << bit
    return Joystick(counts[0], counts[1], counts[2], counts[3], bitmap, timestamp & 0xFFFF)


DeviceReader = Callable[[], tuple[Sequence[float], Sequence[bool]]]


def stream_joystick(
    read_device: DeviceReader,
    mapping: PadMapping,
    dest: tuple[str, int],
    duration_s: float | None = None,
    period_ns: int = SEND_PERIOD_NS,
    on_packet: Callable[[Joystick], None] | None = None,
) -> int:
    """Send one JOYSTICK per period to `dest` (absolute deadlines, no drift); returns the count.

    Runs until `duration_s` (s) has passed, or forever when it is None.
    """
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    start_ns = time.monotonic_ns()
    sent = 0
    try:
        while duration_s is None or sent * period_ns < duration_s * 1e9:
            deadline_ns = start_ns + sent * period_ns
            delay_ns = deadline_ns - time.monotonic_ns()
            if delay_ns > 0:
                time.sleep(delay_ns / 1e9)
            axes, buttons = read_device()
            joy = joystick_from_device(
                axes, buttons, mapping, ticks_from_ns(time.monotonic_ns() - start_ns, 16)
            )
            sock.sendto(joy.pack(), dest)
            sent += 1
            if on_packet is not None:
                on_packet(joy)
    finally:
        sock.close()
    return sent


def _pygame() -> Any:
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    # joystick events without a window or focus
    os.environ.setdefault("SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS", "1")
    try:
        import pygame
    except ImportError as err:
        raise ControlError("gamepads need pygame: pip install 'airobots[joystick]'") from err
    pygame.display.init()
    pygame.joystick.init()
    return pygame


def list_devices() -> list[DeviceInfo]:
    """The joysticks SDL2 sees now (empty with no device)."""
    pygame = _pygame()
    devices = []
    for index in range(pygame.joystick.get_count()):
        pad = pygame.joystick.Joystick(index)
        devices.append(
            DeviceInfo(
                index, pad.get_name(), pad.get_numaxes(), pad.get_numbuttons(), pad.get_guid()
            )
        )
    return devices


def open_device(index: int) -> tuple[DeviceInfo, DeviceReader]:
    """Open SDL joystick `index`; returns its info and a reader of (axes, buttons)."""
    pygame = _pygame()
    count = pygame.joystick.get_count()
    if not 0 <= index < count:
        raise ControlError(
            f"no joystick {index}: SDL sees {count} device(s) (see `airobots joystick --list`)"
        )
    pad = pygame.joystick.Joystick(index)
    info = DeviceInfo(
        index, pad.get_name(), pad.get_numaxes(), pad.get_numbuttons(), pad.get_guid()
    )

    def read() -> tuple[Sequence[float], Sequence[bool]]:
        pygame.event.pump()
        axes = [pad.get_axis(i) for i in range(info.axes)]
        buttons = [bool(pad.get_button(i)) for i in range(info.buttons)]
        return axes, buttons

    return info, read

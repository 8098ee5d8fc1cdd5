"""Where the ground station's HAPTIC goes, and where its HAPTICDEV comes from.

`gs --haptic SPEC` picks the output:

- `udp:HOST:PORT`: a HAPTIC datagram a period to a haptic device driver
  (`airobots haptic`, or the device's own);
- `sdl[:INDEX]`: the force rendered on SDL2 haptic device INDEX (default 0)
  through pysdl2 and its bundled SDL2: one constant-force effect, updated
  every period, its direction along the device's axes and its level the
  force over `[haptic] max_force_n`; on a gamepad that has only rumble
  (pygame's SDL), rumble proportional to the force; a device with neither is
  one ControlError line.

`HapticLink` ties it to the ground station: its `on_step` (the station's
per-period hook) drains the HAPTICDEV port into the telemanipulation mapping
and sends that period's HAPTIC. Device axes: SDL's cartesian x is the
operator's right (base +y), y is towards the operator (base -x), z up (base
-z); SDL directions say where a force comes from, the opposite of where it
pushes.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import os
import select
import socket
import time
import warnings
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from airobots.codecs import DEFAULT_HOST, Haptic, HapticDev, PacketType, RejectCounter, decode
from airobots.codecs.timestamps import ticks_from_ns
from airobots.control.gains import HapticGains
from airobots.control.haptic import ForceFeedback, Telemanipulation, force_limit_n
from airobots.control.modes import FlightMode
from airobots.control.station import ReceivedTelemetry, StationCore, StationStep
from airobots.errors import ControlError, PacketError
from airobots.net import bind_udp, send_socket

MAX_DATAGRAM = 65536
LEVEL_MAX = 32767  # SDL_HapticConstant.level: Sint16
DIR_UNIT = 10_000  # SDL cartesian direction components are Sint32; any scale, one unit here
RUMBLE_MS = 100  # each period renews the rumble; it stops this long after the last


class HapticOutput(Protocol):
    """A sink of HAPTIC packets, one a period."""

    description: str

    def render(self, packet: Haptic) -> None:
        """Render (or send) one period's force."""

    def close(self) -> None:
        """Stop the force and release the device or socket."""


@dataclass(frozen=True, slots=True)
class HapticSpec:
    """A parsed `--haptic` value: kind 'udp' (host, port) or 'sdl' (index)."""

    kind: str
    host: str = DEFAULT_HOST
    port: int = 0
    index: int = 0


def parse_haptic_spec(text: str) -> HapticSpec:
    """'udp:HOST:PORT', 'sdl' or 'sdl:INDEX'; ControlError names what is wrong."""
    kind, _, rest = text.strip().partition(":")
    if kind == "udp":
        host, _, port = rest.rpartition(":")
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise ControlError(f"--haptic udp needs udp:HOST:PORT (port 1..65535), got {text!r}")
        return HapticSpec("udp", host=host.strip("[]"), port=int(port))
    if kind == "sdl":
        if rest and not rest.isdigit():
            raise ControlError(f"--haptic sdl takes sdl or sdl:INDEX (INDEX >= 0), got {text!r}")
        return HapticSpec("sdl", index=int(rest or 0))
    raise ControlError(f"--haptic must be udp:HOST:PORT, sdl or sdl:INDEX, got {text!r}")


class UdpHapticOutput:
    """HAPTIC datagrams to a haptic device driver."""

    def __init__(self, host: str, port: int) -> None:
        self.dst = (host, port)
        self.description = f"HAPTIC to {host}:{port}"
        self._sock = send_socket(host)
        self.sent = 0

    def render(self, packet: Haptic) -> None:
        """Send one HAPTIC; a driver not listening yet (ICMP unreachable) is no error."""
        try:
            self._sock.sendto(packet.pack(), self.dst)
        except OSError:
            return
        self.sent += 1

    def close(self) -> None:
        """Close the socket."""
        self._sock.close()


def sdl_direction(fx_n: float, fy_n: float, fz_n: float) -> tuple[int, int, int]:
    """SDL cartesian direction (where the force comes from) of a base-frame force."""
    norm = math.sqrt(fx_n * fx_n + fy_n * fy_n + fz_n * fz_n)
    if norm == 0.0:
        return (0, DIR_UNIT, 0)  # any direction: the level is 0
    # pushes along (fy, -fx, -fz) in SDL axes; SDL wants the opposite
    return (
        round(-fy_n / norm * DIR_UNIT),
        round(fx_n / norm * DIR_UNIT),
        round(fz_n / norm * DIR_UNIT),
    )


def level_of(packet: Haptic, max_force_n: float) -> float:
    """|force| / max_force_n in 0..1."""
    norm = math.sqrt(packet.fx_n**2 + packet.fy_n**2 + packet.fz_n**2)
    return min(1.0, norm / max_force_n) if max_force_n > 0 else 0.0


class SdlConstantForce:
    """One SDL2 constant-force effect on a haptic device, updated every period."""

    def __init__(self, sdl: Any, device: Any, index: int, max_force_n: float) -> None:
        self.sdl = sdl
        self.device = device
        self.max_force_n = max_force_n
        name = sdl.SDL_HapticName(index)
        label = name.decode(errors="replace") if isinstance(name, bytes) else str(name)
        self.description = f"constant force on SDL haptic {index} ({label})"
        self.effect = sdl.SDL_HapticEffect()
        self.effect.type = sdl.SDL_HAPTIC_CONSTANT
        c = self.effect.constant
        c.type = sdl.SDL_HAPTIC_CONSTANT
        c.direction.type = sdl.SDL_HAPTIC_CARTESIAN
        c.direction.dir[0], c.direction.dir[1], c.direction.dir[2] = 0, DIR_UNIT, 0
        c.length = sdl.SDL_HAPTIC_INFINITY
        c.level = 0
        self.effect_id = sdl.SDL_HapticNewEffect(device, ctypes.byref(self.effect))
        if self.effect_id < 0:
            raise ControlError(
                f"SDL haptic {index}: cannot make a constant force: {_sdl_error(sdl)}"
            )
        if sdl.SDL_HapticRunEffect(device, self.effect_id, 1) < 0:
            raise ControlError(
                f"SDL haptic {index}: cannot run the constant force: {_sdl_error(sdl)}"
            )
        self.updates = 0

    def render(self, packet: Haptic) -> None:
        """Point the effect along the force and set its level."""
        c = self.effect.constant
        c.direction.dir[0], c.direction.dir[1], c.direction.dir[2] = sdl_direction(
            packet.fx_n, packet.fy_n, packet.fz_n
        )
        c.level = round(level_of(packet, self.max_force_n) * LEVEL_MAX)
        if (
            self.sdl.SDL_HapticUpdateEffect(self.device, self.effect_id, ctypes.byref(self.effect))
            < 0
        ):
            raise ControlError(f"SDL haptic: cannot update the force: {_sdl_error(self.sdl)}")
        self.updates += 1

    def close(self) -> None:
        """Stop the force and close the device."""
        self.sdl.SDL_HapticStopEffect(self.device, self.effect_id)
        self.sdl.SDL_HapticDestroyEffect(self.device, self.effect_id)
        self.sdl.SDL_HapticClose(self.device)


class RumbleOutput:
    """Rumble proportional to the force, on a gamepad that has only rumble (pygame)."""

    def __init__(self, pad: Any, index: int, max_force_n: float) -> None:
        self.pad = pad
        self.max_force_n = max_force_n
        self.description = f"rumble on gamepad {index} ({pad.get_name()})"

    def render(self, packet: Haptic) -> None:
        """Rumble both motors at the force's level (stopped at zero)."""
        level = level_of(packet, self.max_force_n)
        if level > 0:
            self.pad.rumble(level, level, RUMBLE_MS)
        else:
            self.pad.stop_rumble()

    def close(self) -> None:
        """Stop rumbling."""
        self.pad.stop_rumble()


def _sdl_error(sdl: Any) -> str:
    err = sdl.SDL_GetError()
    return err.decode(errors="replace") if isinstance(err, bytes) else str(err)


def _pysdl2() -> Any:
    """pysdl2 on its bundled SDL2 (pysdl2-dll), with no window."""
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    os.environ.setdefault("SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS", "1")
    try:
        with warnings.catch_warnings():
            # "Using SDL2 binaries from pysdl2-dll": the bundled SDL2 is the one wanted
            warnings.simplefilter("ignore", UserWarning)
            import sdl2
    except ImportError as err:  # pragma: no cover - a dependency of the package
        raise ControlError("--haptic sdl needs pysdl2: pip install pysdl2 pysdl2-dll") from err
    return sdl2


def _rumble_pad(index: int) -> Any | None:
    """Gamepad `index` through pygame if it rumbles, else None."""
    from airobots.control.gamepad import _pygame

    pygame = _pygame()
    if not 0 <= index < pygame.joystick.get_count():
        return None
    pad = pygame.joystick.Joystick(index)
    # rumble() says whether the pad has the motors; a zero-strength pulse is felt by nobody
    return pad if pad.rumble(0.0, 0.0, 1) else None


def open_sdl_output(
    index: int,
    max_force_n: float,
    sdl: Any | None = None,
    rumble_pad: Callable[[int], Any | None] = _rumble_pad,
) -> HapticOutput:
    """The force on SDL device `index`: constant force, else rumble, else one ControlError line."""
    sdl = sdl if sdl is not None else _pysdl2()
    if sdl.SDL_Init(sdl.SDL_INIT_HAPTIC | sdl.SDL_INIT_JOYSTICK) != 0:
        raise ControlError(f"SDL cannot start its haptic subsystem: {_sdl_error(sdl)}")
    haptics = sdl.SDL_NumHaptics()
    has_haptic = 0 <= index < haptics
    if has_haptic:
        device = sdl.SDL_HapticOpen(index)
        if not device:
            raise ControlError(f"SDL haptic {index} does not open: {_sdl_error(sdl)}")
        if sdl.SDL_HapticQuery(device) & sdl.SDL_HAPTIC_CONSTANT:
            return SdlConstantForce(sdl, device, index, max_force_n)
        sdl.SDL_HapticClose(device)
    pad = rumble_pad(index)
    if pad is not None:
        return RumbleOutput(pad, index, max_force_n)
    found = (
        f"SDL haptic {index} has no constant force"
        if has_haptic
        else f"SDL sees {haptics} haptic device(s)"
    )
    raise ControlError(
        f"no force feedback on SDL device {index}: {found} and no gamepad {index} that rumbles"
    )


def open_output(spec: HapticSpec, gains: HapticGains) -> HapticOutput:
    """The output a `--haptic` value names."""
    if spec.kind == "udp":
        return UdpHapticOutput(spec.host, spec.port)
    return open_sdl_output(spec.index, gains.max_force_n)


class HapticLink:
    """The ground station's haptic side: HAPTICDEV in (telemanipulation), HAPTIC out."""

    def __init__(
        self,
        core: StationCore,
        output: HapticOutput,
        hapticdev_port: int | None = None,
        listen_host: str = DEFAULT_HOST,
    ) -> None:
        gains = core.gains.haptic
        self.feedback = ForceFeedback(gains)
        self.output = output
        self.teleop = Telemanipulation(
            gains,
            core.gains.manipulator,
            core.vehicle.manipulator,
            force_limit_n(core.mission, gains),
        )
        core.teleop = self.teleop
        self.received: Counter[str] = Counter()
        self.rejected = RejectCounter()
        self.sent = 0
        self._sock: socket.socket | None = None
        if hapticdev_port is not None:
            try:
                self._sock = bind_udp(hapticdev_port, listen_host)
            except OSError as err:
                raise ControlError(
                    f"cannot listen for hapticdev on {listen_host}:{hapticdev_port}: {err.strerror}"
                ) from err

    def take_device(self) -> None:
        """Drain the HAPTICDEV port into the mapping (bad datagrams counted, never applied)."""
        if self._sock is None:
            return
        while True:
            try:
                data = self._sock.recv(MAX_DATAGRAM)
            except (BlockingIOError, OSError):
                return
            try:
                packet = decode(data)
            except PacketError as err:
                self.rejected.add(err.reason)
                continue
            if not isinstance(packet, HapticDev):
                self.rejected.add("wrong_channel")
                continue
            self.received[PacketType.HAPTICDEV.name] += 1
            self.teleop.take(packet)

    def on_step(self, step: StationStep, telemetry: ReceivedTelemetry) -> None:
        """One period: that period's HAPTIC out, then the handle for the next period."""
        self.output.render(self.feedback.update(telemetry.mstate, ticks_from_ns(step.time_ns, 32)))
        self.sent += 1
        if step.mode is not FlightMode.FREE_FLIGHT:
            self.teleop.reset()  # back in free flight, no stale integral or velocity
        self.take_device()

    def stats(self) -> dict[str, Any]:
        """Counters for the ground station's JSON line."""
        return {
            "sent": self.sent,
            "received": dict(self.received),
            "rejected": self.rejected.as_dict(),
            "output": self.output.description,
        }

    def close(self) -> None:
        """Release the output and the socket."""
        self.output.close()
        if self._sock is not None:
            self._sock.close()


# --- `airobots haptic`: a small device driver ---------------------------------

DRIVER_PERIOD_NS = 10_000_000  # HAPTICDEV at 100 Hz
DeviceRead = Callable[[], tuple[Sequence[float], Sequence[bool]]]


def handle_from_axes(
    axes: Sequence[float], buttons: Sequence[bool], range_m: float, timestamp: int
) -> HapticDev:
    """A joystick reading as a haptic handle: left stick = forward/right, right stick = up/down.

    Axes -1..1 (SDL: axis 0 right +, axis 1 and 3 towards the operator +) to
    +-`range_m` from the rest centre, manipulator base axes (x forward, y
    right, z down); device button k is bit k of Buttons (button 0: the clutch).
    """

    def axis(i: int) -> float:
        v = float(axes[i]) if i < len(axes) else 0.0
        return max(-1.0, min(1.0, v)) if math.isfinite(v) else 0.0

    bitmap = 0
    for k, pressed in enumerate(buttons[:14]):
        bitmap |= int(bool(pressed)) << k
    return HapticDev(
        -axis(1) * range_m, axis(0) * range_m, axis(3) * range_m, bitmap, timestamp & 0xFFFFFFFF
    )


def run_driver(
    read: DeviceRead,
    dest: tuple[str, int],
    listen: socket.socket,
    range_m: float,
    duration_s: float | None = None,
    on_haptic: Callable[[Haptic], None] | None = None,
    period_ns: int = DRIVER_PERIOD_NS,
) -> tuple[int, int, RejectCounter]:
    """HAPTICDEV to `dest` every period; every HAPTIC arriving on `listen` to `on_haptic`.

    Absolute deadlines (no drift); runs for `duration_s` (None: until
    interrupted). Returns (HAPTICDEV sent, HAPTIC received, rejections).
    """
    sock = send_socket(dest[0])
    rejected = RejectCounter()
    start_ns = time.monotonic_ns()
    sent = received = 0
    try:
        while duration_s is None or sent * period_ns < duration_s * 1e9:
            while True:
                wait_s = (start_ns + sent * period_ns - time.monotonic_ns()) / 1e9
                ready, _, _ = select.select([listen], [], [], max(0.0, wait_s))
                if not ready:
                    break
                try:
                    packet = decode(listen.recv(MAX_DATAGRAM))
                except PacketError as err:
                    rejected.add(err.reason)
                    continue
                except OSError:
                    continue
                if not isinstance(packet, Haptic):
                    rejected.add("wrong_channel")
                    continue
                received += 1
                if on_haptic is not None:
                    on_haptic(packet)
            axes, buttons = read()
            ticks = ticks_from_ns(time.monotonic_ns() - start_ns, 32)
            with contextlib.suppress(OSError):  # the ground station not up yet
                sock.sendto(handle_from_axes(axes, buttons, range_m, ticks).pack(), dest)
            sent += 1
    finally:
        sock.close()
    return sent, received, rejected

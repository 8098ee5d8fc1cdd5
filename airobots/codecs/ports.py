"""Default UDP ports of PROTOCOL.md; every one configurable, all shiftable by an offset."""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

from airobots.errors import ConfigError


@dataclass(frozen=True, slots=True)
class Ports:
    """Who listens where (PROTOCOL.md, Ports)."""

    joystick: int = 9010  # ground station: JOYSTICK
    vehicle: int = 9020  # simulator: WRENCH, CINPUTS, SIMCTL
    manipulator: int = 9021  # simulator: MINPUTS, EEFORCE
    telemetry: int = 9030  # ground station: POSE, OMEGA
    mstate: int = 9031  # ground station: MSTATE
    waypoints: int = 9032  # supervisor: WAYPOINTS
    image: int = 9040  # operator console: IMAGE fragments
    haptic: int = 9050  # haptic device driver: HAPTIC
    hapticdev: int = 9011  # ground station: HAPTICDEV

    def with_offset(self, offset: int) -> Ports:
        """Every port plus `offset`, so several set-ups run side by side."""
        shifted = {f.name: getattr(self, f.name) + offset for f in fields(self)}
        for name, port in shifted.items():
            if not 0 < port < 65536:
                raise ConfigError(f"port {name} + offset {offset} = {port} is outside 1..65535")
        return replace(self, **shifted)

    def direction_of(self, port: int) -> str | None:
        """'in' (towards the vehicle) or 'out' (from it) for what arrives on `port`, one of
        these; None for any other port."""
        for f in fields(self):
            if getattr(self, f.name) == port:
                return PORT_DIRECTIONS[f.name]
        return None


# what each port receives goes this way (PROTOCOL.md, Ports): the vehicle's ports and the
# ground station's inputs (joypad, haptic handle) towards the vehicle, the rest from it
PORT_DIRECTIONS = {
    "joystick": "in",
    "vehicle": "in",
    "manipulator": "in",
    "telemetry": "out",
    "mstate": "out",
    "waypoints": "out",
    "image": "out",
    "haptic": "out",
    "hapticdev": "in",
}

DEFAULT_PORTS = Ports()
DEFAULT_HOST = "127.0.0.1"

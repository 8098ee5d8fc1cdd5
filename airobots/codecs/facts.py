"""ONE table of facts per packet type: field width, direction, port, decoded message.

Everything that needs a fact about a packet type reads it here (framing checks, the
log's layout and schemas, the lockstep flow's addresses, the re-fly's clocks); a
new packet type is added in this table and in `dispatch.PACKET_CLASSES`.
"""

from __future__ import annotations

from dataclasses import dataclass

from airobots.codecs.ports import Ports
from airobots.codecs.types import PacketType

IN = "in"  # towards the vehicle (or simulator)
OUT = "out"  # from the vehicle (or simulator)


@dataclass(frozen=True, slots=True)
class PacketFacts:
    """What PROTOCOL.md says of one packet type."""

    width: int  # bits of every field word and of the Timestamp: 16 or 32
    direction: str  # nominal: IN (to the vehicle) or OUT (from it)
    port: str  # the `Ports` field of the socket it is sent to
    message: str | None  # the airobots.<message> of its decoded log channel, None if none
    sim_port: str | None = None  # the `Ports` field the simulator sends it from

    def port_of(self, ports: Ports) -> int:
        """The port it is sent to under `ports`."""
        return int(getattr(ports, self.port))

    @property
    def timestamp_span(self) -> int:
        """Ticks after which its Timestamp wraps."""
        return 1 << self.width


PACKET_FACTS: dict[PacketType, PacketFacts] = {
    PacketType.JOYSTICK: PacketFacts(16, IN, "joystick", "Joystick"),
    PacketType.CINPUTS: PacketFacts(16, IN, "vehicle", "CInputs"),
    PacketType.OMEGA: PacketFacts(16, OUT, "telemetry", "Omega", sim_port="vehicle"),
    PacketType.MINPUTS: PacketFacts(16, IN, "manipulator", "MInputs"),
    PacketType.WRENCH: PacketFacts(32, IN, "vehicle", "Wrench"),
    PacketType.POSE: PacketFacts(32, OUT, "telemetry", "Pose", sim_port="vehicle"),
    PacketType.EEFORCE: PacketFacts(32, IN, "manipulator", "EEForce"),
    PacketType.MSTATE: PacketFacts(32, OUT, "mstate", "MState", sim_port="manipulator"),
    PacketType.WAYPOINTS: PacketFacts(
        32, OUT, "waypoints", None, sim_port="vehicle"
    ),  # WaypointList
    PacketType.SIMCTL: PacketFacts(32, IN, "vehicle", "SimCtl"),
    PacketType.IMAGE: PacketFacts(32, OUT, "image", "ImageFragmentHeader"),
    # MSTATE's force, from the ground station back to the operator's hand
    PacketType.HAPTIC: PacketFacts(32, OUT, "haptic", "Haptic"),
    # the operator's hand drives the tool, like JOYSTICK
    PacketType.HAPTICDEV: PacketFacts(32, IN, "hapticdev", "HapticDev"),
    # the ground station's reference, to the simulator's manipulator channel: recorded there
    # (with the station's plan as WAYPOINTS), never acted on (docs/architecture.md)
    PacketType.REFERENCE: PacketFacts(32, IN, "manipulator", "Reference"),
}


def facts(ptype: PacketType) -> PacketFacts:
    """The facts of one packet type."""
    return PACKET_FACTS[ptype]

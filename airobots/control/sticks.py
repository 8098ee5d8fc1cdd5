"""JOYSTICK axes -> reference rates, for free flight.

Axis A is the yaw rate, B the climb rate (left stick), C the lateral and D the
forward speed (right stick), each 0..1024 with 512 the centre (PROTOCOL.md).
Lateral and forward are in the yaw frame (body axes levelled), so pushing
forward flies where the vehicle points whatever its heading.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from airobots.codecs.packets import Joystick
from airobots.control.gains import StickGains
from airobots.frozen import fast_init

AXIS_CENTRE = 512
AXIS_HALF_RANGE = 512


@fast_init
@dataclass(frozen=True, slots=True)
class StickRates:
    """Reference rates read off the sticks."""

    yaw_rate_rad_s: float  # positive turns right (clockwise seen from above, NED)
    climb_mps: float  # positive climbs (z NED decreases)
    lateral_mps: float  # positive flies right
    forward_mps: float  # positive flies forward

    def velocity_ned_mps(self, yaw_rad: float) -> tuple[float, float, float]:
        """The commanded velocity in world NED (m/s) at heading `yaw_rad`."""
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        return (
            c * self.forward_mps - s * self.lateral_mps,
            s * self.forward_mps + c * self.lateral_mps,
            -self.climb_mps,
        )


CENTRED = StickRates(0.0, 0.0, 0.0, 0.0)


def axis_fraction(counts: int, deadband_counts: float) -> float:
    """Axis counts (0..1024) -> -1..1, zero inside the deadband, continuous outside it."""
    offset = counts - AXIS_CENTRE
    span = AXIS_HALF_RANGE - deadband_counts
    if abs(offset) <= deadband_counts or span <= 0:
        return 0.0
    magnitude = min((abs(offset) - deadband_counts) / span, 1.0)
    return math.copysign(magnitude, offset)


def rates_from_joystick(joy: Joystick, gains: StickGains) -> StickRates:
    """The reference rates a JOYSTICK packet asks for (rad/s, m/s)."""
    band = gains.deadband_counts
    return StickRates(
        yaw_rate_rad_s=axis_fraction(joy.axis_a, band) * gains.max_yaw_rate_rad_s,
        climb_mps=axis_fraction(joy.axis_b, band) * gains.max_climb_mps,
        lateral_mps=axis_fraction(joy.axis_c, band) * gains.max_lateral_mps,
        forward_mps=axis_fraction(joy.axis_d, band) * gains.max_forward_mps,
    )

"""Flight modes of the seed's button table, as a small state machine.

Buttons arrive as the joypad bitmap every control period. Actions are matched
by the exact bitmap value (PROTOCOL.md); one-shot actions fire on the press
edge, "held" actions (take off, automatic mode, landing) last while their
value stays pressed:

| Button | Value | Effect |
|---|---|---|
| start engine | 8 | ENGINE_OFF -> IDLE (fan at idle, on the ground) |
| take off (held) | 160 | IDLE -> TAKE_OFF: climb to the take-off altitude; release -> FREE_FLIGHT |
| automatic mode (held) | 1 | FREE_FLIGHT -> AUTO: mission references; release -> FREE_FLIGHT |
| landing (held) | 16 | airborne -> LANDING: descend; touchdown -> IDLE; release -> FREE_FLIGHT |
| landing reset | 48 | engine on -> IDLE, references reset (the simulator sets the vehicle down) |
| reset references | 2 | position and yaw references := the current pose |
| stop engine | 80 | any -> ENGINE_OFF (the kill switch) |
| global reset | 32 | any -> ENGINE_OFF, references, integrators and mission reset |
| IMU reset | 256 | on the ground: the current gyro reading becomes its bias |

FREE_FLIGHT holds position; the joystick axes move the references at rates.
Buttons the simulator handles (64, 65, 66, 68) change no mode here.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from airobots.codecs.buttons import Button, ButtonEdges
from airobots.frozen import fast_init


class FlightMode(enum.Enum):
    """What the ground station is doing with the vehicle."""

    ENGINE_OFF = "engine_off"
    IDLE = "idle"
    TAKE_OFF = "take_off"
    FREE_FLIGHT = "free_flight"
    AUTO = "auto"
    LANDING = "landing"

    @property
    def airborne(self) -> bool:
        """True when the position controller flies the vehicle."""
        return self in _AIRBORNE

    @property
    def engine_on(self) -> bool:
        """True when the fan turns."""
        return self is not FlightMode.ENGINE_OFF


_AIRBORNE = frozenset(
    {FlightMode.TAKE_OFF, FlightMode.FREE_FLIGHT, FlightMode.AUTO, FlightMode.LANDING}
)


class Action(enum.Enum):
    """Side effects a mode change asks the ground station for."""

    RESET_REFERENCES = "reset_references"  # references := current pose
    GLOBAL_RESET = "global_reset"  # everything back to the start
    IMU_RESET = "imu_reset"  # gyro bias := current reading
    START_TAKE_OFF = "start_take_off"  # remember where the climb starts
    START_LANDING = "start_landing"
    HOLD_HERE = "hold_here"  # references := current position (leaving a held mode)


@fast_init
@dataclass(frozen=True, slots=True)
class Transition:
    """One mode change or action, for logs and events."""

    before: FlightMode
    after: FlightMode
    button: int
    actions: tuple[Action, ...]


class ModeMachine:
    """The button table as a state machine; feed it the bitmap every period."""

    def __init__(self) -> None:
        self._edges = ButtonEdges()
        self.mode = FlightMode.ENGINE_OFF

    def reset(self) -> None:
        """Back to ENGINE_OFF with no button held."""
        self._edges.reset()
        self.mode = FlightMode.ENGINE_OFF

    def update(self, buttons: int, touched_down: bool = False) -> Transition | None:
        """Feed the bitmap (and whether the vehicle has just landed); returns what changed.

        `touched_down` ends a landing: LANDING -> IDLE.
        """
        before = self.mode
        pressed = self._edges.update(buttons)
        actions: list[Action] = []
        mode = before
        if pressed is Button.GLOBAL_RESET:
            mode = FlightMode.ENGINE_OFF
            actions.append(Action.GLOBAL_RESET)
        elif pressed is Button.ENGINE_STOP:
            mode = FlightMode.ENGINE_OFF
        elif pressed is Button.ENGINE_START and before is FlightMode.ENGINE_OFF:
            mode = FlightMode.IDLE
        elif pressed is Button.RESET_REFS:
            actions.append(Action.RESET_REFERENCES)
        elif pressed is Button.IMU_RESET and not before.airborne:
            actions.append(Action.IMU_RESET)
        elif pressed is Button.LANDING_RESET and before.engine_on:
            mode = FlightMode.IDLE
            actions.append(Action.RESET_REFERENCES)
        elif buttons == Button.TAKE_OFF and before is FlightMode.IDLE:
            mode = FlightMode.TAKE_OFF
            actions.append(Action.START_TAKE_OFF)
        elif buttons == Button.AUTO and before is FlightMode.FREE_FLIGHT:
            mode = FlightMode.AUTO
        elif buttons == Button.LANDING and before in (
            FlightMode.FREE_FLIGHT,
            FlightMode.AUTO,
            FlightMode.TAKE_OFF,
        ):
            mode = FlightMode.LANDING
            actions.append(Action.START_LANDING)
        elif before is FlightMode.LANDING and touched_down:
            mode = FlightMode.IDLE
        elif before is FlightMode.TAKE_OFF and buttons != Button.TAKE_OFF:
            mode = FlightMode.FREE_FLIGHT
        elif (before is FlightMode.AUTO and buttons != Button.AUTO) or (
            before is FlightMode.LANDING and buttons != Button.LANDING
        ):
            mode = FlightMode.FREE_FLIGHT
            actions.append(Action.HOLD_HERE)
        self.mode = mode
        if mode is before and not actions:
            return None
        return Transition(before, mode, buttons, tuple(actions))

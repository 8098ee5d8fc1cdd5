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
        return id(self) in _AIRBORNE_IDS  # by identity: an Enum's hash is a Python call

    @property
    def engine_on(self) -> bool:
        """True when the fan turns."""
        return self is not FlightMode.ENGINE_OFF


_AIRBORNE = frozenset(
    {FlightMode.TAKE_OFF, FlightMode.FREE_FLIGHT, FlightMode.AUTO, FlightMode.LANDING}
)
_AIRBORNE_IDS = frozenset(id(m) for m in _AIRBORNE)
# the members as module constants for the 100 Hz update (a class attribute of an Enum
# costs ~0.25 us a lookup, and the update compares a dozen)
_ENGINE_OFF, _IDLE, _TAKE_OFF_MODE = FlightMode.ENGINE_OFF, FlightMode.IDLE, FlightMode.TAKE_OFF
_FREE_FLIGHT, _AUTO_MODE, _LANDING_MODE = (
    FlightMode.FREE_FLIGHT,
    FlightMode.AUTO,
    FlightMode.LANDING,
)
_B_GLOBAL_RESET, _B_ENGINE_STOP, _B_ENGINE_START = (
    Button.GLOBAL_RESET,
    Button.ENGINE_STOP,
    Button.ENGINE_START,
)
_B_RESET_REFS, _B_IMU_RESET, _B_LANDING_RESET = (
    Button.RESET_REFS,
    Button.IMU_RESET,
    Button.LANDING_RESET,
)
_B_TAKE_OFF, _B_AUTO, _B_LANDING = Button.TAKE_OFF, Button.AUTO, Button.LANDING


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
        # one if/elif chain, split where the press edges end: with no edge (most periods)
        # none of the first branches can match
        matched = pressed is not None
        if not matched:
            pass
        elif pressed is _B_GLOBAL_RESET:
            mode = _ENGINE_OFF
            actions.append(Action.GLOBAL_RESET)
        elif pressed is _B_ENGINE_STOP:
            mode = _ENGINE_OFF
        elif pressed is _B_ENGINE_START and before is _ENGINE_OFF:
            mode = _IDLE
        elif pressed is _B_RESET_REFS:
            actions.append(Action.RESET_REFERENCES)
        elif pressed is _B_IMU_RESET and not before.airborne:
            actions.append(Action.IMU_RESET)
        elif pressed is _B_LANDING_RESET and before is not _ENGINE_OFF:  # engine_on
            mode = _IDLE
            actions.append(Action.RESET_REFERENCES)
        else:
            matched = False
        if matched:
            pass
        elif buttons == _B_TAKE_OFF and before is _IDLE:
            mode = _TAKE_OFF_MODE
            actions.append(Action.START_TAKE_OFF)
        elif buttons == _B_AUTO and before is _FREE_FLIGHT:
            mode = _AUTO_MODE
        elif buttons == _B_LANDING and (
            before is _FREE_FLIGHT or before is _AUTO_MODE or before is _TAKE_OFF_MODE
        ):
            mode = _LANDING_MODE
            actions.append(Action.START_LANDING)
        elif before is _LANDING_MODE and touched_down:
            mode = _IDLE
        elif before is _TAKE_OFF_MODE and buttons != _B_TAKE_OFF:
            mode = _FREE_FLIGHT
        elif (before is _AUTO_MODE and buttons != _B_AUTO) or (
            before is _LANDING_MODE and buttons != _B_LANDING
        ):
            mode = _FREE_FLIGHT
            actions.append(Action.HOLD_HERE)
        self.mode = mode
        if mode is before and not actions:
            return None
        return Transition(before, mode, buttons, tuple(actions))

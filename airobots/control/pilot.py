"""The mission pilot: presses the buttons a human pilot would to fly a whole mission.

start engine -> take off (held until the take-off altitude is reached) ->
automatic mode (held until the mission is done) -> landing (held until
touchdown) -> stop engine. Between two actions it releases every button for
one period, so each press is a clean edge. It reads only the station's
reported mode and flags, as a pilot watching the ground station would.
"""

from __future__ import annotations

import enum

from airobots.codecs.buttons import Button
from airobots.control.modes import FlightMode
from airobots.control.station import PilotInput, StationStep


class PilotStage(enum.Enum):
    """Where the mission pilot is in its checklist."""

    START = "start"
    TAKE_OFF = "take_off"
    AUTO = "auto"
    LAND = "land"
    STOP = "stop"
    DONE = "done"


_PRESS = {
    PilotStage.START: Button.ENGINE_START,
    PilotStage.TAKE_OFF: Button.TAKE_OFF,
    PilotStage.AUTO: Button.AUTO,
    PilotStage.LAND: Button.LANDING,
    PilotStage.STOP: Button.ENGINE_STOP,
}


class MissionPilot:
    """Buttons for each period from the last StationStep."""

    def __init__(self, land: bool = True) -> None:
        self.stage = PilotStage.START
        self.land = land
        self._release = False  # one period with no button between two actions

    @property
    def done(self) -> bool:
        """True once the engine is stopped after landing (or the mission held without landing)."""
        return self.stage is PilotStage.DONE

    def _next(self, stage: PilotStage) -> None:
        self.stage = stage
        self._release = True

    def update(self, last: StationStep | None) -> PilotInput:
        """The buttons to send now, given what the station did last period."""
        if last is not None:
            mode = last.mode
            if self.stage is PilotStage.START and mode is FlightMode.IDLE:
                self._next(PilotStage.TAKE_OFF)
            elif self.stage is PilotStage.TAKE_OFF and last.takeoff_done:
                self._next(PilotStage.AUTO)
            elif self.stage is PilotStage.AUTO and last.mission_done:
                # straight from automatic mode to landing (a new exact value is an edge),
                # so the references stay where the mission left them
                self.stage = PilotStage.LAND if self.land else PilotStage.DONE
            elif self.stage is PilotStage.LAND and mode is FlightMode.IDLE:
                self._next(PilotStage.STOP)
            elif self.stage is PilotStage.STOP and mode is FlightMode.ENGINE_OFF:
                self.stage = PilotStage.DONE
        if self._release:
            self._release = False
            return PilotInput(0)
        if self.stage is PilotStage.DONE:
            return PilotInput(Button.AUTO if not self.land else 0)
        return PilotInput(int(_PRESS[self.stage]))

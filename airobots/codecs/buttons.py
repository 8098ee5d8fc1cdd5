"""Joypad button values of the seed's table 1, and press-edge detection.

Buttons are a bitmap (bit k-1 is button k) but actions are matched by the
exact value of the whole bitmap, and fire on the press edge.
"""

from __future__ import annotations

from enum import IntEnum


class Button(IntEnum):
    """Exact bitmap values and their actions (PROTOCOL.md, Buttons)."""

    AUTO = 1  # switch control to automatic mode (held)
    RESET_REFS = 2
    ENGINE_START = 8
    LANDING = 16  # held
    GLOBAL_RESET = 32
    LANDING_RESET = 48
    SIM_MODIFIER = 64
    FRONT_CAMERA = 65  # simulator
    DROP_WAYPOINT = 66  # simulator
    AMBIENT_CAMERA = 68  # simulator
    ENGINE_STOP = 80
    TAKE_OFF = 160  # held
    IMU_RESET = 256


HELD_BUTTONS = frozenset({Button.AUTO, Button.LANDING, Button.TAKE_OFF})


def button_action(value: int) -> Button | None:
    """The action an exact bitmap value names, or None."""
    try:
        return Button(value)
    except ValueError:
        return None


class ButtonEdges:
    """Reports an action once, when the bitmap changes to its exact value."""

    def __init__(self) -> None:
        self._last = 0

    def update(self, buttons: int) -> Button | None:
        """Feed the current bitmap; returns the action pressed just now, if any."""
        previous, self._last = self._last, buttons
        if buttons == previous or buttons == 0:
            return None
        return button_action(buttons)

    @property
    def held(self) -> int:
        """The bitmap as last seen."""
        return self._last

    def reset(self) -> None:
        """Forget the last bitmap."""
        self._last = 0

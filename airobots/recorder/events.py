"""The /events a recording derives from its datagrams (foxglove.Log records).

Watchdog silences of the vehicle commands, button press edges (JOYSTICK and
WRENCH), SIMCTL commands and rejected datagrams (at most `rejections_per_s`
per reason and second, so a flood cannot fill the log with text).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

from airobots.codecs import ButtonEdges, PacketType, SimCommand
from airobots.log import layout, wire_pb
from airobots.recorder.derived import Message

# foxglove.Log levels
DEBUG, INFO, WARNING, ERROR = 1, 2, 3, 4


class EventCount(Protocol):
    """Where the events made are counted (the recorder's stats)."""

    events: int


def event_message(time_ns: int, level: int, name: str, text: str) -> Message:
    """A foxglove.Log record for /events (level 1 debug .. 4 error)."""
    body = (
        wire_pb.timestamp_field(1, time_ns)
        + b"\x10"
        + wire_pb.varint(level)
        + wire_pb.length_delimited(3, text.encode())
        + wire_pb.length_delimited(4, name.encode())
    )
    return Message(layout.TOPIC_EVENTS, "foxglove.Log", body)


class FlightEvents:
    """Turns what the datagrams show into /events messages; each one made is counted."""

    def __init__(self, watchdog_ns: int | None, rejections_per_s: int, count: EventCount) -> None:
        # watchdog_ns None: no watchdog (lockstep, where a slow step is no silence of the station)
        self.watchdog_ns = watchdog_ns
        self.rejections_per_s = rejections_per_s
        self._count = count
        self._edges: dict[PacketType, ButtonEdges] = {}
        self._last_command_ns: int | None = None
        self._watchdog_fired = False
        self._reject_window: dict[str, tuple[int, int]] = {}

    def message(self, time_ns: int, level: int, name: str, text: str) -> Message:
        """One event record, counted."""
        self._count.events += 1
        return event_message(time_ns, level, name, text)

    def commands(self, times: Sequence[int]) -> list[tuple[int, Message]]:
        """Vehicle commands at `times`: a (time, watchdog event) for each silence before one."""
        out = []
        for t in times:
            last = self._last_command_ns
            watchdog_ns = self.watchdog_ns
            if (
                last is not None
                and watchdog_ns is not None
                and t - last >= watchdog_ns
                and not self._watchdog_fired
            ):
                text = f"no vehicle command for {(t - last) / 1e9:.3f} s"
                out.append((t, self.message(t, WARNING, "watchdog", text)))
            self._last_command_ns = t
            self._watchdog_fired = False
        return out

    def idle(self, time_ns: int) -> Message | None:
        """Nothing came until `time_ns`: the watchdog event, once per silence."""
        last, watchdog_ns = self._last_command_ns, self.watchdog_ns
        if last is None or watchdog_ns is None or self._watchdog_fired:
            return None
        if time_ns - last < watchdog_ns:
            return None
        self._watchdog_fired = True
        silence = watchdog_ns / 1e9
        return self.message(time_ns, WARNING, "watchdog", f"no vehicle command for {silence:g} s")

    def buttons(
        self, ptype: PacketType, buttons: Sequence[int], times: Sequence[int]
    ) -> list[Message | None]:
        """Per packet of `ptype` (JOYSTICK or WRENCH): its press-edge event, if any."""
        edges = self._edges.setdefault(ptype, ButtonEdges())
        out: list[Message | None] = []
        for value, t in zip(buttons, times, strict=True):
            action = edges.update(int(value))
            out.append(
                None
                if action is None
                else self.message(
                    t, INFO, "button", f"{ptype.name} button {action.name} ({int(action)}) pressed"
                )
            )
        return out

    def simctl(self, time_ns: int, command: int, arg: int) -> Message:
        """A SIMCTL command's event."""
        known = command in SimCommand._value2member_map_
        name = SimCommand(command).name if known else str(command)
        return self.message(time_ns, INFO, "simctl", f"SIMCTL {name} arg={arg}")

    def rejection(self, time_ns: int, reason: str, text: str) -> Message | None:
        """A rejected datagram's event, unless its reason has had its share this second."""
        second, count = self._reject_window.get(reason, (-1, 0))
        now_s = time_ns // 1_000_000_000
        count = count + 1 if now_s == second else 1
        self._reject_window[reason] = (now_s, count)
        if count > self.rejections_per_s:
            return None
        return self.message(time_ns, WARNING, "rejected", f"{reason}: {text}")

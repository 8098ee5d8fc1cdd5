"""Entry point of the `airobots` command.

Subcommands load lazily, so `airobots decode` does not import PyBullet or Rerun.
Each lives in its own module as a click command named `command`.
"""

from __future__ import annotations

import importlib
from typing import Any

import click

from airobots import PROTOCOL_VERSION, __version__

# name -> module under airobots_cli that defines `command`
COMMANDS: dict[str, tuple[str, str]] = {
    "decode": ("packet_cmds", "Decode datagrams given as hex."),
    "encode": ("packet_cmds", "Build one packet from fields in physical units."),
    "send": ("packet_cmds", "Send crafted packets to HOST:PORT."),
    "listen": ("packet_cmds", "Print every datagram arriving on ports."),
    "sim": ("sim_cmd", "Run the PyBullet simulator on the UDP protocol (real time or lockstep)."),
    "record": ("record_cmds", "Record UDP traffic (listen or relay) into MCAP."),
    "import": ("record_cmds", "Import a pcap/pcapng capture, ROS 2 bag or foreign log into MCAP."),
    "export": ("export_cmd", "Export a flight log as a ROS 2 bag (rosbag2: mcap or sqlite3)."),
    "recover": ("record_cmds", "Rebuild an indexed MCAP file from a truncated one."),
    "info": ("record_cmds", "Duration, channels, rates, gaps and rejections of a log."),
    "dump": ("record_cmds", "List a log's packets in arrival order."),
    "replay": ("replay_cmds", "A flight log into a Rerun recording (.rrd, viewer or server)."),
    "compare": ("replay_cmds", "Planned against flown: errors, waypoints, contact force."),
    "check": ("check_cmds", "Re-fly logs in a fresh simulator and compare (golden logs)."),
    "sweep": ("sweep_cmd", "Fly a mission at every point of a parameter sweep, on Ray."),
    "diff": ("check_cmds", "Per channel and field, what differs between two logs."),
    "view": ("view_cmd", "Receive camera frames (IMAGE): save PNGs, print fps and lost frames."),
    "gs": ("gs_cmds", "Ground station: joypad or mission in, vehicle and tool commands out."),
    "joystick": ("gs_cmds", "Read a USB gamepad (SDL2) and send JOYSTICK at 100 Hz."),
    "demo": ("gs_cmds", "Fly the default inspection mission end to end and print a summary."),
    "haptic": ("haptic_cmd", "Haptic device driver: joystick axes to HAPTICDEV, HAPTIC printed."),
}

_ATTRS = {"decode": "decode", "encode": "encode", "send": "send", "listen": "listen"}
_ATTRS.update(record="record", recover="recover", info="info", dump="dump")
_ATTRS["import"] = "import_"
_ATTRS["compare"] = "compare"
_ATTRS["diff"] = "diff"
_ATTRS.update(joystick="joystick", demo="demo")


class LazyGroup(click.Group):
    """A group whose subcommands are imported only when used."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(COMMANDS)

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name not in COMMANDS:
            return None
        module_name, _ = COMMANDS[cmd_name]
        module = importlib.import_module(f"airobots_cli.{module_name}")
        attr = _ATTRS.get(cmd_name, "command")
        cmd: Any = getattr(module, attr)
        return cmd  # type: ignore[no-any-return,unused-ignore]

    def invoke(self, ctx: click.Context) -> Any:
        # every command, wrapped in `handle_errors` or not: a closed stdout ends it quietly
        try:
            return super().invoke(ctx)
        except BrokenPipeError:
            from airobots_cli.common import quiet_broken_pipe

            quiet_broken_pipe()

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        rows = [(name, COMMANDS[name][1]) for name in self.list_commands(ctx)]
        with formatter.section("Commands"):
            formatter.write_dl(rows)


@click.group(cls=LazyGroup)
@click.version_option(
    __version__, prog_name="airobots", message=f"%(prog)s %(version)s (protocol {PROTOCOL_VERSION})"
)
def cli() -> None:
    """AIRobots aerial service robot: simulate, fly, record, replay, check."""

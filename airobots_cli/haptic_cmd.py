"""`airobots haptic`: a small haptic device driver; and `gs --haptic`'s wiring."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

import click

from airobots.codecs import DEFAULT_PORTS
from airobots_cli.common import NON_NEGATIVE, handle_errors, parse_host_port

if TYPE_CHECKING:
    from airobots.control.haptic_io import HapticLink
    from airobots.control.station import StationCore


def open_haptic(
    core: StationCore, spec: str | None, hapticdev_port: int, listen_host: str
) -> HapticLink | None:
    """The ground station's haptic link for `--haptic SPEC` (None: no haptics)."""
    if spec is None:
        return None
    from airobots.control.haptic_io import HapticLink, open_output, parse_haptic_spec

    output = open_output(parse_haptic_spec(spec), core.gains.haptic)
    try:
        return HapticLink(core, output, hapticdev_port, listen_host)
    except BaseException:
        output.close()
        raise


@click.command("haptic")
@click.option(
    "--udp",
    "gs_address",
    default=f"127.0.0.1:{DEFAULT_PORTS.hapticdev}",
    show_default=True,
    help="Ground station HOST:PORT to send HAPTICDEV to.",
)
@click.option(
    "--device",
    default="sdl",
    show_default=True,
    metavar="sdl[:INDEX]",
    help="The SDL2 joystick whose axes are the handle (left stick forward/right, right stick "
    "up/down, button 1 the clutch).",
)
@click.option(
    "--listen",
    "listen_port",
    type=click.IntRange(1, 65535),
    default=DEFAULT_PORTS.haptic,
    show_default=True,
    help="Port where HAPTIC arrives (printed, one line each).",
)
@click.option(
    "--range",
    "range_m",
    type=click.FloatRange(0.0, 1.0, min_open=True),
    default=0.05,
    show_default=True,
    help="Handle travel (m) at full stick deflection.",
)
@click.option("--duration", type=NON_NEGATIVE, default=None, help="Stop after S s.")
@handle_errors
def command(
    gs_address: str, device: str, listen_port: int, range_m: float, duration: float | None
) -> None:
    """A haptic device driver: SDL2 joystick axes to HAPTICDEV, received HAPTIC printed."""
    from airobots.codecs.text import format_packet
    from airobots.control.gamepad import open_device
    from airobots.control.haptic_io import run_driver
    from airobots.net import bind_udp

    dest = parse_host_port(gs_address)
    kind, _, index = device.partition(":")
    if kind != "sdl" or (index and not index.isdigit()):
        raise click.BadParameter(
            f"expected sdl or sdl:INDEX, got {device!r}", param_hint="--device"
        )
    info, read = open_device(int(index or 0))
    try:
        listen = bind_udp(listen_port)
    except OSError as err:
        raise click.ClickException(
            f"cannot listen for HAPTIC on 127.0.0.1:{listen_port}: {err.strerror}"
        ) from err
    click.echo(
        f"{info.name}: HAPTICDEV at 100 Hz to {dest[0]}:{dest[1]}, HAPTIC on {listen_port} "
        "(Ctrl-C stops)"
    )
    try:
        sent, received, rejected = run_driver(
            read, dest, listen, range_m, duration, lambda p: click.echo(format_packet(p))
        )
    except KeyboardInterrupt:
        return
    finally:
        listen.close()
    click.echo(json.dumps({"sent": sent, "received": received, "rejected": rejected.as_dict()}))

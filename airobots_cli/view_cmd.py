"""`airobots view`: receive the cameras' IMAGE frames, save PNGs, print rates and lost frames."""

from __future__ import annotations

from pathlib import Path

import click

from airobots.codecs import DEFAULT_HOST, DEFAULT_PORTS
from airobots_cli.common import ERROR, FORCE, NON_NEGATIVE, PORT, FileArg, handle_errors


@click.command()
@click.option(
    "--port",
    type=PORT,
    default=DEFAULT_PORTS.image,
    show_default=True,
    help="Image port to listen on (PROTOCOL.md 9040 + the simulator's port offset).",
)
@click.option("--host", default=DEFAULT_HOST, show_default=True, help="Address to bind.")
@click.option(
    "--vehicle",
    "vehicle_file",
    type=FileArg(ERROR, as_path=True),
    help="Vehicle TOML whose cameras set the frame size limit (default: the shipped DFMAV).",
)
@click.option(
    "--save",
    "save_dir",
    type=FileArg(ERROR, folder=True, as_path=True),
    help="Write every frame as DIR/<camera>_<seq>.png.",
)
@click.option(
    "--duration",
    type=NON_NEGATIVE,
    default=None,
    help="Stop after S wall seconds (default: Ctrl-C).",
)
@click.option(
    "--interval",
    type=NON_NEGATIVE,
    default=1.0,
    show_default=True,
    help="Seconds between status lines (0: none).",
)
@FORCE
@handle_errors
def command(
    port: int,
    host: str,
    save_dir: Path | None,
    duration: float | None,
    interval: float,
    force: bool,
    vehicle_file: Path | None = None,
) -> None:
    """Show what the simulator's cameras see: assemble IMAGE fragments into frames, save
    them as PNGs, print frames per second and lost frames per camera."""
    from airobots.codecs import frame_limit_bytes
    from airobots.models.vehicle import load_vehicle
    from airobots.outputs import check_folder
    from airobots.sim.render_receiver import ImageReceiver

    if save_dir is not None:  # frames of an earlier run are replaced only with --force
        check_folder(save_dir, "*_[0-9][0-9][0-9][0-9][0-9][0-9].png", force)
    cams = load_vehicle(vehicle_file).cameras
    limit = frame_limit_bytes(
        [
            (cams.stereo.width_px, cams.stereo.height_px),
            (cams.operator.width_px, cams.operator.height_px),
        ]
    )
    receiver = ImageReceiver(port, host, save_dir, max_frame_bytes=limit)
    click.echo(f"listening for IMAGE fragments on {host}:{receiver.port}", err=True)
    try:
        receiver.run(
            duration,
            report=(lambda line: click.echo(line, err=True)) if interval > 0 else None,
            interval_s=interval if interval > 0 else 1.0,
        )
    except KeyboardInterrupt:
        pass
    finally:
        receiver.close()
    for line in receiver.summary_lines():
        click.echo(line)

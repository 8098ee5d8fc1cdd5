"""`airobots export LOG -o DIR --format ros2`: a flight log as a ROS 2 bag."""

from __future__ import annotations

import json
import sys

import click

from airobots_cli.common import FlightArgs, flight_argument, reading_errors


@click.command("export")
@flight_argument("log")
@click.option("-o", "--output", required=True, type=click.Path(), help="bag folder to write")
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["ros2"]),
    default="ros2",
    show_default=True,
    help="output format",
)
@click.option(
    "--storage",
    type=click.Choice(["mcap", "sqlite3"]),
    default="mcap",
    show_default=True,
    help="rosbag2 storage plugin",
)
@click.option(
    "--time",
    "time_base",
    type=click.Choice(["log", "sim"]),
    default="log",
    show_default=True,
    help="bag time and header stamps: the log's (receive) time or the simulator's clock (POSE)",
)
@click.option("--clock", is_flag=True, help="also write /clock (rosgraph_msgs/Clock) at every POSE")
@click.option("--force", is_flag=True, help="replace an existing output folder")
@click.option("--json", "as_json", is_flag=True, help="print the report as JSON")
@reading_errors
def command(
    log: FlightArgs,
    output: str,
    fmt: str,
    storage: str,
    time_base: str,
    clock: bool,
    force: bool,
    as_json: bool,
) -> None:
    """Export a flight log as a ROS 2 bag: /tf, /tf_static, poses, wrenches, /joy, joint
    states, paths, camera images and every packet raw and decoded (airobots_msgs).

    LOG... is one flight: a file, or the pieces of a split recording (the files, their
    folder, a quoted glob, or the name the recording was asked for). Exit 2 for bad input."""
    from airobots.recorder.exporters import export_log

    report = export_log(
        fmt,
        log,
        output,
        storage=storage,
        force=force,
        clock=clock,
        time_base=time_base,
        progress=sys.stderr.isatty(),
    )
    if as_json:
        click.echo(json.dumps(report.as_dict()))
        return
    rate = report.messages / report.seconds if report.seconds > 0 else 0.0
    click.echo(
        f"wrote {report.messages} messages on {len(report.counts)} topics from "
        f"{report.datagrams} datagrams into {output} ({storage}, {report.seconds:.2f} s, "
        f"{rate:.0f} msg/s)"
    )
    if report.skipped:
        click.echo("skipped " + ", ".join(f"{k}={v}" for k, v in sorted(report.skipped.items())))

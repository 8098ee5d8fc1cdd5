"""`airobots sim`: the PyBullet DFMAV simulator on the AIRobots UDP protocol."""

from __future__ import annotations

import dataclasses
import json
import signal
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from types import FrameType
from typing import Any

import click

from airobots.codecs import DEFAULT_HOST, DEFAULT_PORTS
from airobots_cli.common import (
    DEFAULT_SPIN_US,
    ERROR,
    FORCE,
    NON_NEGATIVE,
    PORT,
    POSITIVE,
    SPLIT_DURATION,
    SPLIT_DURATION_HELP,
    SPLIT_SIZE,
    SPLIT_SIZE_HELP,
    FileArg,
    format_counts,
    handle_errors,
    spin_us_option,
)
from airobots_cli.live_opts import echo_live, live_flush_types, live_options, open_live


def print_stats(stats: dict[str, object], lockstep: bool = False) -> None:
    """The stop summary: packets in, rejected, out, periods (steps) and timing."""
    echo = click.echo
    echo(f"received: {format_counts(stats['received'])}", err=True)  # type: ignore[arg-type]
    echo(f"rejected: {format_counts(stats['rejected'])}", err=True)  # type: ignore[arg-type]
    echo(f"sent:     {format_counts(stats['sent'])}", err=True)  # type: ignore[arg-type]
    # `gs --lockstep` counts the POSEs it answered: one fewer, the first step being its kick's
    what = " (one a new command, the ground station's kick first)" if lockstep else ""
    # lockstep: the speed is the flight's, from the first command to the last step, not the
    # run's (the wait for the ground station before it and after it)
    took = (
        f"in {stats['stepping_wall_s']:.2f} s from the first command to the last step "
        f"({stats['wall_time_s']:.2f} s running)"
        if lockstep
        else f"in {stats['wall_time_s']:.2f} s"
    )
    echo(
        f"{stats['steps']} periods{what}, simulated {stats['sim_time_s']:.2f} s {took}, "
        f"late steps {stats['late_steps']}, worst step {stats['worst_step_ms']:.3f} ms, "
        f"watchdog trips {stats['watchdog_trips']}, repeats {stats.get('repeats', 0)}",
        err=True,
    )


def _start_cameras(
    sim: Any,
    port: int,
    host: str,
    lockstep: bool,
    renderer: str,
    render_in: str,
    log: Callable[[str], None],
    tap: Any = None,
    buttons: Any = None,
) -> Any:
    """The cameras (airobots.sim.render_stream), hooked into the simulator's steps and buttons."""
    from airobots.sim.render_stream import CameraStreamOptions, attach_cameras

    options = CameraStreamOptions(
        host=host,
        port=port,
        renderer=renderer,
        render_in=render_in,
        lockstep=lockstep,
        tap=tap,
    )
    return attach_cameras(sim, options, log, buttons)


@click.command()
@click.option(
    "--vehicle",
    "vehicle_file",
    type=FileArg(ERROR, as_path=True),
    help="Vehicle TOML (merged over the default DFMAV).",
)
@click.option(
    "--scene",
    "scene_file",
    type=FileArg(ERROR, as_path=True),
    help="Scene TOML (merged over the default arena).",
)
@click.option(
    "--lockstep", is_flag=True, help="Step one period per WRENCH/CINPUTS instead of real time."
)
@click.option(
    "--realtime-factor",
    type=POSITIVE,
    default=1.0,
    show_default=True,
    help="Simulated seconds per wall second (real-time mode).",
)
@click.option("--duration", type=NON_NEGATIVE, default=None, help="Stop after S simulated seconds.")
@click.option(
    "--port-offset",
    type=int,
    default=0,
    show_default=True,
    help="Add N to every port of PROTOCOL.md.",
)
@click.option(
    "--gs-host",
    default=DEFAULT_HOST,
    show_default=True,
    help="Ground-station host: telemetry goes there; commands are taken from it.",
)
@click.option(
    "--gs-port",
    type=PORT,
    default=None,
    help="The ground station's source port: WRENCH/CINPUTS/EEFORCE/MINPUTS from another "
    "port of its host are foreign_source (default: learn it from the first valid command).",
)
@click.option("--listen-host", default=DEFAULT_HOST, show_default=True, help="Address to bind.")
@click.option(
    "--allow-from", multiple=True, help="Another host allowed to send commands (repeatable)."
)
@click.option(
    "--stats-json",
    type=FileArg(ERROR, as_path=True),
    help="Write the counters as JSON on stop.",
)
@click.option("--gui", is_flag=True, help="Open PyBullet's window.")
@click.option("--fixed-base", is_flag=True, help="Test stand: hold the vehicle in place.")
@click.option("--no-manipulator", is_flag=True, help="The bare vehicle, without its delta arm.")
@click.option(
    "--physics-hz",
    type=int,
    default=1000,
    show_default=True,
    help="PyBullet step rate, a multiple of the 500 Hz tick (higher is slower, finer).",
)
@click.option("--print-vehicle", is_flag=True, help="Print the effective vehicle file and exit.")
@click.option(
    "--record",
    "record_file",
    type=FileArg(ERROR, as_path=True),
    help="Record every datagram, raw and decoded, into this MCAP file.",
)
@click.option(
    "--split-size",
    "split_size_mb",
    type=SPLIT_SIZE,
    metavar="MB",
    help=f"--record: start a new numbered file (NAME_000.mcap, ...) {SPLIT_SIZE_HELP}.",
)
@click.option(
    "--split-duration",
    "split_duration_s",
    type=SPLIT_DURATION,
    metavar="S",
    help=f"--record: start a new numbered file {SPLIT_DURATION_HELP}.",
)
@click.option(
    "--cameras",
    is_flag=True,
    help="Render the stereo pair and the operator view; IMAGE frames to the ground station's 9040.",
)
@click.option(
    "--renderer",
    type=click.Choice(["auto", "tiny", "egl"]),
    default="auto",
    show_default=True,
    help="Camera renderer: EGL on hardware OpenGL, else TinyRenderer.",
)
@click.option(
    "--render-in",
    type=click.Choice(["auto", "inline", "process"]),
    default="auto",
    show_default=True,
    help="Render in the step (lockstep default) or in worker processes (real-time default).",
)
@spin_us_option("the next command")
@FORCE
@live_options
@handle_errors
def command(
    vehicle_file: Path | None,
    scene_file: Path | None,
    lockstep: bool,
    realtime_factor: float,
    duration: float | None,
    port_offset: int,
    gs_host: str,
    gs_port: int | None,
    listen_host: str,
    allow_from: tuple[str, ...],
    stats_json: Path | None,
    gui: bool,
    fixed_base: bool,
    no_manipulator: bool,
    physics_hz: int,
    print_vehicle: bool,
    record_file: Path | None = None,
    cameras: bool = False,
    renderer: str = "auto",
    render_in: str = "auto",
    spin_us: int = DEFAULT_SPIN_US,
    force: bool = False,
    live: tuple[str, ...] = (),
    rerun_url: str = "",
    foxglove_host: str = "127.0.0.1",
    foxglove_port: int = 8765,
    split_size_mb: float | None = None,
    split_duration_s: float | None = None,
) -> None:
    """Run the simulator: WRENCH/CINPUTS/SIMCTL on 9020, MINPUTS/EEFORCE on 9021;
    POSE+OMEGA to 9030, MSTATE to 9031, WAYPOINTS to 9032 of the ground station."""
    from airobots.models.scene import load_scene
    from airobots.models.vehicle import load_vehicle, vehicle_to_toml
    from airobots.outputs import OutputPolicy, prepare_output

    inputs = [vehicle_file, scene_file]
    if record_file is None and (split_size_mb is not None or split_duration_s is not None):
        raise click.UsageError("--split-size and --split-duration split the --record file")
    # outputs refused now, before PyBullet starts, not after the flight
    if record_file is not None:
        OutputPolicy.of([*inputs, stats_json], force).check(record_file)
    if stats_json is not None:
        OutputPolicy.of([*inputs, record_file], force).check(stats_json)
    vehicle = load_vehicle(vehicle_file)
    if print_vehicle:
        click.echo(vehicle_to_toml(vehicle), nl=False)
        return
    from airobots.sim import ServerOptions, SimOptions, SimServer, Simulator

    physics_substeps = SimOptions.substeps_for_hz(physics_hz)

    scene = load_scene(scene_file)
    ports = DEFAULT_PORTS.with_offset(port_offset)  # a ConfigError past 1..65535
    options = ServerOptions(
        ports=ports,
        listen_host=listen_host,
        gs_host=gs_host,
        gs_port=gs_port,
        allow_from=allow_from,
        lockstep=lockstep,
        realtime_factor=realtime_factor,
        duration_ns=None if duration is None else round(duration * 1e9),
        lockstep_spin_ns=spin_us * 1000,
    )
    sim = Simulator(
        vehicle,
        scene,
        SimOptions(
            physics_substeps=physics_substeps,
            fixed_base=fixed_base,
            manipulator=not no_manipulator,
            gui=gui,
        ),
    )
    recorder = None
    log = lambda line: click.echo(line, err=True)  # noqa: E731
    hub = open_live(live, rerun_url, foxglove_host, foxglove_port, vehicle, scene)
    live_config = None
    if hub is not None:
        from airobots.recorder.flight_recorder import RecorderConfig

        live_config = RecorderConfig(flush_types=live_flush_types())
    # --live without --record: the recorder decodes for the viewers and writes nowhere
    scratch = (
        tempfile.TemporaryDirectory(prefix="airobots-live-") if hub and not record_file else None
    )
    if scratch is not None:
        from airobots.recorder.sim_recording import live_only_recorder

        recorder = live_only_recorder(scratch.name, vehicle, hub, live_config)
    if record_file is not None:
        from airobots.recorder.flight_recorder import RecorderConfig
        from airobots.recorder.sim_recording import sim_log, sim_recorder

        base = live_config or RecorderConfig()
        split = dataclasses.replace(
            base,
            split_bytes=None if split_size_mb is None else int(split_size_mb * 1e6),
            split_duration_ns=None if split_duration_s is None else round(split_duration_s * 1e9),
            # lockstep: a slow step (camera frames) is no silence of the ground station
            watchdog_ns=None if lockstep else base.watchdog_ns,
        )
        try:
            recorder = sim_recorder(
                record_file,
                vehicle,
                vehicle_to_toml(vehicle),
                scene_file,
                config=split,
                force=force,
                inputs=[vehicle_file, stats_json],
                live=hub,
            )
        except BaseException:
            if hub is not None:
                hub.close()
            raise
        from airobots.flows.flightfiles import attach_sim_options  # `airobots check` steps alike

        attach_sim_options(recorder, sim.options)
        log = sim_log(recorder, log)
    ran = False
    try:
        try:
            # the recorder's tick while the loop waits: its 0.5 s flush holds when idle too
            idle = recorder.tick if recorder is not None else None
            server = SimServer(sim, options, log=log, packet_tap=recorder, on_idle=idle)
        except BaseException:
            if recorder is not None:  # never started: an existing --record file stays
                recorder.discard()
            raise
        streamer = None
        try:
            if cameras:
                streamer = _start_cameras(
                    sim,
                    ports.image,
                    gs_host,
                    lockstep,
                    renderer,
                    render_in,
                    log,
                    recorder,
                    server.buttons,
                )

            def on_signal(signum: int, frame: FrameType | None) -> None:
                server.stop()

            signal.signal(signal.SIGINT, on_signal)
            signal.signal(signal.SIGTERM, on_signal)
            stats = server.run().as_dict()
            ran = True
        finally:
            server.close()
            if streamer is not None:
                for line in streamer.stats().lines():
                    log(line)
                streamer.close()
    finally:
        sim.close()
        if recorder is not None and not recorder.closed:
            # SIGINT/SIGTERM stop the loop (a complete file); an error cuts it: kept partial
            rec_stats = recorder.close(complete=ran).as_dict()
            if record_file is not None:
                files = rec_stats.get("files") or [str(record_file)]
                into = (
                    files[0]
                    if len(files) == 1
                    else f"{files[0]} .. {files[-1]} ({len(files)} files)"
                )
                click.echo(f"recorded {rec_stats['datagrams']} datagrams into {into}", err=True)
            echo_live(rec_stats, err=True)
        if scratch is not None:
            scratch.cleanup()
    print_stats(stats, lockstep)
    if stats_json is not None:
        with prepare_output(stats_json, [*inputs, record_file], force) as tmp:
            tmp.write_text(json.dumps(stats, indent=2) + "\n")
    sys.stdout.flush()

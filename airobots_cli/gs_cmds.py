"""`airobots gs`, `airobots joystick` and `airobots demo`: parse, wire, print."""

from __future__ import annotations

import json
import signal
from collections import Counter
from pathlib import Path
from typing import Any

import click

from airobots.codecs import DEFAULT_PORTS
from airobots.control.station_files import make_station
from airobots.errors import Interrupted
from airobots_cli.common import (
    DEFAULT_SPIN_US,
    ERROR,
    FORCE,
    NON_NEGATIVE,
    POSITIVE,
    FileArg,
    format_counts,
    handle_errors,
    parse_host_port,
    spin_us_option,
)
from airobots_cli.haptic_cmd import open_haptic
from airobots_cli.live_opts import live_options, open_live

OUTPUTS = click.Choice(["wrench", "cinputs"])
TOOL_OUTPUTS = click.Choice(["eeforce", "minputs"])


def _stop_on_signals(stop: Any) -> None:
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop())


@click.command("gs")
@click.option(
    "--mission",
    "mission_file",
    type=FileArg(ERROR),
    default=None,
    help="Mission TOML flown in automatic mode (button 1 held).",
)
@click.option(
    "--output",
    type=OUTPUTS,
    default="wrench",
    show_default=True,
    help="Vehicle command: the resultant wrench, or servo inputs through allocation.",
)
@click.option(
    "--tool-output",
    type=TOOL_OUTPUTS,
    default="eeforce",
    show_default=True,
    help="Manipulator command: end-effector force, or joint torques J^T F.",
)
@click.option(
    "--port-offset", type=int, default=0, show_default=True, help="Added to every PROTOCOL.md port."
)
@click.option(
    "--sim-host",
    default="127.0.0.1",
    show_default=True,
    help="Where the simulator (or vehicle) listens.",
)
@click.option(
    "--listen-host",
    default="127.0.0.1",
    show_default=True,
    help="Address the ground station binds.",
)
@click.option("--vehicle", "vehicle_file", type=FileArg(ERROR), default=None)
@click.option(
    "--gains",
    "gains_file",
    type=FileArg(ERROR),
    default=None,
    help="Controller gains TOML over the default.",
)
@click.option(
    "--autopilot",
    is_flag=True,
    help="Press the buttons for the mission (no joypad needed): start, take off, "
    "automatic mode, land, stop.",
)
@click.option(
    "--lockstep",
    is_flag=True,
    help="The simulator runs in lockstep: send the first command to start it.",
)
@click.option("--duration", type=NON_NEGATIVE, default=None, help="Stop after S s of telemetry.")
@click.option(
    "--haptic",
    "haptic_spec",
    default=None,
    metavar="udp:HOST:PORT|sdl[:INDEX]",
    help="Send the tool's contact force as HAPTIC every period (udp:HOST:PORT, e.g. "
    "udp:127.0.0.1:9050) or render it on an SDL2 force-feedback device or rumble pad "
    "(sdl[:INDEX]); HAPTICDEV on the hapticdev port (9011) then drives the tool in free flight.",
)
@click.option(
    "--mission-timeout",
    type=POSITIVE,
    default=300.0,
    show_default=True,
    help="--autopilot: a mission not done after S s of flight ends with exit 1.",
)
@click.option(
    "--resend-ms",
    type=POSITIVE,
    default=30.0,
    show_default=True,
    help="--lockstep: send the last command again when its telemetry has not come in MS ms.",
)
@click.option(
    "--no-publish",
    is_flag=True,
    help="Do not send the plan (WAYPOINTS) and each period's REFERENCE to the simulator "
    "(which records them for compare and replay).",
)
@click.option(
    "--stats-json",
    metavar="PATH|-",
    help="On stop, write what the station counted (packets, events, haptics) as JSON to "
    "PATH, or as the last line of stdout with '-' (stdout has a summary of it otherwise).",
)
@FORCE
@spin_us_option("telemetry")
@handle_errors
def command(
    mission_file: str | None,
    output: str,
    tool_output: str,
    port_offset: int,
    sim_host: str,
    listen_host: str,
    vehicle_file: str | None,
    gains_file: str | None,
    autopilot: bool,
    lockstep: bool,
    duration: float | None,
    haptic_spec: str | None = None,
    mission_timeout: float = 300.0,
    resend_ms: float = 30.0,
    spin_us: int = DEFAULT_SPIN_US,
    no_publish: bool = False,
    stats_json: str | None = None,
    force: bool = False,
) -> None:
    """Ground station: JOYSTICK (9010) and telemetry in, WRENCH|CINPUTS and EEFORCE|MINPUTS out."""
    from airobots.control.pilot import MissionPilot
    from airobots.control.udp import GroundStation, GroundStationOptions
    from airobots.control.watch import WatchLimits
    from airobots.errors import ControlError
    from airobots.outputs import OutputPolicy, prepare_output

    inputs = [f for f in (mission_file, gains_file, vehicle_file) if f is not None]
    if stats_json not in (None, "-"):  # refused before the flight, not after
        OutputPolicy.of(inputs, force).check(stats_json)
    core, mission = make_station(
        vehicle_file, gains_file, mission_file, output, tool_output, mission_default=autopilot
    )
    ports = DEFAULT_PORTS.with_offset(port_offset)
    options = GroundStationOptions(
        ports=ports,
        sim_host=sim_host,
        listen_host=listen_host,
        duration_ns=None if duration is None else int(duration * 1e9),
        spin_ns=spin_us * 1000,
        resend_ns=max(1, round(resend_ms * 1e6)),
        watch=WatchLimits(mission_timeout_ns=round(mission_timeout * 1e9) if autopilot else None),
        abort_on_fatal=autopilot,  # a mission flown alone must not go on after a fatal event
        publish_plan=not no_publish,
    )
    pilot = MissionPilot(land=mission.land) if autopilot and mission is not None else None
    haptic = open_haptic(core, haptic_spec, ports.hapticdev, listen_host)
    try:
        gs = GroundStation(
            core, options, pilot=pilot, log=click.echo, on_step=haptic.on_step if haptic else None
        )
    except BaseException:
        if haptic is not None:
            haptic.close()
        raise
    _stop_on_signals(gs.stop)
    click.echo(
        f"ground station on {listen_host}: joystick {ports.joystick}, telemetry "
        f"{ports.telemetry}/{ports.mstate}; commands ({output}, {tool_output}) to "
        f"{sim_host}:{ports.vehicle}/{ports.manipulator}"
        + (f"; mission {mission.name}" if mission else "")
        + (f"; {haptic.output.description}, HAPTICDEV on {ports.hapticdev}" if haptic else "")
    )
    try:
        if lockstep:
            gs.kick()
        run = gs.run(lockstep=lockstep)
    finally:
        gs.close()
        if haptic is not None:
            haptic.close()
    stats = run.as_dict()
    if haptic is not None:
        stats["haptic"] = haptic.stats()
    for line in summary_lines(stats):
        click.echo(line)
    if stats_json == "-":
        click.echo(json.dumps(stats))  # one line, the last of stdout
    elif stats_json is not None:
        with prepare_output(stats_json, inputs, force) as tmp:
            Path(tmp).write_text(json.dumps(stats, indent=2) + "\n", encoding="utf-8")
    click.echo(closing_line(stats["steps"], lockstep), err=True)
    if run.aborted is not None:
        raise ControlError(f"mission aborted: {run.aborted}")


def summary_lines(stats: dict[str, Any]) -> list[str]:
    """The end of a ground-station run in a few lines (the whole in `--stats-json`)."""
    kinds = Counter(str(e.get("kind")) for e in stats["events"])
    lines = [
        f"received: {format_counts(stats['received'])}",
        f"rejected: {format_counts(stats['rejected'])}",
        f"sent:     {format_counts(stats['sent'])}",
        f"re-sent {stats['resends']}, duplicates {stats['duplicates']}, periods without "
        f"OMEGA {stats['missing_omega']}, without MSTATE {stats['missing_mstate']}; "
        f"events: {format_counts(dict(kinds))}",
    ]
    haptic = stats.get("haptic")
    if haptic is not None:
        lines.append(
            f"haptic: {haptic['sent']} sent ({haptic['output']}), received "
            f"{format_counts(haptic['received'])}, rejected {format_counts(haptic['rejected'])}"
        )
    return lines


def closing_line(steps: int, lockstep: bool) -> str:
    """What the ground station counted, in the words of `airobots sim`'s closing line."""
    line = f"ground station: {steps} periods (each a POSE answered with a command)"
    if lockstep:  # the simulator's first step answers the kick, before any POSE
        line += f"; the lockstep simulator counts {steps + 1}, its first for the kick"
    return line


@click.command("joystick")
@click.option("--list", "list_only", is_flag=True, help="List the gamepads SDL2 sees, and exit.")
@click.option("--device", type=int, default=0, show_default=True, help="SDL joystick index.")
@click.option(
    "--gs",
    "gs_address",
    default="127.0.0.1:9010",
    show_default=True,
    help="Ground station HOST:PORT to send JOYSTICK to.",
)
@click.option(
    "--mapping",
    "mapping_file",
    type=FileArg(ERROR),
    default=None,
    help="Axis and button mapping TOML (default: airobots/data/joystick/gamepad.toml).",
)
@click.option("--duration", type=NON_NEGATIVE, default=None, help="Stop after S s.")
@handle_errors
def joystick(
    list_only: bool, device: int, gs_address: str, mapping_file: str | None, duration: float | None
) -> None:
    """Read a USB gamepad (SDL2) and send JOYSTICK at 100 Hz."""
    from airobots.control.gamepad import list_devices, load_mapping, open_device, stream_joystick

    if list_only:
        devices = list_devices()
        if not devices:
            click.echo("no joystick found")
        for d in devices:
            click.echo(f"{d.index}: {d.name} ({d.axes} axes, {d.buttons} buttons, guid {d.guid})")
        return
    mapping = load_mapping(mapping_file)
    dest = parse_host_port(gs_address)
    info, read = open_device(device)
    click.echo(f"{info.name}: JOYSTICK at 100 Hz to {dest[0]}:{dest[1]} (Ctrl-C stops)")
    try:
        sent = stream_joystick(read, mapping, dest, duration)
    except KeyboardInterrupt:
        return
    click.echo(f"sent {sent} JOYSTICK packets")


def print_summary(r: dict[str, Any]) -> None:
    """The demo summary, one figure a line."""
    f = r["slide_force"]
    errors = r["waypoint_errors_m"]
    reached = sum(1 for e in errors if e <= 0.05)
    click.echo(
        f"{r['mission']} mission flown ({r['output']}, {r['tool_output']}, {r['mode']}) in "
        f"{r['wall_time_s']:.1f} s wall for {r['sim_time_s']:.1f} s simulated"
    )
    click.echo(f"  flight time                        {r['flight_time_s']:.1f} s")
    click.echo(f"  largest distance from planned path {r['max_path_deviation_m'] * 100:.1f} cm")
    click.echo(
        f"  waypoints within 5 cm              {reached}/{len(errors)} (closest: "
        + ", ".join(f"{e * 100:.1f}" for e in errors)
        + " cm)"
    )
    click.echo(
        f"  contact force while sliding        {f['mean_n']:.3f} N mean, {f['std_n']:.3f} N std "
        f"(min {f['min_n']:.2f} N, {f['lost_samples']} of {f['samples']} samples off the wall)"
    )
    for name, path in r["outputs"].items():
        click.echo(f"  {name:<34} {path}")
    for note in r["notes"]:
        click.echo(f"  note: {note}")


@click.command("demo")
@click.option(
    "--out",
    "out_dir",
    type=FileArg(ERROR, folder=True),
    default="out/demo",
    show_default=True,
    help="Directory for the log, the Rerun recording and the summary.",
)
@click.option("--output", type=OUTPUTS, default="wrench", show_default=True)
@click.option("--tool-output", type=TOOL_OUTPUTS, default="eeforce", show_default=True)
@click.option("--realtime", is_flag=True, help="Fly in real time instead of lockstep.")
@click.option("--gui", is_flag=True, help="Show PyBullet's window.")
@click.option("--no-replay", is_flag=True, help="Skip writing the Rerun recording.")
@click.option(
    "--udp",
    is_flag=True,
    help="Lockstep over real UDP on 127.0.0.1 (default: direct calls, same log).",
)
@click.option(
    "--cameras",
    is_flag=True,
    help="Fly with the stereo pair and the operator view on; their frames go into the log.",
)
@click.option(
    "--force",
    is_flag=True,
    help="Write into an --out folder holding files that are not an earlier demo's output.",
)
@live_options
@handle_errors
def demo(
    out_dir: str,
    output: str,
    tool_output: str,
    realtime: bool,
    gui: bool,
    no_replay: bool,
    udp: bool,
    cameras: bool,
    force: bool = False,
    live: tuple[str, ...] = (),
    rerun_url: str = "",
    foxglove_host: str = "127.0.0.1",
    foxglove_port: int = 8765,
) -> None:
    """Fly the default inspection mission end to end: simulator, ground station, recorder."""
    from airobots.flows.demo import check_demo_out, fly_demo

    check_demo_out(Path(out_dir), force)  # before any live view opens
    hub = None
    if live:
        from airobots.models.scene import load_scene
        from airobots.models.vehicle import load_vehicle

        hub = open_live(live, rerun_url, foxglove_host, foxglove_port, load_vehicle(), load_scene())
    try:
        result = fly_demo(
            Path(out_dir),
            output,
            tool_output,
            realtime,
            gui,
            replay=not no_replay,
            udp=udp,
            cameras=cameras,
            live=hub,
            force=force,
        )
    except KeyboardInterrupt:  # not in flight (fly_demo says what it kept then)
        raise Interrupted("demo interrupted (not in flight: no partial log)") from None
    print_summary(result)

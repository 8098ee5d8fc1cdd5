"""Flight logs: record, import, recover, info, dump."""

from __future__ import annotations

import dataclasses
import json
import os
import re
import signal
import sys
from pathlib import Path
from typing import Any

import click

from airobots_cli.common import (
    BAD_INPUT,
    ERROR,
    FORCE,
    NON_NEGATIVE,
    PORT,
    SPLIT_DURATION,
    SPLIT_DURATION_HELP,
    SPLIT_SIZE,
    SPLIT_SIZE_HELP,
    FileArg,
    Finite,
    FlightArgs,
    flight_argument,
    flight_inputs,
    handle_errors,
    input_file,
    parse_host_port,
    quiet_broken_pipe,
    reading_errors,
)
from airobots_cli.live_opts import echo_live, live_flush_types, live_options, open_live

_RELAY = re.compile(r"^(?P<listen>.+):(?P<host>\[[^\]]+\]|[^:\[\]]+):(?P<port>\d+)$")


def parse_relay(text: str) -> tuple[tuple[str, int], tuple[str, int]]:
    """'LISTEN:HOST:PORT' (LISTEN is PORT or HOST:PORT) -> (listen address, target address)."""
    m = _RELAY.match(text.strip())
    if not m:
        raise click.BadParameter(f"expected LISTEN:HOST:PORT, got {text!r}")
    listen = parse_host_port(m["listen"])
    target = parse_host_port(f"{m['host']}:{m['port']}")
    return listen, target


def _config(
    image_format: str,
    compression: str,
    include: tuple[str, ...],
    exclude: tuple[str, ...],
    split_size_mb: float | None,
    split_duration_s: float | None,
    raw_only: bool,
) -> Any:
    from airobots.recorder.flight_recorder import RecorderConfig

    return RecorderConfig(
        compression=compression,
        image_format=image_format,
        include=include,
        exclude=exclude,
        split_bytes=None if split_size_mb is None else int(split_size_mb * 1e6),
        split_duration_ns=None if split_duration_s is None else round(split_duration_s * 1e9),
        decoded=not raw_only,
    )


def recording_options(func: Any) -> Any:
    """The options every command that writes a log shares."""
    options = [
        click.option(
            "--image-format",
            type=click.Choice(["raw", "png", "jpeg"]),
            default="raw",
            show_default=True,
            help="camera frames as foxglove.RawImage or CompressedImage",
        ),
        click.option(
            "--compression",
            type=click.Choice(["zstd", "lz4", "none"]),
            default="zstd",
            show_default=True,
            help="MCAP chunk compression",
        ),
        click.option(
            "--include", multiple=True, metavar="GLOB", help="record only matching topics"
        ),
        click.option("--exclude", multiple=True, metavar="GLOB", help="skip matching topics"),
        click.option(
            "--split-size",
            "split_size_mb",
            type=SPLIT_SIZE,
            metavar="MB",
            help=f"start a new numbered file {SPLIT_SIZE_HELP}",
        ),
        click.option(
            "--split-duration",
            "split_duration_s",
            type=SPLIT_DURATION,
            metavar="S",
            help=f"start a new numbered file {SPLIT_DURATION_HELP}",
        ),
        click.option("--raw-only", is_flag=True, help="raw channels only, no decoded ones"),
        FORCE,
        click.option(
            "--attach",
            multiple=True,
            type=FileArg(ERROR, exists=True),
            help="vehicle, scene or mission file to store in the log",
        ),
    ]
    for option in reversed(options):
        func = option(func)
    return func


def _counts(counts: dict[str, int], empty: str) -> str:
    """'a=1, b=2' in key order, or `empty` for no counts."""
    return ", ".join(f"{k}={v}" for k, v in sorted(counts.items())) or empty


def _print_summary(
    stats: dict[str, Any], as_json: bool, extra: dict[str, Any] | None = None
) -> None:
    if as_json:
        click.echo(json.dumps({**stats, **(extra or {})}))
        return
    rejected = _counts(stats["rejected"], "none")
    files = ", ".join(stats["files"])
    click.echo(
        f"recorded {stats['datagrams']} datagrams ({stats['bytes']} B, "
        f"{stats['duration_s']:.3f} s of log time) into {files}"
    )
    click.echo(
        f"rejected: {rejected}; frames: {stats['frames']} complete, "
        f"{stats['frames_dropped']} dropped, {stats['frames_incomplete']} incomplete; "
        f"events: {stats['events']}"
    )
    dropped = stats.get("frames_dropped_by_reason", {})
    fragments = stats.get("fragments_rejected", {})
    if dropped or fragments:
        click.echo(
            f"image channel: frames dropped {_counts(dropped, 'none')}; "
            f"fragments rejected {_counts(fragments, 'none')}"
        )


@click.command("record")
@click.option("-o", "--output", required=True, type=FileArg(ERROR), help="MCAP file to write")
@click.option(
    "--listen", multiple=True, metavar="[HOST:]PORT", help="UDP port to listen on (repeatable)"
)
@click.option(
    "--relay",
    multiple=True,
    metavar="LISTEN:HOST:PORT",
    help="bind LISTEN, forward to HOST:PORT, relay replies back (repeatable)",
)
@click.option(
    "--relay-drop",
    type=Finite(min=0.0, max=0.99),
    default=0.0,
    metavar="FRACTION",
    help="fault injection: each relay drops this fraction of what it forwards, at random",
)
@click.option("--relay-seed", type=int, default=None, help="seed of --relay-drop's choices")
@click.option(
    "--port-offset",
    type=int,
    default=0,
    show_default=True,
    help="the sim's and gs's --port-offset: a port listened on gets its PROTOCOL.md direction",
)
@click.option("--duration", type=NON_NEGATIVE, metavar="S", help="stop after S seconds")
@click.option("--json", "as_json", is_flag=True, help="print the summary as JSON")
@click.argument("more", nargs=-1, metavar="[PORT|LISTEN:HOST:PORT]...")
@recording_options
@live_options
@handle_errors
def record(
    output: str,
    listen: tuple[str, ...],
    relay: tuple[str, ...],
    more: tuple[str, ...],
    relay_drop: float,
    relay_seed: int | None,
    port_offset: int,
    duration: float | None,
    as_json: bool,
    image_format: str,
    compression: str,
    include: tuple[str, ...],
    exclude: tuple[str, ...],
    split_size_mb: float | None,
    split_duration_s: float | None,
    raw_only: bool,
    attach: tuple[str, ...],
    force: bool,
    live: tuple[str, ...] = (),
    rerun_url: str = "",
    foxglove_host: str = "127.0.0.1",
    foxglove_port: int = 8765,
) -> None:
    """Record UDP traffic to MCAP: listen on ports, or sit between two hosts as a relay.

    SIGINT or SIGTERM close the file cleanly and print a summary.
    """
    from airobots.codecs import DEFAULT_PORTS
    from airobots.recorder.capture import RelaySpec, UdpCapture
    from airobots.recorder.flight_recorder import FlightRecorder, default_metadata

    # `--listen 9030 9031` and `--relay A B`, as the issue writes them: the values
    # after the first go to whichever of the two options was given
    if more:
        if listen and relay:
            raise click.UsageError("with both --listen and --relay, repeat the option per value")
        if listen:
            listen = (*listen, *more)
        elif relay:
            relay = (*relay, *more)
        else:
            raise click.UsageError(f"unexpected argument {more[0]!r}")
    listen_addrs = [parse_host_port(p) for p in listen]
    relays = [
        RelaySpec(
            *parse_relay(r),
            drop_fraction=relay_drop,
            seed=None if relay_seed is None else relay_seed + i,
        )
        for i, r in enumerate(relay)
    ]
    if not listen_addrs and not relays:
        raise click.UsageError("give at least one --listen PORT or --relay LISTEN:HOST:PORT")
    ports = DEFAULT_PORTS.with_offset(port_offset)  # a ConfigError past 1..65535
    mode = "relay" if relays else "listen"
    config = _config(
        image_format, compression, include, exclude, split_size_mb, split_duration_s, raw_only
    )
    hub = open_live(live, rerun_url, foxglove_host, foxglove_port)
    if hub is not None:
        config = dataclasses.replace(config, flush_types=live_flush_types())
    try:
        recorder = FlightRecorder(
            output,
            config,
            metadata=default_metadata(mode),
            attachments=attach,
            force=force,
            live=hub,
        )
    except BaseException:
        if hub is not None:
            hub.close()
        raise
    try:
        capture = UdpCapture(recorder, listen_addrs, relays, ports=ports)
    except BaseException:
        recorder.discard()  # nothing recorded: the file at `output` stays as it was
        raise
    previous = {
        s: signal.signal(s, lambda *_: capture.stop()) for s in (signal.SIGINT, signal.SIGTERM)
    }
    bound = ", ".join(f"{h}:{p}" for h, p in capture.bound)
    click.echo(f"recording {mode} on {bound} into {output} (Ctrl-C to stop)", err=True)
    click.echo(f"writing {recorder.writing} until the end", err=True)
    ran = False
    try:
        capture.run(duration)
        ran = True
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        capture.close()
        # SIGINT/SIGTERM end the capture (a complete file); an error cuts it: kept partial
        stats = recorder.close(complete=ran)
    _print_summary(stats.as_dict(), as_json, {"capture": vars(capture.stats)})
    if not as_json:
        c = capture.stats
        click.echo(
            f"capture: {c.received} received, {c.forwarded} forwarded, {c.replies} replies, "
            f"{c.kernel_drops} dropped by the kernel, {c.send_errors} send errors"
            + (f", {c.injected_drops} dropped by --relay-drop" if relay_drop else "")
        )
        echo_live(stats.as_dict())


def _is_ros2(source: str) -> bool:
    return os.path.isdir(source) or source.lower().endswith(".mcap")


def _ros2_options(source: str, pose_topic: str | None, frame: str | None) -> dict[str, Any]:
    """The ROS 2 importer's options: a progress bar on a terminal, the pose choice."""
    options: dict[str, Any] = {k: v for k, v in (("pose_topic", pose_topic), ("frame", frame)) if v}
    if _is_ros2(source):
        options["progress"] = sys.stderr.isatty()
    return options


@click.command("import")
@click.argument("source", type=click.Path())
@click.option("-o", "--output", required=True, type=FileArg(ERROR), help="MCAP file to write")
@click.option("--json", "as_json", is_flag=True, help="print the report as JSON")
@click.option(
    "--port", "ports", multiple=True, type=PORT, help="keep only datagrams from or to this port"
)
@click.option("--rigid-body", help="OptiTrack CSV: the rigid body to import (default: the one)")
@click.option(
    "--up-axis", type=click.Choice(["y", "z"]), help="OptiTrack CSV: Motive's up axis (default y)"
)
@click.option("--pose-topic", help="ROS 2 bag: the pose topic (default: the one pose-like topic)")
@click.option("--frame", help="ROS 2 bag: the TF child frame to take as the vehicle pose")
@recording_options
@handle_errors
def import_(
    source: str,
    output: str,
    as_json: bool,
    ports: tuple[int, ...],
    rigid_body: str | None,
    up_axis: str | None,
    pose_topic: str | None,
    frame: str | None,
    image_format: str,
    compression: str,
    include: tuple[str, ...],
    exclude: tuple[str, ...],
    split_size_mb: float | None,
    split_duration_s: float | None,
    raw_only: bool,
    attach: tuple[str, ...],
    force: bool,
) -> None:
    """Import a capture (.pcap, .pcapng), a ROS 2 bag (folder or .mcap) or a foreign log
    into a flight MCAP file."""
    from airobots.recorder.importers import import_file

    if not (_is_ros2(source) and Path(source).is_dir()):  # a rosbag2 bag is a folder
        input_file(source)
    elif not os.access(source, os.R_OK | os.X_OK):
        raise click.FileError(source, "permission denied")
    config = _config(
        image_format, compression, include, exclude, split_size_mb, split_duration_s, raw_only
    )
    given = (("rigid_body", rigid_body), ("up_axis", up_axis))
    options: dict[str, Any] = {k: v for k, v in given if v}
    options.update(_ros2_options(source, pose_topic, frame))
    report, recorder = import_file(
        source,
        output,
        dataclasses.replace(config, ports=frozenset(ports)),
        list(attach),
        options,
        force=force,
    )
    if as_json:
        click.echo(json.dumps({"import": report.as_dict(), **recorder.stats.as_dict()}))
        return
    skipped = _counts(report.skipped, "nothing")
    click.echo(f"read {report.frames_read} frames of {Path(source).name}; skipped {skipped}")
    _print_summary(recorder.stats.as_dict(), False)


@click.command("recover")
@click.argument("broken", type=click.Path())
@click.option("-o", "--output", required=True, type=FileArg(ERROR), help="repaired MCAP file")
@click.option("--json", "as_json", is_flag=True, help="print the report as JSON")
@FORCE
@handle_errors
def recover(broken: str, output: str, as_json: bool, force: bool) -> None:
    """Rebuild a complete, indexed MCAP file from a truncated one; say what was lost.

    BROKEN may name a recording killed mid-flight: its side file
    (BROKEN's stem + .partial + extension) is used; of several (a --force recording
    beside an earlier one's: stem + .partial-PID + extension) the newest, named.
    A split recording's name (or its folder) recovers the piece it never closed
    (STEM_NNN.partial.mcap); of several, each is named with its own command.
    """
    from airobots.errors import LogError
    from airobots.log.recover import recover as do_recover
    from airobots.outputs import prepare_output, side_files

    sides = side_files(broken) if not Path(broken).exists() else []
    if len(sides) == 1:
        click.echo(f"{broken} was never completed: recovering its side file {sides[0]}", err=True)
    elif sides:  # recordings forced beside an earlier one's side file: the last flown wins
        others = ", ".join(str(s) for s in sides[1:])
        click.echo(
            f"{broken} was never completed: recovering the newest of {len(sides)} side files: "
            f"{sides[0]} (older: {others}; `airobots recover SIDE_FILE -o FILE` takes another)",
            err=True,
        )
    if sides:
        broken = str(sides[0])
    elif not Path(broken).exists() or Path(broken).is_dir():
        broken = _unclosed_piece(broken)
    else:
        _note_newer_side_files(broken)
    input_file(broken)
    with prepare_output(output, [broken], force) as tmp:
        report = do_recover(broken, tmp)
        if report.messages == 0 and not report.complete:
            raise LogError(
                f"{broken}: no complete message before the damage ({report.stopped_by} "
                f"at byte {report.good_bytes} of {report.source_bytes}); no file written"
            )
    if as_json:
        click.echo(json.dumps(report.as_dict()))
        return
    if report.complete:
        click.echo(f"{broken} was complete: {report.messages} messages copied into {output}")
        return
    span = ""
    if report.first_ns is not None and report.last_ns is not None:
        span = f", {(report.last_ns - report.first_ns) / 1e9:.3f} s of log time"
    click.echo(
        f"recovered {report.messages} messages in {report.chunks} chunks{span} into {output}"
    )
    lost = f"lost the last {report.lost_bytes} B of {report.source_bytes} B ({report.stopped_by})"
    if report.lost_chunk_start_ns is not None and report.last_ns is not None:
        cut = report.lost_chunk_end_ns or report.lost_chunk_start_ns
        lost += (
            f"; a cut chunk held {max(0, cut - report.lost_chunk_start_ns) / 1e9:.3f} s "
            "(log time) of messages"
        )
    click.echo(lost)


def _unclosed_piece(name: str) -> str:
    """The side file of the piece a killed split recording never closed, the recording named
    by the name it was asked for or by its folder: `recover NAME.mcap` (or `recover FOLDER`)
    finds `NAME_NNN.partial.mcap`. `name` itself when it names no split recording; one error
    line naming each piece's command when several were never closed, or none."""
    from airobots.errors import LogError
    from airobots.log.pieces import closed_name, is_piece_side, pieces_of, unclosed_pieces

    p = Path(name)
    if p.is_dir():
        files = sorted(q for q in p.glob("*.mcap") if q.is_file())
        closed = [q for q in files if not is_piece_side(q)]
        unclosed = unclosed_pieces(closed) if closed else [q for q in files if is_piece_side(q)]
        if not closed and not unclosed:
            return name  # input_file: a folder, not a file
    else:
        closed = pieces_of(p)
        unclosed = unclosed_pieces(closed or [p.with_name(f"{p.stem}_000{p.suffix or '.mcap'}")])
        if not unclosed and not closed:
            return name
    if not unclosed:
        raise LogError(
            f"{name}: its {len(closed)} piece{'s' if len(closed) > 1 else ''} "
            f"{'were all' if len(closed) > 1 else 'was'} closed: nothing to recover "
            f"(`airobots info {name}` reads the set)"
        )
    if len(unclosed) > 1:
        first = unclosed[0]
        raise LogError(
            f"{name}: {len(unclosed)} pieces were never closed "
            f"({', '.join(u.name for u in unclosed)}): recover each into its closed name to "
            f"add it to the set, `airobots recover {first} -o {closed_name(first)}`, ..."
        )
    side = unclosed[0]
    click.echo(
        f"{name}: its piece {closed_name(side).name} was never closed: recovering its side "
        f"file {side} (name the output {closed_name(side)} to add it to the set)",
        err=True,
    )
    return str(side)


@click.command("info")
@flight_argument("file")
@click.option("--json", "as_json", is_flag=True, help="print as JSON")
@reading_errors
def info(file: FlightArgs, as_json: bool) -> None:
    """Duration, per-channel counts and rates, gaps, rejections, frames, metadata.

    LOG... is one flight: a file, or the pieces of a split recording (the files, their
    folder, a quoted glob, or the name the recording was asked for)."""
    from airobots.log.info import log_info
    from airobots.log.reader import open_log

    with open_log(file) as log:
        result = log_info(log)
    _note_newer_side_files(file)
    try:
        _print_info(result, as_json)
    except BrokenPipeError:
        quiet_broken_pipe()


def _note_newer_side_files(given: FlightArgs | str) -> None:
    """On stderr, the side files of a later recording of the one file given, killed: that
    flight is not the one read."""
    from airobots.outputs import newer_side_files

    names = [given] if isinstance(given, str) else list(given)
    if len(names) != 1 or not Path(names[0]).is_file():
        return
    for side in newer_side_files(names[0]):
        click.echo(
            f"note: {side} is newer than {names[0]} (a later recording of it, killed or "
            f"interrupted): `airobots recover {side} -o FILE` saves it",
            err=True,
        )


def _print_info(result: Any, as_json: bool) -> None:
    if as_json:
        click.echo(json.dumps(result.as_dict()))
        return
    sim = (
        f" ({result.sim_duration_s:.3f} s of sim time)" if result.sim_duration_s is not None else ""
    )
    # log time is the datagrams' span; other messages (an importer's start and end events)
    # may lie outside it
    span_ns = result.end_ns - result.start_ns if result.messages else 0
    over = f" over {span_ns / 1e9:.3f} s" if abs(span_ns / 1e9 - result.duration_s) >= 5e-4 else ""
    click.echo(
        f"{result.path}: {result.duration_s:.3f} s of log time{sim}, {result.messages} messages"
        f"{over}, {result.datagrams} datagrams"
    )
    if result.files:
        click.echo(f"files: {len(result.files)} pieces, {result.files[0]} .. {result.files[-1]}")
    for start, step in result.sim_restarts:
        click.echo(
            f"sim clock restarted at {start:.3f} s of log time (stepped back {-step:.3f} s): "
            "segments added up in the sim duration and rates"
        )
    # min, mean and max Hz on the channel's clock (sim where it has one), the mean in log
    # time beside; gaps "-" where none are computed (no packet type: nothing to miss)
    click.echo(
        f"{'topic':<28} {'schema':<30} {'count':>8} {'min Hz':>8} {'mean Hz':>8} {'max Hz':>8} "
        f"clock {'log Hz':>8} gaps"
    )
    for c in result.channels:
        gaps = "-" if c.gaps is None else str(len(c.gaps))
        click.echo(
            f"{c.topic:<28} {c.schema:<30} {c.count:>8} {c.rate_min_hz:>8.1f} "
            f"{c.rate_mean_hz:>8.1f} {c.rate_max_hz:>8.1f} {c.clock:<5} {c.rate_log_hz:>8.1f} "
            f"{gaps}"
        )
        if c.repeated:
            click.echo(f"    {c.repeated} re-sent (the Timestamp before), not in the rates")
        for start, length in (c.gaps or [])[:5]:
            click.echo(f"    gap at {start:.3f} s (log time) for {length:.3f} s ({c.clock} time)")
    click.echo(f"rejections: {_counts(result.rejections, 'none')}")
    click.echo(f"frames: {result.frames_complete} complete, {result.frames_incomplete} incomplete")
    for name, meta in result.metadata.items():
        click.echo(f"metadata {name}:")
        for k, v in sorted(meta.items()):
            click.echo(f"    {k}: {v}")
    for name, size in result.attachments.items():
        click.echo(f"attachment {name}: {size} B")


@click.command("dump")
@flight_argument("file")
@click.option(
    "--type", "types", metavar="T,...", help="packet types, comma-separated (e.g. WRENCH,POSE)"
)
@click.option(
    "--direction", type=click.Choice(["in", "out"]), help="to (in) or from (out) the vehicle"
)
@click.option("--start", type=NON_NEGATIVE, metavar="S", help="from S seconds after the log starts")
@click.option("--end", type=NON_NEGATIVE, metavar="S", help="up to S seconds after the log starts")
@click.option(
    "--format", "fmt", type=click.Choice(["text", "json", "csv"]), default="text", show_default=True
)
@click.option("--bad-only", is_flag=True, help="only rejected datagrams")
@click.option("--hex", "with_hex", is_flag=True, help="add the datagram bytes in hex")
@click.option(
    "--sim-time",
    "sim",
    is_flag=True,
    help=(
        "add each packet's sim time (s, its own Timestamp on the POSE clock; a rejected one"
        " between its channel's accepted ones, as info counts it; '-' where the log has no"
        " clock for it; reads twice)"
    ),
)
@click.option("-o", "--output", type=FileArg(BAD_INPUT), help="write the lines to this file")
@FORCE
@reading_errors
def dump(
    file: FlightArgs,
    types: str | None,
    direction: str | None,
    start: float | None,
    end: float | None,
    fmt: str,
    bad_only: bool,
    with_hex: bool,
    output: str | None,
    force: bool,
    sim: bool = False,
) -> None:
    """List the packets of a log in arrival order, one line a packet (LOG...: as `info`)."""
    from airobots.log.dump import DumpFilter, format_rows, rows_of
    from airobots.log.reader import open_log
    from airobots.outputs import prepare_output

    type_list = tuple(t.strip().upper() for t in types.split(",") if t.strip()) if types else None
    flt = DumpFilter(type_list, direction, start, end, bad_only)
    with open_log(file) as log:
        rows = rows_of(log, flt, with_hex, sim)
        if output is not None:
            n = 0
            with (
                prepare_output(output, flight_inputs(file), force) as tmp,
                open(tmp, "w", encoding="utf-8", newline="\n") as f,
            ):
                try:
                    for line in format_rows(rows, fmt, with_hex, sim):
                        f.write(line + "\n")
                        n += 1
                    f.flush()
                except OSError as err:  # a write fails without a file name: give it
                    if err.filename is None:
                        err.filename = output
                    raise
            click.echo(f"wrote {n} lines to {output}", err=True)
            return
        try:
            for line in format_rows(rows, fmt, with_hex, sim):
                click.echo(line)
        except BrokenPipeError:
            quiet_broken_pipe()

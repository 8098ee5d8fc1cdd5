"""`airobots replay` and `airobots compare`: flights into Rerun, planned against flown."""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING

import click

from airobots_cli.common import (
    BAD_INPUT,
    CHECK_FAILED,
    FORCE,
    NON_NEGATIVE,
    PLAN,
    PORT,
    FileArg,
    FlightArgs,
    flight_argument,
    flight_inputs,
    flight_name,
    plan_inputs,
    reading_errors,
)

if TYPE_CHECKING:
    from airobots.log.flight import Flight
    from airobots.viewers.plan import Plan

PLANNED_HELP = (
    "plan: a mission .toml, a CSV of t,x,y,z[,yaw] (NED), or another .mcap log (or split set)"
)


@contextmanager
def _progress(quiet: bool, what: str) -> Iterator[Callable[[int, int], None] | None]:
    """A tqdm bar on stderr (off when quiet or not a terminal)."""
    if quiet or not sys.stderr.isatty():
        yield None
        return
    from tqdm import tqdm

    bar = tqdm(desc=what, unit="chunk", file=sys.stderr, leave=False)

    def step(n: int, total: int) -> None:
        if bar.total != total:
            bar.total = total
        bar.update(n)

    try:
        yield step
    finally:
        bar.close()


def _load(log: FlightArgs, planned: str | None, quiet: bool) -> tuple[Flight, Plan | None]:
    from airobots.log.flight import load_overview
    from airobots.viewers.plan import load_plan

    with _progress(quiet, f"reading {flight_name(log).name}") as progress:
        # the comparison reads POSE, MSTATE's force, REFERENCE (with the waypoints and
        # events) only, gathered window by window into compact columns
        flight = load_overview(log, progress=progress)
    return flight, load_plan(flight, planned)


@click.command("replay")
@flight_argument("log")
@click.option("--planned", type=PLAN, help=PLANNED_HELP)
@click.option("--save", "save", type=FileArg(BAD_INPUT), help="write OUT.rrd (default)")
@click.option("--spawn", is_flag=True, help="open a Rerun viewer and stream into it")
@click.option("--serve", is_flag=True, help="serve the recording on 127.0.0.1 until Ctrl-C")
@click.option("--port", type=PORT, default=9876, show_default=True, help="gRPC port of --serve")
@click.option("--start", type=NON_NEGATIVE, help="skip the first S seconds of the log")
@click.option("--end", type=NON_NEGATIVE, help="stop at S seconds from the log's start")
@click.option("-q", "--quiet", is_flag=True, help="no progress bar")
@FORCE
@reading_errors
def command(
    log: FlightArgs,
    planned: str | None,
    save: str | None,
    spawn: bool,
    serve: bool,
    port: int,
    start: float | None,
    end: float | None,
    quiet: bool,
    force: bool,
) -> None:
    """Turn a flight log (recorded, simulated or imported) into a Rerun recording.

    LOG... is one flight: a file, or the pieces of a split recording (the files, their
    folder, a quoted glob, or the name the recording was asked for). Exit 2 for bad input."""
    if sum((save is not None, spawn, serve)) > 1:
        raise click.UsageError("give one of --save, --spawn and --serve")
    from airobots.errors import ViewerError
    from airobots.viewers.replay import WriterStopped, replay_file, replay_live

    t0 = time.perf_counter()
    if spawn or serve:
        mode = "spawn" if spawn else "serve"
        with _progress(quiet, f"replaying {flight_name(log).name}") as progress:
            rec, (flight, plan, stats), where = replay_live(
                log, mode, port, planned, start, end, progress
            )
        plan_text = plan.source if plan is not None else "no plan"
        rows = sum(stats.rows.values())
        click.echo(f"sent {rows} rows of {flight_name(log).name} ({plan_text}) to {where}")
        if serve:
            click.echo("serving on 127.0.0.1; Ctrl-C to stop", err=True)
            try:
                while True:
                    time.sleep(1.0)
            except KeyboardInterrupt:
                pass
        rec.disconnect()
        return
    from airobots.outputs import prepare_output

    out = save or str(flight_name(log).with_suffix(".rrd"))
    try:
        with (
            prepare_output(out, [*flight_inputs(log), *plan_inputs(planned)], force) as tmp,
            _progress(quiet, f"replaying {flight_name(log).name}") as progress,
        ):
            flight, plan, stats = replay_file(log, tmp, planned, start, end, progress)
            if not stats.rows:  # no message on any timeline: nothing to replay
                name = flight_name(log)
                raise ViewerError(f"{name} holds no messages: nothing to replay; no file written")
    except ViewerError as err:
        if isinstance(err.__cause__, WriterStopped) and err.__cause__.stuck:
            # the side file is gone (prepare_output); Rerun's threads wait behind the dead
            # writer, and its finaliser and exit handler would wait for them for good
            click.secho(f"error: {err}", fg="red", err=True)
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(BAD_INPUT)
        raise
    plan_text = plan.source if plan is not None else "no plan"
    rows = sum(stats.rows.values())
    sim_s = _warn_restarts(flight)
    click.echo(
        f"wrote {out}: {len(stats.rows)} entities, {rows} rows, {sim_s:.2f} s "
        f"of flight on its own clock, {flight.duration_s:.2f} s of log ({plan_text}) "
        f"in {time.perf_counter() - t0:.2f} s"
    )


def _warn_restarts(flight: Flight) -> float:
    """On stderr, each restart of the flight's POSE clock (a simulator started again under
    one recording, a clock set back): the `sim_time` timeline draws the segments over each
    other, `log_time` keeps them apart. The flight's sim duration (s), the segments added
    up."""
    from airobots.log.timebase import clock_restarts, segments_span_ns

    anchor = flight.anchor
    restarts = [] if anchor is None else clock_restarts(anchor.log_ns, anchor.sim_ns)
    for at_ns, step_ns in restarts:
        click.echo(
            f"warning: the sim clock restarted at {(at_ns - flight.start_ns) / 1e9:.3f} s of "
            f"log time (stepped back {-step_ns / 1e9:.3f} s): on the sim_time timeline its "
            "segments lie over each other; the log_time timeline keeps them apart",
            err=True,
        )
    if anchor is None or not restarts:
        return float(flight.sim_duration_s)
    return segments_span_ns(anchor.sim_ns) / 1e9


@click.command("compare")
@flight_argument("log")
@click.option("--planned", type=PLAN, help=PLANNED_HELP)
@click.option("--json", "as_json", is_flag=True, help="print the report as JSON")
@click.option("--plot", type=FileArg(BAD_INPUT), help="write a figure (PNG) here")
@click.option("--max-error", type=NON_NEGATIVE, help="exit 1 when the largest error passes METRES")
@click.option("-q", "--quiet", is_flag=True, help="no progress bar")
@FORCE
@reading_errors
def compare(
    log: FlightArgs,
    planned: str | None,
    as_json: bool,
    plot: str | None,
    max_error: float | None,
    quiet: bool,
    force: bool,
) -> None:
    """Planned against flown: position error, waypoints, path length, contact force
    (LOG...: as `replay`).

    Exit 0, 1 when the largest error passes --max-error, 2 for bad input."""
    from airobots.errors import ViewerError
    from airobots.outputs import OutputPolicy, prepare_output
    from airobots.viewers.compare import compare_flight, format_table

    if plot is not None:  # refused before the work, not after
        from airobots.viewers.plot import figure_format

        OutputPolicy.of([*flight_inputs(log), *plan_inputs(planned)], force).check(plot)
        figure_format(plot)
    if plot is None:  # the report alone: streamed, in memory that does not grow with the log
        from airobots.viewers.compare_stream import compare_log

        with _progress(quiet, f"reading {flight_name(log).name}") as progress:
            report, plan = compare_log(log, planned, progress=progress)
    else:  # the figure draws every sample
        flight, plan = _load(log, planned, quiet)
        report, series = compare_flight(flight, plan)
    if as_json:
        click.echo(json.dumps(report.as_dict(), indent=2))
    else:
        click.echo(format_table(report))
    if plot is not None:
        if plan is None or not plan.has_path:
            raise ViewerError("--plot needs a planned path; give one with --planned")
        from airobots.viewers.plot import plot_comparison

        with prepare_output(plot, [*flight_inputs(log), *plan_inputs(planned)], force) as tmp:
            plot_comparison(report, series, plan, tmp, flight)
        if not as_json:
            click.echo(f"figure: {plot}")
    if max_error is not None:
        if report.error_kind == "none":
            raise ViewerError("--max-error needs a planned path; give one with --planned")
        if report.error_m > max_error:
            click.secho(
                f"FAIL: largest {report.error_kind} error {report.error_m:.3f} m > {max_error:g} m",
                fg="red",
                err=True,
            )
            sys.exit(CHECK_FAILED)

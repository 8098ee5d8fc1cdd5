"""`airobots check` and `airobots diff`: golden logs as regression tests."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from airobots.errors import AirobotsError
from airobots_cli.common import (
    BAD_INPUT,
    CHECK_FAILED,
    NON_NEGATIVE,
    POSITIVE,
    FileArg,
    fail,
    interrupted,
    reading_errors,
)


def _echo_json(payload: object) -> None:
    click.echo(json.dumps(payload, indent=2, default=str))


@click.command("check")
@click.argument("logs", nargs=-1, required=True, type=click.Path(path_type=Path))
# the defaults are flows.check.Tolerances' (what each stands for: docs/golden-logs.md)
@click.option("--tolerance-pos", type=NON_NEGATIVE, default=5e-3, show_default=True, help="m")
@click.option("--tolerance-att", type=NON_NEGATIVE, default=5e-3, show_default=True, help="rad")
@click.option("--tolerance-rate", type=NON_NEGATIVE, default=0.05, show_default=True, help="rad/s")
@click.option(
    "--tolerance-force", type=NON_NEGATIVE, default=2.0, show_default=True, help="N (MSTATE)"
)
@click.option(
    "--tolerance-command-force",
    type=NON_NEGATIVE,
    default=0.25,
    show_default=True,
    help="N (WRENCH, EEFORCE; closed route)",
)
@click.option(
    "--tolerance-command-torque",
    type=NON_NEGATIVE,
    default=0.2,
    show_default=True,
    help="N m (WRENCH, EEFORCE, MINPUTS; closed route)",
)
@click.option(
    "--tolerance-servo",
    type=NON_NEGATIVE,
    default=96.0,
    show_default=True,
    help="counts (CINPUTS; closed route)",
)
@click.option("--exact", is_flag=True, help="Demand identical bytes.")
@click.option("--json", "as_json", is_flag=True, help="Print the reports as JSON.")
@click.option(
    "--jobs",
    type=click.IntRange(min=1),
    default=1,
    show_default=True,
    help="Re-fly on a local Ray cluster of this many processes.",
)
@click.option("--ray-address", help="Re-fly on this Ray cluster (default: $RAY_ADDRESS).")
@click.option(
    "--vehicle",
    type=FileArg(BAD_INPUT, as_path=True),
    help="Vehicle TOML to fly with instead of the log's own.",
)
@click.option(
    "--open-loop",
    is_flag=True,
    help="Real-flight log: re-simulate short windows from the measured states.",
)
@click.option("--every", type=POSITIVE, default=1.0, show_default=True, help="--open-loop: s")
@click.option(
    "--route",
    type=click.Choice(["auto", "closed", "open"]),
    default="auto",
    show_default=True,
    help="closed: simulator and ground station re-fly the recorded pilot input; open: the "
    "recorded commands into the simulator; auto: closed where the log carries its ground station.",
)
@reading_errors
def command(
    logs: tuple[Path, ...],
    tolerance_pos: float,
    tolerance_att: float,
    tolerance_rate: float,
    tolerance_force: float,
    tolerance_command_force: float,
    tolerance_command_torque: float,
    tolerance_servo: float,
    exact: bool,
    as_json: bool,
    jobs: int,
    ray_address: str | None,
    vehicle: Path | None,
    open_loop: bool,
    every: float,
    route: str,
) -> None:
    """Re-fly each LOG in a fresh lockstep simulator and compare POSE, OMEGA and MSTATE.

    The pieces of one split recording (its folder, a quoted glob, the name it was asked
    for, or its files given one by one) are one flight.

    Closed route (the default where the log carries its ground station): the
    ground station flies too, fed the recorded JOYSTICK, and its commands are
    compared as well. Open route: the recorded commands into the simulator.

    Exit 0 within the tolerances, 1 past them, 2 for bad input.
    """
    if open_loop:
        _open_loop(logs, vehicle, every, as_json)
        return
    from airobots.fingerprint import platform_fingerprint
    from airobots.flows.check import Tolerances, check_logs

    try:
        tol = Tolerances(
            tolerance_pos,
            tolerance_att,
            tolerance_rate,
            tolerance_force,
            tolerance_command_force,
            tolerance_command_torque,
            tolerance_servo,
        )
        run = check_logs(
            logs,
            tol,
            exact=exact,
            vehicle=vehicle,
            jobs=jobs,
            route=route,
            ray_address=ray_address,
        )
    except AirobotsError as err:
        fail(str(err), BAD_INPUT)
        return
    except KeyboardInterrupt:
        interrupted()
    if as_json:
        _echo_json(
            {
                "reports": [r.as_dict() for r in run.reports],
                "jobs": run.jobs,
                "wall_time_s": run.wall_time_s,
                "exit_code": run.exit_code,
                # the checking machine's numerics (each log's own are in its metadata)
                "platform": platform_fingerprint(),
            }
        )
    else:
        for report in run.reports:
            if report.error is not None:
                where = "" if report.path in report.error else f"{report.path}: "
                click.secho(f"error: {where}{report.error}", fg="red", err=True)
                continue
            lines = report.lines()
            click.secho(lines[0], fg="green" if report.ok else "red")
            for line in lines[1:]:
                click.echo(line)
        passed = sum(r.exit_code == 0 for r in run.reports)
        click.echo(
            f"{passed}/{len(run.reports)} passed in {run.wall_time_s:.2f} s ({run.jobs} job(s))"
        )
    sys.exit(run.exit_code)


def _open_loop(logs: tuple[Path, ...], vehicle: Path | None, every_s: float, as_json: bool) -> None:
    from airobots.flows.check import flight_label, flights_of
    from airobots.flows.openloop import open_loop_check

    reports = []
    for path in flights_of(logs):  # the pieces of one split recording are one flight
        try:
            reports.append(open_loop_check(path, vehicle=vehicle, every_s=every_s))
        except AirobotsError as err:
            fail(f"{flight_label(path)}: {err}", BAD_INPUT)
    if as_json:
        _echo_json([r.as_dict() for r in reports])
    else:
        for r in reports:
            for line in r.lines():
                click.echo(line)
    sys.exit(0)


@click.command("diff")
@click.argument("a", type=click.Path(path_type=Path))
@click.argument("b", type=click.Path(path_type=Path))
@click.option(
    "--tolerance",
    "tolerances",
    multiple=True,
    metavar="[CHANNEL:]FIELD=V | V",
    help="Threshold per field (repeat), or one for every field.",
)
@click.option("--json", "as_json", is_flag=True, help="Print the diff as JSON.")
@click.option("--all", "all_fields", is_flag=True, help="List every channel and field.")
@reading_errors
def diff(a: Path, b: Path, tolerances: tuple[str, ...], as_json: bool, all_fields: bool) -> None:
    """Per channel and per field, what differs between logs A and B, packets paired by
    their Timestamp (a re-sent or lost one is named as only in A or B; a sender clock
    offset between the logs, found on each channel's first packets, is taken off B's
    first). A and B may each be a split recording: its folder, a quoted glob, or the
    name it was asked for.

    Exit 0 when nothing differs past the tolerances, 1 when something does, 2 for bad input.
    """
    from airobots.flows.diff import diff_logs, parse_tolerances

    try:
        per_field, default = parse_tolerances(tolerances)
        report = diff_logs(a, b, per_field, default)
    except AirobotsError as err:
        fail(str(err), BAD_INPUT)
        return
    if as_json:
        _echo_json(report.as_dict())
    else:
        for line in report.lines(all_fields):
            click.echo(line)
    sys.exit(0 if report.identical else CHECK_FAILED)

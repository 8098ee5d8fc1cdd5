"""`airobots sweep`: a mission flown at every point of a parameter sweep, on Ray."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import click

from airobots.errors import AirobotsError
from airobots_cli.common import BAD_INPUT, NON_NEGATIVE, FileArg, fail, os_error_line

INTERRUPTED = 130

_FILE = FileArg(BAD_INPUT, as_path=True)


def _cell(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


@click.command("sweep")
@click.option("--mission", type=_FILE, help="Mission TOML (default: the shipped inspection).")
@click.option("--vehicle", type=_FILE, help="Vehicle TOML the swept keys override.")
@click.option("--gains", type=_FILE, help="Gains TOML the swept keys override.")
@click.option("--scene", type=_FILE, help="Scene TOML (default: the shipped arena).")
@click.option(
    "--set",
    "sets",
    multiple=True,
    required=True,
    metavar="KEY=V1,V2,...|KEY=START:STOP:COUNT",
    help="A swept vehicle or gains key (dotted, e.g. body.mass_kg); repeat for more keys.",
)
@click.option("--grid", "mode", flag_value="grid", default=True, help="Every combination.")
@click.option("--zip", "mode", flag_value="zip", help="The i-th value of every key together.")
@click.option("--out", "out_dir", type=click.Path(path_type=Path), required=True, help="DIR.")
@click.option("--workers", type=click.IntRange(1, 1024), default=1, show_default=True,
              help="Size of the local Ray cluster (ignored with --ray-address).")  # fmt: skip
@click.option("--ray-address", help="Join this Ray cluster (default: $RAY_ADDRESS, else local).")
@click.option("--output", type=click.Choice(["wrench", "cinputs"]), default="wrench",
              show_default=True, help="Vehicle command the ground station sends.")  # fmt: skip
@click.option("--max-error", type=NON_NEGATIVE, help="m: a point passes within this error.")
@click.option(
    "--force",
    is_flag=True,
    help="Replace a sweep already in DIR: its results and the point logs they name go first.",
)
@click.option("--quiet", is_flag=True, help="No progress bar.")
def command(
    mission: Path | None,
    vehicle: Path | None,
    gains: Path | None,
    scene: Path | None,
    sets: tuple[str, ...],
    mode: str,
    out_dir: Path,
    workers: int,
    ray_address: str | None,
    output: str,
    max_error: float | None,
    force: bool,
    quiet: bool,
) -> None:
    """Fly the mission in lockstep at every point and write DIR/point-NNN.mcap,
    DIR/results.json, DIR/results.csv and DIR/results.png.

    Exit 0 when every point flew (and passed --max-error), 1 otherwise, 2 for bad input,
    130 on Ctrl-C (the finished points are kept).
    """
    from airobots.flows.sweep import SweepConfig, run_sweep
    from airobots.flows.sweep_points import parse_set

    try:
        cfg = SweepConfig(
            axes=tuple(parse_set(s) for s in sets),
            out_dir=out_dir,
            zip_axes=mode == "zip",
            mission=mission,
            vehicle=vehicle,
            gains=gains,
            scene=scene,
            output=output,
            max_error_m=max_error,
            workers=workers,
            ray_address=ray_address,
            force=force,
            progress=not quiet,
        )
        run = run_sweep(cfg)
    except KeyboardInterrupt:  # before any point flew (the cluster starting): nothing kept
        fail("interrupted before any point flew", INTERRUPTED)
        return
    except AirobotsError as err:
        fail(str(err), BAD_INPUT)
        return
    except OSError as err:
        fail(os_error_line(err), BAD_INPUT)
        return
    keys = [a.name for a in cfg.axes]
    columns = ["index", *keys, "cross_track_max_m", "waypoint_misses", "slide_force_mean_n",
               "flight_time_s", "passed"]  # fmt: skip
    table = [columns] + [[_cell(r.get(c)) for c in columns] for r in run.rows]
    widths = [max(len(line[i]) for line in table) for i in range(len(columns))]
    for line in table:
        click.echo("  ".join(cell.rjust(w) for cell, w in zip(line, widths, strict=True)))
    for r in run.rows:
        if r["error"] is not None:
            click.secho(f"error: point {r['index']}: {r['error']}", fg="red", err=True)
    click.echo(
        f"{len(run.rows)}/{run.points} points in {run.wall_time_s:.1f} s on {run.cpus} CPU(s); "
        f"results in {run.out_dir}"
    )
    if run.interrupted:
        click.secho("interrupted: the finished points are kept", fg="yellow", err=True)
        sys.exit(INTERRUPTED)
    sys.exit(1 if run.failed else 0)
